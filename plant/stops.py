"""Range-of-motion stops of the passive joints: progressive springs with Hunt-Crossley damping.

Beyond its range of motion a joint column meets a soft stop. Its penetration p >= 0 (rad) is the excess of the
angle over the range's bound; the stop pushes back into the range with

    m = f(p) (1 + alpha dp/dt),  f(p) = k_stop p (1 + STOP_PROGRESSION p),  clipped at m >= 0,

the Hunt-Crossley form (Hunt KH, Crossley FRE (1975) "Coefficient of restitution interpreted as damping in
vibroimpact", J. Appl. Mech. 42(2):440-445; Marhefka DW, Orin DE (1999) "A compliant contact model with
nonlinear damping for simulation of robotic systems", IEEE Trans. Syst. Man Cybern. A 29(6):566-572). Its
damping alpha f(p) grows from zero with the penetration, so the moment is continuous where the stop engages
(a Kelvin-Voigt stop starts with its whole damping torque c dp/dt at p = 0), and the clip keeps a stop that is
left quickly from pulling the joint back. The same form as OpenSim's CoordinateLinearStopForce (Simbody's
MobilityLinearStop), with the plant's progressive spring.
"""
from __future__ import annotations

import numpy as np

STOP_PROGRESSION = 10.0        # 1/rad: the stop's stiffness grows as k_stop (1 + 2 STOP_PROGRESSION p)
                               # (assumption, docs/plant.md "Passive joints")
# The stops' damping before Hunt-Crossley: Kelvin-Voigt with c = STOP_DAMPING_TIME k_stop (assumption). alpha is
# chosen so that the Hunt-Crossley damping alpha f(p) equals that value at STOP_REFERENCE_PENETRATION, the median
# penetration of the loaded stops over validate's eight runs (measured with the Kelvin-Voigt stops:
# docs/plant.md "Passive joints").
STOP_DAMPING_TIME = 0.02       # s
STOP_REFERENCE_PENETRATION = 0.029  # rad (quartiles 0.027 / 0.034, 2433 loaded samples)
STOP_HC_ALPHA = STOP_DAMPING_TIME / (STOP_REFERENCE_PENETRATION * (1.0 + STOP_PROGRESSION * STOP_REFERENCE_PENETRATION))


def stop_penetration(theta: np.ndarray, rom_min: np.ndarray, rom_max: np.ndarray) -> np.ndarray:
    """x = clip(theta, min, max) - theta: the excess below min (> 0), or minus the excess above max (< 0)."""
    return np.minimum(np.maximum(theta, rom_min), rom_max) - theta


def stop_elastic(k_stop: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The stops' elastic moment f(|x|) >= 0 (magnitude; it pushes towards the range, sign of x)."""
    p = np.abs(x)
    return k_stop * p * (1.0 + STOP_PROGRESSION * p)


def stop_energy(k_stop: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The stops' elastic energy, the integral of f from 0 to |x|."""
    p = np.abs(x)
    return k_stop * (0.5 * p * p + (STOP_PROGRESSION / 3.0) * p ** 3)
