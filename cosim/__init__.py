"""Co-simulation master: the controller FMU coupled to the pybullet occupant.

    from cosim import load_scenario, run
    result = run(load_scenario())          # the 5.0 G braced run
    result.timeseries, result.summary
"""
from cosim.core.scenario import Scenario, ScenarioError, load_scenario, paper_scenario, scenario_from_dict

__all__ = ["Result", "Scenario", "ScenarioError", "load_scenario", "paper_scenario", "run", "scenario_from_dict"]


def __getattr__(name: str):  # noqa: ANN202 - the lockstep master (numpy, pandas) is imported when first used
    if name in ("Result", "run"):
        from cosim.core import lockstep
        return getattr(lockstep, name)
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")
