"""Where validate's checks hold over two plant assumptions (or controller parameters) at once: a map written
into docs/plant.md.

Run: .venv/bin/python -m cosim.studies.bench.findings_map [--x KEY=V1,V2,...] [--y KEY=V1,V2,...] [--set KEY=V ...]
                                             [--section NAME] [--workers N] [--no-write]

KEY is a numeric plant option (belt_slack), `initial_posture.` and a rotation of plant/joint_properties.csv (deg;
without its side for both: initial_posture.shoulder.extension_flexion) or `fmu.` and an FMU parameter or gain
group of `cosim.core.gains` (fmu.posture.kp.trunk_neck). The sensitivity table (`cosim.studies.bench.sensitivity`) moves one
assumption at a time; this map moves two together over a grid, with the `--set` values held in every cell.
Each cell repeats the validation runs and shows how many of validate's enforced checks pass, with a letter for
each one that fails (the legend below the map). The cell of today's defaults is in bold (none when a `--set`
value is not its default). Cells run in parallel processes, one cell's runs after another inside each. The map
goes between the markers `<!-- NAME:begin -->` and `<!-- NAME:end -->` of docs/plant.md (NAME: `--section`,
default findings-map).
"""
from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from string import ascii_uppercase
from typing import NamedTuple

from cosim.studies.bench.sensitivity import (FMU_PREFIX, POSTURE_PREFIX, add_common_arguments, add_setting_argument, check_settings,
                               inadmissible, parse_values, posture_rotations, publish, split_settings,
                               validation_checks)
from cosim.core import gains
from plant.options import PlantOptions, read_joint_properties

REPO = Path(__file__).resolve().parents[3]   # cosim/studies/bench/ -> the repository
DOC = REPO / "docs" / "plant.md"
SECTION = "findings-map"

# the two rig assumptions that move the 2.5 G downward ordering most (docs/plant.md, "Doubtful / missing"); plates
# steeper than 50 deg would start the ankles past their dorsiflexion range (not run; 55 and 65 show it)
DEFAULT_X = ("foot_plate_angle_deg", (30.0, 35.0, 40.0, 42.5, 45.0, 47.5, 50.0, 55.0, 65.0))
DEFAULT_Y = ("belt_slack", (0.0, 0.005, 0.01, 0.0125, 0.015, 0.0175, 0.02, 0.0225, 0.025))

Axis = tuple[str, tuple[float, ...]]


class Cell(NamedTuple):
    """One cell's validation: its enforced checks and how near it lies to losing one of the findings."""

    names: list[str]                    # all enforced checks, in validate's order
    failed: list[str]                   # the names of those that fail
    margin: float | None                # smallest margin (mm) of the passing excursion checks; None: none passes
    inadmissible: str | None = None     # why the cell was not run (a joint would start outside its range)


def markers(section: str) -> tuple[str, str]:
    """The begin and end markers of a generated section of docs/plant.md."""
    return f"<!-- {section}:begin -->", f"<!-- {section}:end -->"


def evaluate_cell(settings: dict[str, float], fmu: Path | None = None) -> Cell:
    """The enforced checks of the validation runs with the plant options and FMU parameters of `settings`
    (keys as on the command line), those that fail, and the smallest margin (mm) of the passing excursion checks."""
    options, controller = split_settings(settings, fmu)
    reason = inadmissible(options)
    if reason:
        return Cell([], [], None, reason)
    paper, phys = validation_checks(options, 1, fmu, controller or None)
    enforced = [c for c in paper + phys if c.enforced]
    margins = [c.margin for c in enforced if c.passed and c.unit == "mm" and c.margin is not None]
    return Cell([c.name for c in enforced], [c.name for c in enforced if not c.passed],
                min(margins) if margins else None)


def _run_cells(cells: dict[tuple[float, float], tuple]) -> list[Cell]:
    return [cell for cell in (Cell(*cell) for cell in cells.values()) if not cell.inadmissible]


def legend(cells: dict[tuple[float, float], Cell]) -> dict[str, str]:
    """A letter per check that fails somewhere in the map, in validate's order of the checks."""
    run = _run_cells(cells)
    order = run[0].names if run else []
    failing = {name for cell in run for name in cell.failed}
    ranked = sorted(failing, key=lambda n: order.index(n) if n in order else len(order))
    if len(ranked) > len(ascii_uppercase):
        raise ValueError(f"{len(ranked)} different failing checks: more than the {len(ascii_uppercase)} letters")
    return {name: ascii_uppercase[i] for i, name in enumerate(ranked)}


def map_table(x: Axis, y: Axis, cells: dict[tuple[float, float], Cell], nominal: tuple[float, float] | None = None,
              fixed: dict[str, float] | None = None) -> str:
    """The Markdown map (rows: x values, columns: y values), the values held in every cell, and its legend."""
    codes = legend(cells)
    run = _run_cells(cells)
    total = len(run[0].names) if run else 0
    reasons: list[str] = []
    lines = [f"In every cell: {', '.join(f'{k} = {v:g}' for k, v in fixed.items())}.", ""] if fixed else []
    lines += [f"| {x[0]} \\ {y[0]} | " + " | ".join(f"{v:g}" for v in y[1]) + " |",
              "|---|" + "---:|" * len(y[1])]
    for xv in x[1]:
        row = []
        for yv in y[1]:
            names, failed, margin, why = Cell(*cells[(xv, yv)])
            if why:
                reasons.append(f"{x[0]} = {xv:g}, {y[0]} = {yv:g}: {why}")
                text = "not run"
            else:
                letters = "".join(sorted(codes[n] for n in failed))
                text = f"{len(names) - len(failed)} {letters}".rstrip() + ("" if margin is None else f" ({margin:.2f})")
            row.append(f"**{text}**" if nominal == (xv, yv) else text)
        lines.append(f"| {xv:g} | " + " | ".join(row) + " |")
    lines.append("")
    lines.append(f"Each cell: how many of the {total} enforced checks pass, a letter per check that fails, and in "
                 f"brackets the smallest margin (mm) of the excursion checks that pass:")
    lines.append("")
    lines.extend(f"- {code}: {name}" for name, code in codes.items())
    if reasons:
        lines += ["", "Not run: cells whose rig would start a joint of the occupant outside its range of motion. "
                  f"The first: {reasons[0]}."]
    return "\n".join(lines)


def compute(x: Axis, y: Axis, workers: int, fmu: Path | None = None,
            fixed: dict[str, float] | None = None) -> dict[tuple[float, float], Cell]:
    """Every cell of the grid x × y (with `fixed` held), `workers` cells at a time; each cell's result is
    printed as it arrives."""
    keys = [(xv, yv) for xv in x[1] for yv in y[1]]
    with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = {key: pool.submit(evaluate_cell, {**(fixed or {}), x[0]: key[0], y[0]: key[1]}, fmu)
                   for key in keys}
        cells = {}
        for key, future in futures.items():
            cells[key] = cell = future.result()
            print(f"{x[0]} = {key[0]:g}, {y[0]} = {key[1]:g}: "
                  + (f"not run, {cell.inadmissible}" if cell.inadmissible else
                     f"{len(cell.names) - len(cell.failed)}/{len(cell.names)}"
                     + (f", failing: {'; '.join(cell.failed)}" if cell.failed else "")), flush=True)
    return cells


def nominal_value(option: str, fmu: Path | None = None) -> float | None:
    """Today's default of a plant option (belt_slack None: the retractor's lock-up slack) or of an FMU
    parameter (`fmu.` key: its start value in the FMU) or a rotation's initial angle (`initial_posture.` key, deg)."""
    if option.startswith(FMU_PREFIX):
        from cosim.core.scenario import DEFAULT_FMU
        return gains.default_value(option[len(FMU_PREFIX):], fmu or DEFAULT_FMU)
    if option.startswith(POSTURE_PREFIX):
        rotation = posture_rotations(option[len(POSTURE_PREFIX):])[0]
        return read_joint_properties()[rotation]["initial_deg"]
    value = getattr(PlantOptions(), option)
    if value is None and option == "belt_slack":
        from plant.environment import RETRACTOR_LOCK_SLACK
        return RETRACTOR_LOCK_SLACK
    return value


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--x", type=parse_values, default=DEFAULT_X, help="rows: KEY=V1,V2,...")
    parser.add_argument("--y", type=parse_values, default=DEFAULT_Y, help="columns: KEY=V1,V2,...")
    add_setting_argument(parser, "cell")
    parser.add_argument("--section", default=SECTION, help="the markers of docs/plant.md to write between")
    add_common_arguments(parser, "map", "parallel processes (one cell each)")
    args = parser.parse_args()
    fmu = args.fmu.resolve() if args.fmu else None
    fixed = dict(args.set)
    check_settings(parser, {args.x[0]: 0.0, args.y[0]: 0.0, **fixed}, fmu)
    # today's defaults are a cell of the map only while every held value is its own default
    nominal = (nominal_value(args.x[0], fmu), nominal_value(args.y[0], fmu))
    if None in nominal or any(nominal_value(k, fmu) != v for k, v in fixed.items()):
        nominal = None
    cells = compute(args.x, args.y, args.workers, fmu, fixed)
    return publish(map_table(args.x, args.y, cells, nominal, fixed), args.no_write, DOC, *markers(args.section))


if __name__ == "__main__":
    raise SystemExit(main())
