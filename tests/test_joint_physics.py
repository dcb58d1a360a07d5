"""The plant's joint and contact physics as a reviewer checks it: generalised forces conjugate to the joint
coordinates (the gradient of the potential, by central differences with scipy's kinematics), coordinates
continuous through |r| = pi, contact and stop forces continuous where they engage and never pulling, and the
energy of a passive occupant that never rises."""
from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest
from scipy.spatial.transform import Rotation

from plant import Occupant, PlantOptions, Pulse, read_joint_properties
from plant.contacts import SoftContacts, Surface, edge_support
from plant.stops import stop_energy, stop_penetration

H = 1e-3


@pytest.fixture(scope="module")
def cadaver():
    occ = Occupant(Pulse.none(), PlantOptions(condition="cadaver", settle_time=0.02, release_time=0.0), t_start=0.0)
    occ._activation[:] = 0.0
    yield occ
    occ.close()


def _set_dofs(occ: Occupant, q: np.ndarray, qd: np.ndarray, continuous: bool = False) -> None:
    for k in occ.dofs:
        pb.resetJointState(occ.occ, k, float(q[k]), float(qd[k]), physicsClientId=occ._cid)
    occ._forget_state(continuous=continuous)


def _rows(occ: Occupant, q: np.ndarray) -> list[Rotation]:
    """The relative rotation of every pivot and every multi-pivot joint, by scipy from the DOF angles."""
    n_dof = occ.n_links
    pivots = []
    for p in range(len(occ.pivot_cols)):
        R = Rotation.identity()
        for k in occ.slots[p]:
            if k < n_dof:
                R = R * Rotation.from_rotvec(occ.dof_axis[k] * q[k])
        pivots.append(R)
    return pivots + [pivots[lower] * pivots[upper] for lower, upper in occ._composites]


def _potential(occ: Occupant, q: np.ndarray) -> float:
    """The joints' elastic energy (springs, stops, the muscles' passive elements) at DOF angles q, the column
    angles from scipy's rotation vectors (the principal branch)."""
    rv = np.array([R.as_rotvec() for R in _rows(occ, q)])
    theta = occ.col_sign * rv[occ._col_row, occ.col_axis]
    x = stop_penetration(theta, occ.rom_min, occ.rom_max)
    springs = 0.5 * occ.k_passive * (theta - occ.passive_neutral) ** 2 + stop_energy(occ.k_stop, x)
    return float(springs.sum() + occ.muscles.passive_energy(theta))


def _random_dofs(occ: Occupant, rng: np.random.Generator) -> np.ndarray:
    """DOF angles drawn up to (and 10 % past) each column's range of motion, composite rotations below pi."""
    n_dof = occ.n_links
    while True:
        q = np.zeros(n_dof)
        for c, k in enumerate(occ.dof_of_col):
            if 0 <= k < n_dof:
                lo, hi = occ.rom_min[c], occ.rom_max[c]
                q[k] = occ.col_sign[c] * rng.uniform(1.1 * lo, 1.1 * hi)
        if max(np.linalg.norm(R.as_rotvec()) for R in _rows(occ, q)) < math.pi - 0.05:
            return q


def test_generalised_forces_are_minus_the_gradient_of_the_joint_potential(cadaver):
    """At rest (no damping) in random rotations up to the ranges (stops engaged), the DOF forces of the compiled
    kernel, the numpy path and the straightforward oracle all equal -dV/dq, V the joints' elastic energy with
    scipy's kinematics, by central differences, to 1e-6 of the largest."""
    occ = cadaver
    rng = np.random.default_rng(30)
    zero = np.zeros(occ.n_links)
    worst = 0.0
    for _ in range(6):
        q = _random_dofs(occ, rng)
        eps = 1e-6
        gradient = np.array([(_potential(occ, q + eps * e) - _potential(occ, q - eps * e)) / (2 * eps)
                             for e in np.eye(len(q))])
        _set_dofs(occ, q, zero)
        paths = {"compiled": np.array(occ._joint_forces_compiled(with_bias=False)[0]),
                 "numpy": np.array(occ._joint_forces(q, zero, with_bias=False)[0]),
                 "oracle": np.array(occ._joint_forces_reference(q, zero, with_bias=False)[0])}
        scale = np.abs(gradient).max()
        assert scale > 10.0                                    # the stops and springs are loaded
        for name, Q in paths.items():
            error = np.abs(Q + gradient).max() / scale
            worst = max(worst, error)
            assert error < 1e-6, (name, error)
    print(f"largest relative error of -dV/dq: {worst:.2e}")


def test_joint_coordinates_turn_continuously_through_pi(cadaver):
    """A shoulder flexed from 170 to 190 deg: its rotation vector grows through pi instead of flipping to -r,
    in the read-outs the FMU receives, the compiled joint kernel and the numpy path alike."""
    occ = cadaver
    n_dof = occ.n_links
    col = occ.col_names.index("shoulder_r.extension_flexion")
    k = occ.dof_of_col[col]
    j = occ.rotation_names.index("shoulder_r.extension_flexion")
    zero = np.zeros(n_dof)
    readout, kernel, numpy_path = [], [], []
    angles = np.radians(np.arange(170.0, 190.01, 0.5))
    for i, a in enumerate(angles):
        q = zero.copy()
        q[k] = occ.col_sign[col] * -a                          # flexion is negative extension_flexion
        _set_dofs(occ, q, zero, continuous=i > 0)
        readout.append(occ.joint_angles()[j])
        kernel.append(np.array(occ._joint_forces_compiled(with_bias=False)[1])[j])
        numpy_path.append(np.array(occ._joint_forces(q, zero, with_bias=False)[1])[j])
    for name, values in (("read-out", readout), ("kernel", kernel), ("numpy", numpy_path)):
        assert np.allclose(values, -angles, atol=1e-9), name
    assert min(readout) < -math.pi < max(readout)


# ------------------------------------------------------------------------------------------ contacts and stops
def _plane(extent: float = 1.0) -> Surface:
    return Surface("floor", np.eye(3), np.array([[-extent, extent], [-extent, extent]]))


def test_contact_force_is_continuous_at_onset_and_never_pulls():
    """Hunt-Crossley: approaching at 1 m/s the normal force grows from zero with the penetration (a Kelvin-Voigt
    contact would start at c v = 100 N), is monotonic in it, and never pulls, however fast the sphere leaves."""
    c = SoftContacts([_plane()], [0], 0.05, 1e4, 2.0, 100.0, 1e4, 100.0, 0.5)
    origin, still = np.zeros((1, 3)), np.zeros((1, 3))
    approach = np.array([[0.0, 0.0, -1.0]])
    depths = np.linspace(0.0, 0.02, 201)
    normal = [c.forces(np.array([[0.0, 0.0, 0.05 - d]]), approach, origin, still)[0][0, 2] for d in depths]
    assert normal[0] == 0.0
    assert normal[1] == pytest.approx(3.0)                     # 0.1 mm in: 1 N elastic + 2 N damping
    assert np.all(np.diff(normal) > 0.0)
    assert np.abs(np.diff(normal)).max() < 5.0                 # no jump (a Kelvin-Voigt onset: 100 N)
    rng = np.random.default_rng(2)
    for _ in range(200):
        centre = np.array([[0.0, 0.0, 0.05 - abs(rng.normal(0, 0.01))]])
        f, _ = c.forces(centre, np.array([[0.0, 0.0, abs(rng.normal(0, 20.0))]]), origin, still)   # leaving
        assert f[0, 2] >= 0.0


def test_contact_damping_is_capped_at_its_kelvin_voigt_value():
    """Above its reference load (c / alpha = 50 N) a contact's damping stays at c: 100 N s/m at 1 m/s."""
    c = SoftContacts([_plane()], [0], 0.05, 1e4, 2.0, 100.0, 1e4, 100.0, 0.5)
    origin, still = np.zeros((1, 3)), np.zeros((1, 3))
    centre = np.array([[0.0, 0.0, 0.05 - 0.02]])                                     # 200 N elastic
    f_still = c.forces(centre, still, origin, still)[0][0, 2]
    f_moving = c.forces(centre, np.array([[0.0, 0.0, -1.0]]), origin, still)[0][0, 2]
    assert f_still == pytest.approx(200.0)
    assert f_moving - f_still == pytest.approx(100.0)


def test_contact_force_fades_continuously_over_a_surface_edge_and_its_edge_force_is_conservative():
    """A pressed sphere slid over the edge of its surface: the force falls smoothly to zero over one radius,
    and the tangential edge force is minus the derivative of the contact's elastic energy along the slide."""
    radius = 0.05
    c = SoftContacts([_plane(extent=0.2)], [0], radius, 1e4, 0.0, 0.0, 0.0, 0.0, 0.5)
    origin, still = np.zeros((1, 3)), np.zeros((1, 3))
    xs = np.linspace(0.1, 0.3, 2001)
    normal, tangent, energy = [], [], []
    for x in xs:
        f, _ = c.forces(np.array([[x, 0.0, radius - 0.01]]), still, origin, still)
        normal.append(f[0, 2])
        tangent.append(f[0, 0])
        energy.append(c.elastic_energy())
    normal, tangent, energy = map(np.array, (normal, tangent, energy))
    assert normal[0] == pytest.approx(100.0) and normal[-1] == 0.0
    assert np.abs(np.diff(normal)).max() < 100.0 * 1.6 * (xs[1] - xs[0]) / radius     # the taper's slope, no jump
    dE = np.gradient(energy, xs)
    assert np.allclose(tangent[1:-1], -dE[1:-1], atol=0.05)      # of up to 15 N; central differences
    support, gradient = edge_support(np.array([[0.2, 0.0]]), np.array([[-0.2, -0.2]]), np.array([[0.2, 0.2]]),
                                     np.array([radius]))
    assert support[0] == pytest.approx(0.5) and gradient[0, 0] < 0.0 and gradient[0, 1] == 0.0


def test_stop_torque_is_continuous_at_the_limit_and_never_pulls(cadaver):
    """A column swept over its range's upper bound while moving into the stop at 2 rad/s: the torque has no
    jump at the bound (a Kelvin-Voigt stop would jump by its damping, 0.02 k_stop x 2 rad/s); leaving the stop
    at any rate, the stop's part pushes towards the range or is zero."""
    occ = cadaver
    c = occ.col_names.index("elbow_r.extension_flexion")
    hi = occ.rom_max[c]

    def torque(angle: float, rate: float) -> float:
        th, omega = occ.passive_neutral.copy(), np.zeros(occ.n_cols)
        th[c], omega[c] = angle, rate
        return float(occ._column_torques(th, omega, None)[c])

    taus = [torque(t, 2.0) for t in hi + np.linspace(-1e-3, 1e-3, 41)]
    kelvin_voigt_jump = 0.02 * occ.k_stop[c] * 2.0
    assert np.abs(np.diff(taus)).max() < kelvin_voigt_jump / 10.0
    depth = 0.05
    stop = occ.k_stop[c] * depth * (1.0 + 10.0 * depth)
    for rate in (-0.5, -5.0, -50.0):                          # leaving the stop
        x = (occ.c_passive[c] + occ.stop_alpha * stop) * occ._h / occ.I_eff[c]
        den = x / -math.expm1(-x)                            # the damping over the substep (kernels.joint_forces)
        spring_and_damper = -occ.k_passive[c] * (hi + depth - occ.passive_neutral[c]) - occ.c_passive[c] * rate / den
        assert torque(hi + depth, rate) <= spring_and_damper + 1e-9          # the stop pushes back, or nothing
    assert torque(hi + depth, -50.0) == pytest.approx(spring_and_damper)   # so fast that it lets go


# ------------------------------------------------------------------------------------------ energy
def _random_posture(rng: np.random.Generator) -> dict[str, float]:
    """An admissible seated posture: composite rotations of at least 90 deg at shoulders, elbows, hips and knees,
    at least 80 % of the range at neck and wrists, the rest within 30 % of the range."""
    rows = read_joint_properties()
    posture = {}
    big = {"shoulder": "extension_flexion", "elbow": "extension_flexion", "hip": "extension_flexion",
           "knee": "flexion_extension"}
    for name, row in rows.items():
        joint, motion = name.split(".")
        lo, hi = row["rom_min_deg"], row["rom_max_deg"]
        kind = joint.split("_")[0]
        if kind in big and motion == big[kind]:
            bound = lo if abs(lo) > abs(hi) else hi
            # (shoulders to 150 deg, so that no composite rotation starts beyond pi)
            value = math.copysign(rng.uniform(90.0, min(0.95 * abs(bound), 150.0)), bound)
        elif kind in ("neck", "wrist"):
            bound = lo if rng.random() < 0.5 else hi
            value = rng.uniform(0.8, 0.95) * bound
        elif kind == "ankle":
            continue                                  # the soles are set on the foot plates
        else:
            value = rng.uniform(0.3 * lo, 0.3 * hi)
        posture[name] = value
    return posture


def test_a_released_passive_occupant_never_gains_energy():
    """A cadaver released with no pulse from 20 random admissible postures: over the following second its
    mechanical energy never rises by more than 1 % of what it loses from release to rest."""
    rng = np.random.default_rng(2026)
    zeros = None
    worst = 0.0
    for n in range(20):
        posture = _random_posture(rng)
        occ = Occupant(Pulse.none(), PlantOptions(condition="cadaver", initial_posture=posture, settle_time=0.02,
                                                  release_time=0.0, foot_plate_angle_deg=None), t_start=0.0)
        try:
            zeros = np.zeros(occ.n_muscles) if zeros is None else zeros
            energy = [occ.energy()["total"]]
            while occ.time < 1.0 - 1e-9:
                occ.step(zeros, H)
                energy.append(occ.energy()["total"])
        finally:
            occ.close()
        energy = np.array(energy)
        gain = float((energy - np.minimum.accumulate(energy)).max())
        lost = energy[0] - energy[-1]
        assert lost > 0.0, (n, posture)
        worst = max(worst, gain / lost)
        assert gain <= 0.01 * lost, (n, gain, lost, posture)
    print(f"largest energy rise: {100 * worst:.3f} % of the energy lost")


def test_a_free_occupant_without_dissipation_keeps_its_energy():
    """No gravity, damping, contacts, belt or muscles; random joint rates of at least 1 rad/s: over 1 s the
    energy (kinetic and the joints' springs and stops) changes by at most 0.5 % of its initial value."""
    opt = PlantOptions(condition="cadaver", muscles=False, belt="none", gravity=0.0, box_damping_ratio=0.0,
                       settle_time=0.02, release_time=0.0, compiled_step=False)
    occ = Occupant(Pulse.none(), opt, t_start=0.0)
    try:
        c = occ.contacts
        for a in (c.k_n, c.k_t, c.alpha, c.c_n, c.c_t, c.energy, occ.grips.energy):
            a[:] = 0.0                  # (the energies: the settling's last, read until the next substep)
        occ.c_passive[:] = 0.0
        occ.stop_alpha = 0.0
        rng = np.random.default_rng(7)
        q, _, _ = occ._dof_state()
        qd = rng.choice([-1.0, 1.0], size=len(q)) * rng.uniform(1.0, 2.0, size=len(q))
        _set_dofs(occ, q, qd)
        zeros = np.zeros(occ.n_muscles)
        e0 = occ.energy()
        energy = [e0["total"]]
        while occ.time < 1.0 - 1e-9:
            occ.step(zeros, H)
            energy.append(occ.energy()["total"])
        energy = np.array(energy)
        drift = np.abs(energy - energy[0]).max()
        print(f"free occupant: E0 {energy[0]:.3f} J (kinetic {e0['kinetic']:.3f}), largest drift {drift:.2e} J")
        assert e0["kinetic"] > 1.0
        assert drift <= 0.005 * (e0["kinetic"] + e0["joints"] + e0["boxes"])
    finally:
        occ.close()
