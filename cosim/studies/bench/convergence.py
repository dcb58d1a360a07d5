"""Convergence of the contact forces in the substep: every validation run at the default substep and at half of it.

Run: .venv/bin/python -m cosim.studies.bench.convergence [--workers N] [--substep S]
For each of validate's eight runs and each contact surface (seat pan, seat back, each hand, each foot; the belt
excluded) it prints the peak resultant force of the whole run at both substeps and their relative difference,
|a - b| / max(a, b). The contacts are meant to change by less than 10 % (docs/plant.md, "Solver and step").
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import pandas as pd

from cosim.studies.validate import run_matrix
from plant.options import PlantOptions

SURFACES = ("pan", "back", "hand_r", "hand_l", "foot_r", "foot_l")
TOLERANCE = 0.10


def peak_forces(substep: float, workers: int, root: Path, fmu_path: Path | None = None) -> pd.DataFrame:
    """Peak resultant force (N) per run (rows: condition_pulse) and surface (columns) at `substep`."""
    results = run_matrix(root, workers, fmu_path, plant_overrides={"substep": substep}, write_plots=False)
    rows = {f"{condition}_{pulse}": r.timeseries[[f"surface.{s}" for s in SURFACES]].max().to_numpy()
            for (condition, pulse), r in results.items()}
    return pd.DataFrame.from_dict(rows, orient="index", columns=list(SURFACES))


def convergence_table(workers: int = 2, substep: float | None = None, fmu_path: Path | None = None) -> pd.DataFrame:
    """One row per run and surface: peak at the substep, at half of it, and the relative difference."""
    coarse = substep or PlantOptions().substep
    with tempfile.TemporaryDirectory() as tmp:
        a = peak_forces(coarse, workers, Path(tmp) / "coarse", fmu_path)
        b = peak_forces(coarse / 2, workers, Path(tmp) / "fine", fmu_path)
    table = pd.DataFrame({f"peak at {1000 * coarse:g} ms (N)": a.stack(),
                          f"peak at {500 * coarse:g} ms (N)": b.stack()})
    table["relative difference"] = (a - b).abs().stack() / pd.concat([a.stack(), b.stack()], axis=1).max(axis=1)
    table.index.names = ["run", "surface"]
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--substep", type=float, default=None, help="coarse substep in s (default: the plant's)")
    args = parser.parse_args()
    table = convergence_table(args.workers, args.substep)
    print(table.reset_index().to_markdown(index=False, floatfmt=("", "", ".0f", ".0f", ".3f")))
    worst = table["relative difference"].idxmax()
    print(f"\nlargest relative difference: {table['relative difference'].max():.3f} ({worst[0]}, {worst[1]}); "
          f"{int((table['relative difference'] >= TOLERANCE).sum())} of {len(table)} at or above {TOLERANCE:.0%}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
