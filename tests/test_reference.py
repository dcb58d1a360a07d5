"""Unit checks of the numpy reference controller against hand-computed values (the step semantics of docs/design.md)."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from modelDescription.tables import MUSCLES_CSV, SIGMOID_B, SIGMOID_S, Tables, load_tables
from modelDescription._reference.controller import ReferenceController
from modelDescription.kinematics import box_resultant_forces, joint_angles_from_nodes, nodes_from_frames, rotation_matrix


def write_muscle_table(path: Path, rows: list[dict[str, float]]) -> Path:
    """A muscle CSV in the project's format; unspecified R/P cells are 0, A0 = 0, C = 1."""
    with MUSCLES_CSV.open(newline="", encoding="utf-8") as f:
        header = next(csv.reader(f))
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=header)
        writer.writeheader()
        for i, row in enumerate(rows):
            full = {c: 0 for c in header}
            full.update({"name": f"synthetic_{i}", "side": "", "region": "test", "C": 1,
                         "max_isometric_force_N": 1000, "optimal_fiber_length_m": 0.1, "moment_arm_m": 0.05,
                         "source": "test"})
            full.update(row)
            writer.writerow(full)
    return path


@pytest.fixture
def synthetic(tmp_path: Path) -> Tables:
    return load_tables(write_muscle_table(tmp_path / "muscles.csv", [
        {},                                                          # w = 0 always: s(0)
        {"R.neck.rotation": 1.0},                                    # w = u_neck.rotation
        {"R.neck.rotation": -0.5, "R.knee_r.flexion_extension": 0.25, "P.hand_r": 0.3, "A0": 0.1, "C": 0.8},
        {"A0": 0.5, "R.neck.rotation": 1.0},                         # saturates above 1
        {"P.hand_r": 0.3},                                           # force-only muscle
    ]))


def sigmoid(w: np.ndarray | float, S: float = SIGMOID_S, B: float = SIGMOID_B) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-S * np.asarray(w) + B))


def test_sigmoid_endpoints_with_default_constants(synthetic: Tables) -> None:
    """s(0) ~ 0.01 and s(1) ~ 0.99 with S = 9.19, B = 4.60 (paper, posture control)."""
    ctl = ReferenceController({"mode": "posture", "posture.kp.neck.rotation": 1.0}, tables=synthetic)
    ctl.set_joint_angles(np.zeros(36))
    ctl.exit_initialization()
    assert ctl.activations[0] == pytest.approx(0.01, abs=1e-3)
    assert ctl.activations[0] == pytest.approx(1.0 / (1.0 + np.exp(4.60)), rel=1e-15)
    angles = np.zeros(36)
    angles[synthetic.joint_names.index("neck.rotation")] = -1.0       # e = 0 - (-1) = 1 -> u = 1 -> w = 1
    ctl.set_joint_angles(angles)
    ctl.do_step(0.0, 0.001)
    assert ctl.activations[1] == pytest.approx(0.99, abs=1e-3)
    assert ctl.activations[1] == pytest.approx(1.0 / (1.0 + np.exp(-9.19 + 4.60)), rel=1e-15)


def test_defaults_are_the_papers(tables: Tables) -> None:
    ctl = ReferenceController(tables=tables)
    assert ctl.mode == "total" and ctl.input_mode == "angles" and ctl.force_mode == "direct"
    assert ctl.get_parameter("posture.target_from_initial") is True
    assert ctl.get_parameter("posture.kp.neck.flexion_extension") == 8.0
    assert ctl.get_parameter("posture.kp.trunk.rotation") == 8.0
    assert ctl.get_parameter("posture.kp.knee_l.flexion_extension") == 2.0
    assert ctl.get_parameter("posture.kp.wrist_r.extension_flexion") == 10.0
    assert ctl.get_parameter("posture.ki.hip_r.extension_flexion") == 0.0
    assert ctl.get_parameter("posture.kd.elbow_l.pronation_supination") == 0.0
    assert [ctl.get_parameter(f"force.target.{h}") for h in tables.force_names] == [300.0, 300.0, 400.0, 400.0]
    assert ctl.get_parameter("force.kp.foot_l") == 0.002
    assert ctl.get_parameter("force.ki.hand_r") == 0.1
    assert ctl.get_parameter("force.kd.hand_l") == 0.0
    assert ctl.get_parameter("sigmoid.S") == 9.19 and ctl.get_parameter("sigmoid.B") == 4.60
    assert ctl.get_parameter("joint.neck.rotation.axis") == 1 and ctl.get_parameter("joint.neck.rotation.sign") == 1


def test_pid_integral_and_derivative_hand_computed(synthetic: Tables) -> None:
    """Variable steps; I_n = I_{n-1} + e_n h_n, D_n = (e_n - e_{n-1}) / (t_n - t_{n-1}), D_0 = 0."""
    params = {"mode": "total",
              "posture.kp.neck.rotation": 1.0, "posture.ki.neck.rotation": 2.0, "posture.kd.neck.rotation": 3.0,
              "force.kp.hand_r": 0.01, "force.ki.hand_r": 0.1, "force.kd.hand_r": 0.001}
    ctl = ReferenceController(params, tables=synthetic)
    j = synthetic.joint_names.index("neck.rotation")
    angles = np.zeros(36)
    angles[j] = 0.1                                    # target (initial) = 0.1
    ctl.set_joint_angles(angles)
    ctl.set_forces([0.0, 0.0, 0.0, 0.0])
    ctl.exit_initialization()
    # before the first step: I = D = 0, e = 0 for posture, eps = 300 N for hand_r
    assert ctl.u[j] == 0.0
    assert ctl.v[0] == pytest.approx(0.01 * 300.0, rel=1e-15)

    #        t,    h,    theta, F_hand_r -> u_neck.rotation, v_hand_r
    steps = [(0.0, 0.1, 0.3, 250.0, -0.24, 1.0),     # e=-0.2, I=-0.02, D=0;      eps=50,  I=5,  D=0
             (0.1, 0.2, 0.2, 350.0, 2.82, -2.0),     # e=-0.1, I=-0.04, D=1.0;    eps=-50, I=-5, D=-1000
             (0.3, 0.05, 0.1, 300.0, 1.42, -0.25)]   # e=0,    I=-0.04, D=0.5;    eps=0,   I=-5, D=250
    for t, h, theta, force, u_expected, v_expected in steps:
        angles[j] = theta
        ctl.set_joint_angles(angles)
        ctl.set_forces([force, 0.0, 0.0, 0.0])
        ctl.do_step(t, h)
        assert ctl.u[j] == pytest.approx(u_expected, abs=1e-13)
        assert ctl.v[0] == pytest.approx(v_expected, abs=1e-12)
        u = ctl.u[j]
        # muscle 2: w = -0.5 u (knee error is 0); a = 0.1 + 0.8 s(w) + 0.3 v, clamped
        expected = np.clip(0.1 + 0.8 * sigmoid(-0.5 * u) + 0.3 * ctl.v[0], 0.0, 1.0)
        assert ctl.activations[2] == pytest.approx(expected, abs=1e-15)
        assert ctl.angles[j] == theta and ctl.forces[0] == force
    assert np.all(np.delete(ctl.u, j) == 0.0)


def test_mode_none_outputs_zero_but_still_computes_signals(synthetic: Tables) -> None:
    ctl = ReferenceController({"mode": "none", "posture.target_from_initial": False,
                               "posture.target.neck.rotation": 0.2}, tables=synthetic)
    ctl.exit_initialization()
    ctl.do_step(0.0, 0.01)
    assert np.all(ctl.activations == 0.0)
    assert ctl.u[synthetic.joint_names.index("neck.rotation")] == pytest.approx(8.0 * 0.2)
    assert np.allclose(ctl.v, 0.002 * np.array([300, 300, 400, 400]) + 0.1 * 0.01 * np.array([300, 300, 400, 400]))


def test_posture_mode_ignores_force_and_clamps(synthetic: Tables) -> None:
    ctl = ReferenceController({"mode": "posture", "posture.kp.neck.rotation": 1.0}, tables=synthetic)
    ctl.exit_initialization()
    angles = np.zeros(36)
    angles[synthetic.joint_names.index("neck.rotation")] = -2.0            # u = 2
    ctl.set_joint_angles(angles)
    ctl.do_step(0.0, 0.001)
    assert ctl.activations[3] == 1.0                                        # 0.5 + s(2) > 1
    assert ctl.activations[4] == pytest.approx(sigmoid(0.0))                # P ignored in posture mode
    assert ctl.v[0] != 0.0


def test_total_mode_adds_force_activation_and_clamps_at_zero(synthetic: Tables) -> None:
    ctl = ReferenceController({"mode": "total", "force.ki.hand_r": 0.0}, tables=synthetic)
    ctl.exit_initialization()
    ctl.set_forces([1300.0, 0.0, 0.0, 0.0])                # eps = -1000 -> v = -2 -> a = s(0) - 0.6 < 0
    ctl.do_step(0.0, 0.001)
    assert ctl.v[0] == pytest.approx(-2.0)
    assert ctl.activations[4] == 0.0
    ctl.set_forces([0.0, 0.0, 0.0, 0.0])                   # v = 0.6 -> a = s(0) + 0.18
    ctl.do_step(0.001, 0.001)
    assert ctl.activations[4] == pytest.approx(sigmoid(0.0) + 0.3 * 0.6, abs=1e-15)


def test_targets_from_parameters_when_not_from_initial(synthetic: Tables) -> None:
    target = np.linspace(-0.5, 0.5, 36)
    params = {"posture.target_from_initial": False, "mode": "posture"}
    params.update({f"posture.target.{n}": float(x) for n, x in zip(synthetic.joint_names, target)})
    ctl = ReferenceController(params, tables=synthetic)
    ctl.set_joint_angles(np.full(36, 0.1))
    ctl.exit_initialization()
    kp = synthetic.default_gains()[0]
    assert np.allclose(ctl.u, kp * (target - 0.1), rtol=1e-15)           # initial outputs: I = D = 0
    ctl.do_step(0.0, 0.5)
    assert np.allclose(ctl.u, kp * (target - 0.1), rtol=1e-15)           # ki = kd = 0 by default


def test_tunable_gains_take_effect_at_the_next_step(synthetic: Tables) -> None:
    ctl = ReferenceController({"mode": "posture"}, tables=synthetic)
    ctl.exit_initialization()
    angles = np.zeros(36)
    angles[synthetic.joint_names.index("neck.rotation")] = -0.1
    ctl.set_joint_angles(angles)
    ctl.do_step(0.0, 0.01)
    assert ctl.u[2] == pytest.approx(0.8)
    ctl.set_parameter("posture.kp.neck.rotation", 3.0)
    assert ctl.u[2] == pytest.approx(0.8)                 # outputs hold the last step's result
    ctl.do_step(0.01, 0.01)
    assert ctl.u[2] == pytest.approx(0.3)


def test_bad_calls_are_errors_and_leave_state_unchanged(synthetic: Tables) -> None:
    ctl = ReferenceController(tables=synthetic)
    with pytest.raises(RuntimeError):
        ctl.do_step(0.0, 0.1)
    with pytest.raises(ValueError, match="mode"):
        ctl.set_parameter("mode", "tensed")
    with pytest.raises(KeyError, match="posture.kp.nope"):
        ctl.set_parameter("posture.kp.nope", 1.0)
    ctl.exit_initialization()
    with pytest.raises(ValueError, match="fixed"):
        ctl.set_parameter("mode", "none")
    ctl.do_step(0.0, 0.1)
    before = ctl.get_state()
    with pytest.raises(ValueError, match="joint.neck.rotation"):
        ctl.set_input("joint.neck.rotation", float("nan"))
    with pytest.raises(ValueError, match="h = 0"):
        ctl.do_step(0.1, 0.0)
    with pytest.raises(ValueError, match="advance"):
        ctl.do_step(0.0, 0.1)
    after = ctl.get_state()
    assert all(np.array_equal(before[k], after[k]) for k in before)


def test_state_round_trip_reproduces_outputs(synthetic: Tables) -> None:
    rng = np.random.default_rng(1)
    ctl = ReferenceController({"posture.ki.neck.rotation": 1.0, "posture.kd.neck.rotation": 0.1}, tables=synthetic)
    ctl.exit_initialization()
    ctl.set_joint_angles(rng.normal(size=36))
    ctl.do_step(0.0, 0.01)
    state = ctl.get_state()
    angles = rng.normal(size=36)
    ctl.set_joint_angles(angles)
    ctl.do_step(0.01, 0.01)
    first = ctl.activations.copy()
    ctl.set_state(state)
    ctl.do_step(0.01, 0.01)
    assert np.array_equal(ctl.activations, first)


def test_nodes_and_box_modes_use_the_kinematics(tables: Tables) -> None:
    rng = np.random.default_rng(2)
    frames = rotation_matrix(rng.normal(scale=0.5, size=(17, 3)))
    nodes = nodes_from_frames(rng.normal(size=(17, 3)), frames, 0.1)
    box = rng.uniform(0, 2e-3, size=(4, 3))
    ctl = ReferenceController({"input_mode": "nodes", "force_mode": "box", "box.foot_l.E": 1e6}, tables=tables)
    ctl.set_nodes(nodes)
    ctl.set_box_deformations(box)
    ctl.set_joint_angles(np.full(36, 9.0))                  # ignored in nodes mode
    ctl.set_forces(np.full(4, 9.0))                         # ignored in box mode
    ctl.exit_initialization()
    assert np.array_equal(ctl.angles, joint_angles_from_nodes(nodes, tables))
    E = np.array([2e6, 2e6, 2e6, 1e6])
    assert np.allclose(ctl.forces, box_resultant_forces(box, E, 2.5e-3, 0.02), rtol=1e-15)
    # the same through the named inputs
    other = ReferenceController({"input_mode": "nodes", "force_mode": "box", "box.foot_l.E": 1e6}, tables=tables)
    other.set_inputs({name: float(x) for name, x in zip(tables.node_input_names(), nodes.reshape(-1))})
    other.set_inputs({name: float(x) for name, x in zip(tables.box_input_names(), box.reshape(-1))})
    other.exit_initialization()
    assert np.array_equal(other.angles, ctl.angles) and np.array_equal(other.forces, ctl.forces)
    assert set(other.outputs()) >= {f"activation.{m}" for m in tables.muscle_names}


def test_muscle_table_parameter_loads_another_table(tmp_path: Path, synthetic: Tables) -> None:
    path = write_muscle_table(tmp_path / "my table.csv", [{"A0": 0.25}, {"A0": 0.5}])
    for value in (str(path), path.as_uri()):
        ctl = ReferenceController({"muscle_table": value, "mode": "posture"})
        ctl.exit_initialization()
        assert ctl.muscle_names == ["synthetic_0", "synthetic_1"]
        assert np.allclose(ctl.activations, [0.25 + sigmoid(0.0), 0.5 + sigmoid(0.0)], rtol=1e-15)
