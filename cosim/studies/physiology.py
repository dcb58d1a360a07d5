"""The physiological scenario set: the paper's six sled runs with a neural delay and first-order activation
dynamics inside the FMU (docs/design.md, "Neural delay and activation dynamics").

The paper's controller acts instantly; these runs ask what its gains do when the loop has a physiological
latency and the muscles a physiological activation lag. Their checks are the paper's, reported but not
enforced: the findings are the paper's, not physiology's.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

SCENARIO_SETS = ("paper", "physiological")

# Loop delay of both feedback paths: 45 ms, the neural transmission delay of the musculoskeletal
# postural-control model of Jiang P, Chiba R, Takakusaki K, Ota J (2014) "Stance postural control of a
# musculoskeletal model able to compensate neurological time delay", IEEE ROBIO 2014,
# doi:10.1109/ROBIO.2014.7090484 (45 ms transmission + 20 ms activation dynamics). It is consistent with
# the latencies measured in relaxed volunteers, which include the time for the perturbation to be
# sensed: EMG onset about 100 ms after the onset of a 1 g sled pulse (Ejima S, Ono K, Kaneoka K (2007) "A
# study on occupant kinematics behaviour and muscle activities during pre-impact braking based on
# volunteer tests", IRCOBI 2007) and about 130 ms in low-speed frontal sled tests (Whiplash and
# Biomechanics Literature database, entry 10015534, wbldb.lievers.net/10015534.html). The same delay
# on the force path is an assumption (no separate figure for the reaction-force loop was found); the
# README's delay-sensitivity table records what the delay changes.
LOOP_DELAY_S = 0.045

# Activation and deactivation time constants 10 ms and 40 ms: Thelen DG (2003) "Adjustment of muscle
# mechanics model parameters to simulate dynamic contractions in older adults", J Biomech Eng 125:70-77
# (the FMU's defaults for activation.tau_act / activation.tau_deact, set here explicitly).
TAU_ACT_S = 0.010
TAU_DEACT_S = 0.040


def physiological_fmu_parameters(delay: float = LOOP_DELAY_S) -> dict[str, Any]:
    """FMU parameters of the physiological set (`delay` overrides the loop delay of both paths)."""
    return {"delay.posture": delay, "delay.force": delay, "activation.dynamics": "first_order",
            "activation.tau_act": TAU_ACT_S, "activation.tau_deact": TAU_DEACT_S}


def scenario_overrides(scenario_set: str) -> dict[str, Any]:
    """Scenario fields that turn the paper's runs into those of `scenario_set`."""
    if scenario_set not in SCENARIO_SETS:
        raise ValueError(f"scenario set '{scenario_set}' is unknown (known: {', '.join(SCENARIO_SETS)})")
    return {} if scenario_set == "paper" else {"fmu_parameters": physiological_fmu_parameters()}


SENSITIVITY_DELAYS_S = (0.0, 0.010, 0.020, LOOP_DELAY_S, 0.070)


def delay_sensitivity(delays: tuple[float, ...] = SENSITIVITY_DELAYS_S, workers: int | None = None,
                      output_root: Path | None = None, fmu_path: Path | None = None) -> pd.DataFrame:
    """The six runs with activation dynamics and each loop delay in `delays` (both paths): one row per run."""
    from cosim.core.outputs import write_atomic
    from cosim.core.scenario import REPO
    from cosim.studies.validate import run_matrix, summary_table
    root = output_root or REPO / "results" / "delay_sensitivity"
    tables = []
    for delay in delays:
        results = run_matrix(root / f"delay_{1000 * delay:g}ms", workers, fmu_path,
                             fmu_parameters=physiological_fmu_parameters(delay), write_plots=False)
        table = summary_table(results)
        table.insert(0, "delay_ms", 1000 * delay)
        tables.append(table)
    result = pd.concat(tables, ignore_index=True)
    write_atomic(root / "sensitivity.csv", lambda tmp: result.to_csv(tmp, index=False, float_format="%.4g"))
    return result


def main(argv: list[str] | None = None) -> int:
    """`python -m cosim.studies.physiology`: the delay-sensitivity table (Markdown) of the physiological set."""
    import argparse
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    parser.add_argument("--output", type=Path, help="output folder (default results/delay_sensitivity)")
    args = parser.parse_args(argv)
    table = delay_sensitivity(workers=args.workers, output_root=args.output)
    columns = [c for c in ("delay_ms", "pulse", "condition", "complete", "head fwd (mm)", "head down (mm)",
                           "steering t0 (N)", "pedal R t0 (N)") if c in table.columns]
    print(table[columns].to_markdown(index=False, floatfmt=".1f"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
