"""Property tests (hypothesis) of the inputs users write: scenarios, pulses, rating curves.

Each property holds for every input hypothesis generates: a valid input gives a result with the
stated invariants, any other input a clear error of the documented type, never another exception.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim.core.scenario import _SCHEMA, ScenarioError, scenario_from_dict
from cosim.rating.curves import MIN_SAMPLES, SAMPLE_RATE_HZ, rate_curves, resample
from plant.pulse import Pulse

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

scalars = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(allow_nan=True),
                    st.text(max_size=12))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8),
                                                                                             inner, max_size=3),
                      max_leaves=6)
known_keys = st.sampled_from(sorted(_SCHEMA))


def _nest(flat: dict[str, object]) -> dict:
    out: dict = {}
    for key, value in flat.items():
        *parents, last = key.split(".")
        node = out
        for p in parents:
            node = node.setdefault(p, {}) if isinstance(node.get(p, {}), dict) else {}
        node[last] = value
    return out


@SETTINGS
@given(flat=st.dictionaries(st.one_of(known_keys, st.text(max_size=10)), values, max_size=6))
def test_any_scenario_gives_a_scenario_or_a_scenario_error(flat: dict, tmp_path: Path) -> None:
    try:
        s = scenario_from_dict(_nest(flat), tmp_path)
    except ScenarioError as exc:
        assert str(exc).startswith("scenario ")   # names the key or the table
        return
    assert s.t_end > s.t_start and s.step > 0
    assert s.t_start + s.n_steps * s.step == pytest.approx(s.t_end, rel=1e-9, abs=1e-12)
    for name in ("peak_g", "delta_v_kmh", "pulse_start", "t_start", "t_end", "step", "max_speed"):
        assert math.isfinite(getattr(s, name))
    assert s.output_folder is not None


@SETTINGS
@given(start=st.floats(-10, 10), steps=st.integers(1, 5000), step=st.sampled_from([1e-4, 2.5e-4, 5e-4, 1e-3, 2e-3]))
def test_a_whole_number_of_steps_is_accepted_and_ends_on_time(start: float, steps: int, step: float,
                                                             tmp_path: Path) -> None:
    end = start + steps * step
    s = scenario_from_dict({"time": {"start": start, "end": end, "step": step}}, tmp_path)
    assert s.n_steps == steps
    assert s.t_start + s.n_steps * s.step == pytest.approx(end, rel=1e-12, abs=1e-12)


@SETTINGS
@given(name=st.text(min_size=1, max_size=20))
def test_any_accepted_name_keeps_the_default_folder_in_results(name: str, tmp_path: Path) -> None:
    try:
        s = scenario_from_dict({"name": name}, tmp_path)
    except ScenarioError as exc:
        assert "'name'" in str(exc)
        return
    assert s.output_folder.parent == (Path.cwd() / "results").resolve() and s.output_folder.name == name


finite = st.floats(allow_nan=False, allow_infinity=False)


@SETTINGS
@given(peak_g=st.floats(0.1, 100), dv=st.floats(0.1, 100), t0=st.floats(-1, 1),
       a=st.floats(-1, 2), b=st.floats(-1, 2))
def test_a_half_sine_integrates_to_its_delta_v(peak_g: float, dv: float, t0: float, a: float, b: float) -> None:
    p = Pulse.half_sine(peak_g, dv, t_start=t0)
    assert p.delta_v() == pytest.approx(dv / 3.6, rel=1e-12)
    assert p.velocity_change(t0 - 1, p.t_end + 1) == pytest.approx(dv / 3.6, rel=1e-9)
    lo, hi = min(a, b), max(a, b)
    assert 0.0 <= p.acceleration(a) <= p.peak * (1 + 1e-12)
    assert p.velocity_change(t0 - 1, lo) + p.velocity_change(lo, hi) == pytest.approx(
        p.velocity_change(t0 - 1, hi), rel=1e-9, abs=1e-12)
    if hi > lo:
        assert p.mean_acceleration(lo, hi) * (hi - lo) == pytest.approx(p.velocity_change(lo, hi), rel=1e-9, abs=1e-12)


@SETTINGS
@given(peak_g=st.one_of(finite, st.just(math.nan), st.just(math.inf)), dv=st.one_of(finite, st.just(math.inf)),
       t0=st.one_of(finite, st.just(math.nan)))
def test_a_half_sine_is_valid_or_a_value_error(peak_g: float, dv: float, t0: float) -> None:
    try:
        p = Pulse.half_sine(peak_g, dv, t_start=t0)
    except ValueError:
        return
    assert p.peak > 0 and 0 < p.duration < math.inf and math.isfinite(p.delta_v())


@st.composite
def pulse_tables(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    n = draw(st.integers(2, 30))
    steps = draw(st.lists(st.floats(1e-4, 0.05), min_size=n - 1, max_size=n - 1))
    t0 = draw(st.floats(-0.5, 0.5))
    times = t0 + np.concatenate([[0.0], np.cumsum(steps)])
    accel = np.array(draw(st.lists(st.floats(-50, 500), min_size=n, max_size=n)))
    return times, accel


def _write(path: Path, times: np.ndarray, accel: np.ndarray, header: str = "time,acceleration") -> Path:
    path.write_text(header + "\n" + "".join(f"{float(t)!r},{float(a)!r}\n" for t, a in zip(times, accel)))
    return path


@SETTINGS
@given(table=pulse_tables())
def test_a_pulse_table_integrates_by_the_trapezoid_rule(table: tuple, tmp_path: Path) -> None:
    times, accel = table
    p = Pulse.from_csv(_write(tmp_path / "p.csv", times, accel))
    expected = float(np.sum(0.5 * (accel[1:] + accel[:-1]) * np.diff(times)))
    assert p.delta_v() == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert p.acceleration(times[0] - 1.0) == 0.0 and p.acceleration(times[-1] + 1.0) == 0.0
    mid = 0.5 * (times[0] + times[-1])
    assert p.velocity_change(times[0], mid) + p.velocity_change(mid, times[-1]) == pytest.approx(
        p.delta_v(), rel=1e-9, abs=1e-9)


@SETTINGS
@given(table=pulse_tables(), row=st.integers(0, 29), column=st.integers(0, 1),
       bad=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_a_non_finite_pulse_value_is_rejected_at_load(table: tuple, row: int, column: int, bad: float,
                                                     tmp_path: Path) -> None:
    times, accel = (np.array(table[0]), np.array(table[1]))
    row %= len(times)
    (times if column == 0 else accel)[row] = bad
    with pytest.raises(ValueError, match="not finite"):
        Pulse.from_csv(_write(tmp_path / "p.csv", times, accel))


@SETTINGS
@given(text=st.text(max_size=200))
def test_any_pulse_file_loads_or_is_a_value_error(text: str, tmp_path: Path) -> None:
    f = tmp_path / "p.csv"
    f.write_text(text, encoding="utf-8")
    try:
        p = Pulse.from_csv(f)
    except ValueError:
        return
    assert all(math.isfinite(v) for v in p.times + p.values)
    assert all(b > a for a, b in zip(p.times, p.times[1:]))


@st.composite
def curves(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    n = draw(st.integers(2, 40))
    dt = draw(st.lists(st.floats(1e-4, 2e-2), min_size=n - 1, max_size=n - 1))
    t = draw(st.floats(-0.05, 0.05)) + np.concatenate([[0.0], np.cumsum(dt)])
    v = np.array(draw(st.lists(st.floats(-1e3, 1e3), min_size=n, max_size=n)))
    return t, v


RATING_SETTINGS = settings(max_examples=40, deadline=None)


@RATING_SETTINGS
@given(sim=curves(), test=curves())
def test_a_rating_is_in_zero_one_or_a_value_error(sim: tuple, test: tuple) -> None:
    try:
        r = rate_curves(sim[0], sim[1], test[0], test[1])
    except ValueError as exc:
        assert "overlap" in str(exc) or "samples" in str(exc) or "units" in str(exc)
        return
    for name in ("corridor", "phase", "magnitude", "slope", "overall"):
        value = getattr(r, name)
        assert 0.0 <= value <= 1.0 + 1e-12 or math.isnan(value), f"{name} = {value}"
    assert r.t_start >= max(sim[0][0], test[0][0]) and r.t_end <= min(sim[0][-1], test[0][-1])
    assert r.samples == int(np.floor((r.t_end - r.t_start) * SAMPLE_RATE_HZ + 1e-9)) + 1


@RATING_SETTINGS
@given(curve=curves())
def test_a_curve_rated_against_itself_is_excellent(curve: tuple) -> None:
    t, v = curve
    v = v + np.linspace(0.0, 1.0, len(v))   # not constant (a constant curve has no shape to rate)
    if (t[-1] - t[0]) * SAMPLE_RATE_HZ < MIN_SAMPLES:
        with pytest.raises(ValueError, match="at least"):
            rate_curves(t, v, t, v)
        return
    r = rate_curves(t, v, t, v)
    assert r.grade == "excellent" and r.corridor == pytest.approx(1.0, abs=1e-12)
    grid = resample(t, v, r.t_start, r.t_end)[:, 1]
    chord = np.linspace(grid[0], grid[-1], len(grid))
    if np.max(np.abs(grid - chord)) <= 1e-6 * np.ptp(grid):
        # a straight line correlates perfectly with itself at every shift, so the standard's search for the
        # best shift (the objective-rating-metrics package's, which cosim.rating.iso18571 follows) may settle on a
        # non-zero one by rounding: the phase then drops, and the rating stays excellent
        return
    assert r.overall == pytest.approx(1.0, abs=1e-9)


@RATING_SETTINGS
@given(curve=curves(), index=st.integers(0, 39), fault=st.sampled_from(["nan", "inf", "unsorted", "short", "length"]))
def test_bad_rating_inputs_are_a_value_error(curve: tuple, index: int, fault: str) -> None:
    t, v = (np.array(curve[0]), np.array(curve[1]))
    index %= len(t)
    if fault == "nan":
        v[index] = math.nan
    elif fault == "inf":
        t[index] = math.inf
    elif fault == "unsorted":
        t[index] = t[index - 1] if index else t[1]
    elif fault == "short":
        t, v = t[:1], v[:1]
    else:
        v = v[:-1]
    with pytest.raises(ValueError):
        rate_curves(t, v, curve[0], curve[1])


@SETTINGS
@given(curve=curves(), a=st.floats(0, 1), b=st.floats(0, 1))
def test_resampling_is_on_the_10_khz_grid_inside_the_interval(curve: tuple, a: float, b: float) -> None:
    t, v = curve
    lo = t[0] + min(a, b) * (t[-1] - t[0])
    hi = t[0] + max(a, b) * (t[-1] - t[0])
    grid = resample(t, v, lo, hi)
    assert grid[0, 0] == lo and grid[-1, 0] <= hi + 1e-12
    np.testing.assert_allclose(np.diff(grid[:, 0]), 1.0 / SAMPLE_RATE_HZ, rtol=0, atol=1e-9)
    assert np.all(grid[:, 1] >= v.min() - 1e-9) and np.all(grid[:, 1] <= v.max() + 1e-9)
