"""The compiled kernels' small geometry: cross products, body points and frames, wrenches, the log and exponential
maps of SO(3), the rotation vector on a continuous chart and the inverse left Jacobian (plant/kernels.py and the
force kernels beside it call these; inlined where they are called).

No allocation (numba's runtime off, `_nrt=False`): every out-argument is a buffer of the caller's.
"""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def body_point(P, R, V, W, b, local, point, velocity, arm):
    """World position and velocity of the point `local` (body frame, from the CoM) of body b; arm = R local."""
    for r in range(3):
        arm[r] = R[b, r, 0] * local[0] + R[b, r, 1] * local[1] + R[b, r, 2] * local[2]
        point[r] = P[b, r] + arm[r]
    w0, w1, w2 = cross(W[b, 0], W[b, 1], W[b, 2], arm[0], arm[1], arm[2])
    velocity[0], velocity[1], velocity[2] = V[b, 0] + w0, V[b, 1] + w1, V[b, 2] + w2


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def in_frame(F, x, origin, out):
    """Coordinates F^T (x - origin) of a point (or velocity) in the frame F (columns e1, e2, n)."""
    for j in range(3):
        out[j] = F[0, j] * (x[0] - origin[0]) + F[1, j] * (x[1] - origin[1]) + F[2, j] * (x[2] - origin[2])


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def add_wrench(F, N, P, b, f0, f1, f2, x0, x1, x2):
    """Force f at the world point x on body b: force and moment about the body's CoM."""
    F[b, 0] += f0
    F[b, 1] += f1
    F[b, 2] += f2
    m0, m1, m2 = cross(x0 - P[b, 0], x1 - P[b, 1], x2 - P[b, 2], f0, f1, f2)
    N[b, 0] += m0
    N[b, 1] += m1
    N[b, 2] += m2


@njit(cache=True, error_model="numpy", _nrt=False)
def rotvec(M, out):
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
def expmap(r, out, K):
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
def chart_rotvec(M, chart, out):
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
def inverse_jacobian_coefficient(angle):
    """c of the inverse left Jacobian of SO(3)'s exponential map, J_l(r)^-1 = I - [r]x / 2 + c [r]x^2:
    c = 1/angle^2 - cot(angle/2) / (2 angle) (singular only at 2 pi); its Taylor series below 0.05 rad, where the
    closed form loses digits to cancellation and is 0/0 at zero (error there below 1e-15)."""
    a2 = angle * angle
    if angle < 0.05:
        return 1.0 / 12.0 + a2 * (1.0 / 720.0 + a2 * (1.0 / 30240.0))
    half = 0.5 * angle
    return (1.0 - half * math.cos(half) / math.sin(half)) / a2


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def apply_inverse_jacobian(r, v, transpose, out):
    """out = J_l(r)^-1 v (transpose False: the coordinate rates of a relative angular velocity v in the proximal
    frame) or J_l(r)^-T v (True: the moment, proximal frame, of the coordinate torques v: conjugate to the rates).
    J_l^-1 = I - [r]x / 2 + c [r]x^2; its transpose flips the sign of the skew term."""
    angle = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    c = inverse_jacobian_coefficient(angle)
    h = 0.5 if transpose else -0.5
    u0, u1, u2 = cross(r[0], r[1], r[2], v[0], v[1], v[2])
    w0, w1, w2 = cross(r[0], r[1], r[2], u0, u1, u2)
    out[0] = v[0] + h * u0 + c * w0
    out[1] = v[1] + h * u1 + c * w1
    out[2] = v[2] + h * u2 + c * w2
