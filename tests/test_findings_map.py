"""cosim.studies.bench.findings_map: the map of validate's checks over two plant assumptions (formatting and axes; the
validation runs themselves are covered by test_cosim_validate)."""
from __future__ import annotations

import argparse

import pytest

from cosim.studies.bench.findings_map import legend, map_table, markers, nominal_value
from cosim.studies.bench.sensitivity import parse_setting as _setting
from cosim.studies.bench.sensitivity import parse_values as _axis
from cosim.studies.bench.sensitivity import check_settings, split_settings

CHECKS = ["2.5g: cadaver > relaxed", "2.5g: braced > relaxed", "5g: braced > relaxed", "relaxed_2.5g: found"]


def _cells() -> dict[tuple[float, float], tuple[list[str], list[str], float | None]]:
    return {(45.0, 0.0): (CHECKS, [CHECKS[1]], 2.345),
            (45.0, 0.025): (CHECKS, [CHECKS[3], CHECKS[0]], 0.5),
            (65.0, 0.0): (CHECKS, [], 0.081),
            (65.0, 0.025): (CHECKS, [CHECKS[1], CHECKS[3]], None)}


def test_legend_letters_follow_validates_order_of_the_checks():
    assert legend(_cells()) == {CHECKS[0]: "A", CHECKS[1]: "B", CHECKS[3]: "C"}


def test_each_cell_counts_the_passing_checks_and_names_the_failing_ones():
    text = map_table(("foot_plate_angle_deg", (45.0, 65.0)), ("belt_slack", (0.0, 0.025)), _cells(),
                     nominal=(45.0, 0.025))
    rows = text.splitlines()
    assert rows[0] == "| foot_plate_angle_deg \\ belt_slack | 0 | 0.025 |"
    assert rows[2] == "| 45 | 3 B (2.35) | **2 AC (0.50)** |"          # the nominal cell in bold
    assert rows[3] == "| 65 | 4 (0.08) | 2 BC |"                       # no passing excursion check: no margin
    assert "how many of the 4 enforced checks pass" in text and "smallest margin (mm)" in text
    assert f"- A: {CHECKS[0]}" in text and f"- C: {CHECKS[3]}" in text
    assert not any(line.endswith(f": {CHECKS[2]}") for line in rows)   # a check that never fails: no letter


def test_a_cell_that_was_not_run_says_why_and_gets_no_letter():
    from cosim.studies.bench.findings_map import Cell
    cells = {**_cells(), (65.0, 0.025): Cell([], [], None, "PlantOptions.foot_plate_angle_deg = 65 puts the soles "
                                                           "on the plates with the ankle past its stop")}
    text = map_table(("foot_plate_angle_deg", (45.0, 65.0)), ("belt_slack", (0.0, 0.025)), cells)
    rows = text.splitlines()
    assert rows[3] == "| 65 | 4 (0.08) | not run |"
    assert "how many of the 4 enforced checks pass" in text
    assert "The first: foot_plate_angle_deg = 65, belt_slack = 0.025: PlantOptions.foot_plate_angle_deg" in text
    assert legend(cells) == {CHECKS[0]: "A", CHECKS[1]: "B", CHECKS[3]: "C"}


def test_axis_takes_a_plant_option_and_numbers():
    assert _axis("belt_slack=0,0.0125,0.025") == ("belt_slack", (0.0, 0.0125, 0.025))
    with pytest.raises(argparse.ArgumentTypeError, match="not a plant option"):
        _axis("belt_slak=0,1")
    with pytest.raises(argparse.ArgumentTypeError, match="must be numbers"):
        _axis("belt_slack=0,lots")
    with pytest.raises(argparse.ArgumentTypeError, match="KEY=V1,V2"):
        _axis("belt_slack")


def test_axis_and_setting_take_controller_parameters_by_name_or_group(fmu_path):
    assert _axis("fmu.posture.kp.trunk_neck=4,8") == ("fmu.posture.kp.trunk_neck", (4.0, 8.0))
    assert _setting("fmu.posture.kp.lower=1") == ("fmu.posture.kp.lower", 1.0)
    with pytest.raises(argparse.ArgumentTypeError, match="one value"):
        _setting("fmu.posture.kp.lower=1,2")
    with pytest.raises(argparse.ArgumentTypeError, match="not a plant option"):
        _axis("fmu.=1")
    plant, controller = split_settings({"belt_slack": 0.01, "fmu.posture.kp.lower": 1.0,
                                        "fmu.force.kp.hand_r": 0.001}, fmu_path)
    assert plant == {"belt_slack": 0.01}
    assert controller["force.kp.hand_r"] == 0.001
    lower = {k for k in controller if k.startswith("posture.kp.")}
    assert "posture.kp.knee_r.flexion_extension" in lower and "posture.kp.neck.flexion_extension" not in lower
    assert all(controller[k] == 1.0 for k in lower)
    parser = argparse.ArgumentParser()
    check_settings(parser, {"fmu.posture.kp.upper": 7.0, "belt_slack": 0.0}, fmu_path)     # known: no error
    with pytest.raises(SystemExit):
        check_settings(parser, {"fmu.posture.kp.trunk": 4.0}, fmu_path)    # no such parameter or group
    # the paper's gains (Results: trunk and neck 8, upper extremity 10, lower extremity 2 rad^-1) are the nominal
    assert [nominal_value(f"fmu.posture.kp.{g}", fmu_path) for g in ("trunk_neck", "upper", "lower")] == [8, 10, 2]


def test_a_posture_key_sets_one_rotation_or_both_sides_and_merges_with_the_others():
    assert _axis("initial_posture.shoulder.extension_flexion=-45,-90") == (
        "initial_posture.shoulder.extension_flexion", (-45.0, -90.0))
    with pytest.raises(argparse.ArgumentTypeError, match="joint_properties"):
        _axis("initial_posture.shoulder.flexion=-45")           # no such motion
    with pytest.raises(argparse.ArgumentTypeError, match="joint_properties"):
        _axis("initial_posture.neck_r.flexion_extension=10")    # the neck has no sides
    plant, controller = split_settings({"initial_posture.shoulder.extension_flexion": -90.0,
                                        "initial_posture.knee_r.flexion_extension": 50.0, "belt_slack": 0.01})
    assert controller == {}
    assert plant == {"belt_slack": 0.01, "initial_posture": {"shoulder_r.extension_flexion": -90.0,
                                                             "shoulder_l.extension_flexion": -90.0,
                                                             "knee_r.flexion_extension": 50.0}}
    # the nominal is joint_properties.csv's initial angle: 45 deg of shoulder flexion, 70 deg of knee flexion
    assert nominal_value("initial_posture.shoulder.extension_flexion") == -45.0
    assert nominal_value("initial_posture.knee_l.flexion_extension") == 70.0


def test_sensitivity_rows_of_a_posture_key_run_with_that_posture(monkeypatch):
    from cosim.studies.bench import sensitivity
    seen = []

    def fake_evaluate(options, workers, fmu=None, fmu_parameters=None):
        seen.append(options)
        return {"finding": True}, 1, 1

    monkeypatch.setattr(sensitivity, "evaluate", fake_evaluate)
    monkeypatch.setattr(sensitivity, "VARIANTS", [("elbow", "initial_posture.elbow.extension_flexion", -30.0, -90.0)])
    monkeypatch.setattr(sensitivity, "EXTRA_ROWS", [])
    text = sensitivity.table(1, base={"belt_slack": 0.02})
    assert "elbow -50 % (initial_posture.elbow.extension_flexion = -30)" in text
    assert seen[1] == {"belt_slack": 0.02, "initial_posture": {"elbow_r.extension_flexion": -30.0,
                                                               "elbow_l.extension_flexion": -30.0}}


def test_values_held_in_every_cell_head_the_map_and_sections_have_their_own_markers():
    text = map_table(("fmu.posture.kp.trunk_neck", (45.0, 65.0)), ("fmu.posture.kp.upper", (0.0, 0.025)),
                     _cells(), fixed={"fmu.posture.kp.lower": 1.0})
    assert text.splitlines()[0] == "In every cell: fmu.posture.kp.lower = 1."
    assert markers("findings-map-gains") == ("<!-- findings-map-gains:begin -->", "<!-- findings-map-gains:end -->")


def test_the_nominal_slack_is_the_retractors_own():
    from plant.environment import RETRACTOR_LOCK_SLACK
    assert nominal_value("belt_slack") == RETRACTOR_LOCK_SLACK
    assert nominal_value("foot_plate_angle_deg") == 45.0


def test_generated_text_replaces_only_what_lies_between_its_markers(tmp_path):
    from cosim.studies.bench.sensitivity import write_generated
    doc = tmp_path / "plant.md"
    doc.write_text("intro\n<!-- m:begin -->\nold\n<!-- m:end -->\noutro\n", encoding="utf-8")
    assert write_generated(doc, "<!-- m:begin -->", "<!-- m:end -->", "new map")
    assert doc.read_text(encoding="utf-8") == "intro\n<!-- m:begin -->\nnew map\n<!-- m:end -->\noutro\n"
    assert not write_generated(doc, "<!-- other:begin -->", "<!-- other:end -->", "lost")
    assert "lost" not in doc.read_text(encoding="utf-8")


def test_sensitivity_rows_around_a_moved_base_leave_out_the_held_keys(monkeypatch, fmu_path):
    import cosim.studies.bench.sensitivity as sensitivity
    seen = []

    def fake_evaluate(options, workers, fmu=None, fmu_parameters=None):
        seen.append((options, fmu_parameters))
        return {"a finding": True}, 18, 18

    monkeypatch.setattr(sensitivity, "evaluate", fake_evaluate)
    text = sensitivity.table(1, fmu_path, {"belt_slack": 0.02, "fmu.posture.kp.upper": 7.0})
    assert text.splitlines()[2].startswith("| baseline (belt_slack = 0.02, fmu.posture.kp.upper = 7) |")
    assert "belt_slack = 0.0125" not in text and "belt_slack = 0.0375" not in text   # the held key's rows
    # the +50 % plate would start the ankles past their range: its row is not run and says why
    steep = next(line for line in text.splitlines() if "foot_plate_angle_deg = 67.5)" in line)
    assert steep.endswith("| not run | not run |")
    assert "Not run, foot-plate angle (45 deg) +50 % (foot_plate_angle_deg = 67.5): PlantOptions." in text
    assert "plates of 0.0 to 50.0 deg" in text
    assert len(seen) == 1 + 2 * (len(sensitivity.VARIANTS) - 1) - 1 + len(sensitivity.EXTRA_ROWS)
    # the steep plate runs only in the extra row whose straighter knees let the soles fit
    steep_runs = [options for options, _ in seen if options.get("foot_plate_angle_deg") == 67.5]
    assert steep_runs == [{"belt_slack": 0.02, "foot_plate_angle_deg": 67.5,
                           "initial_posture": {"knee_r.flexion_extension": 47.5, "knee_l.flexion_extension": 47.5}}]
    assert all(options["belt_slack"] == 0.02 for options, _ in seen)
    assert seen[1][0] == {"belt_slack": 0.02, "belt_stiffness_scale": 0.5}
    assert all(controller["posture.kp.elbow_r.extension_flexion"] == 7.0 for _, controller in seen)
