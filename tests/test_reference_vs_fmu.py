"""The built FMU against the numpy reference (to 1e-12 in all modes; nodes vs angles and box vs direct to 1e-9).

The FMU is driven with fmpy's low-level FMI 2.0 API, value references looked up by name in its
modelDescription.xml. Random input sequences with random variable step sizes, non-default gains
(kI, kD != 0), all three modes, angles/direct and nodes/box input modes:
* FMU vs reference: activations, u, v (and the angles and forces used) agree to 1e-12;
* FMU in nodes mode vs FMU in angles mode fed with `modelDescription.kinematics` angles, and box vs
  direct force mode fed with `box_resultant_forces`: the same activations to 1e-9 over a run.
"""
from __future__ import annotations

import csv
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from modelDescription.tables import MUSCLES_CSV, Tables, load_tables
from modelDescription._reference.controller import ReferenceController
from modelDescription.kinematics import body_frames, box_resultant_forces, joint_angles_from_nodes, nodes_from_frames, rotation_matrix

import fmpy
from fmu_driver import FmuDriver

FMI2_ERROR = 3

TOLERANCE = 1e-12          # FMU vs reference, every mode
MODE_TOLERANCE = 1e-9      # nodes vs angles, box vs direct, over a whole run
N_STEPS = 250

# Largest deviations seen, per quantity, over the whole module (printed by the last test).
MAX_DEVIATION: dict[str, float] = {}


# ------------------------------------------------------------------ driving the FMU by name

@pytest.fixture(scope="module")
def unpacked_fmu(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory):
    directory = fmpy.extract(str(fmu_path), unzipdir=str(tmp_path_factory.mktemp("fmu")))
    md = fmpy.read_model_description(directory)
    yield directory, md
    shutil.rmtree(directory, ignore_errors=True)


def open_fmu(unpacked: tuple[str, object]) -> FmuDriver:
    """An instance of the unpacked FMU, driven through the tests' shared FMU driver."""
    return FmuDriver(None, instance_name="reference_check", unpacked=unpacked)


def set_reals(fmu: FmuDriver, names: list[str], values: np.ndarray) -> None:
    fmu.set(dict(zip(names, np.ravel(values).tolist())))


def output_names(tables: Tables) -> dict[str, list[str]]:
    return {"activations": [f"activation.{m}" for m in tables.muscle_names],
            "excitations": [f"excitation.{m}" for m in tables.muscle_names],
            "u": [f"posture.u.{j}" for j in tables.joint_names],
            "v": [f"force.v.{h}" for h in tables.force_names],
            "angles": [f"posture.angle.{j}" for j in tables.joint_names],
            "forces": [f"force.measured.{h}" for h in tables.force_names]}


# ------------------------------------------------------------------ random scenarios

def random_parameters(rng: np.random.Generator, tables: Tables, mode: str, input_mode: str = "angles",
                      force_mode: str = "direct", target_from_initial: bool = True) -> dict[str, object]:
    params: dict[str, object] = {"mode": mode, "input_mode": input_mode, "force_mode": force_mode,
                                 "posture.target_from_initial": target_from_initial,
                                 "sigmoid.S": rng.uniform(8.0, 10.0), "sigmoid.B": rng.uniform(4.0, 5.0)}
    for j in tables.joint_names:
        params[f"posture.kp.{j}"] = rng.uniform(0.5, 10.0)
        params[f"posture.ki.{j}"] = rng.uniform(0.0, 2.0)
        params[f"posture.kd.{j}"] = rng.uniform(0.0, 0.05)
        if not target_from_initial:
            params[f"posture.target.{j}"] = rng.normal(scale=0.3)
    for h in tables.force_names:
        params[f"force.kp.{h}"] = rng.uniform(0.001, 0.005)
        params[f"force.ki.{h}"] = rng.uniform(0.01, 0.2)
        params[f"force.kd.{h}"] = rng.uniform(0.0, 1e-4)
        params[f"force.target.{h}"] = rng.uniform(200.0, 500.0)
        if force_mode == "box":
            params[f"box.{h}.E"] = rng.uniform(1e6, 3e6)
            params[f"box.{h}.A"] = rng.uniform(1.5e-3, 3.5e-3)
            params[f"box.{h}.l"] = rng.uniform(0.015, 0.03)
    return params


def random_steps(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Communication points t_n and variable step sizes h_n (log-uniform 0.1 ms .. 5 ms)."""
    h = np.exp(rng.uniform(np.log(1e-4), np.log(5e-3), n))
    t = np.concatenate([[0.0], np.cumsum(h)[:-1]])
    return t, h


def random_angles(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n + 1, 36): initial angles, then a random walk (row k + 1 is set before step k)."""
    start = rng.normal(scale=0.3, size=(1, 36))
    return start + np.cumsum(np.vstack([np.zeros((1, 36)), rng.normal(scale=0.004, size=(n, 36))]), axis=0)


def random_forces(rng: np.random.Generator, n: int) -> np.ndarray:
    start = rng.uniform(250.0, 450.0, size=(1, 4))
    return np.abs(start + np.cumsum(np.vstack([np.zeros((1, 4)), rng.normal(scale=3.0, size=(n, 4))]), axis=0))


def random_deformations(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n + 1, 4, 3): axial around 1.5 mm, shear around 0."""
    start = np.concatenate([rng.uniform(1e-3, 2e-3, (1, 4, 1)), rng.normal(scale=2e-4, size=(1, 4, 2))], axis=2)
    return start + np.cumsum(np.concatenate([np.zeros((1, 4, 3)), rng.normal(scale=1e-5, size=(n, 4, 3))]), axis=0)


def pose_frames(tables: Tables, rotvecs: np.ndarray) -> np.ndarray:
    """Body frames (..., 17, 3, 3) from per-body rotation vectors relative to the proximal body
    (pelvis: relative to the world); bodies.csv lists every proximal part before its distal ones."""
    parent = {d: p for p, d in zip(tables.joints["proximal"], tables.joints["distal"])}
    index = {b: i for i, b in enumerate(tables.bodies)}
    local = rotation_matrix(rotvecs)
    frames = np.empty_like(local)
    for b, name in enumerate(tables.bodies):
        frames[..., b, :, :] = local[..., b, :, :] if name not in parent else \
            frames[..., index[parent[name]], :, :] @ local[..., b, :, :]
    return frames


def random_nodes(rng: np.random.Generator, tables: Tables, n: int) -> np.ndarray:
    """(n + 1, 17, 3, 3) nodes of a moving occupant; node 3 is not orthogonal to node 2."""
    rotvecs = rng.normal(scale=0.5, size=(1, 17, 3)) + np.cumsum(
        np.concatenate([np.zeros((1, 17, 3)), rng.normal(scale=0.003, size=(n, 17, 3))]), axis=0)
    frames = pose_frames(tables, rotvecs)
    origins = rng.normal(scale=0.5, size=(1, 17, 3)) + np.cumsum(
        np.concatenate([np.zeros((1, 17, 3)), rng.normal(scale=1e-3, size=(n, 17, 3))]), axis=0)
    nodes = nodes_from_frames(origins, frames, rng.uniform(0.03, 0.2, size=17))
    skew = rng.uniform(-0.3, 0.3, size=(17, 1))
    nodes[..., 2, :] += skew * (nodes[..., 1, :] - nodes[..., 0, :])
    return nodes


@dataclass
class Inputs:
    """Input rows: row 0 is set before initialization, row k + 1 before step k."""

    angles: np.ndarray | None = None
    forces: np.ndarray | None = None
    nodes: np.ndarray | None = None
    boxes: np.ndarray | None = None

    def named(self, tables: Tables, row: int) -> tuple[list[str], np.ndarray]:
        names: list[str] = []
        values: list[np.ndarray] = []
        if self.angles is not None:
            names += [f"joint.{j}" for j in tables.joint_names]
            values.append(self.angles[row])
        if self.forces is not None:
            names += [f"force.{h}" for h in tables.force_names]
            values.append(self.forces[row])
        if self.nodes is not None:
            names += tables.node_input_names()
            values.append(self.nodes[row].reshape(-1))
        if self.boxes is not None:
            names += tables.box_input_names()
            values.append(self.boxes[row].reshape(-1))
        return names, np.concatenate(values)


def set_reference_inputs(ctl: ReferenceController, inputs: Inputs, row: int) -> None:
    if inputs.angles is not None:
        ctl.set_joint_angles(inputs.angles[row])
    if inputs.forces is not None:
        ctl.set_forces(inputs.forces[row])
    if inputs.nodes is not None:
        ctl.set_nodes(inputs.nodes[row])
    if inputs.boxes is not None:
        ctl.set_box_deformations(inputs.boxes[row])


def run_fmu(unpacked, tables: Tables, params: dict[str, object], inputs: Inputs, t: np.ndarray, h: np.ndarray,
            changes: dict[int, dict[str, float]] | None = None) -> dict[str, np.ndarray]:
    """Outputs (n_steps + 1, ...) of the FMU: row 0 after initialization, row k + 1 after step k.
    `changes[k]` are tunable parameters set just before step k."""
    directory, md = unpacked
    fmu = open_fmu((directory, md))
    names = output_names(tables)
    out: dict[str, list[np.ndarray]] = {k: [] for k in names}
    try:
        for name, value in params.items():
            fmu.set({name: value})
        set_reals(fmu, *inputs.named(tables, 0))
        fmu.initialize(start_time=0.0)
        for k in names:
            out[k].append(fmu.get_reals(names[k]))
        for step, (t_n, h_n) in enumerate(zip(t, h)):
            for name, value in (changes or {}).get(step, {}).items():
                fmu.set({name: value})
            set_reals(fmu, *inputs.named(tables, step + 1))
            fmu.step(float(t_n), float(h_n))
            for k in names:
                out[k].append(fmu.get_reals(names[k]))
    finally:
        fmu.free()
    return {k: np.array(v) for k, v in out.items()}


def run_reference(tables: Tables, params: dict[str, object], inputs: Inputs, t: np.ndarray, h: np.ndarray,
                  changes: dict[int, dict[str, float]] | None = None) -> dict[str, np.ndarray]:
    ctl = ReferenceController(params, tables=tables)
    keys = ("activations", "excitations", "u", "v", "angles", "forces")
    out: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    set_reference_inputs(ctl, inputs, 0)
    ctl.exit_initialization()
    for k in keys:
        out[k].append(np.copy(getattr(ctl, k)))
    for step, (t_n, h_n) in enumerate(zip(t, h)):
        for name, value in (changes or {}).get(step, {}).items():
            ctl.set_parameter(name, value)
        set_reference_inputs(ctl, inputs, step + 1)
        ctl.do_step(float(t_n), float(h_n))
        for k in keys:
            out[k].append(np.copy(getattr(ctl, k)))
    return {k: np.array(v) for k, v in out.items()}


def assert_agree(fmu: dict[str, np.ndarray], ref: dict[str, np.ndarray], tolerance: float,
                 keys: tuple[str, ...] = ("activations", "excitations", "u", "v", "angles", "forces"),
                 label: str = "") -> None:
    """|fmu - ref| <= tolerance * max(1, |ref|) for every output at every communication point."""
    failures = []
    for k in keys:
        deviation = np.abs(fmu[k] - ref[k]) / np.maximum(1.0, np.abs(ref[k]))
        worst = float(deviation.max())
        MAX_DEVIATION[f"{label}{k}"] = max(MAX_DEVIATION.get(f"{label}{k}", 0.0), worst)
        if worst > tolerance:
            row, col = np.unravel_index(np.argmax(deviation), deviation.shape)
            failures.append(f"{k}: max relative deviation {worst:.3g} at output row {row} (0 = after "
                            f"initialization, k + 1 = after step k), element {col}: fmu {fmu[k][row, col]!r}, "
                            f"reference {ref[k][row, col]!r}")
    assert not failures, "\n".join(failures)


# ------------------------------------------------------------------ FMU vs reference

@pytest.mark.parametrize("mode", ["none", "posture", "total"])
@pytest.mark.parametrize("target_from_initial", [True, False])
def test_angles_direct_mode_matches_reference(unpacked_fmu, tables: Tables, mode: str,
                                              target_from_initial: bool) -> None:
    rng = np.random.default_rng([1, ["none", "posture", "total"].index(mode), target_from_initial])
    params = random_parameters(rng, tables, mode, target_from_initial=target_from_initial)
    inputs = Inputs(angles=random_angles(rng, N_STEPS), forces=random_forces(rng, N_STEPS))
    t, h = random_steps(rng, N_STEPS)
    fmu = run_fmu(unpacked_fmu, tables, params, inputs, t, h)
    ref = run_reference(tables, params, inputs, t, h)
    if mode == "none":
        assert np.all(fmu["activations"] == 0.0)
    else:
        # a meaningful comparison: activations neither all clamped nor constant
        inside = (ref["activations"] > 0.0) & (ref["activations"] < 1.0)
        assert inside.mean() > 0.2 and np.ptp(ref["activations"], axis=0).max() > 1e-3
    assert_agree(fmu, ref, TOLERANCE)


@pytest.mark.parametrize("mode", ["none", "posture", "total"])
def test_nodes_box_mode_matches_reference(unpacked_fmu, tables: Tables, mode: str) -> None:
    rng = np.random.default_rng([2, ["none", "posture", "total"].index(mode)])
    params = random_parameters(rng, tables, mode, input_mode="nodes", force_mode="box")
    inputs = Inputs(nodes=random_nodes(rng, tables, N_STEPS), boxes=random_deformations(rng, N_STEPS),
                    # ignored in nodes/box mode: set to nonsense to show they are not read
                    angles=np.full((N_STEPS + 1, 36), 7.0), forces=np.full((N_STEPS + 1, 4), -1e4))
    t, h = random_steps(rng, N_STEPS)
    fmu = run_fmu(unpacked_fmu, tables, params, inputs, t, h)
    ref = run_reference(tables, params, inputs, t, h)
    if mode != "none":
        inside = (ref["activations"] > 0.0) & (ref["activations"] < 1.0)
        assert inside.mean() > 0.2 and np.ptp(ref["activations"], axis=0).max() > 1e-3
    assert_agree(fmu, ref, TOLERANCE, label="nodes/box ")


def test_mixed_input_modes_match_reference(unpacked_fmu, tables: Tables) -> None:
    """nodes + direct and angles + box (the two modes are independent switches)."""
    for input_mode, force_mode, seed in (("nodes", "direct", 3), ("angles", "box", 4)):
        rng = np.random.default_rng(seed)
        params = random_parameters(rng, tables, "total", input_mode=input_mode, force_mode=force_mode)
        inputs = Inputs(angles=random_angles(rng, N_STEPS), forces=random_forces(rng, N_STEPS),
                        nodes=random_nodes(rng, tables, N_STEPS), boxes=random_deformations(rng, N_STEPS))
        t, h = random_steps(rng, N_STEPS)
        assert_agree(run_fmu(unpacked_fmu, tables, params, inputs, t, h),
                     run_reference(tables, params, inputs, t, h), TOLERANCE, label="mixed ")


def test_tunable_parameter_changes_between_steps(unpacked_fmu, tables: Tables) -> None:
    """Gains, force targets and sigmoid constants changed mid-run take effect at the next step."""
    rng = np.random.default_rng(5)
    params = random_parameters(rng, tables, "total")
    inputs = Inputs(angles=random_angles(rng, N_STEPS), forces=random_forces(rng, N_STEPS))
    t, h = random_steps(rng, N_STEPS)
    changes: dict[int, dict[str, float]] = {}
    for step in (40, 41, 120, 200):
        change: dict[str, float] = {}
        for j in rng.choice(tables.joint_names, 8, replace=False):
            change[f"posture.{rng.choice(['kp', 'ki', 'kd'])}.{j}"] = rng.uniform(0.0, 5.0) / 10.0
        for hname in tables.force_names:
            change[f"force.{rng.choice(['kp', 'ki', 'kd', 'target'])}.{hname}"] = rng.uniform(0.0, 0.01)
        change["sigmoid.S"] = rng.uniform(8.0, 10.0)
        changes[step] = change
    changes[150] = {f"force.target.{hname}": rng.uniform(250.0, 450.0) for hname in tables.force_names}
    assert_agree(run_fmu(unpacked_fmu, tables, params, inputs, t, h, changes),
                 run_reference(tables, params, inputs, t, h, changes), TOLERANCE, label="tunable ")


def test_posture_target_change_when_not_from_initial(unpacked_fmu, tables: Tables) -> None:
    """A tunable posture target enters e_n, and D_n = (e_n - e_{n-1}) / dt sees the jump."""
    rng = np.random.default_rng(6)
    params = random_parameters(rng, tables, "posture", target_from_initial=False)
    inputs = Inputs(angles=random_angles(rng, 60), forces=random_forces(rng, 60))
    t, h = random_steps(rng, 60)
    changes = {30: {f"posture.target.{j}": 0.1 for j in tables.joint_names[:10]}}
    assert_agree(run_fmu(unpacked_fmu, tables, params, inputs, t, h, changes),
                 run_reference(tables, params, inputs, t, h, changes), TOLERANCE, label="target change ")


def test_axis_and_sign_parameters_in_nodes_mode(unpacked_fmu, tables: Tables) -> None:
    """A tool with node 2 superior, node 3 anterior: frames (Y, X, -Z) of ours; the axis/sign
    parameters (x, y, z) -> (y, x, -z) make the FMU see the same joint angles."""
    rng = np.random.default_rng(7)
    nodes = random_nodes(rng, tables, 80)
    # Their nodes from our frames: node 2 along our Y, node 3 along our X.
    frames = body_frames(nodes)
    theirs = nodes_from_frames(nodes[..., 0, :], np.stack((frames[..., 1], frames[..., 0], -frames[..., 2]), -1), 0.1)
    axis = tables.joint_axis_index
    params = random_parameters(rng, tables, "total", input_mode="nodes")
    for j, name in enumerate(tables.joint_names):
        params[f"joint.{name}.axis"] = int([1, 0, 2][axis[j]])
        params[f"joint.{name}.sign"] = int(tables.joint_sign[j] * (-1 if axis[j] == 2 else 1))
    inputs = Inputs(nodes=theirs, forces=random_forces(rng, 80))
    t, h = random_steps(rng, 80)
    fmu = run_fmu(unpacked_fmu, tables, params, inputs, t, h)
    assert_agree(fmu, run_reference(tables, params, inputs, t, h), TOLERANCE, label="axis/sign ")
    assert np.abs(fmu["angles"] - joint_angles_from_nodes(nodes, tables)).max() <= 1e-12


def test_other_muscle_table_matches_reference(unpacked_fmu, tables: Tables, tmp_path: Path) -> None:
    """`muscle_table` = a synthetic table (same names, random R, P, A0, C) in FMU and reference."""
    rng = np.random.default_rng(8)
    with MUSCLES_CSV.open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for key in row:
            if key.startswith(("R.", "P.")):
                row[key] = repr(float(rng.choice([0.0, 0.0, 0.0, rng.uniform(-1.0, 1.0)])))
        row["A0"] = repr(float(rng.uniform(0.0, 0.1)))
        row["C"] = repr(float(rng.uniform(0.3, 1.0)))
    path = tmp_path / "synthetic muscles.csv"          # a space: percent-encoded in the file: URI
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    synthetic = load_tables(path)
    assert not np.array_equal(synthetic.R, tables.R)
    params = random_parameters(rng, tables, "total")
    params["muscle_table"] = str(path)
    inputs = Inputs(angles=random_angles(rng, 100), forces=random_forces(rng, 100))
    t, h = random_steps(rng, 100)
    assert_agree(run_fmu(unpacked_fmu, tables, params, inputs, t, h),
                 run_reference(synthetic, params, inputs, t, h), TOLERANCE, label="synthetic table ")


# ------------------------------------------------------------------ input modes against each other (FMU only)

@pytest.mark.parametrize("mode", ["posture", "total"])
def test_nodes_mode_equals_angles_mode_fed_with_reference_kinematics(unpacked_fmu, tables: Tables, mode: str) -> None:
    rng = np.random.default_rng([9, mode == "total"])
    nodes = random_nodes(rng, tables, N_STEPS)
    boxes = random_deformations(rng, N_STEPS)
    t, h = random_steps(rng, N_STEPS)
    params = random_parameters(rng, tables, mode, force_mode="box")
    with_nodes = run_fmu(unpacked_fmu, tables, {**params, "input_mode": "nodes"},
                         Inputs(nodes=nodes, boxes=boxes), t, h)
    with_angles = run_fmu(unpacked_fmu, tables, {**params, "input_mode": "angles"},
                          Inputs(angles=joint_angles_from_nodes(nodes, tables), boxes=boxes), t, h)
    assert_agree(with_nodes, with_angles, MODE_TOLERANCE, keys=("activations", "u", "angles"),
                 label="nodes vs angles ")


@pytest.mark.parametrize("mode", ["posture", "total"])
def test_box_mode_equals_direct_mode_fed_with_reference_forces(unpacked_fmu, tables: Tables, mode: str) -> None:
    rng = np.random.default_rng([10, mode == "total"])
    boxes = random_deformations(rng, N_STEPS)
    angles = random_angles(rng, N_STEPS)
    t, h = random_steps(rng, N_STEPS)
    params = random_parameters(rng, tables, mode, force_mode="box")
    E = np.array([params[f"box.{h_}.E"] for h_ in tables.force_names])
    A = np.array([params[f"box.{h_}.A"] for h_ in tables.force_names])
    l_ = np.array([params[f"box.{h_}.l"] for h_ in tables.force_names])
    with_boxes = run_fmu(unpacked_fmu, tables, params, Inputs(angles=angles, boxes=boxes), t, h)
    direct = {k: v for k, v in params.items() if not k.startswith("box.")} | {"force_mode": "direct"}
    with_forces = run_fmu(unpacked_fmu, tables, direct,
                          Inputs(angles=angles, forces=box_resultant_forces(boxes, E, A, l_)), t, h)
    assert_agree(with_boxes, with_forces, MODE_TOLERANCE, keys=("activations", "v", "forces"),
                 label="box vs direct ")


@pytest.mark.parametrize("body, fault, pattern", [
    ("thigh_l", "coincident", r"thigh_l.*nodes 1 and 2 coincide"),
    ("forearm_r", "collinear", r"forearm_r.*nodes 1, 2 and 3 are collinear"),
])
def test_degenerate_nodes_are_an_error_in_both_and_a_retry_works(unpacked_fmu, tables: Tables, body: str,
                                                                 fault: str, pattern: str) -> None:
    """Bad node input is an error naming the body part and nodes; the instance survives
    (state unchanged), and after the master corrects the nodes both continue identically."""
    rng = np.random.default_rng(11)
    n = 20
    params = random_parameters(rng, tables, "total", input_mode="nodes")
    nodes = random_nodes(rng, tables, n)
    forces = random_forces(rng, n)
    t, h = random_steps(rng, n)
    bad = nodes[11].copy()
    b = tables.bodies.index(body)
    bad[b, 1] = bad[b, 0] if fault == "coincident" else bad[b, 1]
    if fault == "collinear":
        bad[b, 2] = bad[b, 0] + 0.5 * (bad[b, 1] - bad[b, 0])

    directory, md = unpacked_fmu
    fmu = open_fmu((directory, md))
    ctl = ReferenceController(params, tables=tables)
    names = output_names(tables)
    try:
        for name, value in params.items():
            fmu.set({name: value})
        set_reals(fmu, *Inputs(nodes=nodes, forces=forces).named(tables, 0))
        fmu.initialize(start_time=0.0)
        set_reference_inputs(ctl, Inputs(nodes=nodes, forces=forces), 0)
        ctl.exit_initialization()
        for step in range(n):
            if step == 10:
                set_reals(fmu, tables.node_input_names(), bad.reshape(-1))
                assert fmu.step(float(t[step]), float(h[step]), check=False) == FMI2_ERROR
                assert any(re.search(pattern, m) for m in fmu.errors()), fmu.errors()
                ctl.set_nodes(bad)
                with pytest.raises(ValueError, match=pattern):
                    ctl.do_step(float(t[step]), float(h[step]))
            inputs = Inputs(nodes=nodes, forces=forces)
            set_reals(fmu, *inputs.named(tables, step + 1))
            set_reference_inputs(ctl, inputs, step + 1)
            fmu.step(float(t[step]), float(h[step]))
            ctl.do_step(float(t[step]), float(h[step]))
            assert_agree({k: fmu.get_reals(v)[None] for k, v in names.items()},
                         {k: np.asarray(getattr(ctl, k))[None] for k in names}, TOLERANCE, label="retry ")
    finally:
        fmu.free()


def test_rewind_with_saved_state_matches_reference(unpacked_fmu, tables: Tables) -> None:
    """A master that saves the state at step 20, runs on, restores it and re-runs with other inputs
    and other step sizes: D uses the restored previous sample time, I the restored integral."""
    rng = np.random.default_rng(12)
    n = 50
    params = random_parameters(rng, tables, "total")
    first = Inputs(angles=random_angles(rng, n), forces=random_forces(rng, n))
    second = Inputs(angles=first.angles + rng.normal(scale=0.01, size=first.angles.shape),
                    forces=first.forces + rng.normal(scale=5.0, size=first.forces.shape))
    t, h = random_steps(rng, n)
    t2, h2 = t.copy(), h.copy()
    h2[20:] = rng.uniform(1e-4, 5e-3, n - 20)
    t2[21:] = t2[20] + np.cumsum(h2[20:])[:-1]

    directory, md = unpacked_fmu
    fmu = open_fmu((directory, md))
    ctl = ReferenceController(params, tables=tables)
    names = output_names(tables)
    try:
        for name, value in params.items():
            fmu.set({name: value})
        set_reals(fmu, *first.named(tables, 0))
        fmu.initialize(start_time=0.0)
        set_reference_inputs(ctl, first, 0)
        ctl.exit_initialization()

        def run(inputs: Inputs, times: np.ndarray, steps: np.ndarray, start: int, stop: int) -> None:
            for step in range(start, stop):
                set_reals(fmu, *inputs.named(tables, step + 1))
                set_reference_inputs(ctl, inputs, step + 1)
                fmu.step(float(times[step]), float(steps[step]))
                ctl.do_step(float(times[step]), float(steps[step]))
                assert_agree({k: fmu.get_reals(v)[None] for k, v in names.items()},
                             {k: np.asarray(getattr(ctl, k))[None] for k in names}, TOLERANCE, label="rewind ")

        run(first, t, h, 0, 20)
        fmu_state, ref_state = fmu.get_state(), ctl.get_state()
        run(first, t, h, 20, n)
        fmu.set_state(fmu_state)
        fmu.free_state(fmu_state)
        ctl.set_state(ref_state)
        run(second, t2, h2, 20, n)
    finally:
        fmu.free()


def test_zz_report_max_deviations() -> None:
    """Print the largest deviations seen (run with -s to see them)."""
    for key, value in sorted(MAX_DEVIATION.items()):
        print(f"max deviation {key}: {value:.3g}")
