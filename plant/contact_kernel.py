"""The soft contacts of one substep, compiled: spheres of the occupant on the rig's flat surfaces, the seat pan and
back, the foot plates and the wheel's rim plates alike (one law for all: plant/contacts.py SoftContacts, whose
numpy formulas these are; tests/test_kernels.py compares them).

Normal: the tissue spring (linear or Fung's exponential law) times the surface's edge support, with Hunt-Crossley
damping up to its Kelvin-Voigt cap, never pulling; the support's gradient pushes a sphere off an edge
(conservatively). Tangential: a stick spring whose anchor follows the rolling patch, capped by Coulomb's limit.
"""
from __future__ import annotations

import math

from numba import njit

from .contacts import TISSUE_EXPONENT_CAP
from .kernel_geometry import add_wrench, body_point, cross, in_frame


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def _edge_support(x0, x1, lo0, lo1, hi0, hi1, width):
    """The surface's support s at in-plane coordinates (x0, x1), fading over a band of `width` centred on the
    extent's edges (contacts.py edge_support), and what its gradient needs: t, the distance into the band and its
    components (e0, e1)."""
    e0 = max(lo0 + 0.5 * width - x0, x0 - (hi0 - 0.5 * width), 0.0)
    e1 = max(lo1 + 0.5 * width - x1, x1 - (hi1 - 0.5 * width), 0.0)
    dist = math.sqrt(e0 * e0 + e1 * e1)
    t = dist / width
    support = 1.0 - t * t * (3.0 - 2.0 * t) if t < 1.0 else 0.0
    return support, t, dist, e0, e1


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def _tissue(k0, d0, d):
    """Elastic force and energy of soft tissue compressed by d > 0 (contacts.py tissue_force, tissue_energy)."""
    if d0 > 0.0:
        x = min(d / d0, TISSUE_EXPONENT_CAP)
        return k0 * d0 * math.expm1(x), k0 * d0 * d0 * (math.expm1(x) - x)
    return k0 * d, 0.5 * k0 * d * d


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def _stick_slip(n, x0, x1, v0, v1, fn, active, anchor, c_kt, c_ct, c_mu):
    """Tangential force (surface coordinates) of contact n: the stick spring from its anchor and its damping,
    capped by Coulomb's (elliptic) limit mu fn; beyond it the anchor slides so that the spring alone carries
    the limit. (v0, v1): the patch's velocity."""
    ft0 = -c_kt[n] * (x0 - anchor[n, 0]) - c_ct[n] * v0
    ft1 = -c_kt[n] * (x1 - anchor[n, 1]) - c_ct[n] * v1
    pressed = fn > 0.0
    safe0 = c_mu[n, 0] * fn if pressed else 1.0
    safe1 = c_mu[n, 1] * fn if pressed else 1.0
    ratio = math.sqrt((ft0 / safe0) ** 2 + (ft1 / safe1) ** 2) if pressed else math.inf
    if active and ratio > 1.0:
        ft0 /= ratio
        ft1 /= ratio
        sp0 = -c_kt[n] * (x0 - anchor[n, 0])
        sp1 = -c_kt[n] * (x1 - anchor[n, 1])
        sratio = math.sqrt((sp0 / safe0) ** 2 + (sp1 / safe1) ** 2)
        if sratio > 1.0:
            anchor[n, 0] = x0 + sp0 / sratio / c_kt[n]
            anchor[n, 1] = x1 + sp1 / sratio / c_kt[n]
    return ft0, ft1


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def _patch_rolling(W, b, radius, frame, out):
    """The tangential velocity (surface coordinates) the patch's material point adds as the sphere rolls:
    w x (-r n)."""
    r0, r1, r2 = cross(W[b, 0], W[b, 1], W[b, 2], -radius * frame[0, 2], -radius * frame[1, 2], -radius * frame[2, 2])
    out[0] = frame[0, 0] * r0 + frame[1, 0] * r1 + frame[2, 0] * r2
    out[1] = frame[0, 1] * r0 + frame[1, 1] * r1 + frame[2, 1] * r2


@njit(cache=True, error_model="numpy", _nrt=False)
def soft_contacts(P, R, V, W, h, c_body, c_local, c_surface, c_radius, c_kn, c_d0, c_alpha, c_cn, c_kt, c_ct, c_mu,
                  s_frame, s_lo, s_hi, so, sv, anchor, stuck, palm_of, c_force, c_point, c_fn, c_pen, c_energy,
                  plate_force, seat_force, palm, F, N, scratch):
    """Every soft contact's force on its body (added to the wrenches F, N about the CoMs), its point, normal
    force, penetration and elastic energy (tissue and stick springs); the occupant's force on each plate and on
    pan and back (added), and the palms' normal forces (added). Surfaces: origins so and velocities sv (pan,
    back, then the plates). Anchors and `stuck` updated; h the substep (by which a rolling patch moves the
    anchor). scratch: 7 rows of 3 (environment_work)."""
    rel, xi, vel, cen, cv, f, roll = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4], scratch[5], scratch[6]
    for n in range(c_body.shape[0]):
        b = c_body[n]
        s = c_surface[n]
        body_point(P, R, V, W, b, c_local[n], cen, cv, rel)
        in_frame(s_frame[n], cen, so[s], xi)
        in_frame(s_frame[n], cv, sv[s], vel)
        d = c_radius[n] - xi[2]
        width = c_radius[n]
        support, t, dist, e0, e1 = _edge_support(xi[0], xi[1], s_lo[n, 0], s_lo[n, 1], s_hi[n, 0], s_hi[n, 1], width)
        active = support > 0.0 and d > 0.0
        fn = 0.0
        tissue = 0.0
        if active:
            elastic, tissue = _tissue(c_kn[n], c_d0[n], d)
            # Hunt-Crossley: damping proportional to the elastic force, zero at first touch, up to its
            # Kelvin-Voigt value c_cn (the explicit contact's stable damping); never pulling
            fn = max(support * (elastic - min(c_alpha[n] * elastic, c_cn[n]) * vel[2]), 0.0)
        # the patch's material point moves with the centre and, as the sphere rolls, by w x (-r n): the stick
        # spring stretches with both (the anchor moves back by the rolling part each substep), so that its
        # energy changes by exactly the work of the friction force at the patch
        _patch_rolling(W, b, c_radius[n], s_frame[n], roll)
        if not active:
            stuck[n] = 0
        elif stuck[n] == 0:
            anchor[n, 0], anchor[n, 1] = xi[0], xi[1]
            stuck[n] = 1
        else:
            anchor[n, 0] -= h * roll[0]
            anchor[n, 1] -= h * roll[1]
        ft0, ft1 = _stick_slip(n, xi[0], xi[1], vel[0] + roll[0], vel[1] + roll[1], fn, active, anchor, c_kt, c_ct,
                               c_mu)
        eg0, eg1 = 0.0, 0.0
        if not active:
            ft0, ft1 = 0.0, 0.0
            c_energy[n] = 0.0
            c_pen[n] = 0.0
        else:
            st0, st1 = xi[0] - anchor[n, 0], xi[1] - anchor[n, 1]
            c_energy[n] = support * tissue + 0.5 * c_kt[n] * (st0 * st0 + st1 * st1)
            c_pen[n] = d
            if dist > 0.0:
                # -tissue ds/dxi at the sphere's centre (the potential's variable): ds/dt = -6 t (1 - t), along
                # the outward distance (e0, e1) / dist
                push = tissue * 6.0 * t * (1.0 - t) / (width * dist)
                eg0 = push * (e0 if xi[0] > s_hi[n, 0] - 0.5 * width else -e0)
                eg1 = push * (e1 if xi[1] > s_hi[n, 1] - 0.5 * width else -e1)
        _apply_contact(n, b, s, ft0, ft1, fn, eg0, eg1, c_radius[n], s_frame[n], cen, P, palm_of, c_force, c_point,
                       c_fn, plate_force, seat_force, palm, F, N, f)


@njit(cache=True, inline="always", error_model="numpy", _nrt=False)
def _apply_contact(n, b, s, ft0, ft1, fn, eg0, eg1, radius, frame, cen, P, palm_of, c_force, c_point, c_fn,
                   plate_force, seat_force, palm, F, N, f):
    """Contact n's force (friction and normal at the patch, the edge force at the centre) into its outputs, the
    surface's reaction and the body's wrench."""
    c_fn[n] = fn
    for r in range(3):
        c_force[n, r] = frame[r, 0] * ft0 + frame[r, 1] * ft1 + frame[r, 2] * fn
        c_point[n, r] = cen[r] - radius * frame[r, 2]
    if eg0 != 0.0 or eg1 != 0.0:
        for r in range(3):
            f[r] = frame[r, 0] * eg0 + frame[r, 1] * eg1
            c_force[n, r] += f[r]
        add_wrench(F, N, P, b, f[0], f[1], f[2], cen[0], cen[1], cen[2])
    if s >= 2:
        for r in range(3):
            plate_force[s - 2, r] -= c_force[n, r]
    else:
        for r in range(3):
            seat_force[s, r] -= c_force[n, r]
    if palm_of[n] >= 0:
        palm[palm_of[n]] += fn
    for r in range(3):
        f[r] = frame[r, 0] * ft0 + frame[r, 1] * ft1 + frame[r, 2] * fn
    add_wrench(F, N, P, b, f[0], f[1], f[2], c_point[n, 0], c_point[n, 1], c_point[n, 2])

# numba's cache of this module's functions, dropped when the code they compile in changed (plant/numba_cache.py)
from . import contacts, kernel_geometry  # noqa: E402
from .numba_cache import drop_if_stale  # noqa: E402

drop_if_stale(__file__, [contacts.__file__, kernel_geometry.__file__], [soft_contacts])
