"""ISO/TS 18571 objective rating of a simulated curve against a test curve.

The metric is the one of the `objective-rating-metrics` package, computed by its vectorised twin
`cosim.rating.iso18571` (same formulas, agreement to rounding; the package stays the test oracle); this module brings
both curves onto the common time base the standard requires (10 kHz over the interval they share, optionally
narrowed to a window) and refuses a pair whose magnitudes differ by a factor of about 1000 (mm against m).
"""
from __future__ import annotations

import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from cosim.rating import iso18571
from cosim.shared.files import read_table

SAMPLE_RATE_HZ = 10_000.0  # ISO/TS 18571: both signals sampled at 10 kHz on one time base

# The metric's slope part smooths the derivative over 9 samples and its phase part shifts by up to 20 % of
# the length, so it needs a few hundred samples to mean anything; below 100 (10 ms) it is undefined or
# crashes inside the package. Impact signals are 100 ms or longer.
MIN_SAMPLES = 100

# ISO/TS 18571 sliding scale (grade thresholds on the overall rating).
GRADES = ((0.94, "excellent"), (0.80, "good"), (0.58, "fair"))

UNIT_FACTOR_BAND = (10 ** 2.5, 10 ** 3.5)   # peak ratios around 1000: mm against m, or N against kN


@dataclass(frozen=True)
class Rating:
    corridor: float
    phase: float
    magnitude: float
    slope: float
    overall: float
    grade: str
    samples: int
    t_start: float
    t_end: float

    def as_dict(self) -> dict[str, float | str | int]:
        return asdict(self)


def grade(overall: float) -> str:
    for threshold, name in GRADES:
        if overall > threshold:
            return name
    return "poor"


def resample(time: np.ndarray, values: np.ndarray, t_start: float, t_end: float) -> np.ndarray:
    """Linear interpolation onto the 10 kHz grid [t_start, t_end]; returns an (n, 2) array (time, value)."""
    n = int(np.floor((t_end - t_start) * SAMPLE_RATE_HZ + 1e-9)) + 1
    grid = t_start + np.arange(n) / SAMPLE_RATE_HZ
    return np.column_stack([grid, np.interp(grid, time, values)])


def check_units(sim: np.ndarray, test: np.ndarray) -> None:
    """Refuse curves whose peak magnitudes differ by a factor of about 1000 (10^2.5 .. 10^3.5), the signature of
    mm against m (or N against kN), which ISO/TS 18571 would silently rate 'poor'."""
    peak_sim, peak_test = float(np.max(np.abs(sim))), float(np.max(np.abs(test)))
    if peak_sim == 0.0 or peak_test == 0.0:
        return
    ratio = peak_test / peak_sim
    low, high = UNIT_FACTOR_BAND
    if low <= ratio <= high or low <= 1.0 / ratio <= high:
        factor = 10.0 ** round(float(np.log10(ratio)))
        raise ValueError(
            f"the test curve's peak |value| {peak_test:.4g} is {ratio:.3g} times the simulation's {peak_sim:.4g}: "
            f"probably different units (e.g. mm against m; the simulation's time series is in s, m, rad, N). "
            f"Rescale the test curve (--test-scale {1.0 / factor:g}), or rate anyway with --no-unit-check")


def rate_curves(sim_time: np.ndarray, sim: np.ndarray, test_time: np.ndarray, test: np.ndarray,
                window: tuple[float, float] | None = None, unit_check: bool = True, progress: bool = False) -> Rating:
    """Rate `sim` against the reference `test` over the interval both cover (within `window`, if given)."""
    for label, t, v in (("simulation", sim_time, sim), ("test", test_time, test)):
        if len(t) < 2 or len(t) != len(v):
            raise ValueError(f"{label} curve needs at least two samples and equal time/value lengths")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ValueError(f"{label} curve contains NaN or infinite values")
        if np.any(np.diff(t) <= 0):
            raise ValueError(f"{label} curve: time must increase strictly")
    t_start, t_end = max(sim_time[0], test_time[0]), min(sim_time[-1], test_time[-1])
    if window is not None:
        if not window[1] > window[0]:
            raise ValueError(f"window {window[0]}..{window[1]} s is empty: T1 must be greater than T0")
        t_start, t_end = max(t_start, window[0]), min(t_end, window[1])
    if t_end <= t_start:
        raise ValueError(f"the curves do not overlap in time (simulation {sim_time[0]}..{sim_time[-1]} s, "
                         f"test {test_time[0]}..{test_time[-1]} s" + (f", window {window[0]}..{window[1]} s)"
                                                                      if window else ")"))
    samples = int(np.floor((t_end - t_start) * SAMPLE_RATE_HZ + 1e-9)) + 1
    if samples < MIN_SAMPLES:
        raise ValueError(f"the curves overlap for {1000 * (t_end - t_start):.2f} ms ({samples} samples at 10 kHz); "
                         f"the rating needs at least {MIN_SAMPLES} samples ({1000 * MIN_SAMPLES / SAMPLE_RATE_HZ:.0f} ms)")
    ref = resample(test_time, test, t_start, t_end)
    cmp_ = resample(sim_time, sim, t_start, t_end)
    if unit_check:
        check_units(cmp_[:, 1], ref[:, 1])
    from tqdm import tqdm
    reference, comparison = ref[:, 1], cmp_[:, 1]
    steps = ("time shift", "corridor", "phase", "magnitude", "slope")
    with tqdm(total=len(steps), disable=not progress, desc="ISO/TS 18571", unit="rating", file=sys.stderr,
              leave=False, bar_format="{desc}: {n}/{total} {postfix}") as bar:
        bar.set_postfix_str(steps[0])
        n_eps = iso18571.best_shift(reference, comparison)
        t_ts, cae_ts = iso18571.shifted(reference, comparison, n_eps)
        ratings = {"corridor": lambda: iso18571.corridor_rating(reference, comparison),
                   "phase": lambda: iso18571.phase_rating(len(reference), abs(n_eps)),
                   "magnitude": lambda: iso18571.magnitude_rating(t_ts, cae_ts),
                   "slope": lambda: iso18571.slope_rating(t_ts, cae_ts)}
        scores = {}
        for name in steps[1:]:
            bar.update(1)
            bar.set_postfix_str(name)
            scores[name] = ratings[name]()
        bar.update(1)
    overall = iso18571.Scores(**scores).overall
    return Rating(**scores, overall=overall, grade=grade(overall), samples=len(ref), t_start=float(t_start),
                  t_end=float(t_end))


def rate_files(sim_file: Path, test_file: Path, column: str, time_column: str = "time",
               test_column: str | None = None, window: tuple[float, float] | None = None, test_scale: float = 1.0,
               unit_check: bool = True, progress: bool = False) -> Rating:
    """Rate column `column` of `sim_file` against `test_column` (default: the same name) of `test_file`
    (CSV or Parquet); the test values are multiplied by `test_scale` first."""
    if not (np.isfinite(test_scale) and test_scale != 0.0):
        raise ValueError(f"test scale {test_scale} must be a finite, non-zero factor")
    curves = []
    for path, col, what in ((sim_file, column, "simulation"), (test_file, test_column or column, "test")):
        df = read_table(path, what)
        for c in (time_column, col):
            if c not in df.columns:
                raise ValueError(f"{what} file {path}: no column '{c}' (columns: "
                                 f"{', '.join(map(str, df.columns[:12]))}{', ...' if len(df.columns) > 12 else ''})")
        try:
            curves.append((df[time_column].to_numpy(float), df[col].to_numpy(float)))
        except (TypeError, ValueError):
            raise ValueError(f"{what} file {path}: columns '{time_column}' and '{col}' must hold numbers") from None
    (ts, vs), (tt, vt) = curves
    return rate_curves(ts, vs, tt, vt * test_scale, window=window, unit_check=unit_check, progress=progress)
