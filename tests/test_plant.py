"""Acceptance tests of the occupant plant (docs/plant.md). Run: .venv/bin/python -m pytest tests/test_plant.py -q

Each test builds its own Occupant (own pybullet client); the whole file takes some tens of seconds.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pybullet as pb
import pytest

from modelDescription.tables import default_tables
from plant import CONTACTS, Occupant, PlantOptions, Pulse
from plant.muscles import MuscleModel, f_length, f_passive, f_velocity, moment_arms
from modelDescription.kinematics import joint_angles_from_nodes

TABLES = default_tables()
NAMES = TABLES.joint_names
PAIRS = [(i, NAMES.index(n.replace("_r.", "_l."))) for i, n in enumerate(NAMES) if "_r." in n]
H = 0.001   # the master's communication step


def run(occ: Occupant, t_end: float, activation=None, every=1):
    """Step to t_end with activations from `activation(occ)` (zero if None); record head, angles, velocities."""
    zeros = np.zeros(occ.n_muscles)
    rows = []
    n = 0
    while occ.time < t_end - 1e-9:
        a = zeros if activation is None else activation(occ)
        occ.step(a, H)
        n += 1
        if n % every == 0:
            rows.append((occ.time, occ.head_cg(), occ.joint_angles(), float(np.abs(occ.dof_velocities()).max())))
    return rows


def head_excursions(rows, t0=0.0):
    t = np.array([r[0] for r in rows])
    head = np.array([r[1] for r in rows])
    i0 = int(np.argmin(np.abs(t - t0)))
    return head[:, 0] - head[i0, 0], -(head[:, 2] - head[i0, 2])


# ------------------------------------------------------------------------------------------ pulses
@pytest.mark.parametrize("peak_g, dv_kmh", [(2.5, 4.8), (5.0, 9.7)])
def test_half_sine_delta_v(peak_g, dv_kmh):
    p = Pulse.half_sine(peak_g=peak_g, delta_v_kmh=dv_kmh, t_start=0.0)
    assert p.delta_v() == pytest.approx(dv_kmh / 3.6, rel=1e-12)
    assert p.duration == pytest.approx(math.pi * dv_kmh / 3.6 / (2 * peak_g * 9.80665))
    assert max(p.acceleration(t) for t in np.linspace(0, p.duration, 1001)) == pytest.approx(peak_g * 9.80665, rel=1e-5)
    assert p.acceleration(-0.01) == 0.0 and p.acceleration(p.duration + 0.01) == 0.0
    # what the plant applies (mean per substep) integrates to delta-V, whatever the substep alignment
    for h, t0 in ((0.001, -0.2), (0.0005, -0.10013), (0.002, -0.0007)):
        ts = t0 + h * np.arange(int(0.5 / h))
        dv = sum(p.mean_acceleration(t, t + h) * h for t in ts)
        assert dv == pytest.approx(dv_kmh / 3.6, rel=1e-9)
        # and point sampling at the substep start would also be within 1 %
        assert sum(p.acceleration(t) * h for t in ts) == pytest.approx(dv_kmh / 3.6, rel=0.01)


def test_csv_pulse(tmp_path):
    path = tmp_path / "pulse.csv"
    t = np.linspace(0.0, 0.1, 101)
    a = 3.0 * np.sin(np.pi * t / 0.1)
    path.write_text("time_s,deceleration_g\n" + "\n".join(f"{x:.6f},{y:.9f}" for x, y in zip(t, a)))
    p = Pulse.from_csv(path, t_start=0.05)
    assert p.acceleration(0.10) == pytest.approx(3.0 * 9.80665, rel=1e-6)
    assert p.acceleration(0.01) == 0.0
    exact = 2 * 3.0 * 9.80665 * 0.1 / math.pi
    assert p.delta_v() == pytest.approx(exact, rel=1e-3)                 # trapezoid of the table
    h = 0.001
    assert sum(p.mean_acceleration(x, x + h) * h for x in np.arange(-0.1, 0.3, h)) == pytest.approx(p.delta_v(), rel=1e-9)


def test_plant_applies_delta_v():
    occ = Occupant(Pulse.half_sine(5.0, 9.7, t_start=0.0), PlantOptions(), t_start=-0.01)
    try:
        run(occ, 0.1, every=1000)
        assert occ.applied_delta_v == pytest.approx(9.7 / 3.6, rel=0.01)
    finally:
        occ.close()


# ------------------------------------------------------------------------------------------ muscle model
def test_muscle_model_zero_activation_is_passive_only():
    theta0 = np.zeros(36)
    mm = MuscleModel(TABLES, theta0)
    a = np.zeros(mm.n)
    F, F_static, dF = mm.forces(a, theta0, np.zeros(36))
    assert np.all(F == 0.0) and np.all(dF == 0.0)               # no passive force at l~ = 1, no active force
    rng = np.random.default_rng(3)
    theta, omega = rng.normal(0, 0.3, 36), rng.normal(0, 2.0, 36)
    F, F_static, dF = mm.forces(a, theta, omega)
    lt, _ = mm.state(theta, omega)
    assert np.allclose(F, mm.f_max * f_passive(lt)[0], rtol=1e-12, atol=1e-9)   # F = F_PE only
    assert np.all(dF == 0.0)
    assert np.all(F >= 0.0)


def test_single_muscle_full_activation_follows_its_R_row():
    theta0 = np.zeros(36)
    mm = MuscleModel(TABLES, theta0)
    arms = moment_arms(TABLES)
    checked = 0
    for i in range(mm.n):
        row = TABLES.R[i]
        if np.count_nonzero(row) < 1:
            continue
        a = np.zeros(mm.n)
        a[i] = 1.0
        tau, tau_static, _ = mm.joint_torques(a, theta0, np.zeros(36))
        # isometric at the optimal length: F = F_max; tau_j = r_i R_ij / max|R_i| F_max
        expected = TABLES.muscles["max_isometric_force_N"].iloc[i] * arms[i]
        assert np.allclose(tau, expected, rtol=1e-12, atol=1e-12)
        nz = row != 0
        assert np.all(np.sign(tau[nz]) == np.sign(row[nz]))
        assert np.all(tau[~nz] == 0.0)
        k = int(np.argmax(np.abs(row)))
        assert np.allclose(tau[nz] / tau[k], row[nz] / row[k], rtol=1e-12)
        assert abs(tau[k]) == pytest.approx(TABLES.muscles["moment_arm_m"].iloc[i] * mm.f_max[i])
        checked += 1
    assert checked >= 50


def test_hill_curves():
    assert f_length(np.array([1.0]))[0] == 1.0
    assert f_velocity(np.array([0.0]))[0][0] == 1.0
    assert f_velocity(np.array([-1.0]))[0][0] == 0.0
    assert f_velocity(np.array([1e6]))[0][0] == pytest.approx(1.4, rel=1e-4)   # F_len (Thelen 2003)
    v = np.linspace(-1.2, 2.0, 400)
    f, df = f_velocity(v)
    assert np.all(np.diff(f) >= -1e-12) and np.all(df >= 0)
    num = np.gradient(f, v)
    smooth = (np.abs(v) > 0.02) & (np.abs(v + 1.0) > 0.02)      # Thelen's curve has kinks at v~ = 0 and -1
    assert np.allclose(df[smooth], num[smooth], rtol=0.02, atol=1e-3)
    lt = np.linspace(0.5, 2.2, 300)
    fp, dfp = f_passive(lt)
    assert np.all(fp[lt <= 1.0] == 0) and f_passive(np.array([1.6]))[0][0] == pytest.approx(1.0, rel=1e-12)


def test_single_muscle_in_the_plant():
    """A single muscle at full activation in the plant: the applied joint torques (muscle part) follow its R row."""
    occ = Occupant(Pulse.none(), PlantOptions(), t_start=0.0)
    try:
        i = TABLES.muscle_names.index("GluteusMaximus_R")
        base = np.zeros(occ.n_muscles)
        occ.step(base, H)
        tau0 = occ.joint_torques()
        a = base.copy()
        a[i] = 1.0
        occ.step(a, H)
        dtau = occ.joint_torques() - tau0
        row = TABLES.R[i]
        k = int(np.argmax(np.abs(row)))
        nz = row != 0
        assert np.all(np.sign(dtau[nz]) == np.sign(row[nz]))
        assert np.allclose(dtau[nz] / dtau[k], row[nz] / row[k], rtol=0.02)
        assert np.max(np.abs(dtau[~nz])) < 0.02 * abs(dtau[k])        # others: only passive changes of one step
    finally:
        occ.close()


def _left_jacobian(r: np.ndarray) -> np.ndarray:
    """J_l(r) = I + (1 - cos t) / t^2 [r]x + (t - sin t) / t^3 [r]x^2 (the exponential map's left Jacobian),
    written independently of plant/rotations.py (which gives its inverse in closed form)."""
    t = float(np.linalg.norm(r))
    K = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    return np.eye(3) + (1.0 - math.cos(t)) / t ** 2 * K + (t - math.sin(t)) / t ** 3 * (K @ K)


def test_torque_mapping_matches_equal_and_opposite_external_torques():
    """Q_k = J_l(r)^-T tau . a_k (our generalised forces of coordinate torques tau, conjugate to the rotation
    vector r) equals applying +T on the distal and -T on the proximal segment as world-frame external torques
    (pybullet applyExternalTorque, WORLD_FRAME), T = R_prox J_l(r)^-T tau with r from scipy's Rotation."""
    from scipy.spatial.transform import Rotation
    occs = [Occupant(Pulse.none(), PlantOptions(settle_time=0.05, release_time=0.0), t_start=0.0) for _ in range(2)]
    try:
        tau = np.zeros(36)
        for name, val in (("shoulder_r.extension_flexion", 3.0), ("shoulder_r.adduction_abduction", -2.0),
                          ("shoulder_r.internal_external_rotation", 1.5), ("neck.flexion_extension", 4.0),
                          ("neck.rotation", -1.0), ("hip_l.adduction_abduction", 5.0), ("elbow_l.pronation_supination", 0.7)):
            tau[NAMES.index(name)] = val
        a, b = occs
        for occ in occs:
            pb.setGravity(0, 0, 0, physicsClientId=occ._cid)
        Q = a.generalized_forces(tau)
        pb.setJointMotorControlArray(a.occ, a.dofs, pb.TORQUE_CONTROL, forces=Q.tolist(), physicsClientId=a._cid)
        origins, frames = b._segment_poses()
        body = {n: k for k, n in enumerate(b.body_names)}
        link = {n: (-1 if n == "pelvis" else b.seg_link[n]) for n in b.body_names}
        sign, axis = TABLES.joint_sign, TABLES.joint_axis_index
        for j in np.nonzero(tau)[0]:
            prox, dist = TABLES.joints["proximal"][j], TABLES.joints["distal"][j]
            e = np.zeros(3)
            e[axis[j]] = 1.0
            r = Rotation.from_matrix(frames[body[prox]].T @ frames[body[dist]]).as_rotvec()
            T_world = frames[body[prox]] @ np.linalg.solve(_left_jacobian(r).T, sign[j] * tau[j] * e)
            pb.applyExternalTorque(b.occ, link[dist], T_world.tolist(), pb.WORLD_FRAME, physicsClientId=b._cid)
            pb.applyExternalTorque(b.occ, link[prox], (-T_world).tolist(), pb.WORLD_FRAME, physicsClientId=b._cid)
        pb.setJointMotorControlArray(b.occ, b.dofs, pb.TORQUE_CONTROL, forces=[0.0] * b.n_links, physicsClientId=b._cid)
        qd_before = a.dof_velocities()
        for occ in occs:
            pb.stepSimulation(physicsClientId=occ._cid)
        dqa, dqb = a.dof_velocities() - qd_before, b.dof_velocities() - qd_before
        assert np.max(np.abs(dqa)) > 1e-3                      # the torques did something
        assert np.allclose(dqa, dqb, rtol=1e-4, atol=1e-5 * np.max(np.abs(dqa)))
    finally:
        for occ in occs:
            occ.close()


# ------------------------------------------------------------------------------------------ read-outs
def test_initial_posture_override_with_multi_axis_joint():
    over = {"hip_r.adduction_abduction": -10.0, "hip_r.internal_external_rotation": 5.0,
            "hip_l.adduction_abduction": -10.0, "hip_l.internal_external_rotation": 5.0}
    occ = Occupant(Pulse.none(), PlantOptions(initial_posture=over, settle_time=0.05, release_time=0.0,
                                              hold_bias=False), t_start=0.0)
    try:
        theta = occ.joint_angles()
        for name, deg in over.items():
            assert theta[NAMES.index(name)] == pytest.approx(math.radians(deg), abs=math.radians(0.3))
        assert theta[NAMES.index("hip_r.extension_flexion")] == pytest.approx(math.radians(-90), abs=math.radians(0.3))
    finally:
        occ.close()


def test_readouts_and_initial_posture():
    occ = Occupant(Pulse.none(), PlantOptions(), t_start=-0.2)
    try:
        assert occ.time == pytest.approx(-0.2)
        nodes = occ.nodes()
        assert nodes.shape == (17, 3, 3)
        theta = occ.joint_angles()
        assert theta.shape == (36,)
        assert np.allclose(theta, joint_angles_from_nodes(nodes, TABLES))
        # the stated initial posture (joint_properties.csv), reproduced to within the settling tolerance
        assert np.max(np.abs(theta - occ.theta_table)) < math.radians(0.5)
        # internal (DOF-based) angles agree with the node-based definition
        q, qd, _ = occ._dof_state()
        assert np.max(np.abs(occ._joint_kinematics(q, qd)[0][0] - theta)) < 1e-6
        assert occ.box_deformations().shape == (4, 3)
        f = occ.box_forces()
        assert f.shape == (4,) and np.all(f > 5) and np.all(f < 100)       # in contact, small preload
        assert set(occ.belt_forces()) == {"shoulder", "lap"}
        assert set(occ.seat_forces()) == {"pan_normal", "pan_shear", "back_normal", "back_shear"}
        assert occ.seat_forces()["pan_normal"] > 300
        head = occ.head_cg()
        assert head.shape == (3,) and 0.6 < head[2] < 1.0 and abs(head[1]) < 0.01
    finally:
        occ.close()


# ------------------------------------------------------------------------------------------ static
def test_static_1g_settles_and_stays_put():
    """1 G, no pulse, posture-level activations (the numpy reference controller in posture mode, 1 ms ZOH),
    2 s: no drift, no penetration."""
    from modelDescription._reference.controller import ReferenceController
    occ = Occupant(Pulse.none(), PlantOptions(), t_start=0.0)
    try:
        ctl = ReferenceController({"mode": "posture"}, tables=TABLES)
        ctl.set_joint_angles(occ.joint_angles())
        ctl.set_forces(occ.box_forces())
        ctl.exit_initialization()
        head0, theta0 = occ.head_cg(), occ.joint_angles()
        pelvis0 = occ.nodes()[0, 0]
        max_pen = 0.0
        t = 0.0
        heads = []
        for n in range(2000):
            ctl.set_joint_angles(occ.joint_angles())
            ctl.set_forces(occ.box_forces())
            ctl.do_step(t, H)
            occ.step(ctl.activations, H)
            t += H
            if n % 50 == 0:
                max_pen = max(max_pen, occ.penetration())
                heads.append(occ.head_cg())
            if n == 999:
                theta_1s = occ.joint_angles()
        heads = np.array(heads)
        theta_2s = occ.joint_angles()
        print(f"static: head moved {1e3 * np.linalg.norm(occ.head_cg() - head0):.2f} mm, largest angle change "
              f"{np.degrees(np.abs(theta_2s - theta0).max()):.2f} deg (second second {np.degrees(np.abs(theta_2s - theta_1s).max()):.3f}), "
              f"penetration {1e3 * max_pen:.2f} mm")
        assert np.all(ctl.activations > 0)                             # posture-level (baseline) activations
        assert np.linalg.norm(occ.head_cg() - head0) < 0.005           # head within 5 mm over 2 s
        assert np.linalg.norm(heads[-1] - heads[len(heads) // 2]) < 0.001   # and not creeping in the second second
        assert np.linalg.norm(occ.nodes()[0, 0] - pelvis0) < 0.003
        # the small baseline co-activation shifts the equilibrium a little, then nothing moves
        assert np.max(np.abs(theta_2s - theta0)) < math.radians(3.0)
        assert np.max(np.abs(theta_2s - theta_1s)) < math.radians(0.2)
        assert max_pen < 0.025          # soft-tissue compression under the static load (~10 mm on the seat)
        assert np.abs(occ.dof_velocities()).max() < 0.05
    finally:
        occ.close()


# ------------------------------------------------------------------------------------------ pulses
@pytest.fixture(scope="module")
def passive_runs():
    out = {}
    for g, dv in ((2.5, 4.8), (5.0, 9.7)):
        occ = Occupant(Pulse.half_sine(g, dv), PlantOptions(), t_start=-0.02)
        try:
            t0 = time.perf_counter()
            rows = run(occ, 0.3)
            out[g] = (rows, time.perf_counter() - t0)
        finally:
            occ.close()
    return out


def test_passive_head_moves_forward_and_down_more_at_5g(passive_runs):
    peaks = {}
    for g, (rows, _) in passive_runs.items():
        fwd, down = head_excursions(rows)
        peaks[g] = (fwd.max(), down.max())
        assert fwd.max() > 0.03, f"{g} G: forward excursion {fwd.max():.3f} m"
        assert down.max() > 0.005, f"{g} G: downward excursion {down.max():.3f} m"
    print("passive peak head excursions (forward, down) mm: " +
          ", ".join(f"{g} G {1e3 * p[0]:.1f} / {1e3 * p[1]:.1f}" for g, p in peaks.items()))
    assert peaks[5.0][0] > peaks[2.5][0] and peaks[5.0][1] > peaks[2.5][1]


# ------------------------------------------------------------------------------------------ symmetry
def test_left_right_symmetry():
    """Symmetric set-up: lap belt only (the three-point belt is asymmetric) and a frictionless seat (pybullet's
    sequential-impulse friction is solved contact by contact and breaks mirror symmetry by degrees, see
    docs/plant.md). Left and right rotations (first-named motion positive on both sides) must agree."""
    occ = Occupant(Pulse.half_sine(5.0, 9.7), PlantOptions(belt="lap", seat_friction=0.0), t_start=-0.02)
    try:
        rows = run(occ, 0.3, every=5)
        worst = max(max(abs(r[2][i] - r[2][j]) for i, j in PAIRS) for r in rows)
        central = max(max(abs(r[2][k]) for k in (0, 2, 3, 5)) for r in rows)   # lateral flexion / rotation
        lateral = max(abs(r[1][1]) for r in rows)                              # head y
        print(f"symmetry: max |left - right| = {math.degrees(worst):.3f} deg, central {math.degrees(central):.3f} deg")
        assert worst < math.radians(2.0)
        assert central < math.radians(1.0)
        assert lateral < 0.005
    finally:
        occ.close()


# ------------------------------------------------------------------------------------------ Fig. A1
def test_box_force_matches_contact_force_in_pedal_push():
    """Paper Fig. A1: right pedal pushed by the right-leg pushing muscles (hip and knee extensors, ramped over
    0.2 s); the Eq. A1/A2 estimate from the box deformation vs the foot-plate contact force (the plant's own
    soft contact)."""
    occ = Occupant(Pulse.none(), PlantOptions(), t_start=0.0)
    try:
        reg = TABLES.muscles["region"].to_numpy()
        pushers = TABLES.P[:, CONTACTS.index("foot_r")] > 0
        pattern = np.where(pushers & (reg == "hip_knee"), 1.0, 0.0)      # hip and knee extensors
        if pattern.sum() == 0:                                            # table without that region name
            pattern = 0.5 * pushers
        assert pattern.sum() > 0
        est, contact, hands = [], [], []
        while occ.time < 0.3 - 1e-9:
            occ.step(pattern * min(occ.time / 0.2, 1.0), H)
            est.append(occ.box_forces()[2])
            contact.append(occ.contact_forces()[2])
            hands.append((occ.box_forces()[:2], occ.contact_forces()[:2]))
        est, contact = np.array(est), np.array(contact)
        hb, hc = np.array([h[0] for h in hands]), np.array([h[1] for h in hands])
        # the hands (palm contact + grip) likewise, to the force of the boxes' own damping (the hands drift slowly
        # while the leg pushes: c ~ 350 N s/m at a few cm/s), which the deformation-based estimate leaves out
        assert np.all(np.abs(hb - hc)[50:] <= 0.05 * hc[50:] + 15.0), np.abs(hb - hc)[50:].max()
        # the foot likewise: Eq. A1 reads the spring, so it misses the box's damping force c v = (c / k) dF/dt, about
        # 7 N while the push ramps at 4 kN/s; from 150 N on that is within 5 %
        use = contact > 150.0
        assert use.sum() > 200
        assert est.max() > 400.0                                      # the pedal force target is reachable
        rel = np.abs(est[use] - contact[use]) / contact[use]
        print(f"Fig. A1: peak {est.max():.0f} N, max relative difference {rel.max():.4f}")
        assert rel.max() < 0.05
    finally:
        occ.close()


# ------------------------------------------------------------------------------------------ stability
def test_passive_5g_stable(passive_runs):
    rows, wall = passive_runs[5.0]
    vmax = max(r[3] for r in rows)
    assert all(np.all(np.isfinite(r[2])) and np.all(np.isfinite(r[1])) for r in rows)
    assert vmax < 50.0
    print(f"passive 5 G, 0.32 s simulated: wall {wall:.2f} s (read-outs each ms included), max |qdot| {vmax:.1f} rad/s")


def test_passive_5g_04s_wall_time():
    occ = Occupant(Pulse.half_sine(5.0, 9.7), PlantOptions(), t_start=0.0)
    try:
        a = np.zeros(occ.n_muscles)
        t0 = time.perf_counter()
        for _ in range(400):
            occ.step(a, H)
        wall = time.perf_counter() - t0
        v = occ.dof_velocities()
        assert np.all(np.isfinite(v)) and np.all(np.isfinite(occ.nodes()))
        # the wall time is reported, not tested (timings belong in the benchmark: shared machines are noisy)
        print(f"passive 5 G 0.4 s: plant wall time {wall:.3f} s ({wall / 0.4:.2f} ms per simulated ms)")
        assert np.abs(v).max() < 100.0, f"exploding velocities: {np.abs(v).max():.1f} rad/s or m/s"
    finally:
        occ.close()


@pytest.mark.parametrize("pattern", ["all", "random", "bracing"])
def test_stable_under_saturating_activation(pattern):
    rng = np.random.default_rng(7)
    occ = Occupant(Pulse.half_sine(5.0, 9.7), PlantOptions(), t_start=-0.1)
    try:
        n = occ.n_muscles
        if pattern == "all":
            f = lambda o: np.ones(n)                                      # noqa: E731
        elif pattern == "random":
            f = lambda o: (rng.random(n) > 0.5).astype(float)             # noqa: E731
        else:
            f = lambda o: np.clip(3.0 * TABLES.P.sum(axis=1), 0.0, 1.0)   # noqa: E731
        rows = run(occ, 0.25, activation=f, every=10)
        assert all(np.all(np.isfinite(r[2])) for r in rows)
        assert max(r[3] for r in rows) < 150.0
        assert np.all(np.isfinite(occ.box_forces()))
    finally:
        occ.close()


def test_reference_controller_total_mode_in_the_loop():
    """The numpy reference controller (total = posture + force control) in the loop at 5 G: stable, and the
    force control presses on the pedals."""
    from modelDescription._reference.controller import ReferenceController
    occ = Occupant(Pulse.half_sine(5.0, 9.7), PlantOptions(), t_start=-0.2)
    try:
        ctl = ReferenceController({"mode": "total"}, tables=TABLES)
        ctl.set_joint_angles(occ.joint_angles())
        ctl.set_forces(occ.box_forces())
        ctl.exit_initialization()
        peak_pedal, vmax = 0.0, 0.0
        while occ.time < 0.2 - 1e-9:
            ctl.set_joint_angles(occ.joint_angles())
            ctl.set_forces(occ.box_forces())
            ctl.do_step(occ.time, H)
            occ.step(ctl.activations, H)
            if occ.time < 0.0:
                peak_pedal = max(peak_pedal, float(occ.box_forces()[2:].min()))
            vmax = max(vmax, float(np.abs(occ.dof_velocities()).max()))
        assert np.all(np.isfinite(occ.nodes()))
        assert vmax < 150.0
        assert peak_pedal > 150.0
    finally:
        occ.close()


# ------------------------------------------------------------------------------------------ determinism
def _short_run(occ, n=150, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        occ.step(rng.random(occ.n_muscles) * 0.3, H)
        out.append(np.concatenate([occ.nodes().ravel(), occ.box_deformations().ravel(), occ.head_cg()]))
    return np.array(out)


def test_deterministic_and_independent_clients():
    def make():
        return Occupant(Pulse.half_sine(5.0, 9.7, t_start=0.02), PlantOptions(settle_time=0.1, release_time=0.02),
                        t_start=0.0)
    a = make()
    try:
        ra = _short_run(a)
    finally:
        a.close()
    b, c = make(), make()
    try:
        # interleave b and c (c with other inputs) in one process: b must not notice c
        rng_b, rng_c = np.random.default_rng(0), np.random.default_rng(99)
        rb = []
        for _ in range(150):
            b.step(rng_b.random(b.n_muscles) * 0.3, H)
            c.step(rng_c.random(c.n_muscles), H)
            rb.append(np.concatenate([b.nodes().ravel(), b.box_deformations().ravel(), b.head_cg()]))
        rb = np.array(rb)
    finally:
        b.close()
        c.close()
    assert np.array_equal(ra, rb)                                      # bit-identical


# ------------------------------------------------------------------------------------------ options
def test_activation_dynamics_option():
    from plant.muscles import activation_step
    a = np.zeros(3)
    u = np.array([1.0, 0.5, 0.0])
    for _ in range(10):                       # 10 ms of excitation
        a = activation_step(a, u, 0.001)
    assert 0.3 < a[0] < 0.9 and 0.2 < a[1] < 0.5 and a[2] == 0.0
    occ = Occupant(Pulse.none(), PlantOptions(activation_dynamics=True, settle_time=0.05, release_time=0.0),
                   t_start=0.0)
    try:
        occ.step(np.ones(occ.n_muscles), 0.001)
        assert np.all(occ.activations > 0.0) and np.all(occ.activations < 0.2)   # lags the excitation
    finally:
        occ.close()


def test_step_rejects_non_multiple_dt():
    occ = Occupant(Pulse.none(), PlantOptions(settle_time=0.02, release_time=0.0), t_start=0.0)
    try:
        with pytest.raises(ValueError):
            occ.step(np.zeros(occ.n_muscles), 0.5 * occ._h)
        with pytest.raises(ValueError):
            occ.step(np.zeros(occ.n_muscles), 1.5 * occ._h)
        with pytest.raises(ValueError):
            occ.step(np.zeros(occ.n_muscles - 1), 0.001)
        occ.step(np.zeros(occ.n_muscles), 0.003)
        assert occ.time == pytest.approx(0.003, abs=1e-15)
    finally:
        occ.close()


# ------------------------------------------------------------------------------------------ fast paths (performance)
@pytest.mark.filterwarnings("ignore:Gimbal lock")
def test_rotation_helpers_match_scipy():
    """plant/rotations.py (used instead of importing scipy at set-up) reproduces scipy's Rotation bit for bit."""
    import itertools
    from scipy.spatial.transform import Rotation

    from plant.rotations import matrix_to_quat, quat_to_intrinsic_euler, rotvec_to_quat
    rng = np.random.default_rng(21)
    vectors = [np.zeros(3), np.array([0.0, 0.0, 2.5]), np.array([1e-5, 0.0, 0.0]), np.array([0.0, -np.pi / 2, 0.0])]
    for k in range(400):
        r = rng.standard_normal(3) * rng.choice([1e-5, 1e-3, 0.3, 1.0, 2.5])
        if k % 3 == 0:
            r[rng.integers(3)] = 0.0
        if k % 5 == 0:
            r[:2] = 0.0
        vectors.append(r)
    for r in vectors:
        assert np.array_equal(rotvec_to_quat(r), Rotation.from_rotvec(r).as_quat())
        R = Rotation.from_rotvec(r).as_matrix()
        assert np.array_equal(matrix_to_quat(R), Rotation.from_matrix(R).as_quat())
        for seq in ("".join(p) for p in itertools.permutations("ZXY")):
            ours = quat_to_intrinsic_euler(rotvec_to_quat(r), seq)
            assert np.array_equal(ours, Rotation.from_rotvec(r).as_euler(seq))


def test_readouts_agree_with_reference_definitions():
    """The read-outs of the plant's own kinematics (plant/kernels.py) equal the straightforward ones: joint angles
    = reference joint_angles_from_nodes(nodes()) to 1e-12 rad; nodes = nodes_from_frames(frames); frames and
    head CG = pybullet's link states to rounding; segment origins = pybullet's CoM minus the rotated inertial
    offset to rounding (pybullet's own link frame positions are single precision); box read-outs bit for bit."""
    from modelDescription.kinematics import box_resultant_forces, nodes_from_frames
    occ = Occupant(Pulse.half_sine(5.0, 9.7), PlantOptions(settle_time=0.05, release_time=0.02), t_start=-0.01)
    rng = np.random.default_rng(5)
    try:
        worst = 0.0
        for n in range(120):
            occ.step(rng.random(occ.n_muscles) * (0.3 if n < 60 else 1.0), H)
            if n % 4:
                continue
            cid = occ._cid
            theta, nodes = occ.joint_angles(), occ.nodes()
            worst = max(worst, float(np.abs(theta - joint_angles_from_nodes(nodes, TABLES)).max()))
            pos, orn = pb.getBasePositionAndOrientation(occ.occ, physicsClientId=cid)
            ls = pb.getLinkStates(occ.occ, occ.body_link_ids, computeForwardKinematics=1, physicsClientId=cid)
            frames = np.array([pb.getMatrixFromQuaternion(o) for o in [orn] + [s[1] for s in ls]]).reshape(-1, 3, 3)
            inertial = [np.asarray(pb.getDynamicsInfo(occ.occ, k, physicsClientId=cid)[3]) for k in occ.body_link_ids]
            origins = np.array([np.asarray(pos) - frames[0] @ occ.pelvis_com] +
                               [np.asarray(s[0]) - F @ c for s, F, c in zip(ls, frames[1:], inertial)])
            o2, f2 = occ._segment_poses()
            assert np.abs(o2 - origins).max() <= 1e-14 and np.abs(f2 - frames).max() <= 1e-14
            assert np.abs(o2[1:] - np.array([s[4] for s in ls])).max() <= 1e-6      # pybullet's float link frames
            assert np.abs(nodes - nodes_from_frames(o2, f2, 0.1)).max() <= 1e-15
            head = pb.getLinkState(occ.occ, occ.head_link, computeForwardKinematics=1, physicsClientId=cid)[0]
            assert np.abs(occ.head_cg() - np.asarray(head)).max() <= 1e-14
            x = np.array([s[0] for s in pb.getJointStates(occ.env, occ.box_dofs, physicsClientId=cid)]).reshape(4, 3)
            d = np.stack((-x[:, 0], x[:, 1], x[:, 2]), axis=1)
            assert np.array_equal(occ.box_deformations(), d)
            assert np.array_equal(occ.box_forces(), box_resultant_forces(d, occ.box_E, occ.box_A, occ.box_l))
        assert worst <= 1e-12, worst
    finally:
        occ.close()


def test_substep_forces_agree_with_reference_path():
    """The per-substep joint forces (fused kinematics, G map, fewer-call muscle model) equal the straightforward
    path (`_joint_kinematics`, `MuscleModel.joint_torques`, `_torque_to_dof`) to rounding."""
    occ = Occupant(Pulse.half_sine(5.0, 9.7), PlantOptions(settle_time=0.05, release_time=0.02), t_start=-0.01)
    rng = np.random.default_rng(8)
    try:
        for n in range(100):
            occ.step(rng.random(occ.n_muscles) * (0.2 if n < 50 else 1.0), H)
            q, qd, _ = occ._dof_state()
            (theta, omega), axes = occ._joint_kinematics(q, qd)
            theta2, omega2, G = occ._substep_kinematics(q, qd)
            assert np.abs(theta2 - theta).max() <= 1e-14
            assert np.abs(omega2 - omega).max() <= 1e-13 * max(1.0, np.abs(omega).max())
            tau = rng.standard_normal(36)
            assert np.abs(G.dot(tau) - occ._torque_to_dof(tau, axes)).max() <= 1e-14
            Q1, th1, tau1 = occ._joint_forces_reference(q, qd)
            Q2, th2, tau2 = occ._joint_forces(q, qd)
            assert np.abs(Q2 - Q1).max() <= 1e-12 * np.abs(Q1).max()
            assert np.abs(tau2 - tau1).max() <= 1e-12 * np.abs(tau1).max()
    finally:
        occ.close()
    # the muscle model alone, including saturated shortening and the linear passive continuation
    muscles = MuscleModel(TABLES, np.zeros(36))
    for k in range(300):
        a = rng.random(TABLES.n_muscles)
        theta = rng.standard_normal(36) * (0.05, 0.5, 1.5)[k % 3]
        omega = rng.standard_normal(36) * (0.1, 3.0, 60.0)[k % 3]
        for ref, fast in zip(muscles.joint_torques(a, theta, omega), muscles.substep_torques(a, theta, omega)):
            assert np.abs(fast - ref).max() <= 1e-13 * max(1.0, np.abs(ref).max())



def test_substep_torques_never_reuse_the_factors_of_another_activation():
    """substep_torques caches the activation factors per activation array; a joint_torques call with
    another activation in between must not leave them stale."""
    rng = np.random.default_rng(5)
    muscles = MuscleModel(TABLES, np.zeros(36))
    a1, a2 = rng.random(TABLES.n_muscles), rng.random(TABLES.n_muscles)
    theta, omega = 0.2 * rng.standard_normal(36), rng.standard_normal(36)
    first = muscles.substep_torques(a1, theta, omega)[0]
    muscles.joint_torques(a2, theta, omega)
    again = muscles.substep_torques(a1, theta, omega)[0]
    np.testing.assert_array_equal(again, first)


def test_readouts_do_not_change_the_trajectory():
    """Reading the state between steps (whose box and belt pybullet reads the next step reuses) leaves the
    physics bit-identical."""
    def make():
        return Occupant(Pulse.half_sine(5.0, 9.7, t_start=0.005), PlantOptions(settle_time=0.05, release_time=0.02),
                        t_start=0.0)
    a, b = make(), make()
    rng = np.random.default_rng(3)
    try:
        for _ in range(80):
            act = rng.random(a.n_muscles) * 0.5
            a.joint_angles(), a.box_forces(), a.nodes(), a.head_cg(), a.seat_forces()
            a.step(act, H)
            b.step(act, H)
        assert np.array_equal(a.nodes(), b.nodes()) and np.array_equal(a.box_deformations(), b.box_deformations())
        assert np.array_equal(a.dof_velocities(), b.dof_velocities())
    finally:
        a.close()
        b.close()
