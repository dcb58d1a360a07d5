"""The constants of the plant's Hill-type muscles, in one place for the numpy model (plant/muscles.py) and the
compiled kernels (plant/muscle_kernel.py, plant/kernels.py).

Thelen DG (2003) "Adjustment of muscle mechanics model parameters to simulate dynamic contractions in older
adults", J. Biomech. Eng. 125:70-77: its default constants.
"""
from __future__ import annotations

import numpy as np

GAMMA = 0.45              # shape of the active force-length curve (Thelen 2003)
K_PE = 4.0                # exponential shape of the passive force-length curve (Thelen 2003)
EPS0 = 0.6                # passive strain at F_max (Thelen 2003)
A_F = 0.25                # force-velocity shape (Thelen 2003)
F_LEN = 1.4               # maximal eccentric force over F_max (Thelen 2003)
V_MAX_PER_LOPT = 10.0     # maximal shortening velocity, optimal fibre lengths per second (Thelen 2003)
PE_LINEAR_FROM = 1.8      # ours: f_PE continued linearly beyond this normalised length (bounds its stiffness)
TAU_ACT = 0.010           # s, activation time constant (Thelen 2003 default)
TAU_DEACT = 0.040         # s, deactivation time constant (Thelen 2003 default)

C_ECC = (2.0 + 2.0 / A_F) / (F_LEN - 1.0)   # the eccentric branch's c of f_V (plant/muscles.py)
PE_DEN = float(np.expm1(K_PE))              # f_PE's normaliser, exp(k_PE) - 1
