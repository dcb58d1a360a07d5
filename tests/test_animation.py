"""Pictures of a run: the animation (frames change, count and size as scheduled) and the key-frame strip."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim import paper_scenario, run
from cosim.core.scenario import ScenarioError, scenario_from_dict
from cosim.views.animation import ANIMATION_FILE, KEY_FRAMES_FILE, FrameSchedule, read_animation

VIEW_WIDTH, VIEW_HEIGHT = 480, 352        # one view; a frame holds the side and three-quarter views


@pytest.fixture(scope="module")
def animated_run(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory):
    folder = tmp_path_factory.mktemp("animated")
    scenario = paper_scenario("cadaver", "5g", output_folder=folder, fmu_path=fmu_path, t_start=-0.02, t_end=0.15,
                              animate=True, key_frames=(0.0, 0.05, 0.10, 0.15))
    return run(scenario), folder


def test_animation_has_the_scheduled_frames_and_size(animated_run) -> None:
    result, folder = animated_run
    assert result.complete
    meta, frames = read_animation(folder / ANIMATION_FILE)
    # one frame every 10 ms of simulated time from -0.02 s to 0.15 s inclusive
    assert len(frames) == 18
    assert tuple(meta["size"]) == (2 * VIEW_WIDTH, VIEW_HEIGHT)
    assert meta["fps"] == pytest.approx(10.0)
    assert all(f.shape == (VIEW_HEIGHT, 2 * VIEW_WIDTH, 3) for f in frames)


def test_frames_change_between_the_start_and_the_peak_excursion(animated_run) -> None:
    result, folder = animated_run
    _, frames = read_animation(folder / ANIMATION_FILE)
    times = np.arange(-0.02, 0.15 + 1e-9, 0.01)
    ts = result.timeseries    # (a run ending at 0.15 s has no windowed peak: the maximum is at its end)
    peak_time = float(ts["time"][ts["head.forward_excursion"].idxmax()])
    peak = int(np.argmin(np.abs(times - peak_time)))
    first, at_peak = frames[0].astype(int), frames[peak].astype(int)
    changed = np.abs(first - at_peak).max(axis=2) > 40
    # the occupant moved: a visible part of both views differs (not just the stamped text)
    assert changed[:, :VIEW_WIDTH].mean() > 0.01 and changed[:, VIEW_WIDTH:].mean() > 0.01
    # and the frames are pictures, not blank: the body and the rig cover part of the view
    assert (first.sum(axis=2) < 600).mean() > 0.05


def test_key_frame_strip_has_one_panel_per_key_time(animated_run) -> None:
    from PIL import Image
    _, folder = animated_run
    strip = np.asarray(Image.open(folder / KEY_FRAMES_FILE))
    panel_width, gap = 360, 4
    assert strip.shape[1] == 4 * panel_width + 3 * gap
    panels = [strip[:, k * (panel_width + gap): k * (panel_width + gap) + panel_width].astype(int) for k in range(4)]
    assert np.abs(panels[0] - panels[3]).max(axis=2).mean() > 0.0 and not np.array_equal(panels[0], panels[3])


def test_a_run_that_asks_for_no_pictures_captures_none(fmu_path: Path, tmp_path: Path) -> None:
    scenario = paper_scenario("cadaver", "5g", output_folder=tmp_path, fmu_path=fmu_path, t_start=-0.01, t_end=0.01)
    result = run(scenario)
    assert result.pictures is None
    assert not (tmp_path / ANIMATION_FILE).exists() and not (tmp_path / KEY_FRAMES_FILE).exists()


def test_schedule_captures_the_communication_point_nearest_each_time() -> None:
    schedule = FrameSchedule(0.0, 0.03, 0.01, key_times=(0.0149,))
    h = 0.001
    captured = [round(n * h, 6) for n in range(31) if schedule.due(n * h, h)]
    assert captured == [0.0, 0.01, 0.015, 0.02, 0.03]


@pytest.mark.parametrize("key, value", [("animation_interval", 0.0), ("animation_fps", -1.0),
                                        ("key_frames", ["0.1"]), ("key_frames", [float("nan")]),
                                        ("animate", "yes")])
def test_bad_picture_keys_are_rejected(key: str, value: object) -> None:
    with pytest.raises(ScenarioError, match=f"output.{key}"):
        scenario_from_dict({"output": {key: value}})
