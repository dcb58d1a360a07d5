"""Fault tests of the master with real processes and real signals.

Every test checks the output folder afterwards: it holds exactly one run's set (every file of the same
run, no file truncated) or the previous set untouched, and nothing stale is left beside it (no lock, no
temporary or trash folder, no unpacked FMU). Phases are reached deterministically with the test-only
COSIM_TEST_PAUSE_AT variable (cosim/shared/signals.py).

COSIM_FAULT_REPEATS=N repeats the signal and concurrency tests N times (default 1; run it with 50 once,
outside CI: `COSIM_FAULT_REPEATS=50 .venv/bin/python -m pytest -n 2 tests/test_cosim_faults.py`).
"""
from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

REPO = Path(__file__).resolve().parents[1]
REPEATS = range(int(os.environ.get("COSIM_FAULT_REPEATS", "1")))
UMASK = 0o027                      # the children's umask: files 0640, folders 0750
ROWS = 51                          # the quick scenario: -0.2 .. -0.15 s at 1 ms
RUN_FILES = {"timeseries.parquet", "timeseries.csv", "summary.json", "head_path.png", "forces.png"}


def _scenario(tmp_path: Path, fmu_path: Path, name: str, end: float = -0.15) -> Path:
    f = tmp_path / f"{name}.toml"
    f.write_text(f'name = "{name}"\n[time]\nstart = -0.2\nend = {end}\nstep = 0.001\n'
                 f'[fmu]\npath = "{fmu_path}"\n[plant]\nsettle_time = 0.05\nrelease_time = 0.02\n')
    return f


class Run:
    """`python -m cosim run` as a child process with its own TMPDIR and umask."""

    def __init__(self, scenario: Path, out: Path, tmpdir: Path, pause: str | None = None) -> None:
        env = {**os.environ, "TMPDIR": str(tmpdir)}
        env.pop("COSIM_TEST_PAUSE_AT", None)
        if pause:
            env["COSIM_TEST_PAUSE_AT"] = pause
        self.proc = subprocess.Popen([sys.executable, "-m", "cosim", "run", str(scenario), "--quiet",
                                      "--output", str(out)], cwd=REPO, env=env, text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     preexec_fn=lambda: os.umask(UMASK))
        self.stderr = ""

    def wait_for_pause(self, timeout: float = 600.0) -> None:   # generous: a loaded CI machine
        deadline = time.monotonic() + timeout
        assert self.proc.stderr is not None
        while time.monotonic() < deadline:
            line = self.proc.stderr.readline()
            self.stderr += line
            if "cosim: test pause at" in line:
                return
            if not line and self.proc.poll() is not None:
                break
        raise AssertionError(f"the run never paused; stderr:\n{self.stderr}")

    def finish(self, timeout: float = 600.0) -> int:
        out, err = self.proc.communicate(timeout=timeout)
        self.stderr += err
        return self.proc.returncode


def check_one_set(folder: Path, tmpdir: Path | None = None) -> dict:
    """The folder holds exactly one run's complete set of files; nothing stale beside it. Returns the summary."""
    assert folder.is_dir(), f"no output folder {folder}"
    names = {p.name for p in folder.iterdir()}
    assert names <= set(RUN_FILES), f"stale or foreign files: {sorted(names - set(RUN_FILES))}"
    for required in ("summary.json", "timeseries.parquet", "timeseries.csv"):
        assert required in names, f"truncated set: {required} missing ({sorted(names)})"
    summary = json.loads((folder / "summary.json").read_text())
    run_id = pq.read_metadata(folder / "timeseries.parquet").metadata[b"run_id"].decode()
    assert run_id == summary["run_id"], "mixed set: the time series is of another run than the summary"
    parquet = pd.read_parquet(folder / "timeseries.parquet")
    csv = pd.read_csv(folder / "timeseries.csv")
    assert len(parquet) == len(csv) == summary["rows"], "truncated or mixed set: row counts differ"
    if len(parquet):
        assert (csv["time"] - parquet["time"]).abs().max() < 1e-9, "mixed set: CSV and Parquet differ"
        assert list(csv.columns) == list(parquet.columns)
    figures = {"head_path.png", "forces.png"} & names
    if summary["complete"]:
        assert summary["interrupted"] is None and summary["error"] is None
        assert figures == {"head_path.png", "forces.png"}, "a complete set lacks its figures"
    else:
        assert summary["error"]
    for name in names:
        mode = (folder / name).stat().st_mode & 0o777
        assert mode == 0o666 & ~UMASK, f"{name} has mode {oct(mode)}, not from the umask"
    leftovers = [p.name for p in folder.parent.iterdir()
                 if p.name.startswith(f".{folder.name}.") or p.name == f"{folder.name}.lock"]
    assert not leftovers, f"stale files beside the folder: {leftovers}"
    if tmpdir is not None:
        assert not list(tmpdir.iterdir()), f"stale temporary files: {list(tmpdir.iterdir())}"
    return summary


@pytest.fixture(scope="module")
def previous_set(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One complete earlier run, copied into each test's output folder."""
    root = tmp_path_factory.mktemp("previous")
    tmpdir = root / "tmp"
    tmpdir.mkdir()
    r = Run(_scenario(root, fmu_path, "previous"), root / "out", tmpdir)
    assert r.finish() == 0, r.stderr
    check_one_set(root / "out", tmpdir)
    return root / "out"


@pytest.fixture
def place(tmp_path: Path, previous_set: Path) -> tuple[Path, Path, str]:
    """(output folder holding the previous set, TMPDIR, the previous run id)."""
    out = tmp_path / "results" / "out"
    out.parent.mkdir()
    shutil.copytree(previous_set, out)
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    return out, tmpdir, json.loads((out / "summary.json").read_text())["run_id"]


PHASE_ROWS = {"lock": 0, "setup": 0, "steps": ROWS // 2, "write": ROWS}
PHASE_NAMES = {"lock": "set-up", "setup": "set-up", "steps": "step loop", "write": "write phase"}


@pytest.mark.parametrize("repeat", REPEATS)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("phase", ["imports", "lock", "setup", "steps", "write"])
def test_a_signal_in_any_phase_leaves_one_whole_set(phase: str, signum: int, repeat: int, fmu_path: Path,
                                                    tmp_path: Path, place: tuple[Path, Path, str]) -> None:
    out, tmpdir, previous_id = place
    r = Run(_scenario(tmp_path, fmu_path, "new"), out, tmpdir, pause=phase)
    r.wait_for_pause()
    r.proc.send_signal(signum)
    code = r.finish()
    assert code == 128 + signum, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    summary = check_one_set(out, tmpdir)
    if phase == "imports":   # the run had not started: the previous set stays
        assert summary["run_id"] == previous_id and summary["complete"]
        return
    assert summary["run_id"] != previous_id and summary["name"] == "new"
    assert summary["complete"] is False
    assert summary["interrupted"]["signal"] == signal.Signals(signum).name
    assert summary["interrupted"]["phase"] == PHASE_NAMES[phase]
    assert summary["rows"] == PHASE_ROWS[phase]
    assert signal.Signals(signum).name in summary["error"] and PHASE_NAMES[phase] in summary["error"]
    if summary["rows"]:
        assert summary["interrupted"]["time_s"] == pytest.approx(-0.2 + (summary["rows"] - 1) * 0.001)
    assert signal.Signals(signum).name in r.stderr and str(out) in r.stderr   # the user is told


@pytest.mark.parametrize("repeat", REPEATS)
def test_a_signal_at_a_random_moment_leaves_one_whole_set(repeat: int, fmu_path: Path, tmp_path: Path,
                                                          place: tuple[Path, Path, str]) -> None:
    out, tmpdir, previous_id = place
    r = Run(_scenario(tmp_path, fmu_path, "new"), out, tmpdir)
    time.sleep(random.uniform(0.0, 4.0))
    signum = random.choice([signal.SIGINT, signal.SIGTERM])
    if r.proc.poll() is None:
        r.proc.send_signal(signum)
    code = r.finish()
    # -signum, or CPython's "init_import_site" fatal error (exit 1): the signal came during interpreter
    # start-up, before the first line of cosim ran; the folder is checked all the same
    startup = code == -signum or (code == 1 and "init_import_site" in r.stderr)
    assert code in (0, 128 + signum) or startup, r.stderr
    assert startup or "Traceback" not in r.stderr, r.stderr
    summary = check_one_set(out, tmpdir)
    if code == 0:
        assert summary["complete"] and summary["name"] == "new"
    elif summary["run_id"] != previous_id:   # the run had started: its set, cut short, or whole if committed
        assert summary["name"] == "new"
        # whole if the signal came after the commit: while exiting (message), or in the interpreter's own
        # teardown, where Python has put the default handlers back (killed, -signum)
        assert summary["complete"] is False or "outside a run" in r.stderr or code == -signum, r.stderr


@pytest.mark.parametrize("repeat", REPEATS)
def test_a_second_run_into_a_busy_folder_is_refused_naming_the_holder(repeat: int, fmu_path: Path, tmp_path: Path,
                                                                      place: tuple[Path, Path, str]) -> None:
    out, tmpdir, previous_id = place
    first = Run(_scenario(tmp_path, fmu_path, "first"), out, tmpdir, pause="lock")
    first.wait_for_pause()
    second = Run(_scenario(tmp_path, fmu_path, "second"), out, tmpdir)
    assert second.finish() == 1
    assert f"process {first.proc.pid}" in second.stderr and "in use" in second.stderr, second.stderr
    assert json.loads((out / "summary.json").read_text())["run_id"] == previous_id   # untouched meanwhile
    first.proc.send_signal(signal.SIGUSR1)   # resume
    assert first.finish() == 0, first.stderr
    summary = check_one_set(out, tmpdir)
    assert summary["name"] == "first" and summary["complete"]


@pytest.mark.parametrize("repeat", REPEATS)
def test_concurrent_runs_into_one_folder_leave_one_run_set(repeat: int, fmu_path: Path, tmp_path: Path,
                                                           place: tuple[Path, Path, str]) -> None:
    out, tmpdir, _ = place
    runs = [Run(_scenario(tmp_path, fmu_path, name, end), out, tmpdir)
            for name, end in (("a", -0.15), ("b", -0.16))]
    codes = [r.finish() for r in runs]
    assert 0 in codes and set(codes) <= {0, 1}, [r.stderr for r in runs]
    for r, code in zip(runs, codes):
        if code == 1:
            assert "in use by another run" in r.stderr, r.stderr
    summary = check_one_set(out, tmpdir)
    assert summary["complete"]
    assert codes[["a", "b"].index(summary["name"])] == 0   # the set is the one of a run that succeeded
    assert summary["rows"] == {"a": ROWS, "b": ROWS - 10}[summary["name"]]


def test_a_lock_whose_process_is_gone_is_taken_over(fmu_path: Path, tmp_path: Path,
                                                    place: tuple[Path, Path, str]) -> None:
    out, tmpdir, _ = place
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock = out.with_name("out.lock")
    lock.write_text(f"{dead.pid}\n")
    r = Run(_scenario(tmp_path, fmu_path, "new"), out, tmpdir)
    assert r.finish() == 0, r.stderr
    assert check_one_set(out, tmpdir)["name"] == "new"


def test_a_lock_of_a_live_process_is_respected(fmu_path: Path, tmp_path: Path, place: tuple[Path, Path, str]) -> None:
    out, tmpdir, previous_id = place
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        lock = out.with_name("out.lock")
        lock.write_text(f"{holder.pid}\n")
        r = Run(_scenario(tmp_path, fmu_path, "new"), out, tmpdir)
        assert r.finish() == 1
        assert f"process {holder.pid}" in r.stderr, r.stderr
        assert lock.read_text() == f"{holder.pid}\n"
        assert json.loads((out / "summary.json").read_text())["run_id"] == previous_id
    finally:
        holder.kill()
        holder.wait()


def test_a_run_killed_outright_is_cleaned_up_by_the_next(fmu_path: Path, tmp_path: Path,
                                                         place: tuple[Path, Path, str]) -> None:
    out, tmpdir, previous_id = place
    r = Run(_scenario(tmp_path, fmu_path, "killed"), out, tmpdir, pause="write")
    r.wait_for_pause()
    r.proc.kill()   # SIGKILL: no handler runs, so leftovers stay
    r.finish()
    assert json.loads((out / "summary.json").read_text())["run_id"] == previous_id   # still the previous set
    assert out.with_name("out.lock").exists() and list(out.parent.glob(".out.tmp-*"))
    shutil.rmtree(tmpdir)
    tmpdir.mkdir()   # the killed run's unpacked FMU is beyond any cleanup; the next run must not leave one
    nxt = Run(_scenario(tmp_path, fmu_path, "next"), out, tmpdir)
    assert nxt.finish() == 0, nxt.stderr
    assert check_one_set(out, tmpdir)["name"] == "next"


def test_a_crash_between_the_two_renames_is_repaired(tmp_path: Path) -> None:
    from cosim.core.outputs import ResultFolder
    folder = tmp_path / "out"
    token = "999999-deadbeef"
    new, trash = tmp_path / f".out.tmp-{token}", tmp_path / f".out.trash-{token}"
    new.mkdir()
    (new / "summary.json").write_text("{}")
    trash.mkdir()
    (trash / "summary.json").write_text('{"old": true}')
    with ResultFolder(folder):
        assert (folder / "summary.json").read_text() == "{}"   # the complete new set, not the old one
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def _read_only(path: Path) -> None:
    if os.geteuid() != 0:
        path.chmod(0o555)
        return
    if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(path)]).returncode != 0:
        pytest.skip("root without chattr +i: no way to make a folder read-only here")


def _writable(path: Path) -> None:
    if os.geteuid() == 0:
        subprocess.run(["chattr", "-i", str(path)], check=False)
    path.chmod(0o755)


@pytest.mark.parametrize("problem", ["file_in_the_way", "below_a_file", "read_only_parent", "read_only_folder",
                                     "foreign_files"])
def test_output_folder_problems_are_found_before_the_plant_is_built(problem: str, fmu_path: Path,
                                                                    tmp_path: Path) -> None:
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    base = tmp_path / "place"
    base.mkdir()
    out = base / "out"
    guarded = None
    if problem == "file_in_the_way":
        out.write_text("a file")
    elif problem == "below_a_file":
        (base / "file").write_text("a file")
        out = base / "file" / "deeper" / "out"
    elif problem == "read_only_parent":
        guarded = base
    elif problem == "read_only_folder":
        out.mkdir()
        (out / "summary.json").write_text("{}")
        guarded = out
    else:
        out.mkdir()
        (out / "thesis.docx").write_text("precious")
    if guarded is not None:
        _read_only(guarded)
    try:
        # the pause at set-up would hang the run if it got that far: it must stop before
        r = Run(_scenario(tmp_path, fmu_path, "new"), out, tmpdir, pause="setup")
        code = r.finish()
    finally:
        if guarded is not None:
            _writable(guarded)
    assert code == 1, r.stderr
    assert "test pause" not in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert f"output folder {out}" in r.stderr, r.stderr
    assert not list(tmpdir.iterdir())
    assert not [p for p in base.iterdir() if p.name.endswith(".lock") or p.name.startswith(".out.")]
    if problem == "foreign_files":
        assert (out / "thesis.docx").read_text() == "precious"


def test_the_python_api_raises_output_errors_before_running(fmu_path: Path, tmp_path: Path) -> None:
    from cosim import paper_scenario, run
    from cosim.core.outputs import OutputError
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="is a file"):
        run(paper_scenario("cadaver", "5g", fmu_path=fmu_path, output_folder=tmp_path / "file" / "out"))
