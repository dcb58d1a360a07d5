"""The co-simulation master end to end: files, the paper's findings, mode equivalence, faults."""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import plant
from cosim import paper_scenario, run
from cosim.core.parameters import FmuError
from cosim.core.replay import replay

REPO = Path(__file__).resolve().parents[1]


def test_main_job_writes_all_files(fmu_path: Path, tables, tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", "--quiet", "--output", str(tmp_path)],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    for name in ("timeseries.parquet", "timeseries.csv", "summary.json", "head_path.png", "forces.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert not list(tmp_path.glob(".*.tmp")), "temporary files left behind"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["complete"] and summary["condition"] == "braced" and summary["rows"] == 601
    for key in ("head_forward_peak_m", "head_downward_peak_m", "head_forward_peak_time_s", "wall_time_s"):
        assert summary[key] is not None
    assert set(summary["force_at_t0_N"]) == {"hand_r", "hand_l", "foot_r", "foot_l", "steering"}
    ts = pd.read_parquet(tmp_path / "timeseries.parquet")
    assert len(ts) == 601
    i0 = int((ts["time"] - 0.0).abs().idxmin())          # excursions are relative to the pulse start
    assert ts["head.forward_excursion"].iloc[i0] == 0.0 and ts["head.downward_excursion"].iloc[i0] == 0.0
    window = (ts["time"] >= 0.0) & (ts["time"] <= 0.25 + 1e-9)     # peaks: pulse start to 0.25 s after it
    assert ts.loc[window, "head.forward_excursion"].max() == pytest.approx(summary["head_forward_peak_m"])
    for region in ("head_cg", "t1", "shoulder_r", "h_point", "knee_r"):
        assert f"region.{region}.forward_excursion" in ts and f"region.{region}.downward_excursion" in ts
    assert "head.rotation_deg" in ts and "surface.pan" in ts and "grip.hand_r" in ts
    assert sum(c.startswith("activation.") for c in ts.columns) == tables.n_muscles
    assert sum(c.startswith("angle.") for c in ts.columns) == 36
    assert sum(c.startswith("posture.u.") for c in ts.columns) == 36
    assert sum(c.startswith("force.v.") for c in ts.columns) == 4
    csv = pd.read_csv(tmp_path / "timeseries.csv")
    np.testing.assert_allclose(csv["head.x"], ts["head.x"], rtol=1e-8, atol=1e-12)


def test_nodes_and_box_modes_give_the_same_head_excursion(fmu_path: Path) -> None:
    base = paper_scenario("braced", "5g", write_outputs=False, fmu_path=fmu_path)
    direct = run(base)
    crash_tool = run(base.replace(input_mode="nodes", force_mode="box"))
    assert direct.complete and crash_tool.complete
    for column in ("head.x", "head.z"):
        diff = np.max(np.abs(direct.timeseries[column] - crash_tool.timeseries[column]))
        assert diff < 1e-6, f"{column} differs by {diff} m"


class _FailingOccupant(plant.Occupant):
    """Reports NaN joint angles after 0.05 s, which the FMU must refuse with an error status."""

    def joint_angles(self) -> np.ndarray:
        angles = super().joint_angles()
        return angles * np.nan if self.time > 0.05 else angles


def test_fmu_failure_mid_run_keeps_a_readable_partial_result(fmu_path: Path, tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(plant, "Occupant", _FailingOccupant)
    scenario = paper_scenario("relaxed", "2.5g", output_folder=tmp_path, fmu_path=fmu_path)
    result = run(scenario)
    assert not result.complete
    assert "fmi2SetReal" in result.summary["error"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["complete"] is False and "fmi2SetReal" in summary["error"]
    ts = pd.read_csv(tmp_path / "timeseries.csv")
    assert 200 < len(ts) < 300          # the run stopped just after t = 0.05 s (starts at -0.2 s)
    assert ts["time"].iloc[-1] == pytest.approx(0.051, abs=2e-3)


def test_missing_or_broken_fmu_is_named(tmp_path: Path) -> None:
    with pytest.raises(FmuError, match="not found"):
        run(paper_scenario("cadaver", "5g", fmu_path=tmp_path / "none.fmu", write_outputs=False))
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(broken, "w") as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription")
    with pytest.raises(FmuError, match="cannot be read"):
        run(paper_scenario("cadaver", "5g", fmu_path=broken, write_outputs=False))


def test_replay_matches_the_reference_controller(fmu_path: Path, tables) -> None:
    from modelDescription._reference.controller import ReferenceController

    rng = np.random.default_rng(7)
    n = 50
    time = np.cumsum(rng.uniform(0.5e-3, 2e-3, n))
    angles = 0.2 * rng.standard_normal((n, 36))
    forces = rng.uniform(0, 500, (n, 4))
    table = pd.DataFrame(np.column_stack([time, angles, forces]),
                         columns=["time"] + [f"joint.{j}" for j in tables.joint_names]
                         + [f"force.{h}" for h in tables.force_names])
    out = replay(table, fmu_path, {"mode": "total"})
    ref = ReferenceController({"mode": "total"}, tables=tables)
    ref.set_joint_angles(angles[0])
    ref.set_forces(forces[0])
    ref.exit_initialization()
    expected = []
    for k in range(n - 1):
        ref.set_joint_angles(angles[k])
        ref.set_forces(forces[k])
        ref.do_step(time[k], time[k + 1] - time[k])
        expected.append(ref.activations.copy())
    got = out[[f"activation.{m}" for m in tables.muscle_names]].to_numpy()
    np.testing.assert_allclose(got, np.array(expected), rtol=0, atol=1e-12)


def test_a_body_faster_than_the_bound_stops_the_run_with_time_and_cause(fmu_path: Path, tmp_path: Path) -> None:
    # 0.7 m/s relative to the sled: the passive occupant exceeds it during the 5 G pulse (its hands, with no grip,
    # slide off the rim just before the pulse at up to about 0.5 m/s, so a lower bound would stop the run there)
    scenario = paper_scenario("cadaver", "5g", output_folder=tmp_path, fmu_path=fmu_path, max_speed=0.7)
    result = run(scenario)
    assert not result.complete
    assert "plant diverged at t = " in result.summary["error"] and "bound 0.7 m/s" in result.summary["error"]
    stop = float(result.summary["error"].split("t = ")[1].split(" s")[0])
    assert 0.0 < stop < 0.2                        # during the pulse, not before it
    ts = pd.read_csv(tmp_path / "timeseries.csv")
    assert ts["time"].iloc[-1] == pytest.approx(stop, abs=1e-9)
    assert json.loads((tmp_path / "summary.json").read_text())["complete"] is False


def test_physiological_run_records_excitations_and_acts_late(fmu_path: Path, tables) -> None:
    """With the FMU's delay and dynamics, the master records `excitation.*` next to the activations; the
    posture signal stays at its initial value until t_start + delay (the initial inputs are used), and the
    activations lag the excitations."""
    from cosim.studies.sets import LOOP_DELAY_S, physiological_fmu_parameters
    scenario = paper_scenario("relaxed", "2.5g", write_outputs=False, fmu_path=fmu_path, t_end=-0.1,
                              fmu_parameters=physiological_fmu_parameters())
    result = run(scenario)
    assert result.complete, result.summary["error"]
    ts = result.timeseries.iloc[:-1]          # the last row holds the plant only
    excitation = ts[[f"excitation.{m}" for m in tables.muscle_names]].to_numpy()
    activation = ts[[f"activation.{m}" for m in tables.muscle_names]].to_numpy()
    u = ts[[f"posture.u.{j}" for j in tables.joint_names]].to_numpy()
    before = ts["time"].to_numpy() < scenario.t_start + LOOP_DELAY_S - 1e-9
    assert before.sum() >= 40 and (~before).sum() >= 40
    np.testing.assert_array_equal(u[before], np.broadcast_to(u[0], u[before].shape))
    assert np.abs(u[~before] - u[0]).max() > 1e-6
    assert np.abs(activation - excitation).max() > 1e-4 and np.all((activation >= 0) & (activation <= 1))


def test_the_loop_breakdown_accounts_for_the_whole_loop(fmu_path: Path) -> None:
    """The summary's loop parts (pybullet's stepSimulation, the plant's state read, joint and environment
    forces and their application, the FMU call, read-outs and recording, the rest) are non-negative and add up
    to the loop's wall time; the ratio is the loop over its own stepSimulation time."""
    s = run(paper_scenario("braced", "5g", t_end=-0.15, write_outputs=False, fmu_path=fmu_path)).summary
    parts = s["loop_breakdown_s"]
    assert set(parts) == {"step_simulation", "plant_state_read", "joint_forces", "environment_forces",
                          "force_application", "fmu_call", "readouts_recording", "other"}
    assert all(v is not None and v >= 0.0 for v in parts.values()), parts
    assert all(parts[k] > 0.0 for k in ("step_simulation", "plant_state_read", "joint_forces", "fmu_call"))
    assert sum(parts.values()) == pytest.approx(s["step_loop_time_s"], abs=5e-4)
    assert parts["step_simulation"] == pytest.approx(s["step_simulation_time_s"], abs=1e-4)
    rounding = 5e-5 / s["step_simulation_time_s"] + 5e-5 / s["step_loop_time_s"]     # both are rounded to 0.1 ms
    assert s["loop_to_step_simulation"] == pytest.approx(s["step_loop_time_s"] / s["step_simulation_time_s"],
                                                         rel=rounding + 1e-3)
