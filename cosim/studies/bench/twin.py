"""Twin experiment: can the tuner recover gains it did not see?

"Test" curves come from one run with known gains (the paper's: posture P gains 8 / 10 / 2 rad^-1 for the
trunk and neck, arms and legs; force P and I gains 0.002 N^-1 and 0.1 N^-1 s^-1 at every contact). The
tuner starts from gains perturbed by factors 2 to 3 (up and down) and searches log-scaled bounds of
known / 6 .. known x 6. Entry point: `make twin` (or `python -m cosim.studies.bench.twin [--evaluations N]`), which writes
results/twin/: the test curves, the configuration, the study, recovery.md (known, start, found, error) and
sensitivity.md (the objective, and every channel's 1 - rating, with one gain alone at ×0.5, ×0.9, ×1.1 and
×1.5 of its known value: a gain the curves cannot identify leaves them near 0).

The channels are those a sled test measures (head excursions, pedal and wheel forces, joint angles from film
analysis); the ankle angle is among them because it is the channel most sensitive to the force loop's P gain
after the pedal force (the P gain is the weakest-identified gain: ±10 % moves the objective by about 5e-3).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import pandas as pd

REPO = Path(__file__).resolve().parents[3]   # cosim/studies/bench/ -> the repository

KNOWN = {"posture.kp.trunk_neck": 8.0, "posture.kp.upper": 10.0, "posture.kp.lower": 2.0,
         "force.kp.contacts": 0.002, "force.ki.contacts": 0.1}
START_FACTOR = {"posture.kp.trunk_neck": 2.5, "posture.kp.upper": 0.4, "posture.kp.lower": 3.0,
                "force.kp.contacts": 0.5, "force.ki.contacts": 2.0}
BOUND_FACTOR = 6.0
CHANNELS = {   # channel -> unit written in the CSV header
    "head.forward_excursion": "mm", "head.downward_excursion": "mm",
    "force.foot_r": "N", "force.hand_r": "N",
    "angle.neck.flexion_extension": "deg", "angle.trunk.flexion_extension": "deg",
    "angle.elbow_r.extension_flexion": "deg", "angle.knee_r.flexion_extension": "deg",
    "angle.ankle_r.plantarflexion_dorsiflexion": "deg",
}


def scenario_toml(t_end: float) -> str:
    return f"""name = "twin_braced_5g"
condition = "braced"
[pulse]
kind = "half_sine"
peak_g = 5.0
delta_v_kmh = 9.7
[time]
start = -0.2
end = {t_end}
step = 0.001
[output]
write = false
"""


def write_test_curves(folder: Path, t_end: float = 0.4, known: dict[str, float] | None = None,
                      filename: str = "twin_test.csv") -> Path:
    """One run with the known gains; its channels written as a test CSV (units in the header)."""
    import tomllib

    from cosim.core.lockstep import run
    from cosim.core.units import CONVERSIONS
    from cosim.studies.configs import FMU_PREFIX, BaseScenario
    folder.mkdir(parents=True, exist_ok=True)
    base = BaseScenario(tomllib.loads(scenario_toml(t_end)), folder, "twin")
    values = {FMU_PREFIX + k: v for k, v in (known or KNOWN).items()}
    result = run(base.scenario(values, write_outputs=False))
    if not result.complete:
        raise RuntimeError(f"the twin's reference run failed: {result.summary['error']}")
    ts = result.timeseries
    table = pd.DataFrame({"time [s]": ts["time"]})
    for channel, unit in CHANNELS.items():
        table[f"{channel} [{unit}]"] = ts[channel] / CONVERSIONS[unit][1]
    path = folder / filename
    table.to_csv(path, index=False, float_format="%.9g")
    return path


def write_config(folder: Path, evaluations: int, parameters: list[str] | None = None, popsize: int | None = None,
                 sigma0: float = 0.25, seed: int = 1) -> Path:
    names = parameters or list(KNOWN)
    (folder / "scenario.toml").write_text(scenario_toml(_t_end_of(folder)))
    lines = ["[tune]", 'output = "study"', f"evaluations = {evaluations}", f"sigma0 = {sigma0}", f"seed = {seed}"]
    if popsize:
        lines.append(f"popsize = {popsize}")
    for name in names:
        k = KNOWN[name]
        lines += ["", "[[tune.parameter]]", f'name = "{name}"', f"bounds = [{k / BOUND_FACTOR:.6g}, "
                  f"{k * BOUND_FACTOR:.6g}]", 'scale = "log"', f"start = {k * START_FACTOR[name]:.6g}",
                  f"known = {k:.6g}"]
    lines += ["", "[[tune.scenario]]", 'file = "scenario.toml"']
    for channel, unit in CHANNELS.items():
        lines += ["", "[[tune.scenario.curve]]", 'test = "twin_test.csv"', f'channel = "{channel}"']
    path = folder / "tune.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _t_end_of(folder: Path) -> float:
    """The end time of the test curves in `folder` (the twin's scenario ends with them)."""
    return float(pd.read_csv(folder / "twin_test.csv", usecols=[0]).iloc[-1, 0])


SENSITIVITY_FACTORS = (0.5, 0.9, 1.1, 1.5)


def sensitivities(folder: Path, workers: Any, factors: tuple[float, ...] = SENSITIVITY_FACTORS) -> pd.DataFrame:
    """The tuning's objective (and every channel's 1 - rating) when one known gain alone is multiplied by each of
    `factors`, the others at their known values: 0 means the curves cannot tell that gain's change."""
    from cosim.studies.configs import FMU_PREFIX
    from cosim.studies.objective import evaluate_run
    from cosim.studies.tune import load_tuning, score
    config = load_tuning(folder / "tune.toml")
    s = config.scenarios[0]
    known = {p.name: p.known for p in config.parameters}
    cases = [(name, f) for name in known for f in factors]
    scenarios = [s.base.scenario({FMU_PREFIX + k: v * (f if k == name else 1.0) for k, v in known.items()})
                 for name, f in cases]
    results = workers.map(evaluate_run, scenarios, list(s.curves), list(s.penalties))
    rows = []
    for (name, f), r in zip(cases, results):
        value, _ = score(config, [r])
        row: dict[str, Any] = {"gain": name, "factor": f, "objective": value}
        for c, rating in zip(s.curves, r["ratings"]):
            row[c.channel] = 1.0 - rating
        rows.append(row)
    return pd.DataFrame(rows)


def sensitivity_summary(table: pd.DataFrame) -> pd.DataFrame:
    """One row per gain: the objective at each factor (columns 'x0.5' ...)."""
    wide = table.pivot(index="gain", columns="factor", values="objective")
    wide.columns = [f"objective at ×{f:g}" for f in wide.columns]
    return wide.reindex(table["gain"].unique()).reset_index()


def _has_channels(path: Path) -> bool:
    """Whether a test CSV written earlier has every channel the twin now rates."""
    header = pd.read_csv(path, nrows=0).columns
    return all(f"{c} [{u}]" in header for c, u in CHANNELS.items())


def _commit() -> str:
    import subprocess
    done = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return done.stdout.strip() or "unknown"


def main(argv: list[str] | None = None) -> int:
    from cosim.studies.parallel import Workers
    from cosim.studies.tune import load_tuning, tune
    parser = argparse.ArgumentParser(prog="python -m cosim.studies.bench.twin", description=__doc__)
    parser.add_argument("--evaluations", type=int, default=400)
    parser.add_argument("--output", default=str(REPO / "results" / "twin"))
    parser.add_argument("--workers", type=int)
    parser.add_argument("--fresh", action="store_true")
    parser.add_argument("--t-end", type=float, default=0.4, help="end of the twin's runs (s)")
    parser.add_argument("--write-curves", metavar="FOLDER",
                        help="only write the test curves of a 0.3 s run as FOLDER/twin_braced_5g.csv (examples)")
    args = parser.parse_args(argv)
    if args.write_curves:
        print(write_test_curves(Path(args.write_curves), t_end=0.3, filename="twin_braced_5g.csv"))
        return 0
    folder = Path(args.output).resolve()
    curves = folder / "twin_test.csv"
    if args.fresh or not curves.is_file() or not _has_channels(curves):
        write_test_curves(folder, t_end=args.t_end)
    write_config(folder, args.evaluations)
    config = load_tuning(folder / "tune.toml")
    load_start = os.getloadavg()[0]
    with Workers(n_workers=args.workers) as workers:
        n_workers = workers.n_workers
        sens = sensitivities(folder, workers)
        summary = sensitivity_summary(sens)
        (folder / "sensitivity.md").write_text(
            "Objective (0 = the known gains' curves) with one gain alone multiplied by a factor:\n\n"
            + summary.to_markdown(index=False, floatfmt=".3g")
            + "\n\nEvery rated channel's 1 - rating in the same runs:\n\n"
            + sens.to_markdown(index=False, floatfmt=".2e") + "\n")
        print(summary.to_markdown(index=False, floatfmt=".3g"))
        outcome = tune(config, workers=workers, fresh=args.fresh)
    table = outcome.table()
    n = outcome.evaluations_this_session
    rate = n / outcome.elapsed_s * 60 if outcome.elapsed_s else 0.0
    (folder / "recovery.md").write_text(
        f"{len(outcome.history)} evaluations ({n} in this session: {outcome.elapsed_s:.0f} s, {rate:.1f} "
        f"evaluations = runs per minute on {n_workers} workers; load average {load_start:.1f} at the start, "
        f"{os.getloadavg()[0]:.1f} at the end), best score {outcome.best_score:.4g} "
        f"(start {outcome.history['score'].iloc[0]:.4g}); code {_commit()}\n\n"
        + table.to_markdown(index=False, floatfmt=".4g") + "\n")
    print(outcome.report())
    return 0 if not outcome.interrupted else 130


if __name__ == "__main__":
    sys.exit(main())
