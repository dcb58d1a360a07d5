"""The plant's per-substep arithmetic, compiled (numba, cached on disk): forward kinematics of the multibody,
every environment force (soft contacts, grips, belt, boxes) and their generalised forces, in one call each.

Why compiled: with the plant's own contacts pybullet's stepSimulation costs ~40-90 us per substep, while the
same formulas as numpy calls on arrays of 2-15 rows cost ~1 ms (hundreds of small calls, each ~1-3 us of
dispatch). One compiled routine per substep does the arithmetic in a few us; what remains is the handful of
pybullet calls that read the state and apply the forces (docs/plant.md, "Speed").

The formulas are those of the numpy reference model, plant/contacts.py (SoftContacts, Grips) and
`EnvironmentMixin._environment_forces_reference` (belt, boxes); tests/test_kernels.py checks that both give the
same forces on random states, and that applying the forces as generalised forces moves the multibody exactly as
pybullet's applyExternalForce at the contact points does.

Conventions: bodies are numbered 0 = base, 1 + i = pybullet link i, parents before children (pybullet's own
order). Every body's frame is its centre-of-mass frame (the plant's inertial frames carry no rotation).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import libm
from .muscles import _C_ECC as C_ECC, _PE_DEN as PE_DEN, A_F, EPS0, F_LEN, GAMMA, K_PE, PE_LINEAR_FROM
from .contacts import TISSUE_EXPONENT_CAP
from .stops import STOP_PROGRESSION

__all__ = ["forward_kinematics", "environment_forces", "joint_forces", "segment_readouts", "readout_row",
           "muscle_torques", "mechanical_energy"]

JOINT_REVOLUTE, JOINT_PRISMATIC, JOINT_FIXED = 0, 1, 4      # pybullet's joint type codes

# Every kernel works in buffers its caller owns (the `work` arguments, sized by these): nothing is allocated and,
# with numba's runtime off (_nrt=False, numba's own target option, which its register_jitable helpers use too),
# no array is reference-counted per substep (with both, ~5 us of a ~30 us substep's overhead went to malloc/free
# and atomic counts on the ~160 arrays the kernels take). A kernel that allocated would fail to compile.
FK_WORK_ROWS = 6


def coordinate_axes(kind: np.ndarray, frame_rot: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """forward_kinematics' coordinate_axis: k where link i is revolute about e_k with an identity frame_rot, else -1."""
    out = np.full(len(kind), -1, dtype=np.int64)
    for i in range(len(kind)):
        unit = np.flatnonzero(axis[i])
        if (kind[i] == JOINT_REVOLUTE and np.array_equal(frame_rot[i], np.eye(3)) and len(unit) == 1
                and axis[i, unit[0]] == 1.0):
            out[i] = unit[0]
    return out


def environment_work(n_bodies: int, n_boxes: int) -> np.ndarray:
    """The scratch of environment_forces: forces and torques per body, surface origins and velocities, temporaries."""
    return np.zeros((2 * n_bodies + 2 * (2 + n_boxes) + 31, 3))


def joint_work(n_pairs: int) -> np.ndarray:
    """The scratch of joint_forces: each pair's rotation vector, angular velocity and torque, temporaries."""
    return np.zeros((3 * n_pairs + 4, 3))


def readout_work(n_joints: int) -> np.ndarray:
    """The scratch of segment_readouts: each joint's rotation vector, temporaries."""
    return np.zeros((n_joints + 4, 3))


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True, error_model="numpy", _nrt=False)
def forward_kinematics(base, q, qd, parent, kind, offset, frame_rot, axis, com, coordinate_axis, P, R, V, W, pivot, axis_w,
                       work):
    """Centre-of-mass positions P (n, 3), rotations R (n, 3, 3), linear and angular velocities V, W (n, 3), joint
    pivots and world joint axes (n, 3) of all bodies, from the base state `base` (13: CoM position, quaternion
    x y z w, linear and angular velocity) and the joint positions and rates q, qd (n - 1).

    Per link i (body b = i + 1) with parent body p: pivot = P_p + R_p offset_i (offset: pybullet's
    parentFramePos, from the parent's CoM), R_b = R_p frame_rot_i Rot(axis_i, q_i) (revolute) and
    P_b = pivot + R_b com_i (+ axis q_i for a prismatic joint); W_b = W_p + a_i qd_i (revolute),
    V_b = V_p + W_p x (pivot - P_p) + W_b x (P_b - pivot) (+ a_i qd_i prismatic), a_i the world axis.
    coordinate_axis[i] = k (coordinate_axes): link i is revolute about its frame's axis e_k with frame_rot the
    identity (every link of the occupant), and its rotation takes only the nonzero terms of the general
    products: the same values (x * 1 = x, x + 0 = x), in half the arithmetic. work: scratch of FK_WORK_ROWS rows."""
    x, y, z, w = base[3], base[4], base[5], base[6]
    P[0, 0], P[0, 1], P[0, 2] = base[0], base[1], base[2]
    R[0, 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 0, 1] = 2.0 * (x * y - z * w)
    R[0, 0, 2] = 2.0 * (x * z + y * w)
    R[0, 1, 0] = 2.0 * (x * y + z * w)
    R[0, 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[0, 1, 2] = 2.0 * (y * z - x * w)
    R[0, 2, 0] = 2.0 * (x * z - y * w)
    R[0, 2, 1] = 2.0 * (y * z + x * w)
    R[0, 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    for c in range(3):
        V[0, c] = base[7 + c]
        W[0, c] = base[10 + c]
        pivot[0, c] = base[c]
        axis_w[0, c] = 0.0
    Rp_f = work[0:3]
    Rj = work[3:6]
    for i in range(q.shape[0]):
        b = i + 1
        p = parent[i] + 1
        k = coordinate_axis[i]
        if k >= 0:
            # pivot, axis a = R_p e_k, R_b = R_p Rot(e_k, q) from the nonzero entries of Rot(e_k, q)
            for r in range(3):
                pivot[b, r] = P[p, r] + R[p, r, 0] * offset[i, 0] + R[p, r, 1] * offset[i, 1] + R[p, r, 2] * offset[i, 2]
                axis_w[b, r] = R[p, r, k]
            s, cq = math.sin(q[i]), math.cos(q[i])
            diagonal = cq + (1.0 - cq)               # Rot's entry (k, k), as the general formula rounds it
            for r in range(3):                       # R_p Rot(e_k, q), the general product's order of terms
                a0, a1, a2 = R[p, r, 0], R[p, r, 1], R[p, r, 2]
                if k == 0:
                    R[b, r, 0] = a0 * diagonal
                    R[b, r, 1] = a1 * cq + a2 * s
                    R[b, r, 2] = a1 * -s + a2 * cq
                elif k == 1:
                    R[b, r, 0] = a0 * cq + a2 * -s
                    R[b, r, 1] = a1 * diagonal
                    R[b, r, 2] = a0 * s + a2 * cq
                else:
                    R[b, r, 0] = a0 * cq + a1 * s
                    R[b, r, 1] = a0 * -s + a1 * cq
                    R[b, r, 2] = a2 * diagonal
            for r in range(3):
                P[b, r] = (pivot[b, r] + R[b, r, 0] * com[i, 0] + R[b, r, 1] * com[i, 1] + R[b, r, 2] * com[i, 2]
                           + 0.0 * axis_w[b, r])
                W[b, r] = W[p, r] + qd[i] * axis_w[b, r]
            d0, d1, d2 = pivot[b, 0] - P[p, 0], pivot[b, 1] - P[p, 1], pivot[b, 2] - P[p, 2]
            e0, e1, e2 = P[b, 0] - pivot[b, 0], P[b, 1] - pivot[b, 1], P[b, 2] - pivot[b, 2]
            u0, u1, u2 = _cross(W[p, 0], W[p, 1], W[p, 2], d0, d1, d2)
            v0, v1, v2 = _cross(W[b, 0], W[b, 1], W[b, 2], e0, e1, e2)
            V[b, 0] = V[p, 0] + u0 + v0 + 0.0 * axis_w[b, 0]
            V[b, 1] = V[p, 1] + u1 + v1 + 0.0 * axis_w[b, 1]
            V[b, 2] = V[p, 2] + u2 + v2 + 0.0 * axis_w[b, 2]
            continue
        # pivot and the parent's rotation composed with the fixed frame rotation
        for r in range(3):
            pivot[b, r] = P[p, r] + R[p, r, 0] * offset[i, 0] + R[p, r, 1] * offset[i, 1] + R[p, r, 2] * offset[i, 2]
            for c in range(3):
                Rp_f[r, c] = R[p, r, 0] * frame_rot[i, 0, c] + R[p, r, 1] * frame_rot[i, 1, c] + R[p, r, 2] * frame_rot[i, 2, c]
        ax, ay, az = axis[i, 0], axis[i, 1], axis[i, 2]
        for r in range(3):
            axis_w[b, r] = Rp_f[r, 0] * ax + Rp_f[r, 1] * ay + Rp_f[r, 2] * az
        if kind[i] == JOINT_REVOLUTE:
            s, cq = math.sin(q[i]), math.cos(q[i])
            t = 1.0 - cq
            Rj[0, 0] = cq + ax * ax * t
            Rj[0, 1] = ax * ay * t - az * s
            Rj[0, 2] = ax * az * t + ay * s
            Rj[1, 0] = ay * ax * t + az * s
            Rj[1, 1] = cq + ay * ay * t
            Rj[1, 2] = ay * az * t - ax * s
            Rj[2, 0] = az * ax * t - ay * s
            Rj[2, 1] = az * ay * t + ax * s
            Rj[2, 2] = cq + az * az * t
            for r in range(3):
                for c in range(3):
                    R[b, r, c] = Rp_f[r, 0] * Rj[0, c] + Rp_f[r, 1] * Rj[1, c] + Rp_f[r, 2] * Rj[2, c]
        else:
            for r in range(3):
                for c in range(3):
                    R[b, r, c] = Rp_f[r, c]
        slide = q[i] if kind[i] == JOINT_PRISMATIC else 0.0
        for r in range(3):
            P[b, r] = (pivot[b, r] + R[b, r, 0] * com[i, 0] + R[b, r, 1] * com[i, 1] + R[b, r, 2] * com[i, 2]
                       + slide * axis_w[b, r])
        spin = qd[i] if kind[i] == JOINT_REVOLUTE else 0.0
        push = qd[i] if kind[i] == JOINT_PRISMATIC else 0.0
        for r in range(3):
            W[b, r] = W[p, r] + spin * axis_w[b, r]
        d0, d1, d2 = pivot[b, 0] - P[p, 0], pivot[b, 1] - P[p, 1], pivot[b, 2] - P[p, 2]
        e0, e1, e2 = P[b, 0] - pivot[b, 0], P[b, 1] - pivot[b, 1], P[b, 2] - pivot[b, 2]
        u0, u1, u2 = _cross(W[p, 0], W[p, 1], W[p, 2], d0, d1, d2)
        v0, v1, v2 = _cross(W[b, 0], W[b, 1], W[b, 2], e0, e1, e2)
        V[b, 0] = V[p, 0] + u0 + v0 + push * axis_w[b, 0]
        V[b, 1] = V[p, 1] + u1 + v1 + push * axis_w[b, 1]
        V[b, 2] = V[p, 2] + u2 + v2 + push * axis_w[b, 2]


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def _body_point(P, R, V, W, b, local, point, velocity, arm):
    """World position and velocity of the point `local` (body frame, from the CoM) of body b; arm = R local."""
    for r in range(3):
        arm[r] = R[b, r, 0] * local[0] + R[b, r, 1] * local[1] + R[b, r, 2] * local[2]
        point[r] = P[b, r] + arm[r]
    w0, w1, w2 = _cross(W[b, 0], W[b, 1], W[b, 2], arm[0], arm[1], arm[2])
    velocity[0], velocity[1], velocity[2] = V[b, 0] + w0, V[b, 1] + w1, V[b, 2] + w2


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def _in_frame(F, x, origin, out):
    """Coordinates F^T (x - origin) of a point (or velocity) in the frame F (columns e1, e2, n)."""
    for j in range(3):
        out[j] = F[0, j] * (x[0] - origin[0]) + F[1, j] * (x[1] - origin[1]) + F[2, j] * (x[2] - origin[2])


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def _add_wrench(F, N, P, b, f0, f1, f2, x0, x1, x2):
    """Force f at the world point x on body b: force and moment about the body's CoM."""
    F[b, 0] += f0
    F[b, 1] += f1
    F[b, 2] += f2
    m0, m1, m2 = _cross(x0 - P[b, 0], x1 - P[b, 1], x2 - P[b, 2], f0, f1, f2)
    N[b, 0] += m0
    N[b, 1] += m1
    N[b, 2] += m2


@njit(cache=True, error_model="numpy", _nrt=False)
def _rotvec(M, out):
    """Rotation vector of a rotation matrix (log map, angles below pi), the reference's formula."""
    cosv = (M[0, 0] + M[1, 1] + M[2, 2] - 1.0) * 0.5
    cosv = min(max(cosv, -1.0), 1.0)
    angle = math.acos(cosv)
    s = math.sin(angle)
    f = angle / max(2.0 * s, 1e-300) if s > 1e-9 else 0.5
    out[0] = (M[2, 1] - M[1, 2]) * f
    out[1] = (M[0, 2] - M[2, 0]) * f
    out[2] = (M[1, 0] - M[0, 1]) * f


@njit(cache=True, error_model="numpy", _nrt=False)
def _expmap(r, out, K):
    """Rotation matrix of a rotation vector (Rodrigues), the reference's formula; K (3, 3): scratch."""
    angle = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    k0, k1, k2 = r[0] / max(angle, 1e-300), r[1] / max(angle, 1e-300), r[2] / max(angle, 1e-300)
    K[0, 0], K[1, 1], K[2, 2] = 0.0, 0.0, 0.0
    K[0, 1], K[0, 2], K[1, 2] = -k2, k1, -k0
    K[1, 0], K[2, 0], K[2, 1] = k2, -k1, k0
    s, c = math.sin(angle), math.cos(angle)
    for i in range(3):
        for j in range(3):
            kk = K[i, 0] * K[0, j] + K[i, 1] * K[1, j] + K[i, 2] * K[2, j]
            out[i, j] = (1.0 if i == j else 0.0) + s * K[i, j] + (1.0 - c) * kk


@njit(cache=True, error_model="numpy", _nrt=False)
def environment_forces(P, R, V, W, pivot, axis_w, parent, bx, bxd, g_vec, h,
                       c_body, c_local, c_surface, c_radius, c_kn, c_d0, c_alpha, c_cn, c_kt, c_ct, c_mu, s_frame, s_lo,
                       s_hi, box_anchor, box_disp, anchor, stuck,
                       g_body, g_local, g_frame, g_limit, g_par, g_anchor, g_anchor_R, g_flags, palm_of,
                       b_body, b_via, b_ends, b_on, b_par, b_state,
                       box_neg_k, box_c, box_chain_mass,
                       c_force, c_point, c_fn, c_pen, c_energy, g_force, g_torque, g_energy, plate_force, seat_force, belt_T,
                       box_F, Q, base_wrench, work):
    """All environment forces of one substep and their generalised forces (see the module docstring).

    Contacts (n): body, centre offset from the body's CoM (body frame), surface index (0 pan, 1 back, 2 + k plate
    k), radius, normal (unloaded) stiffness, stiffening length (0: linear; plant/contacts.py tissue_force),
    Hunt-Crossley damping alpha (s/m) and its cap (N s/m), tangential stiffness/damping, friction (n, 2); surface frames (n, 3, 3) and
    extents lo/hi (n, 2); tangential anchors (n, 2) and their validity `stuck` (n, uint8), updated.
    Grips (2): body, grip point offset, plate frame, limit; g_par = (k, c, k_rot, c_rot, lever); anchors (2, 3)
    and held orientations (2, 3, 3), updated; g_flags = (attached,) updated; palm_of (n): plate of a palm
    contact, else -1. Belt webbings (2): body, via points (2, 2, 3), fixed ends (2, 2, 3), on (2), b_par (2, 8) =
    (fixed length, slack, stiffness, spool stiffness, webbing + tissue stiffness, preload, Hunt-Crossley alpha,
    damping cap); b_state
    (2, 3) = (length, locked length, spool-out), updated. Boxes: anchors (4, 3), displacement axes (4, 3, 3),
    -k, c (4, 3), chain masses (3,). bx, bxd: box DOF positions and rates (4, 3); g_vec the apparent gravity.

    Out: contact forces and points (n, 3, world), normal forces, penetrations, elastic energies (n: tissue and
    stick springs); grip
    forces and torques (2, 3) and elastic energies (2); the occupant's force on each plate (4, 3) and on pan and back (2, 3); belt
    tensions (2); box DOF forces (4, 3); Q (n_bodies - 1) the generalised forces on the occupant's joints and
    base_wrench (6) the force and torque (about the base CoM) on its base: the exact equivalent of applying all
    these forces at their points (J^T F by virtual work). work: scratch of environment_work(nb, nbox) rows."""
    nb = P.shape[0]
    nbox = bx.shape[0]
    m = 2 + nbox
    F = work[:nb]
    N = work[nb:2 * nb]
    so = work[2 * nb:2 * nb + m]
    sv = work[2 * nb + m:2 * nb + 2 * m]
    k0 = 2 * nb + 2 * m
    rel, xi, vel, cen, cv, gv, f, phi = (work[k0], work[k0 + 1], work[k0 + 2], work[k0 + 3], work[k0 + 4],
                                         work[k0 + 5], work[k0 + 6], work[k0 + 7])
    palm = work[k0 + 8, 0:2]
    gp = work[k0 + 9:k0 + 11]
    Mrel = work[k0 + 11:k0 + 14]
    E = work[k0 + 14:k0 + 17]
    pts = work[k0 + 17:k0 + 21]
    pv = work[k0 + 21:k0 + 25]
    units = work[k0 + 25:k0 + 28]
    K = work[k0 + 28:k0 + 31]
    for b in range(2 * nb + 2 * m):       # F, N, so, sv start at zero
        for c in range(3):
            work[b, c] = 0.0
    # surface origins and velocities: seat fixed, plates on their box DOFs
    for k in range(nbox):
        for c in range(3):
            so[2 + k, c] = box_anchor[k, c]
            for j in range(3):
                so[2 + k, c] += bx[k, j] * box_disp[k, j, c]
                sv[2 + k, c] += bxd[k, j] * box_disp[k, j, c]
    for k in range(plate_force.shape[0]):
        for c in range(3):
            plate_force[k, c] = 0.0
    for k in range(seat_force.shape[0]):
        for c in range(3):
            seat_force[k, c] = 0.0
    palm[0], palm[1] = 0.0, 0.0
    # ---- soft contacts (plant/contacts.py SoftContacts.forces)
    for n in range(c_body.shape[0]):
        b = c_body[n]
        s = c_surface[n]
        _body_point(P, R, V, W, b, c_local[n], cen, cv, rel)
        _in_frame(s_frame[n], cen, so[s], xi)
        _in_frame(s_frame[n], cv, sv[s], vel)
        d = c_radius[n] - xi[2]
        # the surface's support s fades over an edge band of one radius (contacts.py edge_support), and its
        # gradient's force -E ds/dxi keeps the tapered tissue spring conservative
        width = c_radius[n]
        e0 = max(s_lo[n, 0] + 0.5 * width - xi[0], xi[0] - (s_hi[n, 0] - 0.5 * width), 0.0)
        e1 = max(s_lo[n, 1] + 0.5 * width - xi[1], xi[1] - (s_hi[n, 1] - 0.5 * width), 0.0)
        dist = math.sqrt(e0 * e0 + e1 * e1)
        t = dist / width
        support = 1.0 - t * t * (3.0 - 2.0 * t) if t < 1.0 else 0.0
        active = support > 0.0 and d > 0.0
        fn = 0.0
        elastic = 0.0
        tissue = 0.0
        if active:
            if c_d0[n] > 0.0:    # soft tissue's exponential law (plant/contacts.py tissue_force)
                x = min(d / c_d0[n], TISSUE_EXPONENT_CAP)
                elastic = c_kn[n] * c_d0[n] * math.expm1(x)
                tissue = c_kn[n] * c_d0[n] * c_d0[n] * (math.expm1(x) - x)
            else:
                elastic = c_kn[n] * d
                tissue = 0.5 * c_kn[n] * d * d
            # Hunt-Crossley: damping proportional to the elastic force, zero at first touch, up to its
            # Kelvin-Voigt value c_cn (the explicit contact's stable damping); never pulling
            fn = max(support * (elastic - min(c_alpha[n] * elastic, c_cn[n]) * vel[2]), 0.0)
        # the contact patch's material point moves with the centre and, as the sphere rolls, by w x (-r n): the
        # stick spring stretches with both (the anchor moves back by the rolling part each substep), so that its
        # energy changes by exactly the work of the friction force at the patch
        r0, r1, r2 = _cross(W[b, 0], W[b, 1], W[b, 2], -c_radius[n] * s_frame[n, 0, 2], -c_radius[n] * s_frame[n, 1, 2],
                            -c_radius[n] * s_frame[n, 2, 2])
        roll0 = s_frame[n, 0, 0] * r0 + s_frame[n, 1, 0] * r1 + s_frame[n, 2, 0] * r2
        roll1 = s_frame[n, 0, 1] * r0 + s_frame[n, 1, 1] * r1 + s_frame[n, 2, 1] * r2
        if not active:
            stuck[n] = 0
        elif stuck[n] == 0:
            anchor[n, 0], anchor[n, 1] = xi[0], xi[1]
            stuck[n] = 1
        else:
            anchor[n, 0] -= h * roll0
            anchor[n, 1] -= h * roll1
        ft0 = -c_kt[n] * (xi[0] - anchor[n, 0]) - c_ct[n] * (vel[0] + roll0)
        ft1 = -c_kt[n] * (xi[1] - anchor[n, 1]) - c_ct[n] * (vel[1] + roll1)
        pressed = fn > 0.0
        safe0 = c_mu[n, 0] * fn if pressed else 1.0
        safe1 = c_mu[n, 1] * fn if pressed else 1.0
        ratio = math.sqrt((ft0 / safe0) ** 2 + (ft1 / safe1) ** 2) if pressed else math.inf
        if active and ratio > 1.0:
            ft0 /= ratio
            ft1 /= ratio
            sp0 = -c_kt[n] * (xi[0] - anchor[n, 0])
            sp1 = -c_kt[n] * (xi[1] - anchor[n, 1])
            sratio = math.sqrt((sp0 / safe0) ** 2 + (sp1 / safe1) ** 2)
            if sratio > 1.0:
                anchor[n, 0] = xi[0] + sp0 / sratio / c_kt[n]
                anchor[n, 1] = xi[1] + sp1 / sratio / c_kt[n]
        if not active:
            ft0 = 0.0
            ft1 = 0.0
            c_energy[n] = 0.0
            c_pen[n] = 0.0
        else:
            st0, st1 = xi[0] - anchor[n, 0], xi[1] - anchor[n, 1]
            c_energy[n] = support * tissue + 0.5 * c_kt[n] * (st0 * st0 + st1 * st1)
            c_pen[n] = d
        eg0 = 0.0
        eg1 = 0.0
        if active and dist > 0.0:
            # -tissue ds/dxi at the sphere's centre (the potential's variable): ds/dt = -6 t (1 - t), along the
            # outward distance (e0, e1) / dist
            push = tissue * 6.0 * t * (1.0 - t) / (width * dist)
            eg0 = push * (e0 if xi[0] > s_hi[n, 0] - 0.5 * width else -e0)
            eg1 = push * (e1 if xi[1] > s_hi[n, 1] - 0.5 * width else -e1)
        c_fn[n] = fn
        for r in range(3):
            c_force[n, r] = s_frame[n, r, 0] * ft0 + s_frame[n, r, 1] * ft1 + s_frame[n, r, 2] * fn
            c_point[n, r] = cen[r] - c_radius[n] * s_frame[n, r, 2]
        if eg0 != 0.0 or eg1 != 0.0:
            for r in range(3):
                f[r] = s_frame[n, r, 0] * eg0 + s_frame[n, r, 1] * eg1
                c_force[n, r] += f[r]
            _add_wrench(F, N, P, b, f[0], f[1], f[2], cen[0], cen[1], cen[2])
        if s >= 2:
            for r in range(3):
                plate_force[s - 2, r] -= c_force[n, r]
        else:
            for r in range(3):
                seat_force[s, r] -= c_force[n, r]
        if palm_of[n] >= 0:
            palm[palm_of[n]] += fn
        for r in range(3):
            f[r] = s_frame[n, r, 0] * ft0 + s_frame[n, r, 1] * ft1 + s_frame[n, r, 2] * fn
        _add_wrench(F, N, P, b, f[0], f[1], f[2], c_point[n, 0], c_point[n, 1], c_point[n, 2])
    # ---- grips (plant/contacts.py Grips.forces and Grips.torques)
    k_g, c_g, k_rot, c_rot, lever = g_par[0], g_par[1], g_par[2], g_par[3], g_par[4]
    for h in range(g_body.shape[0]):
        b = g_body[h]
        _body_point(P, R, V, W, b, g_local[h], gp[h], gv, rel)
        _in_frame(g_frame[h], gp[h], so[2 + h], xi)
        _in_frame(g_frame[h], gv, sv[2 + h], vel)
        if g_flags[0] == 0:
            for j in range(3):
                g_anchor[h, j] = xi[j]
                for i in range(3):
                    g_anchor_R[h, i, j] = R[b, i, j]
        for j in range(3):
            f[j] = -k_g * (xi[j] - g_anchor[h, j]) - c_g * vel[j]
        f[2] = min(f[2], 0.0)
        mag = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
        lim = g_limit[h]
        if mag > lim:
            scale = lim / max(mag, 1e-300)
            for j in range(3):
                f[j] *= scale
            sp0 = -k_g * (xi[0] - g_anchor[h, 0])
            sp1 = -k_g * (xi[1] - g_anchor[h, 1])
            sp2 = min(-k_g * (xi[2] - g_anchor[h, 2]), 0.0)
            smag = math.sqrt(sp0 * sp0 + sp1 * sp1 + sp2 * sp2)
            shift = 1.0 - lim / max(smag, 1e-300) if smag > lim else 0.0
            for j in range(3):
                g_anchor[h, j] += shift * (xi[j] - g_anchor[h, j])
        held = lim > 0.0
        # the spring's energy from the (slid) anchor: the part that pulls (z only outwards)
        sp0 = xi[0] - g_anchor[h, 0]
        sp1 = xi[1] - g_anchor[h, 1]
        sp2 = max(xi[2] - g_anchor[h, 2], 0.0)
        g_energy[h] = 0.5 * k_g * (sp0 * sp0 + sp1 * sp1 + sp2 * sp2) if held else 0.0
        for r in range(3):
            g_force[h, r] = (g_frame[h, r, 0] * f[0] + g_frame[h, r, 1] * f[1] + g_frame[h, r, 2] * f[2]) if held else 0.0
            plate_force[h, r] -= g_force[h, r]
        if held:
            _add_wrench(F, N, P, b, g_force[h, 0], g_force[h, 1], g_force[h, 2], gp[h, 0], gp[h, 1], gp[h, 2])
    g_flags[0] = 1
    if k_rot > 0.0:
        for h in range(g_body.shape[0]):
            b = g_body[h]
            cap = (g_limit[h] + palm[h]) * lever
            for i in range(3):
                for j in range(3):
                    Mrel[i, j] = R[b, i, 0] * g_anchor_R[h, j, 0] + R[b, i, 1] * g_anchor_R[h, j, 1] + R[b, i, 2] * g_anchor_R[h, j, 2]
            _rotvec(Mrel, phi)
            phi0, phi1, phi2 = phi[0], phi[1], phi[2]
            frac = 0.0
            t0 = -k_rot * phi[0] - c_rot * W[b, 0]
            t1 = -k_rot * phi[1] - c_rot * W[b, 1]
            t2 = -k_rot * phi[2] - c_rot * W[b, 2]
            mag = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            if mag > cap:
                scale = cap / max(mag, 1e-300)
                t0 *= scale
                t1 *= scale
                t2 *= scale
                spring = k_rot * math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
                frac = 1.0 - cap / max(spring, 1e-300) if spring > cap else 0.0
                for j in range(3):
                    phi[j] *= frac
                _expmap(phi, E, K)
                for i in range(3):
                    for j in range(3):
                        Mrel[i, j] = E[i, 0] * g_anchor_R[h, 0, j] + E[i, 1] * g_anchor_R[h, 1, j] + E[i, 2] * g_anchor_R[h, 2, j]
                for i in range(3):
                    for j in range(3):
                        g_anchor_R[h, i, j] = Mrel[i, j]
            # the rim's torsional spring from the (rolled) held orientation: phi times the part the anchor did not take
            kept = 1.0
            if mag > cap:
                kept = 1.0 - frac
            g_energy[h] += 0.5 * k_rot * kept * kept * (phi0 * phi0 + phi1 * phi1 + phi2 * phi2)
            g_torque[h, 0], g_torque[h, 1], g_torque[h, 2] = t0, t1, t2
            N[b, 0] += t0
            N[b, 1] += t1
            N[b, 2] += t2
    # ---- belt (EnvironmentMixin._apply_belt_forces): tension-only webbing over two via points
    for c in range(3):        # the fixed ends' velocities
        pv[0, c] = 0.0
        pv[3, c] = 0.0
    for wb in range(b_body.shape[0]):
        if b_on[wb] == 0:
            belt_T[wb] = 0.0
            continue
        b = b_body[wb]
        for i in range(2):
            _body_point(P, R, V, W, b, b_via[wb, i], pts[1 + i], pv[1 + i], rel)
        for r in range(3):
            pts[0, r] = b_ends[wb, 0, r]
            pts[3, r] = b_ends[wb, 1, r]
        L = 0.0
        Ldot = 0.0
        for sgm in range(3):
            l2 = 0.0
            for r in range(3):
                units[sgm, r] = pts[sgm + 1, r] - pts[sgm, r]
                l2 += units[sgm, r] * units[sgm, r]
            ln = math.sqrt(l2)
            L += ln
            for r in range(3):
                units[sgm, r] /= ln
                Ldot += units[sgm, r] * (pv[sgm + 1, r] - pv[sgm, r])
        L += b_par[wb, 0]
        b_state[wb, 0] = L
        payout = L - b_state[wb, 1] - b_par[wb, 1]
        T = b_par[wb, 5]
        if payout > 0.0:
            elastic = b_par[wb, 2] * payout
            spool = elastic / b_par[wb, 3]
            if spool >= b_state[wb, 2]:
                b_state[wb, 2] = spool
            else:
                elastic = max(b_par[wb, 4] * (payout - b_state[wb, 2]), 0.0)
            # Hunt-Crossley damping (alpha s/m) up to its Kelvin-Voigt value b_par[7] (N s/m); never pushing
            T += max(elastic + min(b_par[wb, 6] * elastic, b_par[wb, 7]) * Ldot, 0.0)
        belt_T[wb] = T
        for i in range(2):
            _add_wrench(F, N, P, b, T * (units[i + 1, 0] - units[i, 0]), T * (units[i + 1, 1] - units[i, 1]),
                        T * (units[i + 1, 2] - units[i, 2]), pts[1 + i, 0], pts[1 + i, 1], pts[1 + i, 2])
    # ---- boxes: spring-damper, the occupant's force on the plate, and weight compensation - m_chain g . axis
    for k in range(nbox):
        for j in range(3):
            load = 0.0
            gax = 0.0
            for c in range(3):
                load += plate_force[k, c] * box_disp[k, j, c]
                gax += box_disp[k, j, c] * g_vec[c]
            box_F[k, j] = box_neg_k[k, j] * bx[k, j] - box_c[k, j] * bxd[k, j] + load - box_chain_mass[j] * gax
    # ---- generalised forces: subtree wrenches from the leaves to the base (parents precede children)
    for b in range(nb - 1, 0, -1):
        p = parent[b - 1] + 1
        e0, e1, e2 = P[b, 0] - pivot[b, 0], P[b, 1] - pivot[b, 1], P[b, 2] - pivot[b, 2]
        m0, m1, m2 = _cross(e0, e1, e2, F[b, 0], F[b, 1], F[b, 2])
        Q[b - 1] = (axis_w[b, 0] * (N[b, 0] + m0) + axis_w[b, 1] * (N[b, 1] + m1) + axis_w[b, 2] * (N[b, 2] + m2))
        d0, d1, d2 = P[b, 0] - P[p, 0], P[b, 1] - P[p, 1], P[b, 2] - P[p, 2]
        m0, m1, m2 = _cross(d0, d1, d2, F[b, 0], F[b, 1], F[b, 2])
        for c in range(3):
            F[p, c] += F[b, c]
        N[p, 0] += N[b, 0] + m0
        N[p, 1] += N[b, 1] + m1
        N[p, 2] += N[b, 2] + m2
    for c in range(3):
        base_wrench[c] = F[0, c]
        base_wrench[3 + c] = N[0, c]


@njit(cache=True, error_model="numpy", _nrt=False)
def _relative_rotvec(M, chart, out):
    """Rotation vector of a rotation matrix on a continuous chart: the quaternion of M (Shepperd: from the largest
    of the trace and the diagonal) takes the sign that keeps it in the hemisphere of `chart` (4: the unit
    quaternion of the last call, updated), so that r = 2 atan2(|v|, w) v / |v| turns continuously through
    |r| = pi instead of flipping to -r. With chart = identity (w >= 0) it is the FMU's definition
    (modelDescription.kinematics), which every rotation below pi keeps."""
    tr = M[0, 0] + M[1, 1] + M[2, 2]
    if tr >= M[0, 0] and tr >= M[1, 1] and tr >= M[2, 2]:
        w = 1.0 + tr
        x, y, z = M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]
    elif M[0, 0] >= M[1, 1] and M[0, 0] >= M[2, 2]:
        x = 1.0 - tr + 2.0 * M[0, 0]
        y, z, w = M[1, 0] + M[0, 1], M[2, 0] + M[0, 2], M[2, 1] - M[1, 2]
    elif M[1, 1] >= M[2, 2]:
        y = 1.0 - tr + 2.0 * M[1, 1]
        x, z, w = M[1, 0] + M[0, 1], M[2, 1] + M[1, 2], M[0, 2] - M[2, 0]
    else:
        z = 1.0 - tr + 2.0 * M[2, 2]
        x, y, w = M[2, 0] + M[0, 2], M[2, 1] + M[1, 2], M[1, 0] - M[0, 1]
    if x * chart[0] + y * chart[1] + z * chart[2] + w * chart[3] < 0.0:
        x, y, z, w = -x, -y, -z, -w
    vn = math.sqrt(x * x + y * y + z * z)
    f = 2.0 * math.atan2(vn, w) / max(vn, 1e-300)
    out[0], out[1], out[2] = x * f, y * f, z * f
    norm = math.sqrt(vn * vn + w * w)
    chart[0], chart[1], chart[2], chart[3] = x / norm, y / norm, z / norm, w / norm


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def _inverse_jacobian_coefficient(angle):
    """c of the inverse left Jacobian of SO(3)'s exponential map, J_l(r)^-1 = I - [r]x / 2 + c [r]x^2:
    c = 1/angle^2 - cot(angle/2) / (2 angle) (singular only at 2 pi); its Taylor series below 0.05 rad, where the
    closed form loses digits to cancellation and is 0/0 at zero (error there below 1e-15)."""
    a2 = angle * angle
    if angle < 0.05:
        return 1.0 / 12.0 + a2 * (1.0 / 720.0 + a2 * (1.0 / 30240.0))
    half = 0.5 * angle
    return (1.0 - half * math.cos(half) / math.sin(half)) / a2


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def _apply_inverse_jacobian(r, v, transpose, out):
    """out = J_l(r)^-1 v (transpose False: the coordinate rates of a relative angular velocity v in the proximal
    frame) or J_l(r)^-T v (True: the moment, proximal frame, of the coordinate torques v: conjugate to the rates).
    J_l^-1 = I - [r]x / 2 + c [r]x^2; its transpose flips the sign of the skew term."""
    angle = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    c = _inverse_jacobian_coefficient(angle)
    h = 0.5 if transpose else -0.5
    u0, u1, u2 = _cross(r[0], r[1], r[2], v[0], v[1], v[2])
    w0, w1, w2 = _cross(r[0], r[1], r[2], u0, u1, u2)
    out[0] = v[0] + h * u0 + c * w0
    out[1] = v[1] + h * u1 + c * w1
    out[2] = v[2] + h * u2 + c * w2


@njit(cache=True, error_model="numpy", _nrt=False)
def segment_readouts(P, R, pivot, seg_body, seg_offset, node_spacing, jprox, jdist, rot_joint, rot_axis, rot_sign,
                     origins, nodes, theta, work, chart):
    """Segment origins (17, 3) and nodes (17, 3, 3) from the bodies' state, and the rotations theta (36) by the
    FMU's definition (modelDescription.kinematics): rotation vector of R_rel = R_prox^T R_dist (from its quaternion,
    2 atan2(|v|, |w|) sign(w) v / |v|), component axis_j times sign_j.

    seg_body (17): the body of each segment (0 = base); a segment's origin is seg_offset[s] (body frame) from
    its body's pivot (the base's: from its CoM). jprox, jdist (n_joints): segment indices of each anatomical
    joint; rot_joint, rot_axis, rot_sign (36). work: readout_work(n_joints); its first n_joints rows hold each
    joint's rotation vector on return (joint_forces reuses them for the same state). chart (n_joints, 4): each
    joint's continuous chart (`_relative_rotvec`), updated: past |r| = pi the angles go on continuously, where the
    FMU's own log map of the nodes flips to the other side."""
    for s in range(seg_body.shape[0]):
        b = seg_body[s]
        for r in range(3):
            o = (pivot[b, r] + R[b, r, 0] * seg_offset[s, 0] + R[b, r, 1] * seg_offset[s, 1]
                 + R[b, r, 2] * seg_offset[s, 2])
            origins[s, r] = o
            nodes[s, 0, r] = o
            nodes[s, 1, r] = o + node_spacing * R[b, r, 0]
            nodes[s, 2, r] = o + node_spacing * R[b, r, 1]
    nj = jprox.shape[0]
    rv = work[:nj]
    M = work[nj:nj + 3]
    out = work[nj + 3]
    for J in range(nj):
        a = seg_body[jprox[J]]
        b = seg_body[jdist[J]]
        for i in range(3):
            for j in range(3):
                M[i, j] = R[a, 0, i] * R[b, 0, j] + R[a, 1, i] * R[b, 1, j] + R[a, 2, i] * R[b, 2, j]
        _relative_rotvec(M, chart[J], out)
        rv[J, 0], rv[J, 1], rv[J, 2] = out[0], out[1], out[2]
    for j in range(rot_joint.shape[0]):
        theta[j] = rot_sign[j] * rv[rot_joint[j], rot_axis[j]]


@njit(cache=True, error_model="numpy", _nrt=False)
def readout_row(P, R, theta, bx, box_sign, box_k, belt_T, seat_force, seat_normals, plate_force, grip_force,
                region_body, region_offset, head_body, out):
    """The master's per-step row of read-outs (Occupant.readout_vector) from the substep data, in one call:
    head CG (3), joint angles (n_rot), box forces |k d| (Eq. A1/A2 resultant, n_box), box deformations d
    (n_box x 3), belt tensions (2), seat pan/back normal and shear (4), surface resultants (seat, plates), grip
    forces (2), region points P_b + R_b offset (n_regions x 3), head pitch atan2(-X_z, X_x)."""
    k = 0
    for c in range(3):
        out[k] = P[head_body, c]
        k += 1
    for j in range(theta.shape[0]):
        out[k] = theta[j]
        k += 1
    nbox = bx.shape[0]
    for b in range(nbox):
        s2 = 0.0
        for c in range(3):
            f = box_k[b, c] * (bx[b, c] * box_sign[c])
            s2 += f * f
        out[k] = math.sqrt(s2)
        k += 1
    for b in range(nbox):
        for c in range(3):
            out[k] = bx[b, c] * box_sign[c]
            k += 1
    for w in range(belt_T.shape[0]):
        out[k] = belt_T[w]
        k += 1
    for i in range(seat_force.shape[0]):
        normal = -(seat_force[i, 0] * seat_normals[i, 0] + seat_force[i, 1] * seat_normals[i, 1]
                   + seat_force[i, 2] * seat_normals[i, 2])
        s2 = 0.0
        for c in range(3):
            t = seat_force[i, c] + normal * seat_normals[i, c]
            s2 += t * t
        out[k] = normal
        out[k + 1] = math.sqrt(s2)
        k += 2
    for i in range(seat_force.shape[0]):
        out[k] = math.sqrt(seat_force[i, 0] ** 2 + seat_force[i, 1] ** 2 + seat_force[i, 2] ** 2)
        k += 1
    for i in range(plate_force.shape[0]):
        out[k] = math.sqrt(plate_force[i, 0] ** 2 + plate_force[i, 1] ** 2 + plate_force[i, 2] ** 2)
        k += 1
    for i in range(grip_force.shape[0]):
        out[k] = math.sqrt(grip_force[i, 0] ** 2 + grip_force[i, 1] ** 2 + grip_force[i, 2] ** 2)
        k += 1
    for i in range(region_body.shape[0]):
        b = region_body[i]
        for r in range(3):
            out[k] = P[b, r] + R[b, r, 0] * region_offset[i, 0] + R[b, r, 1] * region_offset[i, 1] \
                + R[b, r, 2] * region_offset[i, 2]
            k += 1
    out[k] = math.atan2(-R[head_body, 2, 0], R[head_body, 0, 0])


@njit(cache=True, error_model="numpy", _nrt=False)
def muscle_torques(act, f_max, v_max, inv_lopt, theta0, theta, omega, col_ptr, col_muscle, col_arm, tau, tau_static,
                   damping, work):
    """plant/muscles.py MuscleModel.substep_torques over the sparse moment arms (by column: the entries
    col_ptr[j]:col_ptr[j + 1] of col_muscle, col_arm are rotation j's muscles, in muscle order, and their moment
    arms): per muscle l~ - 1 = sum r (theta0 - theta) / l_opt, v~ = -sum r omega / v_max(a) with v_max(a) =
    v_max (0.25 + 0.75 a), Thelen's f_L, f_PE (continued linearly beyond l~ = 1.8) and f_V with its slope; out
    tau = sum_i r_ij F_i, its static part, and the damping sum_i r_ij^2 dF_i/dv. work (5, n_muscles): scratch.

    Why by column and in passes: each muscle's sums still run over its rotations in rotation order and each
    rotation's over its muscles in muscle order (the same sums, bit for bit, as muscle by muscle), but the
    loops are long, the scatter has no chain through memory, and the force-velocity pass has no calls, so the
    compiler vectorises it (half the cost of the muscle-by-muscle loop)."""
    n = act.shape[0]
    length, velocity, f_l, f_pe, dF = work[0], work[1], work[2], work[3], work[4]
    # lengths and velocities: l~ - 1 and sum r omega, each muscle's rotations in order
    for i in range(n):
        length[i] = 0.0
        velocity[i] = 0.0
    for j in range(col_ptr.shape[0] - 1):
        x = theta0[j] - theta[j]
        w = omega[j]
        for e in range(col_ptr[j], col_ptr[j + 1]):
            i = col_muscle[e]
            length[i] += col_arm[e] * x
            velocity[i] += col_arm[e] * w
    # f_L and f_PE (f_PE = 0 for l~ <= 1: exp(<= 0) - 1 <= 0, so its exp is skipped there); libm.exp: the C
    # library's exp without the compatibility wrapper numba's math.exp goes through (the same values)
    x_lin = PE_LINEAR_FROM - 1.0
    c_pe = K_PE / EPS0
    slope_lin = c_pe * math.exp(c_pe * x_lin) / PE_DEN
    for i in range(n):
        d = inv_lopt[i] * length[i]
        f_l[i] = libm.exp(d * d * (-1.0 / GAMMA))
        fpe = 0.0
        if d > 0.0:
            fpe = max(libm.exp(min(d, x_lin) * c_pe) - 1.0, 0.0) * (1.0 / PE_DEN)
            if d > x_lin:
                fpe += slope_lin * (d - x_lin)
        f_pe[i] = fpe
    # f_V and the forces: both branches of f_V are (1 + alpha v) / (1 + beta v), v = max(v~, -1): concentric
    # alpha = 1, beta = -1/A_F; eccentric alpha = C F_len, beta = C; df_V/dv = (alpha - beta) / (1 + beta v)^2
    for i in range(n):
        inv_vmax = 1.0 / (v_max[i] * (0.25 + 0.75 * act[i]))
        vt = velocity[i] * (-inv_vmax)
        v = max(vt, -1.0)
        eccentric = vt > 0.0
        alpha = C_ECC * F_LEN if eccentric else 1.0
        beta = C_ECC if eccentric else -1.0 / A_F
        num = C_ECC * (F_LEN - 1.0) if eccentric else 1.0 + 1.0 / A_F
        den = beta * v + 1.0
        fv = (alpha * v + 1.0) / den
        dfv = num / (den * den) if vt > -1.0 else 0.0
        active = (act[i] * f_max[i]) * f_l[i]
        passive = f_max[i] * f_pe[i]
        length[i] = active * fv + passive          # (the buffers reused: F, its static part, dF/dv)
        velocity[i] = active + passive
        dF[i] = active * dfv * inv_vmax
    F, F_static = length, velocity
    for j in range(col_ptr.shape[0] - 1):
        t = 0.0
        ts = 0.0
        dm = 0.0
        for e in range(col_ptr[j], col_ptr[j + 1]):
            r = col_arm[e]
            i = col_muscle[e]
            t += r * F[i]
            ts += r * F_static[i]
            dm += r * r * dF[i]
        tau[j] = t
        tau_static[j] = ts
        damping[j] = dm


@njit(cache=True, error_model="numpy", _nrt=False)
def joint_forces(R, W, axis_w, pair_prox, pair_dist, pair_ptr, pair_links, col_pair, col_axis, col_sign,
                 k_passive, neutral, rom_min, rom_max, k_stop, stop_alpha, c_passive, I_eff, h, n_muscle_cols,
                 act, f_max, v_max, inv_lopt, theta0, m_col_ptr, m_col_muscle, m_col_arm, bias,
                 theta, omega, tau, Q, tau_m, tau_m_static, C_m, m_work, work, pair_joint, joint_rotvec, reuse,
                 pair_chart, joint_chart):
    """Muscle and passive joint torques of one substep and their generalised forces, from the bodies' state.

    Columns c (rotations): a body pair col_pair[c] (proximal, distal body), an axis and a sign. The pair's
    coordinates are the rotation vector r of R_prox^T R_dist on its continuous chart (`_relative_rotvec`,
    pair_chart updated) and their rates dr/dt = J_l(r)^-1 w, w = R_prox^T (W_dist - W_prox) the relative angular
    velocity in the proximal frame (J_l the left Jacobian of SO(3)'s exponential map); theta_c = sign_c r_axis,
    omega_c = sign_c (dr/dt)_axis. Passive: linear spring about `neutral`, progressive Hunt-Crossley stops beyond
    rom_min/rom_max (plant/stops.py), damping (skeleton.py `_joint_forces_reference`); the muscles
    (muscle_torques) act on the first n_muscle_cols columns; the damping terms are taken over the substep, tau = static +
    dynamic / den, den = x / (1 - exp(-x)), x = C h / I_eff: the exact decay of a column of inertia I_eff
    (backward Euler's den = 1 + x at small x), a stop's part clipped so that it never pulls. The coordinate torques
    tau_r = sum sign_c tau_c e_axis are conjugate to r, so the pair's moment in the proximal frame is
    T = J_l(r)^-T tau_r (exact at any rotation: the power T . w equals tau_r . dr/dt). It acts equal and opposite
    on the two bodies: Q_k = a_k . (R_prox T) for every DOF k on the path between them
    (pair_links[pair_ptr[p]:pair_ptr[p + 1]]), a_k the world axis. m_work: muscle_torques' scratch; work:
    scratch of joint_work(n_pairs) rows. With reuse, the rotation vector of a pair that is segment joint
    pair_joint[p] (>= 0) is taken from joint_rotvec, which segment_readouts computed for this state with the same
    formula and chart (joint_chart: the pair's chart follows it)."""
    n_pairs = pair_prox.shape[0]
    rv = work[:n_pairs]
    wr = work[n_pairs:2 * n_pairs]
    T = work[2 * n_pairs:3 * n_pairs]
    M = work[3 * n_pairs:3 * n_pairs + 3]
    out = work[3 * n_pairs + 3]
    for p in range(n_pairs):
        a, b = pair_prox[p], pair_dist[p]
        J = pair_joint[p] if reuse else -1
        if J >= 0:
            for i in range(3):
                out[i] = joint_rotvec[J, i]
            for i in range(4):
                pair_chart[p, i] = joint_chart[J, i]
        else:
            for i in range(3):
                for j in range(3):
                    M[i, j] = R[a, 0, i] * R[b, 0, j] + R[a, 1, i] * R[b, 1, j] + R[a, 2, i] * R[b, 2, j]
            _relative_rotvec(M, pair_chart[p], out)
        d0, d1, d2 = W[b, 0] - W[a, 0], W[b, 1] - W[a, 1], W[b, 2] - W[a, 2]
        for i in range(3):
            rv[p, i] = out[i]
            T[p, i] = R[a, 0, i] * d0 + R[a, 1, i] * d1 + R[a, 2, i] * d2     # w, proximal frame
        _apply_inverse_jacobian(rv[p], T[p], False, wr[p])                      # dr/dt
    n_cols = col_pair.shape[0]
    for c in range(n_cols):
        theta[c] = col_sign[c] * rv[col_pair[c], col_axis[c]]
        omega[c] = col_sign[c] * wr[col_pair[c], col_axis[c]]
    if n_muscle_cols > 0:
        muscle_torques(act, f_max, v_max, inv_lopt, theta0, theta[:n_muscle_cols], omega[:n_muscle_cols],
                       m_col_ptr, m_col_muscle, m_col_arm, tau_m, tau_m_static, C_m, m_work)
    for c in range(n_cols):
        x = min(max(theta[c], rom_min[c]), rom_max[c]) - theta[c]
        depth = abs(x)
        stop = k_stop[c] * depth * (1.0 + STOP_PROGRESSION * depth)        # elastic stop moment, >= 0
        C_stop = stop_alpha * stop                                          # Hunt-Crossley damping
        static = -k_passive[c] * (theta[c] - neutral[c])
        C = c_passive[c] + C_stop
        dyn = -(c_passive[c] * omega[c])
        if c < n_muscle_cols:
            static += tau_m_static[c]
            dyn += tau_m[c] - tau_m_static[c]
            C += C_m[c]
        # the damping over the substep: the rate that gives a column of inertia I_eff the exact decay
        # exp(-C h / I_eff) (environment.substep_damping), where backward Euler's 1 / (1 + C h / I_eff) gives
        # the decay of a step of its own length, far from the continuous damper once C h / I_eff ~ 1
        x_damp = C * h / I_eff[c]
        den = x_damp / -math.expm1(-x_damp) if x_damp > 1e-8 else 1.0 + 0.5 * x_damp
        tau[c] = static + dyn / den
        if depth > 0.0:
            # the stop's moment m = f (1 + alpha dp/dt), dp/dt = -sign(x) omega, damping at the semi-implicit rate
            push = stop - math.copysign(1.0, x) * C_stop * omega[c] / den
            tau[c] += math.copysign(max(push, 0.0), x)
    for p in range(n_pairs):
        for i in range(3):
            T[p, i] = 0.0
    for c in range(n_cols):
        T[col_pair[c], col_axis[c]] += col_sign[c] * tau[c]
    for k in range(Q.shape[0]):
        Q[k] = bias[k]
    for p in range(n_pairs):
        _apply_inverse_jacobian(rv[p], T[p], True, out)                          # the moment, proximal frame
        a = pair_prox[p]
        t0 = R[a, 0, 0] * out[0] + R[a, 0, 1] * out[1] + R[a, 0, 2] * out[2]
        t1 = R[a, 1, 0] * out[0] + R[a, 1, 1] * out[1] + R[a, 1, 2] * out[2]
        t2 = R[a, 2, 0] * out[0] + R[a, 2, 1] * out[1] + R[a, 2, 2] * out[2]
        for e in range(pair_ptr[p], pair_ptr[p + 1]):
            b = pair_links[e] + 1
            Q[b - 1] += axis_w[b, 0] * t0 + axis_w[b, 1] * t1 + axis_w[b, 2] * t2


@njit(cache=True, error_model="numpy", _nrt=False)
def mechanical_energy(P, R, V, W, e_body, e_mass, e_inertia, g_vec,
                      pair_prox, pair_dist, col_pair, col_axis, col_sign, k_passive, neutral, rom_min, rom_max, k_stop,
                      with_muscles, m_col_ptr, m_col_muscle, m_col_arm, theta0, f_max, l_opt,
                      c_energy, g_energy, box_k, bx, belt_state, belt_slack, belt_k, belt_on,
                      theta, m_work, work, pair_chart, out):
    """plant/readouts.py Occupant.energy from the bodies' state in one call: out (8) = total, kinetic,
    gravitational, passive joints, muscles, contacts, boxes, belt (J, sled frame; the numpy formulas of
    `_energy_reference`, equal to rounding, tests/test_kernels.py).

    Kinetic: bodies e_body (mass, principal inertia in the body frame); gravitational in the apparent gravity
    (g_vec[0], 0, g_vec[2]); the passive joints' springs and stops at the columns' angles (joint_forces'
    definition on its continuous chart pair_chart, written into theta); the muscles' passive elements where with_muscles (muscles.py
    passive_energy_density, l~ from the moment arms by column); the soft contacts' tissue and stick springs'
    energies and the grips' of the last environment kernel call (part "contacts"); the boxes' springs; the belt's
    webbing and tissue spring beyond the locked length. m_work: muscle_torques' scratch; work: joint_work rows."""
    kinetic = 0.0
    gravity = 0.0
    for k in range(e_body.shape[0]):
        b = e_body[k]
        v2 = V[b, 0] * V[b, 0] + V[b, 1] * V[b, 1] + V[b, 2] * V[b, 2]
        spin = 0.0
        for i in range(3):
            w = R[b, 0, i] * W[b, 0] + R[b, 1, i] * W[b, 1] + R[b, 2, i] * W[b, 2]
            spin += e_inertia[k, i] * w * w
        kinetic += 0.5 * e_mass[k] * v2 + 0.5 * spin
        gravity -= e_mass[k] * (P[b, 0] * g_vec[0] + P[b, 2] * g_vec[2])
    # the columns' angles, as joint_forces computes them
    n_pairs = pair_prox.shape[0]
    rv = work[:n_pairs]
    M = work[3 * n_pairs:3 * n_pairs + 3]
    rel = work[3 * n_pairs + 3]
    for p in range(n_pairs):
        a, b = pair_prox[p], pair_dist[p]
        for i in range(3):
            for j in range(3):
                M[i, j] = R[a, 0, i] * R[b, 0, j] + R[a, 1, i] * R[b, 1, j] + R[a, 2, i] * R[b, 2, j]
        _relative_rotvec(M, pair_chart[p], rel)
        for i in range(3):
            rv[p, i] = rel[i]
    joints = 0.0
    for c in range(col_pair.shape[0]):
        th = col_sign[c] * rv[col_pair[c], col_axis[c]]
        theta[c] = th
        x = min(max(th, rom_min[c]), rom_max[c]) - th
        ax = abs(x)
        joints += (0.5 * k_passive[c] * (th - neutral[c]) ** 2
                   + k_stop[c] * (0.5 * ax * ax + (STOP_PROGRESSION / 3.0) * ax ** 3))
    muscles = 0.0
    if with_muscles:
        stretch = m_work[0]             # sum_j r_ij (theta_j - theta0_j), each muscle's columns in order
        for i in range(f_max.shape[0]):
            stretch[i] = 0.0
        for j in range(m_col_ptr.shape[0] - 1):
            dth = theta[j] - theta0[j]
            for e in range(m_col_ptr[j], m_col_ptr[j + 1]):
                stretch[m_col_muscle[e]] += m_col_arm[e] * dth
        c_pe = K_PE / EPS0
        x_end = PE_LINEAR_FROM - 1.0
        f_end = (math.exp(c_pe * x_end) - 1.0) / PE_DEN        # f_PE and its slope at l~ = 1.8
        df_end = c_pe * math.exp(c_pe * x_end) / PE_DEN
        for i in range(f_max.shape[0]):
            lt = 1.0 - stretch[i] / l_opt[i]
            x = min(lt, PE_LINEAR_FROM) - 1.0
            if x > 0.0:
                beyond = max(lt - PE_LINEAR_FROM, 0.0)
                density = ((math.exp(c_pe * x) - 1.0) / c_pe - x) / PE_DEN + f_end * beyond + 0.5 * df_end * beyond ** 2
                muscles += f_max[i] * l_opt[i] * density
    contacts = 0.0
    for n in range(c_energy.shape[0]):     # tissue (tapered at edges) and stick springs, environment_forces
        contacts += c_energy[n]
    for h in range(g_energy.shape[0]):     # the grips' and the rim's springs
        contacts += g_energy[h]
    boxes = 0.0
    for k in range(bx.shape[0]):
        for j in range(3):
            boxes += 0.5 * box_k[k, j] * bx[k, j] * bx[k, j]
    belt = 0.0
    for wb in range(belt_state.shape[0]):
        payout = max(belt_state[wb, 0] - belt_state[wb, 1] - belt_slack - belt_state[wb, 2], 0.0)
        if belt_on[wb]:
            belt += 0.5 * belt_k[wb] * payout * payout
    out[1], out[2], out[3], out[4], out[5], out[6], out[7] = kinetic, gravity, joints, muscles, contacts, boxes, belt
    out[0] = kinetic + gravity + joints + muscles + contacts + boxes + belt


@njit(cache=True, error_model="numpy", _nrt=False)
def clip_unit(a, out):
    """out = a clipped to [0, 1]; returns the number of non-finite entries (then out is not meaningful)."""
    bad = 0
    for i in range(a.shape[0]):
        x = a[i]
        if not math.isfinite(x):
            bad += 1
        out[i] = min(max(x, 0.0), 1.0)
    return bad


# numba's cache of these kernels, dropped when the constants they compile in changed (plant/numba_cache.py)
from . import contacts as _contacts, muscles as _muscles, stops as _stops  # noqa: E402
from .numba_cache import drop_if_stale  # noqa: E402

drop_if_stale(__file__, [_muscles.__file__, _contacts.__file__, _stops.__file__, libm.__file__], [forward_kinematics])
