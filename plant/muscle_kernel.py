"""The muscles' joint torques of one substep, compiled over the sparse moment arms: Thelen's Hill-type force
from the columns' angles and rates (plant/muscles.py MuscleModel, whose numpy formulas these are; the joint
kernel, plant/kernels.py joint_forces, calls it; tests/test_kernels.py and tests/test_plant.py compare them).
"""
from __future__ import annotations

import math

from numba import njit

from . import libm
from .muscle_constants import A_F, C_ECC, EPS0, F_LEN, GAMMA, K_PE, PE_DEN, PE_LINEAR_FROM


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

# numba's cache of this module's functions, dropped when the code they compile in changed (plant/numba_cache.py)
from . import libm, muscle_constants  # noqa: E402
from .numba_cache import drop_if_stale  # noqa: E402

drop_if_stale(__file__, [libm.__file__, muscle_constants.__file__], [muscle_torques])
