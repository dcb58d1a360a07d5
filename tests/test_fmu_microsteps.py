"""Explicit finite-element codes call the FMU every few microseconds: h = 1 us in nodes mode with kD != 0 for
0.1 s (100 000 steps). The derivative term D_n = (e_n - e_(n-1)) / h stays bounded by the true angular
velocity of the motion (no 1/h blow-up), and the FMU agrees with the numpy reference at every sampled
communication point to MICRO_TOLERANCE (relative, as in test_reference_vs_fmu)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim.core.fmu import ControllerFmu
from modelDescription._reference.controller import ReferenceController
from modelDescription.kinematics import joint_angles_from_nodes, nodes_from_frames
from modelDescription.tables import Tables
from test_reference_vs_fmu import pose_frames

H = 1e-6                   # s: an explicit FE code's time step
DURATION = 0.1             # s: 100 000 steps
SAMPLE_EVERY = 500         # outputs compared at every 500th step (200 points) and at the end
KD = 0.05                  # s/rad, every joint (the paper's default is 0: the derivative term is what is tested)
# Measured worst relative deviation 2e-11 (u) on the development machine: angles agree to ~1e-15, and the
# derivative turns an angle difference into (difference / h), so the tolerance is looser than the 1e-12 of
# the millisecond tests by the ratio of the step sizes' effect; 1e-9 leaves a margin of 50.
MICRO_TOLERANCE = 1e-9
FREQUENCY = 8.0            # Hz: body rotations of a sled run (tens of ms per swing)
AMPLITUDE = 0.3            # rad


class SmoothMotion:
    """Nodes (..., 17, 3, 3) of a smoothly moving occupant at times t: rotation vectors sinusoidal in time,
    origins drifting, node 3 not orthogonal to node 2. Made in chunks (the whole run would be 120 MB)."""

    def __init__(self, tables: Tables) -> None:
        rng = np.random.default_rng(21)
        self.tables = tables
        self.phase = rng.uniform(0, 2 * np.pi, size=(17, 3))
        self.amplitude = AMPLITUDE * rng.uniform(0.2, 1.0, size=(17, 3))
        self.origin = rng.normal(scale=0.5, size=(17, 3))
        self.length = rng.uniform(0.03, 0.2, size=17)
        self.skew = rng.uniform(-0.3, 0.3, size=(17, 1))

    def nodes(self, t: np.ndarray) -> np.ndarray:
        rotvecs = self.amplitude * np.sin(2 * np.pi * FREQUENCY * t[:, None, None] + self.phase)
        frames = pose_frames(self.tables, rotvecs)
        origins = self.origin + 0.05 * np.sin(2 * np.pi * 3.0 * t)[:, None, None]
        nodes = nodes_from_frames(origins, frames, self.length)
        nodes[..., 2, :] += self.skew * (nodes[..., 1, :] - nodes[..., 0, :])
        return nodes


def test_microsecond_steps_in_nodes_mode_with_derivative(fmu_path: Path, tables: Tables) -> None:
    n = int(round(DURATION / H))
    motion = SmoothMotion(tables)
    chunk = 5000
    parameters = {"mode": "total", "input_mode": "nodes",
                  **{f"posture.kd.{j}": KD for j in tables.joint_names}, "force.kd.hand_r": 1e-4}
    node_names = tables.node_input_names()
    outputs = ([f"activation.{m}" for m in tables.muscle_names] + [f"posture.u.{j}" for j in tables.joint_names]
               + [f"posture.angle.{j}" for j in tables.joint_names])
    n_muscles, n_joints = tables.n_muscles, len(tables.joint_names)
    kp = np.asarray(tables.default_gains()[0], dtype=float)
    start = motion.nodes(np.zeros(1))[0]
    reference = ReferenceController(parameters, tables=tables)
    reference.set_nodes(start)
    reference.exit_initialization()
    target = reference.angles.copy()                 # target_from_initial: the initial joint angles
    worst: dict[str, float] = {}
    derivative_max = np.zeros(n_joints)
    rate_bound = np.zeros(n_joints)
    previous_exact = joint_angles_from_nodes(start, tables)
    with ControllerFmu(fmu_path) as fmu:
        fmu.initialize(0.0, parameters, node_names, start.reshape(-1), outputs)
        buffer = fmu.inputs
        for first in range(0, n, chunk):
            steps = np.arange(first, min(first + chunk, n))
            nodes = motion.nodes((steps + 1) * H)      # the state sampled by step k is the one at t_k+1 - h
            exact = joint_angles_from_nodes(nodes, tables)
            rate_bound = np.maximum(rate_bound, np.abs(np.diff(np.vstack([previous_exact, exact]), axis=0)).max(axis=0) / H)
            previous_exact = exact[-1]
            for row, k in enumerate(steps):
                buffer[:] = nodes[row].reshape(-1)
                fmu.set_inputs()
                out = fmu.do_step(k * H, H)
                reference.set_nodes(nodes[row])
                reference.do_step(k * H, H)
                u, angle = out[n_muscles:n_muscles + n_joints], out[n_muscles + n_joints:]
                # kD * D = u - kP * e (kI = 0): the derivative term the FMU applied in this step
                derivative_max = np.maximum(derivative_max, np.abs(u - kp * (target - angle)) / KD)
                if k % SAMPLE_EVERY == 0 or k == n - 1:
                    for key, fmu_value, ref_value in (("activations", out[:n_muscles], reference.activations),
                                                      ("u", u, reference.u), ("angles", angle, reference.angles)):
                        deviation = np.abs(fmu_value - ref_value) / np.maximum(1.0, np.abs(ref_value))
                        worst[key] = max(worst.get(key, 0.0), float(deviation.max()))
    assert all(value <= MICRO_TOLERANCE for value in worst.values()), worst
    # bounded derivative: |D_j| is a finite difference of the joint angle, so it cannot exceed the largest
    # difference quotient of the exact angles over the run (+ 1e-6 rad/s for rounding)
    assert np.all(derivative_max <= rate_bound * (1 + 1e-9) + 1e-6), (derivative_max - rate_bound).max()
    assert derivative_max.max() > 1.0                # the derivative term was really exercised (rad/s)
    assert derivative_max.max() < 50.0               # and it is the motion's rate, not e / h (~1e5 rad/s)
    print(f"h = 1 us, 0.1 s nodes mode: worst relative deviation {worst}, max |D| {derivative_max.max():.3f} rad/s")
