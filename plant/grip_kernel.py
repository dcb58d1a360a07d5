"""The hands' grips on the wheel, compiled: a capped spring-damper from each hand's grip point to an anchor on its
rim plate (pull and shear; pushing is the palm contact's), and the rim's capped torsional spring on the hand's
orientation (plant/contacts.py Grips, whose numpy formulas these are; tests/test_kernels.py compares them).
"""
from __future__ import annotations

import math

from numba import njit

from .kernel_geometry import add_wrench, body_point, expmap, in_frame, rotvec


@njit(cache=True, error_model="numpy", _nrt=False)
def grip_forces(P, R, V, W, g_body, g_local, g_frame, g_limit, g_par, g_anchor, g_anchor_R, g_flags, so, sv, g_force,
                g_energy, plate_force, F, N, gp, rel, xi, vel, gv, f):
    """Each grip's force on its hand at the grip point (added to the wrenches F, N), its elastic energy and the
    hand's pull on its plate (added to plate_force); the anchors slide beyond the grip limit. On the first call
    (g_flags[0] == 0) every grip engages where its hand is, holding its orientation. gp (2, 3): the grip points,
    out; rel, xi, vel, gv, f (3): scratch."""
    k_g, c_g = g_par[0], g_par[1]
    for h in range(g_body.shape[0]):
        b = g_body[h]
        body_point(P, R, V, W, b, g_local[h], gp[h], gv, rel)
        in_frame(g_frame[h], gp[h], so[2 + h], xi)
        in_frame(g_frame[h], gv, sv[2 + h], vel)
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
            add_wrench(F, N, P, b, g_force[h, 0], g_force[h, 1], g_force[h, 2], gp[h, 0], gp[h, 1], gp[h, 2])
    g_flags[0] = 1


@njit(cache=True, error_model="numpy", _nrt=False)
def rim_torques(R, W, g_body, g_limit, g_par, g_anchor_R, palm, g_torque, g_energy, N, phi, Mrel, E, K):
    """The rim's torque on each hand (added to N) and its spring's energy (added to g_energy): a torsional
    spring-damper to the held orientation, capped at (grip limit + palm force) x lever, beyond which the held
    orientation rolls with the hand. phi (3), Mrel, E, K (3, 3): scratch."""
    k_rot, c_rot, lever = g_par[2], g_par[3], g_par[4]
    if k_rot <= 0.0:
        return
    for h in range(g_body.shape[0]):
        b = g_body[h]
        cap = (g_limit[h] + palm[h]) * lever
        for i in range(3):
            for j in range(3):
                Mrel[i, j] = R[b, i, 0] * g_anchor_R[h, j, 0] + R[b, i, 1] * g_anchor_R[h, j, 1] + R[b, i, 2] * g_anchor_R[h, j, 2]
        rotvec(Mrel, phi)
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
            expmap(phi, E, K)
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

# numba's cache of this module's functions, dropped when the code they compile in changed (plant/numba_cache.py)
from . import kernel_geometry  # noqa: E402
from .numba_cache import drop_if_stale  # noqa: E402

drop_if_stale(__file__, [kernel_geometry.__file__], [grip_forces])
