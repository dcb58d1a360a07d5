"""The paper's elastic boxes, compiled: each plate on its three box DOFs (axial, two shears) feels its
spring-damper (Eq. A1/A2 stiffnesses), the occupant's force on the plate and the compensation of its own weight
(plant/environment.py, the numpy reference; tests/test_kernels.py compares them).
"""
from __future__ import annotations

from numba import njit


@njit(cache=True, error_model="numpy", _nrt=False)
def box_forces(bx, bxd, g_vec, box_neg_k, box_c, box_chain_mass, box_disp, plate_force, box_F):
    """The generalised force of each box DOF (4, 3): -k x - c x' + the occupant's force on the plate along the DOF
    - m_chain g . axis (the box measures only what the occupant applies)."""
    for k in range(bx.shape[0]):
        for j in range(3):
            load = 0.0
            gax = 0.0
            for c in range(3):
                load += plate_force[k, c] * box_disp[k, j, c]
                gax += box_disp[k, j, c] * g_vec[c]
            box_F[k, j] = box_neg_k[k, j] * bx[k, j] - box_c[k, j] * bxd[k, j] + load - box_chain_mass[j] * gax
