"""examples/: every scenario loads and the paper's six are the ones the code uses; the finite-element route
runs and records nodes; a CSV pulse is summarised by its own values; the fmpy input files simulate."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim import load_scenario, paper_scenario, run
from cosim.core.pulse import pulse_title
from cosim.core.scenario import CONDITION_MODES, DEFAULT_SCENARIO, EXAMPLES, PAPER_PULSES, ScenarioError
from modelDescription.kinematics import joint_angles_from_nodes
from modelDescription.tables import Tables

REPO = Path(__file__).resolve().parents[1]
FMPY_CLI = [str(Path(sys.executable).parent / "fmpy")]


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_every_example_scenario_loads(path: Path) -> None:
    s = load_scenario(path)
    assert s.name == path.stem
    assert s.fmu_path.name == "MuscleController.fmu"


def test_the_paper_scenarios_are_the_example_files() -> None:
    assert load_scenario() == load_scenario(DEFAULT_SCENARIO)
    for condition in CONDITION_MODES:
        for pulse, (peak_g, dv) in PAPER_PULSES.items():
            s = paper_scenario(condition, pulse)
            assert (s.condition, s.peak_g, s.delta_v_kmh, s.pulse_kind) == (condition, peak_g, dv, "half_sine")
            assert s == load_scenario(EXAMPLES / f"{condition}_{pulse}.toml")
    with pytest.raises(ScenarioError, match="no paper scenario"):
        paper_scenario("tense", "5g")


def test_nodes_box_example_runs_and_records_nodes_that_give_its_joint_angles(fmu_path: Path, tables: Tables,
                                                                           tmp_path: Path) -> None:
    scenario = load_scenario(EXAMPLES / "nodes_box_5g.toml").replace(output_folder=tmp_path, write_plots=False,
                                                                      t_end=0.0)
    assert (scenario.input_mode, scenario.force_mode, scenario.record_nodes) == ("nodes", "box", True)
    result = run(scenario)
    assert result.complete, result.summary["error"]
    ts = pd.read_parquet(tmp_path / "timeseries.parquet")
    nodes = ts[tables.node_input_names()].to_numpy().reshape(len(ts), len(tables.bodies), 3, 3)
    angles = joint_angles_from_nodes(nodes, tables)
    np.testing.assert_allclose(angles, ts[[f"angle.{j}" for j in tables.joint_names]].to_numpy(), atol=1e-9)
    assert ts.attrs["units"]["node.head.1.x"] == "m"


def test_a_csv_pulse_is_summarised_and_titled_by_its_own_values(fmu_path: Path, tmp_path: Path) -> None:
    t = np.linspace(0.0, 0.1, 101)
    pd.DataFrame({"time": t, "deceleration_g": 3.0 * np.sin(np.pi * t / 0.1)}).to_csv(tmp_path / "p.csv", index=False)
    (tmp_path / "s.toml").write_text('name = "p"\ncondition = "cadaver"\n[pulse]\nkind = "csv"\ncsv = "p.csv"\n'
                                     '[time]\nend = 0.02\n')
    result = run(load_scenario(tmp_path / "s.toml").replace(output_folder=tmp_path / "out"))
    pulse = json.loads((tmp_path / "out" / "summary.json").read_text())["pulse"]
    assert pulse["kind"] == "csv" and pulse["peak_g"] == pytest.approx(3.0, abs=1e-9)
    assert pulse["delta_v_kmh"] == pytest.approx(3.0 * 9.80665 * 2 * 0.1 / np.pi * 3.6, rel=2e-3)
    assert "3 G p.csv" in pulse_title(pulse) and "5 G" not in pulse_title(pulse)
    from cosim.core.lockstep import figures
    head, forces = figures([result], pulse_title(pulse))
    assert "3 G" in head.axes[0].get_title() and "3 G" in forces.get_suptitle()


def test_the_csv_pulse_example_is_the_papers_5g_pulse() -> None:
    from cosim.core.pulse import describe_pulse, make_pulse
    s = load_scenario(EXAMPLES / "csv_pulse.toml")
    pulse = describe_pulse(make_pulse(s), s.pulse_csv)
    assert pulse["peak_g"] == pytest.approx(5.0, abs=1e-3) and pulse["delta_v_kmh"] == pytest.approx(9.7, rel=1e-3)


def test_a_negative_pulse_is_rejected_before_anything_runs(tmp_path: Path) -> None:
    t = np.linspace(0.0, 0.1, 101)
    pd.DataFrame({"time": t, "a": -40.0 * np.sin(np.pi * t / 0.1)}).to_csv(tmp_path / "neg.csv", index=False)
    (tmp_path / "s.toml").write_text('[pulse]\nkind = "csv"\ncsv = "neg.csv"\n')
    with pytest.raises(ScenarioError, match="flip the sign"):
        load_scenario(tmp_path / "s.toml")


@pytest.mark.parametrize("csv_name, start_values", [
    ("fmpy_input_angles_direct.csv", []),
    ("fmpy_input_nodes_box.csv", ["input_mode", "2", "force_mode", "2"]),
])
def test_the_fmpy_input_examples_simulate(fmu_path: Path, tmp_path: Path, csv_name: str,
                                          start_values: list[str]) -> None:
    """The README's fmpy command for each input mode."""
    out = tmp_path / "out.csv"
    cmd = FMPY_CLI + ["simulate", str(fmu_path), "--input-file", str(EXAMPLES / csv_name), "--stop-time", "0.1",
                      "--output-file", str(out)]
    if start_values:
        cmd += ["--start-values", *start_values]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    result = pd.read_csv(out)
    activations = result[[c for c in result.columns if c.startswith("activation.")]].to_numpy()
    assert len(result) > 90 and activations.max() > 0.0 and np.all((activations >= 0) & (activations <= 1))


def test_the_fmpy_inputs_are_cut_from_the_nodes_box_run_by_the_inputs_command(fmu_path: Path, tmp_path: Path) -> None:
    """examples/fmpy_input_*.csv have the layout `cosim inputs` makes of the nodes_box example (the values follow
    the plant of the day: regenerate them with the commands in examples/README.md after a plant change)."""
    scenario = load_scenario(EXAMPLES / "nodes_box_5g.toml").replace(output_folder=tmp_path, write_plots=False,
                                                                      t_end=0.1)
    assert run(scenario).complete
    for name, modes in (("fmpy_input_angles_direct.csv", ["angles", "direct"]),
                        ("fmpy_input_nodes_box.csv", ["nodes", "box"])):
        out = tmp_path / name
        subprocess.run([sys.executable, "-m", "cosim", "inputs", str(tmp_path / "timeseries.parquet"),
                        "--input-mode", modes[0], "--force-mode", modes[1], "--start", "0", "--end", "0.1",
                        "--output", str(out)], check=True, capture_output=True, text=True, cwd=tmp_path)
        made, shipped = pd.read_csv(out), pd.read_csv(EXAMPLES / name)
        assert list(made.columns) == list(shipped.columns)
        assert len(made) == len(shipped) and np.allclose(made["time"], shipped["time"])
