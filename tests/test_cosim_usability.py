"""The master as a new user meets it: --version and --help, replay of a run's own output, units in the time
series, clean errors, runs from another folder, and the rating's window, progress and units check."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim import paper_scenario, run
from cosim.core.replay import replay_file
from cosim.core.scenario import EXAMPLES, ScenarioError, load_scenario
from cosim.rating.curves import rate_files
from modelDescription.tables import Tables
from modelDescription.version import MODEL_VERSION

REPO = Path(__file__).resolve().parents[1]


def _cosim(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, cwd=cwd)


def test_version_and_help_with_examples() -> None:
    proc = _cosim("--version")
    assert proc.returncode == 0 and "muscle-controller 0." in proc.stdout and MODEL_VERSION in proc.stdout
    proc = _cosim("--help")
    assert proc.returncode == 0 and "examples" in proc.stdout and "python -m cosim run examples/" in proc.stdout
    for command in ("run", "validate", "rate", "replay", "inputs"):
        sub = _cosim(command, "--help")
        assert sub.returncode == 0 and "example" in sub.stdout, command


@pytest.fixture(scope="module")
def braced_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("braced")
    scenario = paper_scenario("braced", "5g", output_folder=folder, t_end=0.05, write_plots=False)
    assert run(scenario).complete
    return folder


def test_replay_of_a_runs_own_time_series_reproduces_its_activations(fmu_path: Path, braced_run: Path,
                                                                     tmp_path: Path, tables: Tables) -> None:
    ts = pd.read_parquet(braced_run / "timeseries.parquet")
    activations = [f"activation.{m}" for m in tables.muscle_names]
    files, used = replay_file(braced_run / "timeseries.parquet", tmp_path / "p", fmu_path)
    assert used["mode"] == "total" and used["input_mode"] == "angles"      # from the run's summary.json
    replayed = pd.read_parquet(tmp_path / "p" / "activations.parquet")
    np.testing.assert_allclose(replayed[activations].to_numpy(), ts[activations].to_numpy()[:-1], rtol=0, atol=1e-12)
    proc = _cosim("replay", str(braced_run / "timeseries.csv"), "--output", str(tmp_path / "c"))
    assert proc.returncode == 0, proc.stderr
    from_csv = pd.read_csv(tmp_path / "c" / "activations.csv")
    np.testing.assert_allclose(from_csv[activations].to_numpy(), ts[activations].to_numpy()[:-1], atol=1e-6)


def test_replay_names_a_column_that_is_not_an_input(fmu_path: Path, tmp_path: Path) -> None:
    pd.DataFrame({"time": [0.0, 0.001], "joint.neck.rotation": [0.0, 0.1], "hed.x": [0, 0]}).to_csv(
        tmp_path / "k.csv", index=False)
    proc = _cosim("replay", str(tmp_path / "k.csv"), "--output", str(tmp_path / "out"))
    assert proc.returncode == 2 and "'hed.x' is not an FMU input" in proc.stderr and "Traceback" not in proc.stderr


def test_every_column_of_the_time_series_has_its_unit(braced_run: Path, tables: Tables) -> None:
    ts = pd.read_parquet(braced_run / "timeseries.parquet")
    units = ts.attrs["units"]
    assert list(units) == list(ts.columns)
    assert units["time"] == "s" and units["head.forward_excursion"] == "m" and units["angle.neck.rotation"] == "rad"
    assert units["force.hand_r"] == "N" and units["box.hand_r.axial"] == "m" and units["force.v.hand_r"] == "1"
    assert all(units[f"activation.{m}"] == "1" for m in tables.muscle_names)
    summary = json.loads((braced_run / "summary.json").read_text())
    assert summary["units"]["activation.*"] == "1" and summary["units"]["belt.*"] == "N"


def test_a_run_from_another_folder_writes_there(fmu_path: Path, tmp_path: Path) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text((EXAMPLES / "cadaver_5g.toml").read_text().replace("end = 0.4", "end = -0.15"))
    proc = _cosim("run", str(scenario), "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "results" / "cadaver_5g" / "summary.json").is_file()


def test_a_missing_fmu_path_names_the_resolved_path_and_the_rule(tmp_path: Path) -> None:
    (tmp_path / "s.toml").write_text('[fmu]\npath = "build/MuscleController.fmu"\n')
    with pytest.raises(ScenarioError) as err:
        load_scenario(tmp_path / "s.toml")
    text = str(err.value)
    assert str(tmp_path / "build" / "MuscleController.fmu") in text and "taken from its folder" in text
    assert str(REPO / "build" / "MuscleController.fmu") in text


def _curves(tmp_path: Path, scale: float = 1.0) -> tuple[Path, Path]:
    tmp_path.mkdir(parents=True, exist_ok=True)
    t = np.linspace(0.0, 0.2, 401)
    pd.DataFrame({"time": t, "x": 0.08 * np.sin(np.pi * t / 0.2)}).to_csv(tmp_path / "sim.csv", index=False)
    pd.DataFrame({"time": t, "x": scale * 0.08 * np.sin(np.pi * (t - 0.004) / 0.2)}).to_csv(tmp_path / "test.csv",
                                                                                              index=False)
    return tmp_path / "sim.csv", tmp_path / "test.csv"


def test_rate_refuses_mm_against_m_and_accepts_the_rescaled_curve(tmp_path: Path) -> None:
    sim, test = _curves(tmp_path, scale=1000.0)
    with pytest.raises(ValueError, match="--test-scale 0.001"):
        rate_files(sim, test, "x")
    rescaled = rate_files(sim, test, "x", test_scale=0.001)
    sim_m, test_m = _curves(tmp_path / "in_m")
    assert rescaled.overall == pytest.approx(rate_files(sim_m, test_m, "x").overall, abs=1e-12)
    assert rescaled.grade in ("excellent", "good")


def test_rate_window_limits_the_interval(tmp_path: Path) -> None:
    sim, test = _curves(tmp_path)
    r = rate_files(sim, test, "x", window=(0.05, 0.15))
    assert (r.t_start, r.t_end) == pytest.approx((0.05, 0.15)) and r.samples == 1001
    with pytest.raises(ValueError, match="do not overlap"):
        rate_files(sim, test, "x", window=(1.0, 2.0))


def test_rate_command_errors_are_clean_and_progress_goes_to_stderr(tmp_path: Path) -> None:
    sim, test = _curves(tmp_path)
    proc = _cosim("rate", str(tmp_path / "nope.csv"), str(test), "--column", "x")
    assert proc.returncode == 2 and "not found" in proc.stderr and "Traceback" not in proc.stderr
    proc = _cosim("rate", str(sim), str(test), "--column", "x", "--json", "--window", "0", "0.1")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["t_end"] == pytest.approx(0.1)
    assert "ISO/TS 18571" in proc.stderr          # the progress of the four ratings


def test_plots_take_plain_data_and_know_nothing_of_the_master() -> None:
    import ast
    tree = ast.parse((REPO / "cosim" / "views" / "plots.py").read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | \
        {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not {m for m in imported if m and ("master" in m or m.startswith(("cosim", ".")))}, imported
