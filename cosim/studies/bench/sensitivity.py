"""Sensitivity of the paper's findings to the plant's assumed constants (each +-50 %), written into docs/plant.md.

Run: .venv/bin/python -m cosim.studies.bench.sensitivity [--workers N] [--no-write] [--set KEY=V ... --no-write]
For each variant the six validation runs are repeated with one plant option changed; the table shows which
of validate's findings still pass (the physics checks are listed as a count). `--set` moves the base of every
row (KEY a plant option, initial_posture.<rotation> or fmu.<FMU parameter or gain group>, as in
`cosim.studies.bench.findings_map`); the rows of a key it holds are left out, and the table is printed only (the one in
docs/plant.md is the defaults').

A key initial_posture.<rotation> sets that rotation's initial angle (deg, the sign of plant/joint_properties.csv);
a rotation named without its side (initial_posture.shoulder.extension_flexion) sets both sides. The wheel and the
foot plates are placed where hands and feet are, so the arms' initial angles also set the wheel's height.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from cosim.core import gains
from cosim.studies.validate import Check, physics_checks, qualitative_checks, run_matrix
from plant.options import PlantOptions, read_joint_properties

REPO = Path(__file__).resolve().parents[3]   # cosim/studies/bench/ -> the repository
DOC = REPO / "docs" / "plant.md"
BEGIN, END = "<!-- sensitivity:begin -->", "<!-- sensitivity:end -->"

# (label, plant option, value at -50 %, value at +50 %); defaults: scale 1, slack 25 mm, plate 45 deg, seat back
# and pan 10 deg, neck link 1 kg
VARIANTS = [
    ("belt stiffness", "belt_stiffness_scale", 0.5, 1.5),
    ("belt slack (25 mm)", "belt_slack", 0.0125, 0.0375),
    ("tissue stiffness", "tissue_stiffness_scale", 0.5, 1.5),
    ("seat tissue unloaded / seated stiffness (0.25)", "tissue_unloaded_stiffness_ratio", 0.125, 0.375),
    ("seat back stiffness alone (40 kN/m)", "back_stiffness_scale", 0.5, 1.5),
    ("grip limit", "grip_limit_scale", 0.5, 1.5),
    ("foot-plate angle (45 deg)", "foot_plate_angle_deg", 22.5, 67.5),
    ("seat back recline (10 deg)", "seat_back_recline_deg", 5.0, 15.0),
    ("seat pan angle (10 deg)", "seat_pan_angle_deg", 5.0, 15.0),
    ("thoracic pivot range", "thoracic_range_scale", 0.5, 1.5),
    ("neck link mass (1 kg)", "neck_link_mass", 0.5, 1.5),
    # the arms' initial posture places the wheel (environment: the rim under the palms), i.e. its height
    ("shoulder flexion (45 deg)", "initial_posture.shoulder.extension_flexion", -22.5, -67.5),
    ("elbow flexion (60 deg)", "initial_posture.elbow.extension_flexion", -30.0, -90.0),
]
# rows beyond the +-50 % ones: (label, settings keyed as on the command line). The +50 % plate would start the
# ankles 17.5 deg past their 20 deg of dorsiflexion, so: the steepest plate on which the soles lie flat in today's
# posture, and the +50 % plate with the knees extended by its 22.5 deg, which puts the ankles where today's rig has
# them (-15 deg)
EXTRA_ROWS = [
    ("foot-plate angle at the ankles' dorsiflexion limit (foot_plate_angle_deg = 50)", {"foot_plate_angle_deg": 50.0}),
    ("foot-plate angle +50 % with the knees 22.5 deg more extended (foot_plate_angle_deg = 67.5, knees 47.5 deg)",
     {"foot_plate_angle_deg": 67.5, "initial_posture.knee.flexion_extension": 47.5}),
]


def _finding(name: str) -> str:
    """Short column label of a finding check: the check name without its pulse prefix."""
    return name.split(": ", 1)[-1]


def validation_checks(options: dict, workers: int, fmu: Path | None = None,
                      fmu_parameters: dict | None = None) -> tuple[list[Check], list[Check]]:
    """validate's findings and physics checks of the validation runs with the plant `options` (and the
    controller's `fmu_parameters`) changed (nothing written)."""
    with tempfile.TemporaryDirectory() as tmp:
        results = run_matrix(Path(tmp), workers, fmu, plant_overrides=options, fmu_overrides=fmu_parameters,
                             write_outputs=False, write_plots=False)
    return qualitative_checks(results), physics_checks(results)


FMU_PREFIX = "fmu."
POSTURE_PREFIX = "initial_posture."


def posture_rotations(name: str) -> list[str]:
    """The rotations of plant/joint_properties.csv that a posture key's rotation stands for: itself, or both sides
    of a rotation named without its side ('knee.flexion_extension'); [] when it names none."""
    known = read_joint_properties()
    if name in known:
        return [name]
    joint, sep, motion = name.partition(".")
    sides = [f"{joint}_{side}.{motion}" for side in "rl"] if sep else []
    return sides if sides and all(s in known for s in sides) else []


def is_setting_key(name: str) -> bool:
    """A plant option, an initial_posture.<rotation> key or an fmu.<name> key (the FMU's names are checked later)."""
    if name.startswith(POSTURE_PREFIX):
        return bool(posture_rotations(name[len(POSTURE_PREFIX):]))
    return name in PlantOptions.__dataclass_fields__ or (name.startswith(FMU_PREFIX) and bool(name[len(FMU_PREFIX):]))


def merged_options(*parts: dict) -> dict:
    """Plant options of several settings in one dict; their initial_posture overrides are merged, not replaced."""
    out: dict = {}
    for part in parts:
        for key, value in part.items():
            out[key] = {**out.get(key, {}), **value} if key == "initial_posture" else value
    return out


def parse_values(text: str) -> tuple[str, tuple[float, ...]]:
    """KEY=V1,V2,... with KEY a numeric plant option, initial_posture.<rotation> (deg) or fmu.<FMU parameter or
    gain group> (the FMU's names are checked by `split_settings`, once the FMU is known)."""
    name, sep, values = text.partition("=")
    if not sep or not values:
        raise argparse.ArgumentTypeError(f"'{text}': expected KEY=V1,V2,... (KEY a plant option, "
                                         f"initial_posture.ROTATION or fmu.NAME)")
    if not is_setting_key(name):
        raise argparse.ArgumentTypeError(
            f"'{name}' is not a plant option nor initial_posture.ROTATION with a rotation of "
            f"plant/joint_properties.csv, side optional (FMU parameters: fmu.NAME)")
    try:
        return name, tuple(float(v) for v in values.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{values}': the values of {name} must be numbers") from None


def parse_setting(text: str) -> tuple[str, float]:
    """KEY=V, one value held in every row or cell (--set)."""
    name, values = parse_values(text)
    if len(values) != 1:
        raise argparse.ArgumentTypeError(f"'{text}': --set takes one value (KEY=V)")
    return name, values[0]


def split_settings(settings: dict[str, float], fmu: Path | None = None) -> tuple[dict, dict]:
    """Keys as on the command line -> (plant options, FMU parameters); an FMU key's group stands for all its
    members. gains.ParameterError names an unknown FMU key."""
    from cosim.core.scenario import DEFAULT_FMU
    plant, controller = {}, {}
    for key, value in settings.items():
        if key.startswith(FMU_PREFIX):
            name = key[len(FMU_PREFIX):]
            controller.update({member: value for member in gains.expand(name, fmu or DEFAULT_FMU, key)})
        elif key.startswith(POSTURE_PREFIX):
            posture = {rotation: value for rotation in posture_rotations(key[len(POSTURE_PREFIX):])}
            plant = merged_options(plant, {"initial_posture": posture})
        else:
            plant[key] = value
    return plant, controller


def add_setting_argument(parser: argparse.ArgumentParser, where: str) -> None:
    """--set KEY=V (repeatable): a value held in every row or cell."""
    parser.add_argument("--set", type=parse_setting, action="append", default=[], metavar="KEY=V",
                        help=f"a value held in every {where} (repeatable)")


def check_settings(parser: argparse.ArgumentParser, settings: dict[str, float], fmu: Path | None) -> None:
    """Stop with the parser's usage error when a key names no FMU parameter or group, before any run."""
    try:
        split_settings(settings, fmu)
    except gains.ParameterError as exc:
        parser.error(str(exc))


def inadmissible(options: dict) -> str | None:
    """Why the plant options cannot be run (a joint of some condition's occupant would start outside its range
    of motion: plant.initial_posture), or None."""
    from cosim.core.scenario import PLANT_CONDITIONS
    from plant import PlantOptionError, initial_posture
    for condition in dict.fromkeys(PLANT_CONDITIONS.values()):
        try:
            initial_posture(PlantOptions(**{"condition": condition, **options}))
        except PlantOptionError as exc:
            return str(exc)
    return None


def evaluate(options: dict, workers: int, fmu: Path | None = None,
             fmu_parameters: dict | None = None) -> tuple[dict[str, bool], int, int]:
    paper, phys = validation_checks(options, workers, fmu, fmu_parameters)
    findings: dict[str, bool] = {}
    for c in paper:
        if c.enforced:
            key = _finding(c.name)
            findings[key] = findings.get(key, True) and c.passed     # both pulses must pass
    return findings, sum(c.passed for c in phys), len(phys)


def table(workers: int, fmu: Path | None = None, base: dict[str, float] | None = None) -> str:
    """The rows: the baseline (today's defaults, or `base` held), each variant at -50 % and +50 %, then EXTRA_ROWS."""
    base = base or {}
    base_options, controller = split_settings(base, fmu)
    rows = [("baseline" + (f" ({', '.join(f'{k} = {v:g}' for k, v in base.items())})" if base else ""), {})]
    for label, option, low, high in VARIANTS:
        if option in base:
            continue
        rows.append((f"{label} -50 % ({option} = {low:g})", {option: low}))
        rows.append((f"{label} +50 % ({option} = {high:g})", {option: high}))
    rows += [(label, options) for label, options in EXTRA_ROWS if not set(options) & set(base)]
    evaluated, reasons = [], []
    for label, settings in rows:
        options = merged_options(base_options, split_settings(settings, fmu)[0])
        reason = inadmissible(options)
        if reason:
            reasons.append((label, reason))
            evaluated.append((label, None, 0, 0))
            print(f"{label}: not run, {reason}", flush=True)
            continue
        evaluated.append((label, *evaluate(options, workers, fmu, controller or None)))
        findings, passed, total = evaluated[-1][1:]
        print(f"{label}: " + ", ".join(f"{k} {'yes' if v else 'no'}" for k, v in findings.items())
              + f"; physics {passed}/{total}", flush=True)
    columns = list(next(findings for _, findings, _, _ in evaluated if findings is not None))
    lines = ["| variant | " + " | ".join(columns) + " | physics checks |",
             "|---|" + "---|" * len(columns) + "---|"]
    for label, findings, passed, total in evaluated:
        if findings is None:
            lines.append(f"| {label} | " + " | ".join(["not run"] * len(columns)) + " | not run |")
            continue
        cells = ["yes" if findings.get(c) else "**no**" for c in columns]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {passed}/{total} |")
    if reasons:
        lines += [""] + [f"Not run, {label}: {reason}." for label, reason in reasons]
    return "\n".join(lines)


def add_common_arguments(parser: argparse.ArgumentParser, what: str, workers_help: str | None = None) -> None:
    """--workers, --no-write (print `what` only) and --fmu, shared by the generated tables of docs/plant.md."""
    parser.add_argument("--workers", type=int, default=2, help=workers_help)
    parser.add_argument("--no-write", action="store_true", help=f"print the {what} only")
    parser.add_argument("--fmu", type=Path, default=None, help="controller FMU (default build/MuscleController.fmu)")


def publish(text: str, no_write: bool, doc: Path, begin: str, end: str) -> int:
    """Print a generated table and, unless `no_write`, put it between its markers in `doc`; the exit status."""
    print(text)
    if not no_write:
        write_generated(doc, begin, end, text)
    return 0


def write_generated(doc: Path, begin: str, end: str, text: str) -> bool:
    """Put `text` between the markers `begin` and `end` of `doc` (False: a marker is missing, nothing written)."""
    content = doc.read_text(encoding="utf-8")
    if begin not in content or end not in content:
        return False
    head, rest = content.split(begin, 1)
    _, tail = rest.split(end, 1)
    doc.write_text(f"{head}{begin}\n{text}\n{end}{tail}", encoding="utf-8")
    return True


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_common_arguments(parser, "table")
    add_setting_argument(parser, "row")
    args = parser.parse_args()
    fmu = args.fmu.resolve() if args.fmu else None
    base = dict(args.set)
    if base and not args.no_write:
        parser.error("--set moves the base of every row; the table in docs/plant.md is the defaults': add --no-write")
    check_settings(parser, base, fmu)
    return publish(table(args.workers, fmu, base), args.no_write, DOC, BEGIN, END)


if __name__ == "__main__":
    raise SystemExit(main())
