"""The FMI 3.0 FMU (build/MuscleController3.fmu): generated from the same variable list as the FMI 2.0
FMU, valid for fmpy, runs in fmpy, and computes the same activations. Its error behaviour is tested by
the FMI 3.0 twins of the FMI 2.0 tests (test_fmu_errors.py, test_fmu_lifecycle.py run against both)."""
from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cosim.core.parameters import parameter_items
from fmu_driver import FmuDriver
from modelDescription.tables import Tables

FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def test_fmpy_validates_the_fmi3_fmu(fmu3_path: Path) -> None:
    assert validate_fmu(str(fmu3_path)) == []


def test_same_variables_as_the_fmi2_fmu(fmu_path: Path, fmu3_path: Path) -> None:
    md2, md3 = read_model_description(str(fmu_path)), read_model_description(str(fmu3_path))
    assert md3.fmiVersion == "3.0" and md3.guid == md2.guid     # instantiationToken = GUID: same interface
    v3 = {v.name: v for v in md3.modelVariables}
    assert v3.pop("time").causality == "independent"            # FMI 3.0's independent variable
    assert list(v3) == [v.name for v in md2.modelVariables]
    for v in md2.modelVariables:
        w = v3[v.name]
        assert w.type == FMI3_TYPE[v.type], v.name
        assert (w.valueReference, w.causality, w.variability, w.description, w.unit) == \
            (v.valueReference, v.causality, v.variability, v.description, v.unit), v.name
        assert str(w.start) == str(v.start) or float(w.start) == float(v.start), v.name
    v2 = {v.name: v for v in md2.modelVariables}
    for name in ("mode", "input_mode", "force_mode"):      # named values from either description
        assert v3[name].type == "Int32" and v3[name].declaredType.name == v2[name].declaredType.name
        assert parameter_items(v3[name]) == parameter_items(v2[name]) != {}


def test_capabilities_say_what_is_not_supported(fmu3_path: Path) -> None:
    cs = ET.fromstring(zipfile.ZipFile(fmu3_path).read("modelDescription.xml")).find("CoSimulation").attrib
    for flag in ("canGetAndSetFMUState", "canSerializeFMUState", "canHandleVariableCommunicationStepSize"):
        assert cs[flag] == "true", flag
    for flag in ("hasEventMode", "mightReturnEarlyFromDoStep", "providesIntermediateUpdate",
                 "canReturnEarlyAfterIntermediateUpdate", "providesDirectionalDerivatives",
                 "providesAdjointDerivatives", "providesEvaluateDiscreteStates", "needsExecutionTool"):
        assert cs[flag] == "false", flag


def test_build_description_lists_sources_defines_and_libm(fmu3_path: Path) -> None:
    archive = zipfile.ZipFile(fmu3_path)
    names = set(archive.namelist())
    assert "binaries/x86_64-linux/MuscleController.so" in names
    root = ET.fromstring(archive.read("sources/buildDescription.xml"))
    assert root.get("fmiVersion") == "3.0"
    config = root.find("BuildConfiguration")
    assert config.get("modelIdentifier") == "MuscleController"
    files = [f.get("name") for f in config.iter("SourceFile")]
    assert "fmi3.c" in files and "instance.c" in files and "controller.c" in files and "fmi2.c" not in files
    assert all(f"sources/{f}" in names for f in files)
    c_files = {n.removeprefix("sources/") for n in names if n.startswith("sources/") and n.endswith(".c")}
    assert set(files) == c_files                                 # every source listed, nothing else
    assert [d.get("name") for d in config.iter("PreprocessorDefinition")] == ["MC_NO_AVX2"]
    assert [(lib.get("name"), lib.get("external")) for lib in config.iter("Library")] == [("m", "true")]


def _run(path: Path, tables: Tables, parameters: dict, inputs: list[dict[str, float]], h: float) -> np.ndarray:
    with FmuDriver(path) as d:
        d.initialize(parameters=parameters, inputs=inputs[0])
        out = [d.activations()]
        for k, values in enumerate(inputs[1:]):
            d.set(values)
            d.step(k * h, h)
            out.append(d.activations())
            if k == len(inputs) // 2:                           # a state rewind in the middle
                state = d.get_state()
                d.step((k + 1) * h, h)
                d.set_state(state)
                d.free_state(state)
        return np.array(out)


@pytest.mark.parametrize("parameters", [{"mode": "total", "posture.kd.neck.rotation": 0.2},
                                        {"mode": "posture", "posture.ki.trunk.rotation": 3.0},
                                        {"mode": "total", "force_mode": "box"}], ids=["total", "posture", "box"])
def test_fmi3_activations_equal_fmi2(fmu_path: Path, fmu3_path: Path, tables: Tables, parameters: dict) -> None:
    rng = np.random.default_rng(3)
    names = [f"joint.{j}" for j in tables.joint_names] + [f"force.{h}" for h in tables.force_names]
    names += [f"box.{h}.axial" for h in tables.force_names]
    inputs = [dict(zip(names, map(float, np.concatenate([0.1 * rng.standard_normal(36),
                                                          300 + 80 * rng.standard_normal(4),
                                                          0.004 + 0.001 * rng.standard_normal(4)]))))
              for _ in range(120)]
    a2 = _run(fmu_path, tables, parameters, inputs, 1e-3)
    a3 = _run(fmu3_path, tables, parameters, inputs, 1e-3)
    assert np.ptp(a2) > 0.05
    np.testing.assert_allclose(a3, a2, rtol=0, atol=1e-15)


def test_fmpy_simulates_the_fmi3_fmu_like_the_fmi2_fmu(fmu_path: Path, fmu3_path: Path, tables: Tables) -> None:
    t = np.linspace(0.0, 0.2, 201)
    names = [f"joint.{j}" for j in tables.joint_names] + [f"force.{h}" for h in tables.force_names]
    signals = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in names])
    signals["time"] = t
    for i, n in enumerate(names):
        signals[n] = 0.1 * np.sin(20 * t + i) if n.startswith("joint.") else 300 + 50 * np.cos(10 * t + i)
    outputs = [f"activation.{m}" for m in tables.muscle_names[::10]]
    start = {"mode": 2, "posture.kd.neck.rotation": 0.2}
    r2 = simulate_fmu(str(fmu_path), stop_time=0.2, step_size=1e-3, input=signals, start_values=start, output=outputs)
    r3 = simulate_fmu(str(fmu3_path), stop_time=0.2, step_size=1e-3, input=signals, start_values=start,
                      output=outputs)
    a2 = np.array([r2[n] for n in outputs])
    a3 = np.array([r3[n] for n in outputs])
    assert a3.shape == a2.shape and np.ptp(a2) > 0.05
    np.testing.assert_allclose(a3, a2, rtol=0, atol=1e-15)
