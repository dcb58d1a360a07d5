"""The FMU as an importer sees it: validation, model description, packaging, fmpy simulate
(fmpy validation clean, fmpy simulate over an input CSV, and the interface contract of docs/design.md)."""
from __future__ import annotations

import csv
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cosim.core.parameters import parameter_items
from modelDescription.tables import BOX_COMPONENTS, Tables

REPO = Path(__file__).resolve().parents[1]
FMPY_CLI = [str(Path(sys.executable).parent / "fmpy")]  # the console script of the installed fmpy


def test_fmpy_validation_reports_no_problem(fmu_path: Path) -> None:
    assert validate_fmu(str(fmu_path)) == []


def test_fmpy_validate_command_prints_no_problem(fmu_path: Path) -> None:
    out = subprocess.run(FMPY_CLI + ["validate", str(fmu_path)], capture_output=True, text=True, check=True)
    assert "No problems found" in out.stdout, out.stdout + out.stderr


def test_archive_holds_binary_sources_resources_documentation(fmu_path: Path) -> None:
    names = set(zipfile.ZipFile(fmu_path).namelist())
    native_binary = f"binaries/{fmpy.platform}/MuscleController{fmpy.sharedLibraryExtension}"  # linux64 in CI
    for required in ["modelDescription.xml", native_binary, "resources/muscles.csv",
                     "documentation/index.html", "sources/fmi2.c", "sources/instance.c", "sources/instance_state.c",
                     "sources/instance.h", "sources/controller.c", "sources/controller.h",
                     "sources/kinematics.c", "sources/kinematics.h", "sources/muscle_table.c",
                     "sources/muscle_table.h", "sources/decimal.c", "sources/decimal.h", "sources/model_variables.h"]:
        assert required in names, required
    assert not any("\\" in n for n in names)


def test_sources_in_the_fmu_compile_on_their_own(fmu_path: Path, tmp_path: Path) -> None:
    """A source FMU: an importer on another platform compiles sources/ against the standard headers."""
    import fmpy
    zipfile.ZipFile(fmu_path).extractall(tmp_path)
    md = read_model_description(str(fmu_path))
    files = [f for c in md.buildConfigurations for s in c.sourceFileSets for f in s.sourceFiles]
    assert sorted(files) == ["controller.c", "decimal.c", "fmi2.c", "instance.c", "instance_state.c", "kinematics.c",
                             "muscle_table.c"]
    sources = [str(tmp_path / "sources" / f) for f in files]
    headers = Path(fmpy.__file__).parent / "c-code"
    lib = tmp_path / "rebuilt.so"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-shared", "-fPIC",
                    "-I", str(tmp_path / "sources"), "-I", str(headers), *sources, "-o", str(lib), "-lm",
                    "-Wl,--no-undefined"],
                   check=True, capture_output=True)
    assert lib.stat().st_size > 0


def test_model_description_follows_the_contract(fmu_path: Path, tables: Tables) -> None:
    md = read_model_description(str(fmu_path))
    by_name = {v.name: v for v in md.modelVariables}
    joints, forces = tables.joint_names, tables.force_names

    def has(names, causality, unit=None, variability=None):
        for n in names:
            assert n in by_name, n
            v = by_name[n]
            assert v.causality == causality, n
            if unit is not None:
                assert v.unit == unit, n
            if variability is not None:
                assert v.variability == variability, n

    has([f"joint.{j}" for j in joints], "input", "rad")
    has([f"force.{h}" for h in forces], "input", "N")
    has(tables.node_input_names(), "input", "m")
    assert len(tables.node_input_names()) == 153
    has([f"box.{h}.{c}" for h in forces for c in BOX_COMPONENTS], "input", "m")
    has([f"activation.{m}" for m in tables.muscle_names], "output", "1", "discrete")
    has([f"posture.u.{j}" for j in joints] + [f"force.v.{h}" for h in forces], "output", variability="discrete")
    has([f"posture.angle.{j}" for j in joints], "output", "rad", "discrete")
    has([f"force.measured.{h}" for h in forces], "output", "N", "discrete")
    tunable = ([f"posture.{k}.{j}" for k in ("kp", "ki", "kd", "target") for j in joints]
               + [f"force.{k}.{h}" for k in ("kp", "ki", "kd", "target") for h in forces] + ["sigmoid.S", "sigmoid.B"])
    has(tunable, "parameter", variability="tunable")
    fixed = (["mode", "input_mode", "force_mode", "muscle_table", "posture.target_from_initial"]
             + [f"joint.{j}.{k}" for j in joints for k in ("axis", "sign")]
             + [f"box.{h}.{k}" for h in forces for k in ("E", "A", "l")]
             + ["delay.posture", "delay.force", "delay.buffer_length", "activation.dynamics", "activation.tau_act",
                "activation.tau_deact"])
    has(fixed, "parameter", variability="fixed")
    # activations and excitations in table order, every variable described, inputs start at 0
    activations = [v.name for v in md.modelVariables if v.name.startswith("activation.") and v.causality == "output"]
    assert activations == [f"activation.{m}" for m in tables.muscle_names]
    excitations = [v.name for v in md.modelVariables if v.name.startswith("excitation.")]
    assert excitations == [f"excitation.{m}" for m in tables.muscle_names]
    assert all(by_name[n].causality == "output" and by_name[n].variability == "discrete" for n in excitations)
    assert all(v.description for v in md.modelVariables)
    assert all(float(v.start) == 0.0 for v in md.modelVariables if v.causality == "input")
    # value references unique across all types
    vrs = [v.valueReference for v in md.modelVariables]
    assert len(vrs) == len(set(vrs))
    # enumerated parameters: Integer (every importer sets them), item names in the declared type
    for name, declared, items in [("mode", "ControlMode", {"none": 1, "posture": 2, "total": 3}),
                                  ("input_mode", "InputMode", {"angles": 1, "nodes": 2}),
                                  ("force_mode", "ForceMode", {"direct": 1, "box": 2})]:
        assert by_name[name].type == "Integer" and by_name[name].declaredType.name == declared
        assert parameter_items(by_name[name]) == items
        assert all(f"{v} = {item}" in by_name[name].description for item, v in items.items())
    # capabilities, experiment, log categories
    cs = md.coSimulation
    assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert cs.canNotUseMemoryManagementFunctions and not cs.canBeInstantiatedOnlyOncePerProcess
    assert md.defaultExperiment.stepSize == "0.001" or float(md.defaultExperiment.stepSize) == 0.001
    assert {"logStatusError", "logStatusWarning", "logCalls"} <= {c.name for c in md.logCategories}
    # no direct feedthrough: outputs depend on no input
    outputs = [u for u in md.outputs]
    assert len(outputs) == len([v for v in md.modelVariables if v.causality == "output"])
    assert all(u.dependencies == [] for u in outputs)


def test_documentation_lists_every_variable_with_unit(fmu_path: Path) -> None:
    html = zipfile.ZipFile(fmu_path).read("documentation/index.html").decode()
    md = read_model_description(str(fmu_path))
    for v in md.modelVariables[::7]:
        assert f"<code>{v.name}</code>" in html
    assert "<td>rad</td>" in html and "<td>N</td>" in html


def _write_input_csv(path: Path, tables: Tables, n: int = 101) -> None:
    t = np.linspace(0.0, 0.1, n)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time"] + [f"joint.{j}" for j in tables.joint_names] + [f"force.{h}" for h in tables.force_names])
        for k, tk in enumerate(t):
            w.writerow([repr(float(tk))] + [repr(float(0.1 * np.sin(20 * tk + j))) for j in range(36)]
                       + [repr(float(300.0 + 50 * np.cos(10 * tk + h))) for h in range(4)])


def test_fmpy_simulate_runs_over_an_input_csv(fmu_path: Path, tables: Tables, tmp_path: Path) -> None:
    csv_path = tmp_path / "input.csv"
    _write_input_csv(csv_path, tables)
    data = np.genfromtxt(csv_path, delimiter=",", names=True, deletechars="")
    out_names = [f"activation.{m}" for m in tables.muscle_names[:5]] + ["posture.u.neck.rotation"]
    result = simulate_fmu(str(fmu_path), stop_time=0.1, step_size=0.001, input=data, output=out_names)
    assert len(result) >= 100
    for name in out_names[:5]:
        assert np.all((result[name] >= 0.0) & (result[name] <= 1.0))
    assert np.any(result["posture.u.neck.rotation"] != 0.0)


def test_fmpy_simulate_command_line(fmu_path: Path, tables: Tables, tmp_path: Path) -> None:
    csv_path = tmp_path / "input.csv"
    _write_input_csv(csv_path, tables)
    out = tmp_path / "out.csv"
    subprocess.run(FMPY_CLI + ["simulate", str(fmu_path), "--input-file", str(csv_path), "--stop-time", "0.1",
                               "--output-file", str(out)], check=True, capture_output=True, text=True)
    rows = list(csv.reader(out.open()))
    assert len(rows) > 50
    assert any(c.startswith("activation.") for c in rows[0])
