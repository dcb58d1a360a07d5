"""Neural delay and activation dynamics (docs/design.md, "Neural delay and activation dynamics"):
the FMU against the numpy reference to 1e-12 in every mode, with variable steps, non-zero delays and
both dynamics settings; the sample selection, the derivative rule and the dynamics against hand
computations; the delay history and the activation state through get/set and serialize/deserialize;
bad parameters and a too-short history as errors that name the variable."""
from __future__ import annotations

import ctypes
import math
import re

import numpy as np
import pytest

from fmu_driver import ERROR, OK, FmuDriver
from modelDescription.tables import Tables
from modelDescription._reference.controller import ReferenceController
from test_reference_vs_fmu import (TOLERANCE, Inputs, assert_agree, output_names, random_angles,
                                   random_deformations, random_forces, random_nodes, random_parameters, random_steps,
                                   run_fmu, run_reference, set_reals, set_reference_inputs, unpacked_fmu)  # noqa: F401

N_STEPS = 300


def physiology(delay_posture: float, delay_force: float, dynamics: str, **extra: object) -> dict[str, object]:
    return {"delay.posture": delay_posture, "delay.force": delay_force, "activation.dynamics": dynamics, **extra}


def reuses_a_sample(angles: np.ndarray) -> bool:
    """Some step used the same (delayed) sample as the step before it."""
    return bool((np.abs(np.diff(angles[1:], axis=0)).max(axis=1) == 0.0).any())


# ------------------------------------------------------------------ FMU vs reference

@pytest.mark.parametrize("mode", ["none", "posture", "total"])
@pytest.mark.parametrize("dynamics", ["off", "first_order"])
def test_delay_and_dynamics_match_reference(unpacked_fmu, tables: Tables, mode: str, dynamics: str) -> None:
    rng = np.random.default_rng([160, ["none", "posture", "total"].index(mode), dynamics == "off"])
    params = random_parameters(rng, tables, mode) | physiology(0.0131, 0.0047, dynamics)
    inputs = Inputs(angles=random_angles(rng, N_STEPS), forces=random_forces(rng, N_STEPS))
    t, h = random_steps(rng, N_STEPS)
    fmu = run_fmu(unpacked_fmu, tables, params, inputs, t, h)
    ref = run_reference(tables, params, inputs, t, h)
    assert_agree(fmu, ref, TOLERANCE, label=f"delay/{dynamics} ")
    # the runs exercise what they claim: delayed samples (initial inputs first), reused samples, dynamics
    np.testing.assert_array_equal(fmu["angles"][1], inputs.angles[0])
    assert reuses_a_sample(fmu["angles"])
    if mode != "none":
        lag = np.abs(fmu["activations"] - fmu["excitations"]).max()
        assert (lag > 1e-3) if dynamics == "first_order" else (lag == 0.0)


@pytest.mark.parametrize("dynamics", ["off", "first_order"])
def test_delay_and_dynamics_in_nodes_box_mode_match_reference(unpacked_fmu, tables: Tables, dynamics: str) -> None:
    rng = np.random.default_rng([161, dynamics == "off"])
    params = (random_parameters(rng, tables, "total", input_mode="nodes", force_mode="box")
              | physiology(0.0087, 0.0213, dynamics, **{"activation.tau_act": 0.015, "activation.tau_deact": 0.05}))
    inputs = Inputs(nodes=random_nodes(rng, tables, N_STEPS), boxes=random_deformations(rng, N_STEPS))
    t, h = random_steps(rng, N_STEPS)
    assert_agree(run_fmu(unpacked_fmu, tables, params, inputs, t, h), run_reference(tables, params, inputs, t, h),
                 TOLERANCE, label=f"nodes/box delay/{dynamics} ")


def test_dynamics_without_delay_and_delay_on_one_path_match_reference(unpacked_fmu, tables: Tables) -> None:
    for seed, extra in ((162, physiology(0.0, 0.0, "first_order")), (163, physiology(0.02, 0.0, "off")),
                        (164, physiology(0.0, 0.035, "first_order", **{"activation.tau_act": 1e-4}))):
        rng = np.random.default_rng(seed)
        params = random_parameters(rng, tables, "total") | extra
        inputs = Inputs(angles=random_angles(rng, N_STEPS), forces=random_forces(rng, N_STEPS))
        t, h = random_steps(rng, N_STEPS)
        assert_agree(run_fmu(unpacked_fmu, tables, params, inputs, t, h),
                     run_reference(tables, params, inputs, t, h), TOLERANCE, label="one path ")


def test_delay_with_steps_larger_than_the_delay_matches_reference(unpacked_fmu, tables: Tables) -> None:
    """h = 5 ms, d = 2 ms: every step uses the previous step's sample (the delay rounds up to one step)."""
    rng = np.random.default_rng(165)
    n = 80
    params = random_parameters(rng, tables, "total") | physiology(0.002, 0.002, "first_order")
    inputs = Inputs(angles=random_angles(rng, n), forces=random_forces(rng, n))
    h = np.full(n, 0.005)
    t = np.arange(n) * 0.005
    fmu = run_fmu(unpacked_fmu, tables, params, inputs, t, h)
    assert_agree(fmu, run_reference(tables, params, inputs, t, h), TOLERANCE, label="h > d ")
    # step k (row k + 1) uses the sample of step k - 1 (set as row k); step 0 the initial inputs
    np.testing.assert_array_equal(fmu["angles"][2:], inputs.angles[1:-1])
    np.testing.assert_array_equal(fmu["forces"][1], inputs.forces[0])


# ------------------------------------------------------------------ semantics by hand

def test_sample_selection_with_a_delay_of_whole_steps(unpacked_fmu, tables: Tables) -> None:
    """h = 1 ms, d = 20 ms: t_n - d lands on t_(n-20) up to rounding; the tolerance makes step n use the
    sample of step n - 20, and steps before t_start + d the initial inputs."""
    rng = np.random.default_rng(166)
    n, lag = 100, 20
    t0 = 0.3
    params = random_parameters(rng, tables, "posture") | physiology(0.001 * lag, 0.001 * lag, "off")
    inputs = Inputs(angles=random_angles(rng, n), forces=random_forces(rng, n))
    t = t0 + np.arange(n) * 0.001          # t_n - d is not always exactly a t_k in floating point
    h = np.full(n, 0.001)
    directory, md = unpacked_fmu
    names = output_names(tables)
    with FmuDriver(None, instance_name="selection", unpacked=(directory, md)) as fmu:
        fmu.set(params)
        set_reals(fmu, *inputs.named(tables, 0))
        fmu.initialize(start_time=t0)
        for step in range(n):
            set_reals(fmu, *inputs.named(tables, step + 1))
            fmu.step(float(t[step]), float(h[step]))
            used = fmu.get_reals(names["angles"])
            expected = inputs.angles[0] if step < lag else inputs.angles[step - lag + 1]
            np.testing.assert_array_equal(used, expected, err_msg=f"step {step}")
            np.testing.assert_array_equal(fmu.get_reals(names["forces"]),
                                          inputs.forces[0] if step < lag else inputs.forces[step - lag + 1])


def test_derivative_is_kept_when_the_same_sample_is_used_again(unpacked_fmu, tables: Tables) -> None:
    """Steps of 0.2 ms with a 0.5 ms delay after 1 ms steps: several steps use the same sample, so e is
    unchanged and D_n = D_(n-1); the integral keeps growing with e h."""
    rng = np.random.default_rng(167)
    params = random_parameters(rng, tables, "posture") | physiology(0.0025, 0.0, "off")
    params |= {f"posture.ki.{j}": 0.0 for j in tables.joint_names}
    h = np.array([0.001] * 10 + [0.0002] * 15)
    t = np.concatenate([[0.0], np.cumsum(h)[:-1]])
    n = len(h)
    inputs = Inputs(angles=random_angles(rng, n), forces=random_forces(rng, n))
    fmu = run_fmu(unpacked_fmu, tables, params, inputs, t, h)
    assert_agree(fmu, run_reference(tables, params, inputs, t, h), TOLERANCE, label="same sample ")
    kp = np.array([params[f"posture.kp.{j}"] for j in tables.joint_names])
    kd = np.array([params[f"posture.kd.{j}"] for j in tables.joint_names])
    e = fmu["angles"][0] - fmu["angles"]            # targets = initial angles
    derivative = (fmu["u"] - kp * e) / kd           # kI = 0: u = kP e + kD D
    same = np.flatnonzero((np.abs(np.diff(fmu["angles"], axis=0)).max(axis=1) == 0.0)[1:]) + 2
    assert len(same) >= 5
    for row in same:
        np.testing.assert_allclose(derivative[row], derivative[row - 1], rtol=1e-9, atol=1e-9)
    assert np.abs(derivative[same]).max() > 1e-3   # a real derivative was carried over


def test_activation_dynamics_follow_the_exact_first_order_solution(unpacked_fmu, tables: Tables) -> None:
    """Excitation held by constant inputs: a_(n+1) = u + (a_n - u) exp(-h/tau), rising with tau_act and
    falling with tau_deact, starting from a_0 = u_0 (the occupant in equilibrium)."""
    params = {"mode": "posture", "activation.dynamics": "first_order", "activation.tau_act": 0.012,
              "activation.tau_deact": 0.047, "posture.target_from_initial": False}
    names = output_names(tables)
    directory, md = unpacked_fmu
    with FmuDriver(None, instance_name="dynamics", unpacked=(directory, md)) as fmu:
        fmu.set(params)
        fmu.initialize()
        a = fmu.get_reals(names["activations"])
        np.testing.assert_array_equal(a, fmu.get_reals(names["excitations"]))
        t = 0.0
        for angle, steps in ((0.4, 30), (-0.4, 30)):      # flex, then extend every joint: excitations change
            fmu.set({f"joint.{j}": angle for j in tables.joint_names})
            for k in range(steps):
                h = 0.001 * (1 + k % 3)
                fmu.step(t, h)
                t += h
                u = fmu.get_reals(names["excitations"])
                tau = np.where(u > a, 0.012, 0.047)
                expected = u + (a - u) * np.exp(-h / tau)
                np.testing.assert_allclose(fmu.get_reals(names["activations"]), expected, rtol=0, atol=1e-15)
                a = expected
        assert np.all((a >= 0.0) & (a <= 1.0))


# ------------------------------------------------------------------ the FMU state

def _drive(fmu: FmuDriver, tables: Tables, inputs: Inputs, t: np.ndarray, h: np.ndarray, start: int,
           stop: int) -> list[np.ndarray]:
    names = output_names(tables)
    rows = []
    for step in range(start, stop):
        set_reals(fmu, *inputs.named(tables, step + 1))
        fmu.step(float(t[step]), float(h[step]))
        rows.append(np.concatenate([fmu.get_reals(v) for v in names.values()]))
    return rows


@pytest.mark.parametrize("buffer_length", [4096, 12])
def test_state_restores_the_delay_history_and_the_activations_exactly(unpacked_fmu, tables: Tables,
                                                                     buffer_length: int) -> None:
    """Get the state mid-run (the ring has wrapped when buffer_length = 12), run on, restore it by
    fmi2SetFMUstate and, serialized, in a fresh instance: the continuation is bit-identical; the
    reference agrees with the restored run to 1e-12."""
    rng = np.random.default_rng([168, buffer_length])
    n, k = 60, 35
    params = random_parameters(rng, tables, "total") | physiology(0.006, 0.004, "first_order",
                                                                  **{"delay.buffer_length": buffer_length})
    inputs = Inputs(angles=random_angles(rng, n), forces=random_forces(rng, n))
    t = np.arange(n) * 0.001
    h = np.full(n, 0.001)
    directory, md = unpacked_fmu
    with FmuDriver(None, instance_name="state", unpacked=(directory, md)) as fmu:
        fmu.set(params)
        set_reals(fmu, *inputs.named(tables, 0))
        fmu.initialize()
        _drive(fmu, tables, inputs, t, h, 0, k)
        state = fmu.get_state()
        data = fmu.serialize(state)
        straight = _drive(fmu, tables, inputs, t, h, k, n)
        fmu.set_state(state)
        again = _drive(fmu, tables, inputs, t, h, k, n)
        fmu.free_state(state)
    with FmuDriver(None, instance_name="fresh", unpacked=(directory, md)) as fresh:
        _, restored = fresh.deserialize(data)
        fresh.set_state(restored)
        fresh.free_state(restored)
        elsewhere = _drive(fresh, tables, inputs, t, h, k, n)
    np.testing.assert_array_equal(np.array(again), np.array(straight))
    np.testing.assert_array_equal(np.array(elsewhere), np.array(straight))
    ref = run_reference(tables, params, inputs, t, h)
    columns = np.cumsum([0] + [len(v) for v in output_names(tables).values()])
    fmu_rows = np.array(elsewhere)
    assert_agree({key: fmu_rows[:, columns[i]:columns[i + 1]] for i, key in enumerate(output_names(tables))},
                 {key: ref[key][k + 1:] for key in output_names(tables)}, TOLERANCE, label="state ")


def test_state_sizes_grow_with_the_history_only_when_a_delay_is_set(unpacked_fmu, tables: Tables) -> None:
    directory, md = unpacked_fmu
    sizes = {}
    for label, params in (("default", {}), ("dynamics", physiology(0.0, 0.0, "first_order")),
                          ("delay", physiology(0.01, 0.0, "off", **{"delay.buffer_length": 50}))):
        with FmuDriver(None, instance_name=label, unpacked=(directory, md)) as fmu:
            fmu.set(params)
            fmu.initialize()
            for step in range(80):
                fmu.step(step * 0.001, 0.001)
            state = fmu.get_state()
            sizes[label] = len(fmu.serialize(state))
            fmu.free_state(state)
    assert sizes["dynamics"] == sizes["default"]
    assert sizes["delay"] == sizes["default"] + 50 * 8 * (1 + 36 + 4)   # the 50 samples held, nothing more


def test_corrupted_delay_memory_in_a_state_is_rejected(unpacked_fmu, tables: Tables) -> None:
    directory, md = unpacked_fmu
    with FmuDriver(None, instance_name="corrupt", unpacked=(directory, md)) as fmu:
        fmu.set(physiology(0.005, 0.005, "first_order", **{"delay.buffer_length": 16}))
        fmu.initialize()
        for step in range(30):
            fmu.step(step * 0.001, 0.001)
        state = fmu.get_state()
        good = fmu.serialize(state)
        fmu.free_state(state)
    # a state whose checksum is right but whose history holds a NaN: rebuild the checksum (FNV-1a)
    payload = bytearray(good[:-8])
    marker = np.float64(0.028).tobytes()                      # the time of the sample of step 28
    where = bytes(payload).find(marker)
    assert where > 0
    payload[where:where + 8] = np.float64(np.nan).tobytes()
    digest = 1469598103934665603
    for byte in payload:
        digest = ((digest ^ byte) * 1099511628211) % (1 << 64)
    bad = bytes(payload) + digest.to_bytes(8, "little")
    with FmuDriver(None, instance_name="victim", unpacked=(directory, md)) as victim:
        status, _ = victim.deserialize(bad, check=False)
        assert status == ERROR
        assert any("delay history" in m for m in victim.errors()), victim.errors()


# ------------------------------------------------------------------ errors

@pytest.mark.parametrize("name, value, pattern", [
    ("delay.posture", -0.01, r"delay\.posture.*>= 0"),
    ("delay.force", math.nan, r"delay\.force.*not finite"),
    ("delay.posture", math.inf, r"delay\.posture.*not finite"),
    ("activation.tau_act", 0.0, r"activation\.tau_act.*positive"),
    ("activation.tau_deact", -1.0, r"activation\.tau_deact.*positive"),
    ("delay.buffer_length", 1, r"delay\.buffer_length.*at least 2"),
    ("activation.dynamics", 3, r"activation\.dynamics.*1 \(off\) or 2 \(first_order\)"),
])
def test_bad_physiology_parameters_are_errors_naming_the_variable(unpacked_fmu, name: str, value: object,
                                                                  pattern: str) -> None:
    directory, md = unpacked_fmu
    with FmuDriver(None, instance_name="bad", unpacked=(directory, md)) as fmu:
        assert fmu.set({name: value}, check=False) == ERROR
        assert any(re.search(pattern, m) for m in fmu.errors()), fmu.errors()
        fmu.clear_messages()
        assert fmu.initialize(check=False) == OK        # nothing was set: the defaults stand
    with pytest.raises(ValueError, match=re.escape(name)):
        ReferenceController({name: value})


def test_fixed_physiology_parameters_cannot_change_after_initialization(unpacked_fmu) -> None:
    directory, md = unpacked_fmu
    with FmuDriver(None, instance_name="fixed", unpacked=(directory, md)) as fmu:
        fmu.initialize()
        for name, value in (("delay.posture", 0.01), ("activation.dynamics", "first_order"),
                            ("delay.buffer_length", 100), ("activation.tau_act", 0.02)):
            assert fmu.set({name: value}, check=False) == ERROR
            assert any(name in m and "fixed" in m for m in fmu.errors())


def test_a_delay_longer_than_the_history_is_an_error_naming_delay_step_and_buffer(unpacked_fmu,
                                                                                   tables: Tables) -> None:
    """buffer_length = 8 holds the initial sample and steps 0..6 at h = 1 ms: step 7 (t = 7 ms) still needs the
    initial inputs for a 10 ms delay, which the ring has just overwritten. The step fails and is not taken
    (the instance keeps its outputs); the reference fails at the same step."""
    params = physiology(0.010, 0.0, "off", **{"delay.buffer_length": 8, "mode": "posture"})
    directory, md = unpacked_fmu
    names = output_names(tables)
    ref = ReferenceController(params, tables=tables)
    ref.exit_initialization()
    with FmuDriver(None, instance_name="short", unpacked=(directory, md)) as fmu:
        fmu.set(params)
        fmu.initialize()
        for step in range(7):
            assert fmu.step(step * 0.001, 0.001, check=False) == OK
            ref.do_step(step * 0.001, 0.001)
        before = fmu.get_reals(names["activations"])
        assert fmu.step(0.007, 0.001, check=False) == ERROR
        message = " ".join(fmu.errors())
        assert re.search(r"delay\.posture = 0\.01 s at step 7 .*delay\.buffer_length = 8 .*>= 12", message), message
        np.testing.assert_array_equal(fmu.get_reals(names["activations"]), before)
        with pytest.raises(ValueError, match=r"delay\.posture.*step 7.*delay\.buffer_length = 8"):
            ref.do_step(0.007, 0.001)
        assert ref.step_count == 7


def test_a_failed_initialization_changes_nothing_also_the_history(unpacked_fmu, tables: Tables) -> None:
    """Outputs read in Initialization Mode start the controller (history allocated, initial sample recorded);
    a new buffer length and degenerate nodes then make fmi2ExitInitializationMode fail: the instance, its
    FMU state included, is exactly as before, and after correcting the nodes it initializes."""
    rng = np.random.default_rng(169)
    nodes = random_nodes(rng, tables, 1)[0]
    names = output_names(tables)
    directory, md = unpacked_fmu
    with FmuDriver(None, instance_name="failed_init", unpacked=(directory, md)) as fmu:
        fmu.set({"input_mode": "nodes"} | physiology(0.01, 0.01, "first_order", **{"delay.buffer_length": 40}))
        fmu.call("SetupExperiment", 0, 0.0, 0.0, 0, 0.0, check=True)
        set_reals(fmu, tables.node_input_names(), nodes.reshape(-1))
        fmu.call("EnterInitializationMode", check=True)
        first = fmu.get_reals(names["excitations"])                   # starts the controller
        fmu.set({"delay.buffer_length": 300, "activation.dynamics": "off"})
        bad = nodes.copy()
        bad[3, 1] = bad[3, 0]
        set_reals(fmu, tables.node_input_names(), bad.reshape(-1))
        state = fmu.get_state()
        before = fmu.serialize(state)
        assert fmu.call("ExitInitializationMode") == ERROR
        fmu.call("GetFMUstate", ctypes.byref(state), check=True)          # overwrites the state handle
        assert fmu.serialize(state) == before
        fmu.free_state(state)
        set_reals(fmu, tables.node_input_names(), nodes.reshape(-1))
        assert fmu.call("ExitInitializationMode") == OK
        np.testing.assert_array_equal(fmu.get_reals(names["excitations"]), first)
        np.testing.assert_array_equal(fmu.get_reals(names["activations"]), first)


def test_fmi3_fmu_has_delay_and_dynamics_like_the_fmi2_fmu(fmu_path, fmu3_path, tables: Tables) -> None:
    """The FMI 3.0 FMU (same instance layer and generated tables) with a delay on a wrapping ring and first-order
    dynamics, through a state rewind and a serialized round trip: the same outputs as the FMI 2.0 FMU."""
    rng = np.random.default_rng(170)
    n = 60
    params = random_parameters(rng, tables, "total") | physiology(0.006, 0.004, "first_order",
                                                                  **{"delay.buffer_length": 12})
    inputs = Inputs(angles=random_angles(rng, n), forces=random_forces(rng, n))
    names = output_names(tables)

    def run(path) -> np.ndarray:
        rows = []
        with FmuDriver(path, instance_name="fmi3_physiology") as fmu:
            fmu.set(params)
            set_reals(fmu, *inputs.named(tables, 0))
            fmu.initialize()
            for step in range(n):
                if step == 30:                               # save, run on, restore serialized
                    state = fmu.get_state()
                    data = fmu.serialize(state)
                    set_reals(fmu, *inputs.named(tables, step + 1))
                    fmu.step(step * 0.001, 0.001)
                    _, restored = fmu.deserialize(data)
                    fmu.set_state(restored)
                    fmu.free_state(restored)
                    fmu.free_state(state)
                set_reals(fmu, *inputs.named(tables, step + 1))
                fmu.step(step * 0.001, 0.001)
                rows.append(np.concatenate([fmu.get_reals(v) for v in names.values()]))
        return np.array(rows)

    fmi2, fmi3 = run(fmu_path), run(fmu3_path)
    np.testing.assert_allclose(fmi3, fmi2, rtol=0, atol=1e-15)
    excitation = fmi3[:, len(tables.muscle_names):2 * len(tables.muscle_names)]
    assert np.abs(fmi3[:, :len(tables.muscle_names)] - excitation).max() > 1e-4   # the dynamics act
