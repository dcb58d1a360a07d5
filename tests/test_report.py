"""The validation report: self-contained, every section present, test curves rated, and it opens in a
real headless browser with every picture loaded."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.studies.validate import validate
from cosim.views.report import read_test_data

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--hide-scrollbars"]


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed: .ci/run installs Debian's chromium for the report tests")
        pytest.skip("chromium is not installed (apt-get install chromium); CI always runs this test")
    return exe


@pytest.fixture(scope="module")
def report_folder(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("validation")
    tests = tmp_path_factory.mktemp("test_data")
    # a user's test curves for one run: a head excursion bump and a pedal force (SI units, as the time series)
    t = np.linspace(-0.1, 0.35, 451)
    bump = np.where((t > 0) & (t < 0.3), np.sin(np.pi * np.clip(t, 0, 0.3) / 0.3) ** 2, 0.0)
    pd.DataFrame({"time": t, "head.forward_excursion": 0.07 * bump, "head.downward_excursion": 0.012 * bump,
                  "force.foot_r": 400.0 - 150.0 * bump}).to_csv(tests / "braced_5g.csv", index=False)
    validate(root, workers=2, fmu_path=fmu_path, test_data=tests)
    return root


def test_report_is_self_contained_with_every_section(report_folder: Path) -> None:
    text = (report_folder / "report.html").read_text(encoding="utf-8")
    # no picture is a link to a file: every image is embedded
    sources = re.findall(r'<img src="([^"]+)"', text)
    assert sources and all(s.startswith("data:image/png;base64,") for s in sources)
    for heading in ("Runs", "Checks", "Pulse 2.5g", "Pulse 5g", "Key frames", "Regional excursion peaks",
                    "Test data: ISO/TS 18571"):
        assert heading in text, heading
    # two head-path figures, two force figures, one key-frame strip per run, three test channels
    from cosim.studies.validate import RUN_CONDITIONS
    assert len(re.findall(r'alt="key frames ', text)) == 2 * len(RUN_CONDITIONS)
    assert len(re.findall(r'alt="head paths ', text)) == 2 and len(re.findall(r'alt="forces ', text)) == 2
    for channel in ("head.forward_excursion", "head.downward_excursion", "force.foot_r"):
        assert f"braced_5g: {channel} — overall" in text, channel
    # every check's numbers are in the report
    assert text.count("PASS") + text.count("FAIL") + text.count("INFO") >= 10


def test_report_renders_in_a_headless_browser(report_folder: Path, tmp_path: Path) -> None:
    from PIL import Image
    exe = _chromium()
    url = (report_folder / "report.html").as_uri()
    with tempfile.TemporaryDirectory() as profile:
        common = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--virtual-time-budget=10000"]
        dom = subprocess.run([*common, "--dump-dom", url], capture_output=True, text=True, timeout=120)
        shot = tmp_path / "report.png"
        subprocess.run([*common, "--window-size=1400,2400", f"--screenshot={shot}", url],
                       capture_output=True, text=True, timeout=120)
    loaded = re.search(r'data-images="(\d+)" data-images-loaded="(\d+)"', dom.stdout)
    assert loaded, "the page's load handler did not run: " + dom.stderr[-500:]
    total, ok = map(int, loaded.groups())
    assert total >= 12 and ok == total, f"{ok} of {total} pictures loaded"
    picture = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    # not blank: text, tables and plots cover a real part of the page, in more than one colour
    assert (picture.sum(axis=2) < 600).mean() > 0.03
    assert len(np.unique(picture.reshape(-1, 3)[::97], axis=0)) > 50


def test_test_data_folder_must_exist_and_files_need_time(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        read_test_data(tmp_path / "missing", ["braced_5g"])
    pd.DataFrame({"t": [0.0, 1.0], "force.foot_r": [1.0, 2.0]}).to_csv(tmp_path / "braced_5g.csv", index=False)
    with pytest.raises(ValueError, match="no 'time' column"):
        read_test_data(tmp_path, ["braced_5g"])
