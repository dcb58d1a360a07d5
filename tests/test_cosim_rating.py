"""ISO/TS 18571 rating through the `rate` command and API."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from objective_rating_metrics.rating import ISO18571

from cosim.rating.curves import SAMPLE_RATE_HZ, grade, rate_curves, rate_files

REPO = Path(__file__).resolve().parents[1]


def _sine(t: np.ndarray, shift: float = 0.0, scale: float = 1.0) -> np.ndarray:
    return scale * np.sin(2 * np.pi * 5.0 * (t - shift)) * np.exp(-3 * t)


def test_identical_curves_rate_one() -> None:
    t = np.linspace(0.0, 0.2, 201)   # 1 kHz, resampled to 10 kHz inside
    r = rate_curves(t, _sine(t), t, _sine(t))
    assert r.overall == pytest.approx(1.0, abs=1e-12)
    assert r.grade == "excellent"
    assert r.samples == int(0.2 * SAMPLE_RATE_HZ) + 1


@pytest.mark.parametrize("shift, scale", [(0.004, 1.0), (0.0, 0.8), (0.002, 1.2)])
def test_shifted_or_scaled_sine_equals_the_package_result(shift: float, scale: float) -> None:
    t = np.arange(0, 2001) / SAMPLE_RATE_HZ   # already on the 10 kHz grid: resampling is the identity
    ref, sim = _sine(t), _sine(t, shift, scale)
    ours = rate_curves(t, sim, t, ref)
    iso = ISO18571(np.column_stack([t, ref]), np.column_stack([t, sim]))
    assert ours.overall == pytest.approx(iso.overall_rating(ndigits=-1), abs=1e-12)
    assert ours.corridor == pytest.approx(iso.corridor_rating(ndigits=-1), abs=1e-12)
    assert ours.phase == pytest.approx(iso.phase_rating(ndigits=-1), abs=1e-12)
    assert ours.magnitude == pytest.approx(iso.magnitude_rating(ndigits=-1), abs=1e-12)
    assert ours.slope == pytest.approx(iso.slope_rating(ndigits=-1), abs=1e-12)
    assert ours.overall < 1.0


def test_grades_follow_the_sliding_scale() -> None:
    assert [grade(x) for x in (0.95, 0.9, 0.6, 0.5)] == ["excellent", "good", "fair", "poor"]


def test_bad_curves_are_rejected() -> None:
    t = np.linspace(0, 1, 11)
    with pytest.raises(ValueError, match="NaN"):
        rate_curves(t, np.full(11, np.nan), t, t)
    with pytest.raises(ValueError, match="overlap"):
        rate_curves(t, t, t + 2.0, t)


def test_rate_command(tmp_path: Path) -> None:
    t = np.linspace(0.0, 0.2, 401)
    pd.DataFrame({"time": t, "force": _sine(t)}).to_csv(tmp_path / "sim.csv", index=False)
    pd.DataFrame({"time": t, "force": _sine(t, 0.003)}).to_csv(tmp_path / "test.csv", index=False)
    proc = subprocess.run([sys.executable, "-m", "cosim", "rate", str(tmp_path / "sim.csv"), str(tmp_path / "test.csv"),
                           "--column", "force", "--json"], capture_output=True, text=True, cwd=REPO, check=True)
    out = json.loads(proc.stdout)
    assert out == pytest.approx(rate_files(tmp_path / "sim.csv", tmp_path / "test.csv", "force").as_dict())
    proc = subprocess.run([sys.executable, "-m", "cosim", "rate", str(tmp_path / "sim.csv"), str(tmp_path / "test.csv"),
                           "--column", "nope"], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2 and "'nope'" in proc.stderr
