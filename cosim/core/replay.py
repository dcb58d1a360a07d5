"""Open loop: drive the FMU alone from recorded inputs: a crash tool's export, or any run of the master.

Input table (CSV or Parquet): a `time` column (s, strictly increasing) and one column per FMU input it
sets, named as in the FMU: `joint.<rotation>` (rad), `force.<contact>` (N), `node.<body>.<1..3>.<x|y|z>` (m,
with input_mode = nodes), `box.<contact>.<axial|shear_1|shear_2>` (m, with force_mode = box). A run's own
time series (results/<name>/timeseries.csv or .parquet) is accepted as it is: its `angle.<rotation>`
columns are the `joint.<rotation>` inputs, and its other recorded quantities (head, belt and seat
read-outs, activations, control signals) are not inputs and are left out. Any other column is an error.
Row n is set at t_n, then fmi2DoStep(t_n, t_(n+1) - t_n); output row n holds the result, i.e. the
activations to apply over [t_n, t_(n+1)].
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cosim.core.fmu import ControllerFmu, FmuError
from cosim.core.outputs import ResultFolder, table_files
from cosim.core.parameters import check_parameters, read_description
from cosim.core.scenario import DEFAULT_FMU
from cosim.shared.files import read_table
from cosim.shared.signals import handle_signals

INPUT_PREFIXES = ("joint.", "force.", "node.", "box.")
# Columns of the master's time series that are not FMU inputs (plant read-outs and FMU outputs).
RUN_ONLY_PREFIXES = ("head.", "belt.", "seat.", "surface.", "grip.", "region.", "energy", "activation.", "posture.u.",
                     "force.v.")
RUN_PARAMETER_KEYS = ("mode", "input_mode", "force_mode")


def fmu_input_table(table: pd.DataFrame, time_column: str = "time") -> pd.DataFrame:
    """The FMU inputs of a table: time first, a run's `angle.*` renamed `joint.*`, a run's other columns dropped."""
    if time_column not in table.columns:
        raise ValueError(f"the table has no '{time_column}' column (columns: {', '.join(map(str, table.columns[:8]))}"
                         f"{', ...' if len(table.columns) > 8 else ''})")
    renamed = {c: "joint." + c.removeprefix("angle.") for c in table.columns if str(c).startswith("angle.")}
    clash = [new for new in renamed.values() if new in table.columns]
    if clash:
        raise ValueError(f"the table has both '{clash[0]}' and 'angle.{clash[0].removeprefix('joint.')}': keep one")
    table = table.rename(columns=renamed)
    keep = [c for c in table.columns if c != time_column and not str(c).startswith(RUN_ONLY_PREFIXES)]
    unknown = [c for c in keep if not str(c).startswith(INPUT_PREFIXES)]
    if unknown:
        raise ValueError(f"column '{unknown[0]}' is not an FMU input (expected a time column and names starting with "
                         f"{', '.join(INPUT_PREFIXES)}; a run's own time series is accepted as written)")
    return table[[time_column] + keep]


def replay(kinematics: pd.DataFrame, fmu_path: Path = DEFAULT_FMU, parameters: Mapping[str, Any] | None = None,
           time_column: str = "time") -> pd.DataFrame:
    """Activations (and control signals) for a table of FMU inputs over time (see the module docstring)."""
    table = fmu_input_table(kinematics, time_column)
    time = table[time_column].to_numpy(float)
    if len(time) < 2 or not np.all(np.isfinite(time)) or np.any(np.diff(time) <= 0):
        raise ValueError(f"column '{time_column}' must hold at least two strictly increasing finite times")
    input_names = [c for c in table.columns if c != time_column]
    values = table[input_names].to_numpy(float)
    bad = np.argwhere(~np.isfinite(values))
    if len(bad):
        row, col = bad[0]
        raise ValueError(f"row {row + 2}, column '{input_names[col]}': value {values[row, col]} is not finite")
    with ControllerFmu(fmu_path, instance_name="replay") as fmu:
        missing = [n for n in input_names if n not in fmu.variables or fmu.variables[n].causality != "input"]
        if missing:
            raise FmuError(f"the FMU has no input '{missing[0]}'")
        outputs = fmu.names("activation.", "output") + fmu.names("posture.u.") + fmu.names("force.v.")
        fmu.initialize(float(time[0]), dict(parameters or {}), input_names, values[0], outputs)
        out = np.full((len(time) - 1, len(outputs)), np.nan)
        for n in range(len(time) - 1):
            fmu.set_inputs(values[n])
            out[n] = fmu.do_step(float(time[n]), float(time[n + 1] - time[n]))
    result = pd.DataFrame(out, columns=outputs)
    result.insert(0, "time", time[:-1])
    return result


def run_parameters(table_path: Path) -> dict[str, Any]:
    """The FMU parameters of the run that wrote `table_path`, from the summary.json beside it ({} if none)."""
    summary_path = Path(table_path).with_name("summary.json")
    if not summary_path.is_file():
        return {}
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not all(k in summary for k in RUN_PARAMETER_KEYS):
        return {}
    return {**{k: summary[k] for k in RUN_PARAMETER_KEYS}, **summary.get("fmu_parameters", {})}


REPLAY_FILES = ("activations.parquet", "activations.csv")


def replay_file(kinematics: Path, output_folder: Path, fmu_path: Path = DEFAULT_FMU,
                parameters: Mapping[str, Any] | None = None) -> tuple[list[Path], dict[str, Any]]:
    """Replay a CSV/Parquet file into output_folder/activations.{parquet,csv}. The parameters of a run's own
    time series (its summary.json) apply unless overridden by `parameters`; returns (files, parameters used).
    The two files are one set, written as a run's are (cosim.core.outputs), after the parameters are checked."""
    used = {**run_parameters(kinematics), **dict(parameters or {})}
    table = read_table(kinematics)
    check_parameters(read_description(fmu_path), used)   # before the folder is touched or the FMU unpacked
    with handle_signals(), ResultFolder(Path(output_folder), REPLAY_FILES) as out:
        return out.commit(table_files("activations", replay(table, fmu_path, used))), used


def export_inputs(run_table: pd.DataFrame, input_mode: str = "angles", force_mode: str = "direct",
                  start: float | None = None, end: float | None = None, every: int = 1) -> pd.DataFrame:
    """The FMU inputs of one input mode from a run's time series: time, then joint.* (angles) or node.* (nodes),
    then force.* (direct) or box.* (box), in the FMU's order; rows in [start, end], every `every`-th."""
    from modelDescription.tables import default_tables
    t = default_tables()
    if input_mode not in ("angles", "nodes") or force_mode not in ("direct", "box"):
        raise ValueError(f"input mode {input_mode!r} / force mode {force_mode!r}: expected angles|nodes, direct|box")
    if every < 1:
        raise ValueError(f"--every {every} must be at least 1")
    table = fmu_input_table(run_table)
    wanted = ([f"joint.{j}" for j in t.joint_names] if input_mode == "angles" else t.node_input_names()) + \
        ([f"force.{h}" for h in t.force_names] if force_mode == "direct" else t.box_input_names())
    missing = [c for c in wanted if c not in table.columns]
    if missing:
        hint = (" (node coordinates are recorded only by runs with output.nodes = true, e.g. "
                "examples/nodes_box_5g.toml)" if missing[0].startswith("node.") else "")
        raise ValueError(f"the run has no column '{missing[0]}' ({len(missing)} of the {input_mode}/{force_mode} "
                         f"inputs missing){hint}")
    time = table["time"]
    keep = (time >= (start if start is not None else -np.inf)) & (time <= (end if end is not None else np.inf))
    out = table.loc[keep, ["time"] + wanted].iloc[::every].reset_index(drop=True)
    if len(out) < 2:
        raise ValueError(f"fewer than two rows between {start} and {end} s")
    return out
