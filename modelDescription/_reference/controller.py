"""Numpy reference implementation of the muscle controller's FMU semantics (Eq. 1-5, nodes and box input
modes, neural delay and activation dynamics).

Written from the specification (docs/design.md "Step semantics" and "Neural delay and activation
dynamics"), not from the C code, so that the two can check each other to 1e-12. The life cycle
mirrors the FMU's:

    ctl = ReferenceController({"mode": "total", "posture.ki.neck.rotation": 0.5})
    ctl.set_joint_angles(theta0); ctl.set_forces(f0)     # initial inputs
    ctl.exit_initialization()                            # targets; outputs with I = D = 0
    for t, h, theta, f in ...:
        ctl.set_joint_angles(theta); ctl.set_forces(f)   # inputs for the state at t
        ctl.do_step(t, h)                                # step n; outputs hold its result
        ctl.activations, ctl.u, ctl.v, ctl.angles, ctl.forces

Step n at time t_n with step size h_n (n = 0, 1, ...):
    record the sample (t_n, theta(inputs), F(inputs)); the initial inputs are the sample at t_start
    s_n per path with delay d: the most recently recorded sample with t(s) <= t_n - d + 1e-9 max(1, |t_n|),
        the initial sample if there is none (d = 0: the sample just recorded)
    e = theta* - theta(s_n),  eps = F* - F(s_n)   (each path with its own sample)
    I_n = I_{n-1} + e_n h_n          (I_{-1} = 0; zero-order hold of e_n over [t_n, t_n + h_n])
    D_0 = 0;  D_n = (e_n - e_{n-1}) / (t(s_n) - t(s_{n-1})) when s_n != s_{n-1} and time has passed
        between them, else D_{n-1}   (= (e_n - e_{n-1}) / (t_n - t_{n-1}) without delay)
    u = kP e + kI I + kD D (Eq. 1);  v likewise (Eq. 3)
    w = R u;  s = 1 / (1 + exp(-S w + B));  a_posture = A0 + C s (Eq. 2)
    a_force = P v (Eq. 4);  a_total = a_posture + a_force (Eq. 5)
    excitation x_n = 0 (mode none) | clamp(a_posture) | clamp(a_total), clamp to [0, 1]
    activation a_{n+1} = x_n (dynamics off) | x_n + (a_n - x_n) exp(-h_n / tau),
        tau = tau_act where x_n > a_n, else tau_deact (first_order); a_0 = x_0.
Parameters and inputs are addressed by their FMU variable names (docs/design.md).
"""
from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
from numpy.typing import ArrayLike, NDArray

from modelDescription.tables import (AXES, BOX_COMPONENTS, NODES_PER_BODY, SIGMOID_B, SIGMOID_S, Tables,
                                     default_tables, load_tables)
from modelDescription.kinematics import JointAngleMap, box_resultant_forces

__all__ = ["ReferenceController", "MODES", "INPUT_MODES", "FORCE_MODES"]

MODES = ("none", "posture", "total")
INPUT_MODES = ("angles", "nodes")
FORCE_MODES = ("direct", "box")
ACTIVATION_DYNAMICS = ("off", "first_order")
DELAY_TOLERANCE = 1e-9   # relative to max(1, |t_n|), docs/design.md

# Fixed parameters (modes, muscle table, target_from_initial, delays and dynamics; joint axis/sign and boxes
# below): only settable before `exit_initialization`.
FIXED_PARAMETERS = ("mode", "input_mode", "force_mode", "muscle_table", "posture.target_from_initial",
                    "delay.posture", "delay.force", "delay.buffer_length", "activation.dynamics",
                    "activation.tau_act", "activation.tau_deact")
# Node convention (joint.<name>.axis|sign) and box geometry (box.<h>.E|A|l) are fixed too; gains,
# targets and sigmoid constants are tunable (take effect at the next step).
FIXED_PREFIXES = ("joint.", "box.")
# Defaults: no delay, no dynamics (the paper); time constants of Thelen DG (2003), J Biomech Eng
# 125:70-77 (10 ms, 40 ms); the FMU's defaults come from the same figures (modelDescription/generate.py).
DEFAULT_FIXED = {"mode": "total", "input_mode": "angles", "force_mode": "direct", "muscle_table": "",
                 "posture.target_from_initial": True, "delay.posture": 0.0, "delay.force": 0.0,
                 "delay.buffer_length": 4096, "activation.dynamics": "off", "activation.tau_act": 0.010,
                 "activation.tau_deact": 0.040}


def _table_path(value: str) -> Path:
    """A `muscle_table` value: a plain path or a file: URI (percent-encoding allowed)."""
    if value.startswith("file:"):
        return Path(unquote(urlparse(value).path))
    return Path(value)


class ReferenceController:
    """The muscle controller of the paper (Eq. 1-5, node angles, box forces), in numpy.

    parameters: FMU parameter names -> values, e.g. {"mode": "posture", "posture.kp.neck.rotation": 3.0,
    "input_mode": "nodes", "joint.neck.rotation.axis": 1, "box.foot_r.E": 1e6}; anything not given
    takes the FMU default (gain groups, forces.csv, S = 9.19, B = 4.60, joints.csv axis/sign).
    tables: the controller's tables; default: `muscle_table` if given, else the built-in tables.
    """

    def __init__(self, parameters: Mapping[str, object] | None = None, tables: Tables | None = None) -> None:
        parameters = dict(parameters or {})
        if tables is None:
            table_param = str(parameters.get("muscle_table", "") or "")
            tables = load_tables(_table_path(table_param)) if table_param else default_tables()
        self.tables = tables
        self.joint_names = tables.joint_names
        self.force_names = tables.force_names
        self.muscle_names = tables.muscle_names
        n_rot, n_force = len(self.joint_names), len(self.force_names)
        self._joint_map = JointAngleMap.from_tables(tables)

        # Tunable parameters, one array per family; `_parameter_slots` maps each FMU name to
        # (array, index) so setting by name writes straight into the vectors used by the step.
        kp, ki, kd = tables.default_gains()
        self.kp, self.ki, self.kd = kp.copy(), ki.copy(), kd.copy()
        self.posture_target = np.zeros(n_rot)
        forces = tables.forces
        self.force_kp = forces["kp"].to_numpy(dtype=np.float64).copy()
        self.force_ki = forces["ki"].to_numpy(dtype=np.float64).copy()
        self.force_kd = forces["kd"].to_numpy(dtype=np.float64).copy()
        self.force_target = forces["target_N"].to_numpy(dtype=np.float64).copy()
        self.box_E = forces["box_E_Pa"].to_numpy(dtype=np.float64).copy()
        self.box_A = forces["box_A_m2"].to_numpy(dtype=np.float64).copy()
        self.box_l = forces["box_l_m"].to_numpy(dtype=np.float64).copy()
        self.sigmoid = np.array([SIGMOID_S, SIGMOID_B])
        self.joint_axis = self._joint_map.axis.copy()
        self.joint_sign = self._joint_map.sign.copy()

        slots: dict[str, tuple[np.ndarray, int]] = {"sigmoid.S": (self.sigmoid, 0), "sigmoid.B": (self.sigmoid, 1)}
        for j, name in enumerate(self.joint_names):
            for family, array in (("kp", self.kp), ("ki", self.ki), ("kd", self.kd), ("target", self.posture_target)):
                slots[f"posture.{family}.{name}"] = (array, j)
            slots[f"joint.{name}.axis"] = (self.joint_axis, j)
            slots[f"joint.{name}.sign"] = (self.joint_sign, j)
        for h, name in enumerate(self.force_names):
            for family, array in (("kp", self.force_kp), ("ki", self.force_ki), ("kd", self.force_kd),
                                  ("target", self.force_target)):
                slots[f"force.{family}.{name}"] = (array, h)
            for family, array in (("E", self.box_E), ("A", self.box_A), ("l", self.box_l)):
                slots[f"box.{name}.{family}"] = (array, h)
        self._parameter_slots = slots
        self._fixed = dict(DEFAULT_FIXED)

        # Inputs (start 0, as in the FMU), and their names -> (array, flat index).
        self._joint_input = np.zeros(n_rot)
        self._force_input = np.zeros(n_force)
        self._node_input = np.zeros((len(tables.bodies), NODES_PER_BODY, 3))
        self._box_input = np.zeros((n_force, len(BOX_COMPONENTS)))
        inputs: dict[str, tuple[np.ndarray, int]] = {}
        inputs.update({f"joint.{n}": (self._joint_input, j) for j, n in enumerate(self.joint_names)})
        inputs.update({f"force.{n}": (self._force_input, h) for h, n in enumerate(self.force_names)})
        # node.<body>.<k>.<xyz> and box.<h>.<component> are listed in C order of the arrays.
        inputs.update({n: (self._node_input.reshape(-1), i) for i, n in enumerate(tables.node_input_names())})
        inputs.update({n: (self._box_input.reshape(-1), i) for i, n in enumerate(tables.box_input_names())})
        self._input_slots = inputs

        self.initialized = False
        self._reset_state()
        for name, value in parameters.items():
            self.set_parameter(name, value)

    # ---------------------------------------------------------------- parameters
    def set_parameter(self, name: str, value: object) -> None:
        """Set a parameter by its FMU name; fixed ones only before `exit_initialization`."""
        if name in FIXED_PARAMETERS:
            if self.initialized:
                raise ValueError(f"parameter '{name}' is fixed: it cannot be set after initialization")
            self._fixed[name] = self._checked_fixed(name, value)
            return
        if name not in self._parameter_slots:
            raise KeyError(f"unknown parameter '{name}'")
        if self.initialized and name.startswith(FIXED_PREFIXES):
            raise ValueError(f"parameter '{name}' is fixed: it cannot be set after initialization")
        array, index = self._parameter_slots[name]
        if name.endswith(".axis"):
            value = AXES.index(value) if isinstance(value, str) else value
            if value not in (0, 1, 2):
                raise ValueError(f"parameter '{name}' = {value!r}: must be 0, 1 or 2 (x, y, z)")
        elif name.endswith(".sign") and name.startswith("joint."):
            if value not in (-1, 1):
                raise ValueError(f"parameter '{name}' = {value!r}: must be +1 or -1")
        else:
            value = float(value)  # type: ignore[arg-type]
            if not np.isfinite(value):
                raise ValueError(f"parameter '{name}' = {value!r}: not finite")
            if name.startswith("box.") and name[-2:] == ".l" and value <= 0.0:
                raise ValueError(f"parameter '{name}' = {value!r}: box length must be positive")
        array[index] = value

    def get_parameter(self, name: str) -> object:
        if name in FIXED_PARAMETERS:
            return self._fixed[name]
        array, index = self._parameter_slots[name]
        return array[index].item()

    @staticmethod
    def _checked_fixed(name: str, value: object) -> object:
        choices = {"mode": MODES, "input_mode": INPUT_MODES, "force_mode": FORCE_MODES,
                   "activation.dynamics": ACTIVATION_DYNAMICS}.get(name)
        if choices is not None:
            if isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= len(choices):
                value = choices[value - 1]       # the FMU's item value (1, 2, ...)
            if value not in choices:
                raise ValueError(f"parameter '{name}' = {value!r}: must be one of {', '.join(choices)}")
            return value
        if name == "posture.target_from_initial":
            return bool(value)
        if name in ("delay.posture", "delay.force"):
            value = float(value)  # type: ignore[arg-type]
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"parameter '{name}' = {value!r}: must be finite and >= 0 (s)")
            return value
        if name in ("activation.tau_act", "activation.tau_deact"):
            value = float(value)  # type: ignore[arg-type]
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"parameter '{name}' = {value!r}: must be positive and finite (s)")
            return value
        if name == "delay.buffer_length":
            if isinstance(value, bool) or int(value) != value or int(value) < 2:  # type: ignore[call-overload]
                raise ValueError(f"parameter '{name}' = {value!r}: must be an integer >= 2 (samples)")
            return int(value)  # type: ignore[call-overload]
        return str(value)

    @property
    def mode(self) -> str:
        return str(self._fixed["mode"])

    @property
    def input_mode(self) -> str:
        return str(self._fixed["input_mode"])

    @property
    def force_mode(self) -> str:
        return str(self._fixed["force_mode"])

    # ---------------------------------------------------------------- inputs
    def set_input(self, name: str, value: float) -> None:
        """Set one input by its FMU name (`joint.*`, `force.*`, `node.*`, `box.*`)."""
        if name not in self._input_slots:
            raise KeyError(f"unknown input '{name}'")
        value = float(value)
        if not np.isfinite(value):
            raise ValueError(f"input '{name}' = {value!r}: not finite")
        array, index = self._input_slots[name]
        array[index] = value

    def set_inputs(self, values: Mapping[str, float]) -> None:
        for name, value in values.items():
            self.set_input(name, value)

    @staticmethod
    def _assign(target: np.ndarray, values: ArrayLike, what: str) -> None:
        values = np.asarray(values, dtype=np.float64)
        if values.shape != target.shape:
            raise ValueError(f"{what}: expected shape {target.shape}, got {values.shape}")
        if not np.isfinite(values).all():
            raise ValueError(f"{what}: non-finite value")
        target[...] = values

    def set_joint_angles(self, angles: ArrayLike) -> None:
        """The 36 `joint.*` inputs (rad), joints.csv order."""
        self._assign(self._joint_input, angles, "joint angles")

    def set_forces(self, forces: ArrayLike) -> None:
        """The 4 `force.*` inputs (N)."""
        self._assign(self._force_input, forces, "forces")

    def set_nodes(self, nodes: ArrayLike) -> None:
        """The 153 `node.*` inputs as an array (17, 3, 3) = (body, node k, xyz), m."""
        self._assign(self._node_input, nodes, "nodes")

    def set_box_deformations(self, deformations: ArrayLike) -> None:
        """The 12 `box.*` inputs as an array (4, 3) = (contact, axial|shear_1|shear_2), m."""
        self._assign(self._box_input, deformations, "box deformations")

    # ---------------------------------------------------------------- life cycle
    def _reset_state(self) -> None:
        n_rot, n_force = len(self.joint_names), len(self.force_names)
        self.step_count = 0
        self.time: float | None = None
        self._theta_initial = np.zeros(n_rot)
        self._e_prev = np.zeros(n_rot)
        self._eps_prev = np.zeros(n_force)
        self._integral_e = np.zeros(n_rot)
        self._integral_eps = np.zeros(n_force)
        self._d_e_prev = np.zeros(n_rot)
        self._d_eps_prev = np.zeros(n_force)
        # the recorded samples (index 0: the initial inputs) and the one each path used last
        self._sample_times: list[float] = []
        self._sample_angles: list[NDArray[np.float64]] = []
        self._sample_forces: list[NDArray[np.float64]] = []
        self._samples_dropped = 0
        self._posture_sample = 0
        self._force_sample = 0
        self._posture_sample_time = 0.0
        self._force_sample_time = 0.0
        self.angles = np.zeros(n_rot)
        self.forces = np.zeros(n_force)
        self.u = np.zeros(n_rot)
        self.v = np.zeros(n_force)
        self.excitations = np.zeros(len(self.muscle_names))
        self.activations = np.zeros(len(self.muscle_names))

    def _measure(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The joint angles and reaction forces the controller uses, per the input modes."""
        if self.input_mode == "nodes":
            angles = self._joint_map.angles(self._node_input, self.joint_axis, self.joint_sign)
        else:
            angles = self._joint_input.copy()
        if self.force_mode == "box":
            forces = box_resultant_forces(self._box_input, self.box_E, self.box_A, self.box_l)
        else:
            forces = self._force_input.copy()
        return angles, forces

    def _angle_targets(self) -> NDArray[np.float64]:
        from_initial = self._fixed["posture.target_from_initial"]
        return self._theta_initial if from_initial else self.posture_target

    def _activations(self, u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.mode == "none":
            return np.zeros(len(self.muscle_names))
        S, B = self.sigmoid
        w = self.tables.R @ u
        with np.errstate(over="ignore"):          # exp overflow -> s = 0, as in C
            s = 1.0 / (1.0 + np.exp(-S * w + B))
        a = self.tables.A0 + self.tables.C * s
        if self.mode == "total":
            a = a + self.tables.P @ v
        return np.clip(a, 0.0, 1.0)

    def exit_initialization(self, start_time: float = 0.0) -> None:
        """End of initialization at `start_time`: targets from the inputs set so far; the inputs recorded as the
        initial sample; outputs with I = D = 0 and a_0 = x_0."""
        self._reset_state()
        angles, forces = self._measure()
        self._record(float(start_time), angles, forces)
        self._posture_sample_time = self._force_sample_time = float(start_time)
        self._theta_initial = angles.copy()
        e = self._angle_targets() - angles
        eps = self.force_target - forces
        self.angles, self.forces = angles, forces
        self.u = self.kp * e
        self.v = self.force_kp * eps
        self.excitations = self._activations(self.u, self.v)
        self.activations = self.excitations.copy()
        self.initialized = True

    # ---------------------------------------------------------------- neural delay
    def _record(self, t: float, angles: NDArray[np.float64], forces: NDArray[np.float64]) -> None:
        self._sample_times.append(t)
        self._sample_angles.append(angles)
        self._sample_forces.append(forces)

    def _select(self, t: float, delay: float, path: str) -> int:
        """Absolute index of the sample a path with this delay uses at t (the samples include the one at t):
        the most recently recorded one with t(s) <= t - d + tol, the initial one if none; only the last
        delay.buffer_length samples are held."""
        n = len(self._sample_times)
        newest = n - 1
        if delay == 0.0:
            return self._samples_dropped + newest       # t(newest) = t <= t + tol, and no later sample exists
        start = max(0, n - int(self._fixed["delay.buffer_length"]))   # oldest held, relative to the lists
        threshold = t - delay + DELAY_TOLERANCE * max(1.0, abs(t))
        k = start + int(np.searchsorted(np.asarray(self._sample_times[start:]), threshold, side="right")) - 1
        if k < start:
            if self._samples_dropped + start > 0:
                raise ValueError(f"delay.{path} = {delay!r} s at step {self.step_count} (t = {t!r}) needs the sample "
                                 f"at t <= {t - delay!r}, older than the delay.buffer_length = "
                                 f"{self._fixed['delay.buffer_length']} samples held")
            k = 0                                        # before t_start + d: the initial inputs
        return self._samples_dropped + k

    def _sample(self, index: int) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
        k = index - self._samples_dropped
        return self._sample_times[k], self._sample_angles[k], self._sample_forces[k]

    def _trim_history(self) -> None:
        """Forget samples no step can select any more (kept up to twice the buffer length, trimmed in blocks)."""
        length = int(self._fixed["delay.buffer_length"])
        if len(self._sample_times) > 2 * length:
            drop = len(self._sample_times) - length
            del self._sample_times[:drop], self._sample_angles[:drop], self._sample_forces[:drop]
            self._samples_dropped += drop

    @staticmethod
    def _derivative(first: bool, same_sample: bool, spacing: float, e: NDArray[np.float64],
                    e_prev: NDArray[np.float64], d_prev: NDArray[np.float64]) -> NDArray[np.float64]:
        """D_0 = 0; the difference quotient for a new, later sample; D_(n-1) for the same sample again (or a
        new one at the same time: the step-0 sample after the initial one, both at t_start)."""
        if first:
            return np.zeros_like(e)
        if same_sample or not spacing > 0.0:
            return d_prev.copy()
        return (e - e_prev) / spacing

    def do_step(self, t: float, h: float) -> None:
        """Step n: sample the inputs as the state at t, advance I and D, update the outputs."""
        if not self.initialized:
            raise RuntimeError("do_step before exit_initialization")
        if not (np.isfinite(h) and h > 0.0):
            raise ValueError(f"step size h = {h!r}: must be positive and finite")
        if self.step_count > 0 and not t > self.time:  # type: ignore[operator]
            raise ValueError(f"t = {t!r} does not advance past the previous step at {self.time!r}")
        t = float(t)
        self._record(t, *self._measure())
        try:
            ks = self._select(t, float(self._fixed["delay.posture"]), "posture")
            kf = self._select(t, float(self._fixed["delay.force"]), "force")
        except ValueError:
            self._drop_last_sample()         # a failed step changes nothing
            raise
        ts, angles, _ = self._sample(ks)
        tf, _, forces = self._sample(kf)
        e = self._angle_targets() - angles
        eps = self.force_target - forces
        first = self.step_count == 0
        d_e = self._derivative(first, ks == self._posture_sample, ts - self._posture_sample_time, e, self._e_prev,
                               self._d_e_prev)
        d_eps = self._derivative(first, kf == self._force_sample, tf - self._force_sample_time, eps, self._eps_prev,
                                 self._d_eps_prev)
        self._integral_e = self._integral_e + e * h
        self._integral_eps = self._integral_eps + eps * h
        self.u = self.kp * e + self.ki * self._integral_e + self.kd * d_e
        self.v = self.force_kp * eps + self.force_ki * self._integral_eps + self.force_kd * d_eps
        self.excitations = self._activations(self.u, self.v)
        if self._fixed["activation.dynamics"] == "first_order":
            x, a = self.excitations, self.activations
            tau = np.where(x > a, float(self._fixed["activation.tau_act"]), float(self._fixed["activation.tau_deact"]))
            self.activations = x + (a - x) * np.exp(-h / tau)
        else:
            self.activations = self.excitations.copy()
        self.angles, self.forces = angles.copy(), forces.copy()
        self._e_prev, self._eps_prev = e, eps
        self._d_e_prev, self._d_eps_prev = d_e, d_eps
        self._posture_sample, self._force_sample = ks, kf
        self._posture_sample_time, self._force_sample_time = ts, tf
        self.time = t
        self.step_count += 1
        self._trim_history()

    def _drop_last_sample(self) -> None:
        self._sample_times.pop()
        self._sample_angles.pop()
        self._sample_forces.pop()

    # ---------------------------------------------------------------- state and outputs
    def get_state(self) -> dict:
        """A deep copy of everything that evolves (like fmi2GetFMUstate)."""
        keys = ("step_count", "time", "_theta_initial", "_e_prev", "_eps_prev", "_integral_e", "_integral_eps",
                "_d_e_prev", "_d_eps_prev", "_sample_times", "_sample_angles", "_sample_forces", "_samples_dropped",
                "_posture_sample", "_force_sample", "_posture_sample_time", "_force_sample_time", "angles", "forces", "u", "v", "excitations", "activations", "initialized")
        return copy.deepcopy({k: getattr(self, k) for k in keys})

    def set_state(self, state: Mapping[str, object]) -> None:
        for k, value in copy.deepcopy(dict(state)).items():
            setattr(self, k, value)

    def outputs(self) -> dict[str, float]:
        """All outputs by FMU name: activation.*, excitation.*, posture.u.*, force.v.*, posture.angle.*,
        force.measured.*."""
        out: dict[str, float] = {}
        out.update({f"activation.{m}": float(a) for m, a in zip(self.muscle_names, self.activations)})
        out.update({f"excitation.{m}": float(x) for m, x in zip(self.muscle_names, self.excitations)})
        out.update({f"posture.u.{j}": float(x) for j, x in zip(self.joint_names, self.u)})
        out.update({f"force.v.{h}": float(x) for h, x in zip(self.force_names, self.v)})
        out.update({f"posture.angle.{j}": float(x) for j, x in zip(self.joint_names, self.angles)})
        out.update({f"force.measured.{h}": float(x) for h, x in zip(self.force_names, self.forces)})
        return out
