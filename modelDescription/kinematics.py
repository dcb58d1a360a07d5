"""Joint angles from three nodes per body part, and reaction forces from box deformations.

This is the project's Python definition of the paper's joint-angle computation (Methods,
"Definition of Joints and Calculation Method for Joint Angles", steps 1-5) and of the
box-force estimate (Appendix, Eq. A1/A2). The plant uses it so that plant and FMU speak the
same language, and the tests use it as the oracle for the FMU's `nodes` and `box` modes.

Conventions (docs/design.md, "Node convention"):

* ``nodes`` arrays have shape ``(..., n_bodies, 3, 3)`` = (body part, node k = 1..3, xyz),
  bodies in ``bodies.csv`` order (17 parts).
* Frame of a body (step 2): origin node 1, X1 = n2 - n1, Y1 = n3 - n1, X = X1/|X1|,
  Z = X1 x Y1 / |X1 x Y1|, Y = Z x X. Its rotation matrix has columns X, Y, Z (global coords).
* Joint rotation: R_rel = R_prox^T R_dist; its rotation vector (axis * angle, angle in [0, pi])
  is expressed in the proximal frame (step 5). Rotation j = sign_j * component axis_j.

Everything is vectorised over leading dimensions; no Python loop over joints or bodies runs
in the hot path (index arrays are precomputed once per table, see `JointAngleMap`).
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from modelDescription.tables import NODES_PER_BODY, Tables, default_tables

__all__ = [
    "DegenerateNodesError",
    "JointAngleMap",
    "body_frames",
    "rotation_vector",
    "rotation_matrix",
    "joint_angles_from_nodes",
    "nodes_from_frames",
    "box_resultant_forces",
]

# Nodes closer than this (relative to the size of their coordinates, i.e. a few thousand ulps)
# cannot define a direction.
COINCIDENCE_TOLERANCE = 1e-12
# |X1 x Y1| / (|X1| |Y1|) = sin of the angle between the two node vectors; below this the plane
# of the three nodes, hence Z, is not defined to better than ~1e-7 rad of a double's precision.
COLLINEARITY_TOLERANCE = 1e-9
# Below this angle theta/sin(theta) is evaluated by its Taylor series (0/0 at theta = 0).
SMALL_ANGLE = 1e-4


class DegenerateNodesError(ValueError):
    """Nodes of a body part do not define a frame (coincident, collinear, or not finite)."""


# --------------------------------------------------------------------------------------------
# Frames (steps 1-2)
# --------------------------------------------------------------------------------------------

def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """a x b over the last axis (np.cross's axis handling costs more than the arithmetic here)."""
    return a[..., [1, 2, 0]] * b[..., [2, 0, 1]] - a[..., [2, 0, 1]] * b[..., [1, 2, 0]]


def _norm(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.sqrt((a * a).sum(axis=-1))


def _sample_label(index: tuple[int, ...]) -> str:
    return f" (sample {index})" if index else ""


def _raise_degenerate(nodes: NDArray[np.float64], body_names: tuple[str, ...]) -> None:
    """Diagnose degenerate nodes (slow path, only after the fast check found a problem): raise
    DegenerateNodesError naming the first body part whose nodes define no frame, and the nodes."""
    finite = np.isfinite(nodes).all(axis=-1)                           # (..., n_bodies, 3)
    if not finite.all():
        where = tuple(int(i) for i in np.argwhere(~finite)[0])
        *sample, body, node = where
        raise DegenerateNodesError(
            f"body part '{body_names[body]}': node {node + 1} (node.{body_names[body]}.{node + 1}.x|y|z) "
            f"has a non-finite coordinate {nodes[tuple(where)].tolist()}{_sample_label(tuple(sample))}")

    n1, n2, n3 = nodes[..., 0, :], nodes[..., 1, :], nodes[..., 2, :]
    scale = 1.0 + np.abs(nodes).max(axis=(-2, -1))                    # (..., n_bodies)
    for (a, b), pa, pb in (((1, 2), n1, n2), ((1, 3), n1, n3), ((2, 3), n2, n3)):
        coincide = _norm(pb - pa) <= COINCIDENCE_TOLERANCE * scale
        if coincide.any():
            *sample, body = (int(i) for i in np.argwhere(coincide)[0])
            raise DegenerateNodesError(
                f"body part '{body_names[body]}': nodes {a} and {b} coincide "
                f"(node.{body_names[body]}.{a} = {nodes[(*sample, body, a - 1)].tolist()}, "
                f"node.{body_names[body]}.{b} = {nodes[(*sample, body, b - 1)].tolist()})"
                f"{_sample_label(tuple(sample))}")

    x1, y1 = n2 - n1, n3 - n1
    sine = _norm(_cross(x1, y1)) / (_norm(x1) * _norm(y1))
    collinear = sine <= COLLINEARITY_TOLERANCE
    if collinear.any():
        *sample, body = (int(i) for i in np.argwhere(collinear)[0])
        raise DegenerateNodesError(
            f"body part '{body_names[body]}': nodes 1, 2 and 3 are collinear "
            f"(sin of the angle between node2-node1 and node3-node1 = {sine[(*sample, body)]:.3g}; "
            f"node.{body_names[body]}.1..3 = {nodes[(*sample, body)].tolist()})"
            f"{_sample_label(tuple(sample))}")


def body_frames(nodes: ArrayLike, body_names: tuple[str, ...] | list[str] | None = None) -> NDArray[np.float64]:
    """Rotation matrices (..., n_bodies, 3, 3) with columns X, Y, Z of each body's frame.

    `nodes` has shape (..., n_bodies, 3, 3) = (body, node k, xyz). `body_names` is only used in
    error messages; it defaults to the bodies of `bodies.csv` when there are 17 bodies.
    Raises DegenerateNodesError naming the body part and nodes if a frame is undefined.
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    if nodes.ndim < 3 or nodes.shape[-2:] != (NODES_PER_BODY, 3):
        raise ValueError(f"nodes must have shape (..., n_bodies, 3, 3), got {nodes.shape}")
    n_bodies = nodes.shape[-3]
    if body_names is None:
        default = default_tables().bodies
        body_names = default if len(default) == n_bodies else tuple(f"body{b + 1}" for b in range(n_bodies))
    body_names = tuple(body_names)
    if not np.isfinite(nodes).all():
        _raise_degenerate(nodes, body_names)

    n1, n2, n3 = nodes[..., 0, :], nodes[..., 1, :], nodes[..., 2, :]
    x1, y1 = n2 - n1, n3 - n1
    z1 = _cross(x1, y1)
    len_x1, len_y1, len_z1 = _norm(x1), _norm(y1), _norm(z1)
    coincidence = COINCIDENCE_TOLERANCE * (1.0 + np.abs(nodes).max(axis=(-2, -1)))
    degenerate = ((len_x1 <= coincidence) | (len_y1 <= coincidence) | (_norm(n3 - n2) <= coincidence)
                  | (len_z1 <= COLLINEARITY_TOLERANCE * len_x1 * len_y1))
    if degenerate.any():
        _raise_degenerate(nodes, body_names)

    frames = np.empty(nodes.shape)
    x = frames[..., :, 0]
    z = frames[..., :, 2]
    np.divide(x1, len_x1[..., None], out=x)
    np.divide(z1, len_z1[..., None], out=z)
    frames[..., :, 1] = _cross(z, x)       # unit by construction (z is orthogonal to x)
    return frames                          # columns X, Y, Z


def nodes_from_frames(origins: ArrayLike, frames: ArrayLike, spacing: ArrayLike = 0.1) -> NDArray[np.float64]:
    """Three nodes per body from a pose: the inverse of `body_frames`.

    origins: (..., n_bodies, 3) positions of node 1; frames: (..., n_bodies, 3, 3) rotation
    matrices with columns X, Y, Z; spacing: distance (m) of nodes 2 and 3 from node 1, a scalar
    or broadcastable to (..., n_bodies). Node 2 = origin + spacing*X, node 3 = origin + spacing*Y,
    so that `body_frames(nodes_from_frames(o, F))` returns F (to rounding).
    """
    origins = np.asarray(origins, dtype=np.float64)
    frames = np.asarray(frames, dtype=np.float64)
    spacing = np.asarray(spacing, dtype=np.float64)[..., None]
    n1 = origins
    n2 = origins + spacing * frames[..., :, 0]
    n3 = origins + spacing * frames[..., :, 1]
    n1, n2, n3 = np.broadcast_arrays(n1, n2, n3)
    return np.stack((n1, n2, n3), axis=-2)


# --------------------------------------------------------------------------------------------
# Rotation vectors (step 4)
# --------------------------------------------------------------------------------------------

def rotation_vector(R: ArrayLike) -> NDArray[np.float64]:
    """Cartesian rotation vector (axis * angle, angle in [0, pi]) of rotation matrices (..., 3, 3).

    Two regimes, both accurate to a few ulps for orthonormal input:
    * angle < pi/2: from the antisymmetric part v = 2 sin(angle) n, scaled by angle/sin(angle)
      (Taylor series for tiny angles, so the identity maps to exactly 0);
    * angle >= pi/2: the antisymmetric part vanishes near pi and loses the axis, so the axis
      comes from the symmetric part (R + R^T)/2 - cos(angle) I = (1 - cos) n n^T (its column
      of largest diagonal), its sign from v. At exactly pi (v = 0) the sign is the one with the
      largest component of n positive: +pi n and -pi n are the same rotation.
    The angle itself is atan2(sin, cos), well conditioned everywhere.
    Works on the nine matrix entries as flat columns: the arrays are small (16 joints per pose),
    so the number of numpy calls, not the arithmetic, sets the cost.
    """
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R must have shape (..., 3, 3), got {R.shape}")
    lead = R.shape[:-2]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R.reshape(-1, 9).T
    vx, vy, vz = r21 - r12, r02 - r20, r10 - r01                         # 2 sin(angle) n
    cos = 0.5 * (r00 + r11 + r22 - 1.0)
    sin = 0.5 * np.sqrt(vx * vx + vy * vy + vz * vz)
    angle = np.arctan2(sin, cos)
    out = np.empty((len(cos), 3))

    # Regime 1: angle / sin(angle); 1 + a^2/6 + 7a^4/360 has error < 1e-27 for a < 1e-4.
    # (sin is only 0 at angle 0, handled by the series, or at pi, handled by regime 2.)
    a2 = angle * angle
    ratio = np.where(angle < SMALL_ANGLE, 1.0 + a2 / 6.0 + 7.0 * a2 * a2 / 360.0,
                     angle / np.where(sin > 0.0, sin, 1.0))
    half_ratio = 0.5 * ratio
    out[:, 0], out[:, 1], out[:, 2] = half_ratio * vx, half_ratio * vy, half_ratio * vz

    large = cos <= 0.0
    if large.any():
        # Regime 2, only where needed: axis from the symmetric part S = (R + R^T)/2 - cos I.
        c = cos[large]
        sym = np.empty((len(c), 3, 3))
        sym[:, 0, 0], sym[:, 1, 1], sym[:, 2, 2] = r00[large] - c, r11[large] - c, r22[large] - c
        sym[:, 0, 1] = sym[:, 1, 0] = 0.5 * (r01[large] + r10[large])
        sym[:, 0, 2] = sym[:, 2, 0] = 0.5 * (r02[large] + r20[large])
        sym[:, 1, 2] = sym[:, 2, 1] = 0.5 * (r12[large] + r21[large])
        diag = np.stack((sym[:, 0, 0], sym[:, 1, 1], sym[:, 2, 2]), axis=-1)   # (1 - cos) n_k^2
        k = np.argmax(diag, axis=-1)
        rows = np.arange(len(c))
        column = sym[rows, :, k]                                              # (1 - cos) n_k n
        axis = column / np.sqrt(np.maximum(diag[rows, k] * (1.0 - c), np.finfo(float).tiny))[:, None]
        v = np.stack((vx[large], vy[large], vz[large]), axis=-1)
        flip = np.einsum("ij,ij->i", axis, v) < 0.0
        axis[flip] = -axis[flip]
        out[large] = angle[large][:, None] * axis
    return out.reshape(lead + (3,))


def rotation_matrix(rotvec: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) (Rodrigues' formula).

    A helper to build poses in the plant and tests; `rotation_vector` is its inverse for
    angles in [0, pi).
    """
    rotvec = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(rotvec, axis=-1)
    a2 = angle * angle
    with np.errstate(divide="ignore", invalid="ignore"):
        # sin(a)/a and (1 - cos(a))/a^2, by series near 0 to avoid 0/0 and cancellation.
        sinc = np.where(angle < SMALL_ANGLE, 1.0 - a2 / 6.0 + a2 * a2 / 120.0, np.sin(angle) / angle)
        cosc = np.where(angle < SMALL_ANGLE, 0.5 - a2 / 24.0 + a2 * a2 / 720.0,
                        2.0 * np.sin(0.5 * angle) ** 2 / a2)
    x, y, z = rotvec[..., 0], rotvec[..., 1], rotvec[..., 2]
    zero = np.zeros_like(x)
    K = np.stack((np.stack((zero, -z, y), -1),
                  np.stack((z, zero, -x), -1),
                  np.stack((-y, x, zero), -1)), -2)
    return np.eye(3) + sinc[..., None, None] * K + cosc[..., None, None] * (K @ K)


# --------------------------------------------------------------------------------------------
# Joint angles (steps 3-5)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class JointAngleMap:
    """Precomputed index arrays turning body frames into the 36 rotations of `joints.csv`.

    The 16 anatomical joints (proximal/distal body pairs) are evaluated once each; every
    rotation then picks one component of its joint's rotation vector and multiplies it by its
    sign. Build with `JointAngleMap.from_tables(tables)`; call `angles(nodes)`.
    """

    body_names: tuple[str, ...]
    proximal: NDArray[np.intp]        # (n_joints,) body index of each joint's proximal part
    distal: NDArray[np.intp]          # (n_joints,) body index of each joint's distal part
    joint_of_rotation: NDArray[np.intp]  # (n_rotations,) which joint each rotation belongs to
    axis: NDArray[np.intp]            # (n_rotations,) default component 0/1/2 = x/y/z
    sign: NDArray[np.float64]         # (n_rotations,) default sign +-1

    @classmethod
    def from_tables(cls, tables: Tables) -> JointAngleMap:
        body_index = {name: b for b, name in enumerate(tables.bodies)}
        pairs = list(zip(tables.joints["proximal"], tables.joints["distal"]))
        for j, (prox, dist) in enumerate(pairs):
            for part in (prox, dist):
                if part not in body_index:
                    raise ValueError(f"joints.csv rotation {tables.joint_names[j]}: unknown body part '{part}'")
        unique_pairs = list(dict.fromkeys(pairs))          # first-appearance order
        pair_index = {pair: i for i, pair in enumerate(unique_pairs)}
        return cls(
            body_names=tuple(tables.bodies),
            proximal=np.array([body_index[p] for p, _ in unique_pairs], dtype=np.intp),
            distal=np.array([body_index[d] for _, d in unique_pairs], dtype=np.intp),
            joint_of_rotation=np.array([pair_index[p] for p in pairs], dtype=np.intp),
            axis=tables.joint_axis_index.astype(np.intp),
            sign=tables.joint_sign.astype(np.float64),
        )

    def joint_rotation_vectors(self, frames: NDArray[np.float64]) -> NDArray[np.float64]:
        """(..., n_joints, 3) rotation vectors of R_prox^T R_dist, in the proximal frame."""
        r_prox = frames[..., self.proximal, :, :]
        r_dist = frames[..., self.distal, :, :]
        return rotation_vector(np.swapaxes(r_prox, -1, -2) @ r_dist)

    def angles_from_frames(self, frames: ArrayLike, axis: ArrayLike | None = None,
                           sign: ArrayLike | None = None) -> NDArray[np.float64]:
        frames = np.asarray(frames, dtype=np.float64)
        axis_idx = self.axis if axis is None else _checked_axis(axis, len(self.axis))
        sign_val = self.sign if sign is None else _checked_sign(sign, len(self.sign))
        vectors = self.joint_rotation_vectors(frames)                  # (..., n_joints, 3)
        return sign_val * vectors[..., self.joint_of_rotation, axis_idx]

    def angles(self, nodes: ArrayLike, axis: ArrayLike | None = None,
               sign: ArrayLike | None = None) -> NDArray[np.float64]:
        return self.angles_from_frames(body_frames(nodes, self.body_names), axis, sign)


def _checked_axis(axis: ArrayLike, n: int) -> NDArray[np.intp]:
    axis = np.asarray(axis)
    if axis.shape != (n,) or not ((axis == 0) | (axis == 1) | (axis == 2)).all():
        raise ValueError(f"axis must be {n} integers in {{0, 1, 2}} (x, y, z), got {axis.tolist()}")
    return axis.astype(np.intp)


def _checked_sign(sign: ArrayLike, n: int) -> NDArray[np.float64]:
    sign = np.asarray(sign, dtype=np.float64)
    if sign.shape != (n,) or not (np.abs(sign) == 1.0).all():
        raise ValueError(f"sign must be {n} values of +1 or -1, got {sign.tolist()}")
    return sign


# One map per Tables object (Tables holds DataFrames, so it is not hashable: key by identity,
# guarded by a weak reference so a recycled id never returns a stale map).
_MAPS: dict[int, tuple[weakref.ref, JointAngleMap]] = {}


def _joint_angle_map(tables: Tables) -> JointAngleMap:
    entry = _MAPS.get(id(tables))
    if entry is not None and entry[0]() is tables:
        return entry[1]
    joint_map = JointAngleMap.from_tables(tables)
    _MAPS[id(tables)] = (weakref.ref(tables), joint_map)
    return joint_map


def joint_angles_from_nodes(nodes: ArrayLike, tables: Tables | None = None, axis: ArrayLike | None = None,
                            sign: ArrayLike | None = None) -> NDArray[np.float64]:
    """The 36 joint rotations (..., 36) in rad from nodes (..., 17, 3, 3).

    `axis` (36 ints 0/1/2) and `sign` (36 values +-1) override the `joints.csv` columns, like the
    FMU parameters `joint.<name>.axis` / `joint.<name>.sign`.
    """
    tables = default_tables() if tables is None else tables
    return _joint_angle_map(tables).angles(nodes, axis, sign)


# --------------------------------------------------------------------------------------------
# Reaction forces from box deformations (Appendix, Eq. A1/A2)
# --------------------------------------------------------------------------------------------

def box_resultant_forces(deformations: ArrayLike, E: ArrayLike, A: ArrayLike, l: ArrayLike) -> NDArray[np.float64]:
    """Resultant reaction forces (..., n_contacts) in N from box deformations (..., n_contacts, 3).

    deformations[..., h, :] = (axial dl, shear dx1, shear dx2) in m. E (Pa), A (m^2), l (m) are
    scalars or per-contact arrays. F = E*A/l*dl (Eq. A1), Q_k = E*A/(2l)*dx_k (Eq. A2, Poisson's
    ratio 0), resultant = sqrt(F^2 + Q_1^2 + Q_2^2). The resultant is a magnitude: a box in
    tension (dl < 0) also gives a positive force, as in the paper's estimate.
    """
    d = np.asarray(deformations, dtype=np.float64)
    if d.shape[-1] != 3:
        raise ValueError(f"deformations must have shape (..., n_contacts, 3), got {d.shape}")
    E, A, l = (np.asarray(x, dtype=np.float64) for x in (E, A, l))
    axial = E * A / l * d[..., 0]                 # Eq. A1
    shear_stiffness = E * A / (2.0 * l)           # Eq. A2
    shear_1 = shear_stiffness * d[..., 1]
    shear_2 = shear_stiffness * d[..., 2]
    return np.sqrt(axial * axial + shear_1 * shear_1 + shear_2 * shear_2)
