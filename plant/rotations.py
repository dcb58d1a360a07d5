"""Small rotation helpers of the plant's set-up, in plain Python floats.

They replace scipy.spatial.transform.Rotation (whose import alone costs ~0.3 s, a sixth of a run) for the few
conversions the occupant's construction needs: matrix -> quaternion (pybullet orientations) and the intrinsic
Euler decomposition of a joint's target rotation into its DOF chain. Same algorithms as scipy 1.17 (the
quaternion from the largest of trace / diagonal entries, normalised; Bernardes & Viollet 2022 for the Euler
angles), so the results agree with scipy to rounding (tests/test_plant.py compares them).
The last two helpers, `chart_rotvec` and `inverse_left_jacobian`, are the numpy forms of the joint kernel's
coordinates (plant/kernels.py `_relative_rotvec`, `_apply_inverse_jacobian`), vectorised over joints.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["matrix_to_quat", "rotvec_to_quat", "quat_to_intrinsic_euler", "chart_rotvec", "inverse_left_jacobian"]

_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}


def matrix_to_quat(R) -> list[float]:
    """Unit quaternion (x, y, z, w) of a proper rotation matrix (3, 3) (orthonormal to rounding)."""
    m = np.asarray(R, dtype=np.float64)
    if m.shape != (3, 3):
        raise ValueError(f"matrix_to_quat: expected a (3, 3) matrix, got {m.shape}")
    if not (np.abs(m @ m.T - np.eye(3)).max() <= 1e-9 and np.linalg.det(m) > 0.0):
        raise ValueError(f"matrix_to_quat: not a rotation matrix: {m.tolist()}")
    m = m.tolist()
    trace = m[0][0] + m[1][1] + m[2][2]
    decision = (m[0][0], m[1][1], m[2][2], trace)
    choice = max(range(4), key=lambda i: (decision[i], -i))      # first maximum, as numpy's argmax
    q = [0.0, 0.0, 0.0, 0.0]
    if choice == 3:
        q = [m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1], 1.0 + trace]
    else:
        i = choice
        j, k = (i + 1) % 3, (i + 2) % 3
        q[i] = 1.0 - trace + 2.0 * m[i][i]
        q[j] = m[j][i] + m[i][j]
        q[k] = m[k][i] + m[i][k]
        q[3] = m[k][j] - m[j][k]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return [c / norm for c in q]


def rotvec_to_quat(r) -> list[float]:
    """Quaternion (x, y, z, w) of a rotation vector (3,) (scipy's from_rotvec, Taylor series below 1e-3 rad)."""
    x, y, z = (float(c) for c in r)
    angle = math.sqrt(x * x + y * y + z * z)
    if angle <= 1e-3:
        a2 = angle * angle
        scale = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        scale = math.sin(angle / 2.0) / angle
    return [x * scale, y * scale, z * scale, math.cos(angle / 2.0)]


def quat_to_intrinsic_euler(quat, seq: str) -> list[float]:
    """Intrinsic Euler angles (rad) of a quaternion (x, y, z, w) for a sequence of three distinct axes, e.g.
    "ZXY" (rotation = Rot(Z, a0) Rot(X, a1) Rot(Y, a2)); angles in [-pi, pi], the middle one in [-pi/2, pi/2].
    At gimbal lock (middle angle within 1e-7 rad of +-pi/2) the third angle is set to zero."""
    seq = seq.upper()
    if len(seq) != 3 or len(set(seq)) != 3 or any(c not in _AXIS_INDEX for c in seq):
        raise ValueError(f"quat_to_intrinsic_euler: expected three distinct axes of XYZ, got {seq!r}")
    i, j, k = (_AXIS_INDEX[c] for c in reversed(seq))          # intrinsic = reversed extrinsic
    sign = float((i - j) * (j - k) * (k - i) // 2)
    q = [float(c) for c in quat]
    a = q[3] - q[j]
    b = q[i] + q[k] * sign
    c = q[j] + q[3]
    d = q[k] * sign - q[i]
    eps = 1e-7
    half_sum = math.atan2(b, a)
    half_diff = math.atan2(d, c)
    angles = [0.0, 2.0 * math.atan2(float(np.hypot(c, d)), float(np.hypot(a, b))), 0.0]
    case1 = abs(angles[1]) <= eps
    case2 = abs(angles[1] - math.pi) <= eps
    # intrinsic: the first angle of the extrinsic (reversed) sequence is the third one here
    angles[0] = 2.0 * half_sum if case1 else 2.0 * half_diff
    if not (case1 or case2):
        angles[2] = half_sum - half_diff
        angles[0] = half_sum + half_diff
    angles[0] *= sign
    angles[1] -= math.pi / 2.0
    for n, x in enumerate(angles):
        if x < -math.pi:
            angles[n] = x + 2.0 * math.pi
        elif x > math.pi:
            angles[n] = x - 2.0 * math.pi
    return angles


def chart_rotvec(quat: np.ndarray, chart: np.ndarray) -> np.ndarray:
    """Rotation vectors (n, 3) of quaternions (n, 4) (x, y, z, w; any norm and sign) on continuous charts (n, 4):
    each quaternion takes the sign of the hemisphere of its chart (the unit quaternion of the last call, updated
    in place), and r = 2 atan2(|v|, w) v / |v|, so that r turns continuously through |r| = pi instead of flipping
    to -r. With identity charts this is the principal branch (|r| <= pi, the FMU's definition)."""
    q = np.asarray(quat, dtype=np.float64)
    q = np.where(((q * chart).sum(axis=1) < 0.0)[:, None], -q, q)
    v, w = q[:, :3], q[:, 3]
    vn = np.sqrt((v * v).sum(axis=1))
    chart[:] = q / np.sqrt(vn * vn + w * w)[:, None]
    return v * (2.0 * np.arctan2(vn, w) / np.maximum(vn, 1e-300))[:, None]


def inverse_left_jacobian(r: np.ndarray) -> np.ndarray:
    """J_l(r)^-1 (..., 3, 3) of rotation vectors r (..., 3), J_l the left Jacobian of SO(3)'s exponential map
    (the relative angular velocity in the proximal frame is J_l(r) dr/dt): I - [r]x / 2 + c [r]x^2 with
    c = 1/angle^2 - cot(angle/2) / (2 angle), its Taylor series below 0.05 rad (no 0/0 at zero)."""
    r = np.asarray(r, dtype=np.float64)
    angle = np.sqrt((r * r).sum(axis=-1))
    small = angle < 0.05
    a2 = angle * angle
    half = np.where(small, 1.0, 0.5 * angle)
    closed = (1.0 - half * np.cos(half) / np.sin(half)) / np.where(small, 1.0, a2)
    c = np.where(small, 1.0 / 12.0 + a2 * (1.0 / 720.0 + a2 * (1.0 / 30240.0)), closed)
    K = np.zeros(r.shape + (3,))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -r[..., 2], r[..., 1], -r[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = r[..., 2], -r[..., 1], r[..., 0]
    return np.eye(3) - 0.5 * K + c[..., None, None] * (K @ K)
