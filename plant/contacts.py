"""Soft tissue contacts and hand grips, evaluated by the plant itself each substep (no pybullet contacts).

Every contact is a sphere of the occupant (ischial tuberosities, sacrum, back, thighs, heels, balls of the
feet, palms) against one flat surface of the rig (seat pan, seat back, a foot plate, a wheel plate):
* normal: a spring with Hunt-Crossley damping on the penetration, F_n = f(d) + min(alpha f(d), c) d', never
  pulling (F_n >= 0) (Hunt KH, Crossley FRE (1975) "Coefficient of restitution interpreted as damping in
  vibroimpact", J. Appl. Mech. 42(2):440-445; Marhefka DW, Orin DE (1999) "A compliant contact model with
  nonlinear damping for simulation of robotic systems", IEEE Trans. Syst. Man Cybern. A 29(6):566-572): the
  damping grows with the elastic force from zero at first touch, so the force is continuous in the
  penetration (a Kelvin-Voigt contact, f + c d', starts with its whole damping force c d' the moment it
  touches). The spring is soft tissue's exponential law (`tissue_force`: stiffness k_n + f / d_0, growing with
  the load) where a stiffening length d_0 > 0 is given and linear, f = k_n d, where d_0 = 0. Each contact's
  alpha = c / F_ref makes its damping rise to a Kelvin-Voigt damping c at its reference load F_ref and stay
  there at higher loads (plant/environment.py: the explicit contact's stable damping bounds it);
* tangential: a stick spring from an anchor on the surface, F_t = -k_t (x - anchor) - c_t v, with
  Coulomb's limit |F_t| <= mu F_n: beyond it the anchor slides so that the spring carries exactly mu F_n
  (stick-slip friction without a velocity regularisation, so a body at rest does not creep);
* at the surface's edges the support fades: the tissue spring's potential is s E(d), with s = 1 inside the
  extent less half a radius and s falling smoothly (1 - 3 t^2 + 2 t^3 over one radius, `edge_support`) to 0
  half a radius beyond it, so the force is continuous where a sphere slides over an edge; the potential's
  tangential gradient, -E ds/dx at the sphere's centre, keeps the tapered spring conservative;
* a contact beyond the band, or whose penetration is <= 0, carries nothing and forgets its anchor.
A grip holds a hand to its wheel plate: a spring-damper from the grip point to an anchor on the plate
whose pulling and shear force (the resultant of tension and shear; pushing is carried by the palm's
contact) is limited to the grip limit; beyond it the anchor slides (the hand slides or lets go). A grip
limit of 0 is no grip: contact and friction only (the cadaver).

Surfaces translate (the box plates move on their prismatic DOFs) but do not rotate. All arrays are
vectorised over contacts. The forces are explicit: the stiffnesses are chosen (docs/plant.md) so that
omega h < 1 for the lightest body at the 1 ms substep.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Surface:
    name: str
    frame: np.ndarray          # (3, 3) columns (e1, e2, n), n the outward normal (towards the occupant)
    extent: np.ndarray         # (2, 2) [[e1 min, e1 max], [e2 min, e2 max]] about the surface origin (m)


def _tissue_terms(k0, d0, d) -> tuple[np.ndarray, ...]:
    """k0, d as arrays; where the law is exponential (d0 > 0); d0 there (1 elsewhere); d / d0, capped."""
    k0, d0, d = np.broadcast_arrays(*(np.asarray(a, float) for a in (k0, d0, d)))
    exponential = d0 > 0.0
    length = np.where(exponential, d0, 1.0)
    return k0, d, exponential, length, np.minimum(d / length, TISSUE_EXPONENT_CAP)


def tissue_force(k0: np.ndarray, d0: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Elastic force of soft tissue compressed by d >= 0: Fung's exponential law, whose stiffness grows linearly
    with the force, df/dd = k0 + f / d0 (Fung YC (1967) "Elasticity of soft tissues in simple elongation", Am J
    Physiol 213:1532-1544), so f = k0 d0 (exp(d / d0) - 1); linear, f = k0 d, where d0 = 0."""
    k0, d, exponential, length, x = _tissue_terms(k0, d0, d)
    return np.where(exponential, k0 * length * np.expm1(x), k0 * d)


def tissue_energy(k0: np.ndarray, d0: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Elastic energy of `tissue_force` compressed by d >= 0 (its integral from 0 to d)."""
    k0, d, exponential, length, x = _tissue_terms(k0, d0, d)
    return np.where(exponential, k0 * length * length * (np.expm1(x) - x), 0.5 * k0 * d * d)


def tissue_compression(k0: float, d0: float, force: float) -> float:
    """The compression at which `tissue_force` carries `force` (its inverse)."""
    return d0 * math.log1p(force / (k0 * d0)) if d0 > 0.0 else force / k0


def edge_support(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, width: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The surface's support s (n,) at in-plane coordinates x (n, 2) of extents lo, hi (n, 2), and its gradient
    ds/dx (n, 2): 1 inside the extent shrunk by width / 2, falling as 1 - 3 t^2 + 2 t^3 with t the distance
    beyond that (corners rounded) over `width` (n,), 0 beyond: C1 and with no jump at an edge."""
    w = np.asarray(width, float)
    inner_lo, inner_hi = lo + 0.5 * w[:, None], hi - 0.5 * w[:, None]
    e = np.maximum(np.maximum(inner_lo - x, x - inner_hi), 0.0)
    direction = np.where(x > inner_hi, 1.0, -1.0)
    dist = np.sqrt((e * e).sum(axis=1))
    t = dist / w
    support = np.where(t < 1.0, 1.0 - t * t * (3.0 - 2.0 * t), 0.0)
    slope = np.where(t < 1.0, -6.0 * t * (1.0 - t), 0.0) / w               # ds/d(dist)
    gradient = (slope / np.where(dist > 0.0, dist, 1.0))[:, None] * e * direction
    return support, gradient


# exp(50) ~ 5e21: a compression of 50 stiffening lengths is far beyond any tissue; the cap only keeps a diverged
# state finite so that the master reports it instead of overflowing
TISSUE_EXPONENT_CAP = 50.0


class SoftContacts:
    """Sphere-on-plane soft contacts with stick-slip friction (see the module docstring)."""

    def __init__(self, surfaces: list[Surface], surface_of: np.ndarray, radius: np.ndarray, k_n: np.ndarray,
                 alpha: np.ndarray, c_n: np.ndarray, k_t: np.ndarray, c_t: np.ndarray, mu: np.ndarray,
                 d0: np.ndarray | float = 0.0) -> None:
        self.surfaces = surfaces
        self.surface_of = np.asarray(surface_of, dtype=int)
        n = len(self.surface_of)
        # alpha: Hunt-Crossley damping (s/m) of the normal force, up to the Kelvin-Voigt damping c_n (N s/m)
        self.radius, self.k_n, self.alpha, self.c_n = (np.broadcast_to(np.asarray(a, float), (n,)).copy()
                                                       for a in (radius, k_n, alpha, c_n))
        self.k_t, self.c_t = (np.broadcast_to(np.asarray(a, float), (n,)).copy() for a in (k_t, c_t))
        self.d0 = np.broadcast_to(np.asarray(d0, float), (n,)).copy()      # stiffening length (0: linear)
        # friction coefficient per contact, isotropic (n,) or per tangent direction (n, 2): a wheel rim carries
        # the in-plane radial direction by its shape and slides only along its own axis
        self.mu = np.broadcast_to(np.asarray(mu, float).reshape(n, -1), (n, 2)).copy()
        self._F = np.stack([s.frame for s in surfaces])[self.surface_of]           # (n, 3, 3)
        ext = np.stack([s.extent for s in surfaces])[self.surface_of]               # (n, 2, 2)
        self._lo, self._hi = ext[:, :, 0], ext[:, :, 1]
        self.anchor = np.zeros((n, 2))          # tangential anchor (surface coordinates e1, e2)
        self.stuck = np.zeros(n, dtype=bool)    # anchor valid
        self.normal_force = np.zeros(n)
        self.penetration = np.zeros(n)
        self.energy = np.zeros(n)               # elastic energy: tissue (tapered) and stick springs
        self.edge_force = np.zeros((n, 3))      # the tapered potential's tangential force, at the centres

    def forces(self, centre: np.ndarray, velocity: np.ndarray, surface_origin: np.ndarray,
               surface_velocity: np.ndarray, angular_velocity: np.ndarray | None = None,
               h: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Forces (n, 3, world) on the occupant's spheres and their points of application (n, 3) for sphere
        centres/velocities (n, 3) and surface origins/velocities (n_surfaces, 3), and the spheres' angular
        velocities (n, 3; None: not rolling) over a substep h. Updates the anchors. The part `edge_force` of each
        force acts at the sphere's centre, the rest at the point."""
        s = self.surface_of
        F = self._F
        rel = centre - surface_origin[s]
        xi = np.einsum("nij,ni->nj", F, rel)                                     # (e1, e2, n) coordinates
        vel = np.einsum("nij,ni->nj", F, velocity - surface_velocity[s])
        d = self.radius - xi[:, 2]
        support, gradient = edge_support(xi[:, :2], self._lo, self._hi, self.radius)
        active = (support > 0.0) & (d > 0.0)
        depth = np.where(active, d, 0.0)
        elastic = tissue_force(self.k_n, self.d0, depth)
        tissue = tissue_energy(self.k_n, self.d0, depth)
        damping = np.minimum(self.alpha * elastic, self.c_n)
        fn = np.where(active, np.maximum(support * (elastic - damping * vel[:, 2]), 0.0), 0.0)
        # stick-slip tangential force; the patch's material point moves with the centre and by w x (-r n) as the
        # sphere rolls, so the anchor of a stuck contact moves back by the rolling part (the spring's energy then
        # changes by the work of the friction force at the patch)
        roll = np.zeros((len(d), 2))
        if angular_velocity is not None:
            rolling = np.cross(angular_velocity, -self.radius[:, None] * F[:, :, 2])
            roll = np.einsum("nij,ni->nj", F[:, :, :2], rolling)
        self.anchor[self.stuck & active] -= h * roll[self.stuck & active]
        self.stuck &= active
        new = active & ~self.stuck
        self.anchor[new] = xi[new, :2]
        self.stuck |= active
        ft = -self.k_t[:, None] * (xi[:, :2] - self.anchor) - self.c_t[:, None] * (vel[:, :2] + roll)
        cap = self.mu * fn[:, None]                        # (n, 2) per direction (Coulomb, elliptic for mu_1 != mu_2)
        pressed = fn > 0.0
        safe = np.where(pressed[:, None], cap, 1.0)
        ratio = np.where(pressed, np.sqrt(((ft / safe) ** 2).sum(axis=1)), np.inf)
        slip = active & (ratio > 1.0)
        if slip.any():
            ft[slip] /= ratio[slip, None]
            # the anchor slides so that the (elastic) spring alone carries the capped force
            spring = -self.k_t[slip, None] * (xi[slip, :2] - self.anchor[slip])
            sratio = np.sqrt(((spring / safe[slip]) ** 2).sum(axis=1))
            over = sratio > 1.0
            idx = np.flatnonzero(slip)[over]
            if len(idx):
                self.anchor[idx] = xi[idx, :2] + spring[over] / sratio[over, None] / self.k_t[idx, None]
        ft[~active] = 0.0
        stretch = np.where(active[:, None], xi[:, :2] - self.anchor, 0.0)
        self.energy = np.where(active, support * tissue, 0.0) + 0.5 * self.k_t * (stretch * stretch).sum(axis=1)
        self.normal_force = fn
        self.penetration = depth
        edge = np.where(active[:, None], -tissue[:, None] * gradient, 0.0)        # -E ds/dxi, surface coordinates
        self.edge_force = np.einsum("nij,nj->ni", F[:, :, :2], edge)
        local = np.concatenate((ft, fn[:, None]), axis=1)
        force = np.einsum("nij,nj->ni", F, local) + self.edge_force
        point = centre - self.radius[:, None] * F[:, :, 2]
        return force, point

    def elastic_energy(self) -> float:
        """Energy stored in the normal tissue springs and the tangential stick springs (last evaluation)."""
        return float(self.energy.sum())


def _rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (n, 3) of rotation matrices (n, 3, 3) (the log map; angles below pi)."""
    cos = np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) * 0.5, -1.0, 1.0)
    angle = np.arccos(cos)
    v = np.stack((R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]), axis=1)
    s = np.sin(angle)
    f = np.where(s > 1e-9, angle / np.maximum(2.0 * s, 1e-300), 0.5)
    return v * f[:, None]


def _expmap(r: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of rotation vectors (n, 3) (Rodrigues)."""
    angle = np.sqrt((r * r).sum(axis=1))
    k = r / np.maximum(angle, 1e-300)[:, None]
    K = np.zeros((len(r), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3)[None] + s * K + (1.0 - c) * (K @ K)


class Grips:
    """Hand grips: capped spring-dampers from each hand's grip point to an anchor on its plate, and the rim's
    resistance to the hand's rotation (the paper constrains the rotations at the contact surfaces, Appendix).

    The rotational part is a torsional spring-damper to the hand's orientation at the anchor, limited to
    (grip force limit + palm contact force) x PALM_LEVER: a hand holds a moment on the rim by its grip and by
    pressing its palm (width ~2 x PALM_LEVER) on it; beyond that the hand rolls on the rim."""

    def __init__(self, frames: np.ndarray, limit: np.ndarray, stiffness: float, damping: float,
                 rot_stiffness: float = 0.0, rot_damping: float = 0.0, lever: float = 0.0) -> None:
        self.frames = np.asarray(frames, float)           # (n, 3, 3) plate frames (e1, e2, n)
        self.limit = np.asarray(limit, float)              # (n,) N; 0 = no grip
        self.k, self.c = float(stiffness), float(damping)
        self.k_rot, self.c_rot, self.lever = float(rot_stiffness), float(rot_damping), float(lever)
        self.anchor = np.zeros((len(self.limit), 3))       # plate coordinates
        self.anchor_R = np.tile(np.eye(3), (len(self.limit), 1, 1))   # hand orientation held by the rim (world)
        self.held = self.limit > 0.0
        self.force = np.zeros((len(self.limit), 3))
        self.torque = np.zeros((len(self.limit), 3))
        self.energy = np.zeros(len(self.limit))            # elastic energy of each grip's and rim's spring

    def torques(self, R_hand: np.ndarray, omega: np.ndarray, palm_force: np.ndarray) -> np.ndarray:
        """Torque (n, 3, world) of the rim on each hand: spring to the held orientation, capped."""
        if self.k_rot <= 0.0:
            return self.torque
        cap = (self.limit + palm_force) * self.lever
        phi = _rotvec(R_hand @ np.transpose(self.anchor_R, (0, 2, 1)))     # world rotation vector from anchor
        tau = -self.k_rot * phi - self.c_rot * omega
        mag = np.sqrt((tau * tau).sum(axis=1))
        over = mag > cap
        kept = np.ones(len(cap))
        if over.any():
            tau[over] *= (cap[over] / np.maximum(mag[over], 1e-300))[:, None]
            # the held orientation rolls with the hand so that the spring alone carries the cap
            spring = self.k_rot * np.sqrt((phi[over] ** 2).sum(axis=1))
            frac = np.where(spring > cap[over], 1.0 - cap[over] / np.maximum(spring, 1e-300), 0.0)
            self.anchor_R[over] = _expmap(phi[over] * frac[:, None]) @ self.anchor_R[over]
            kept[over] = 1.0 - frac
        self.energy = self.energy + 0.5 * self.k_rot * kept * kept * (phi * phi).sum(axis=1)
        self.torque = tau
        return tau

    def attach(self, point: np.ndarray, plate_origin: np.ndarray, R_hand: np.ndarray | None = None) -> None:
        """Anchor each grip where its hand is now (plate coordinates), holding its current orientation."""
        self.anchor = np.einsum("nij,ni->nj", self.frames, point - plate_origin)
        if R_hand is not None:
            self.anchor_R = np.array(R_hand, dtype=float)
        self.held = self.limit > 0.0

    def forces(self, point: np.ndarray, velocity: np.ndarray, plate_origin: np.ndarray,
               plate_velocity: np.ndarray) -> np.ndarray:
        """Force (n, 3, world) on each hand at its grip point; the opposite acts on the plate."""
        xi = np.einsum("nij,ni->nj", self.frames, point - plate_origin)
        vel = np.einsum("nij,ni->nj", self.frames, velocity - plate_velocity)
        f = -self.k * (xi - self.anchor) - self.c * vel
        f[:, 2] = np.minimum(f[:, 2], 0.0)                  # pushing is the palm contact's, the grip only pulls
        mag = np.sqrt((f * f).sum(axis=1))
        over = mag > self.limit
        if over.any():
            f[over] *= (self.limit[over] / np.maximum(mag[over], 1e-300))[:, None]
            # the anchor slides with the hand (beyond the limit the hand slides on, or pulls off, the rim)
            spring = -self.k * (xi[over] - self.anchor[over])
            spring[:, 2] = np.minimum(spring[:, 2], 0.0)
            smag = np.sqrt((spring * spring).sum(axis=1))
            lim = self.limit[over]
            shift = np.where(smag > lim, 1.0 - lim / np.maximum(smag, 1e-300), 0.0)
            self.anchor[over] += shift[:, None] * (xi[over] - self.anchor[over])
        f[~self.held] = 0.0
        stretch = xi - self.anchor
        stretch[:, 2] = np.maximum(stretch[:, 2], 0.0)            # the spring's pulling part
        self.energy = np.where(self.held, 0.5 * self.k * (stretch * stretch).sum(axis=1), 0.0)
        self.force = np.einsum("nij,nj->ni", self.frames, f)
        return self.force
