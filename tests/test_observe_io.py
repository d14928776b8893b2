"""Reading recordings back (`observe.io`) and scoring against the truth they hold
(`observe.pipeline.score`)."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np
import pytest
from bad_recordings import (
    cut_at_message,
    cut_footer,
    truncate,
    write_without_images,
)

from imitate.cli import main
from observe.io import read_recording, recorded_truth
from observe.log import log_frames
from observe.pipeline import observe_frames, score
from world.demonstrator import run_demonstration
from world.errors import ImitateError
from world.generate import generate_scene
from world.record import default_blueprint, write_recording
from world.truth import MIN_VISIBLE_FRAC

TASK, SEED, OBJECTS = "clean", 3, 2


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory):
    """A recording written by `imitate demo` and the same episode simulated here."""
    path = tmp_path_factory.mktemp("io") / "demo.rrd"
    assert main(["demo", "--task", TASK, "--seed", str(SEED), "--objects", str(OBJECTS),
                 "--out", str(path)]) == 0
    episode = run_demonstration(generate_scene(TASK, SEED, OBJECTS), SEED)
    return path, episode


def test_read_back_gives_the_episode_frames_and_truth(demo):
    path, episode = demo
    rec = read_recording(path)
    assert rec.frames.dtype == np.uint8 and rec.frames.shape == episode.frames.shape
    assert rec.frames.tobytes() == episode.frames.tobytes()
    assert rec.spec == episode.spec
    assert rec.camera == episode.camera
    assert rec.frame_period_s == episode.frame_period_s
    truth = rec.truth
    assert truth is not None and truth.names == episode.truth.names and truth.agent == "hand"
    visible = episode.truth.visible_frac >= MIN_VISIBLE_FRAC
    assert np.array_equal(np.isfinite(truth.xy_px[..., 0]), visible)
    expected = episode.camera.to_px(episode.truth.xy_m)
    np.testing.assert_allclose(truth.xy_px[visible], expected[visible], atol=1e-3)
    assert np.array_equal(truth.labels, episode.truth.label)
    assert truth.has_labels
    assert all(texts and texts[0][0] == 0 for texts in truth.behaviour_texts)


def test_recorded_truth_of_an_episode_matches_its_recording(demo):
    path, episode = demo
    read = read_recording(path).truth
    fresh = recorded_truth(episode)
    assert fresh.names == read.names
    np.testing.assert_array_equal(fresh.xy_px, read.xy_px)
    assert np.array_equal(fresh.labels, read.labels)
    np.testing.assert_array_equal(fresh.agent_xy_px, read.agent_xy_px)


def test_scores_fall_when_truth_disagrees(demo):
    path, _ = demo
    rec = read_recording(path)
    obs = observe_frames(rec.frames, rec.camera, rec.frame_period_s)
    good = score(obs, rec.truth.xy_px, rec.truth.labels)
    assert good.tracking.mota >= 0.95 and good.tracking.position_error_px < 1.0
    assert good.segmentation is not None and good.segmentation.frame_accuracy >= 0.9
    shifted = score(obs, rec.truth.xy_px + np.array([25.0, 0.0]), None)
    assert shifted.segmentation is None
    assert shifted.tracking.mota < 0.5 and shifted.tracking.false_positives > 0
    swapped = rec.truth.labels.copy()
    swapped[swapped == swapped[0, 0]] = 127
    worse = score(obs, rec.truth.xy_px, swapped)
    assert worse.segmentation.frame_accuracy < good.segmentation.frame_accuracy


def test_recording_without_scene_takes_camera_from_the_image(tmp_path: Path):
    frames = np.zeros((4, 64, 120, 3), np.uint8)
    frames[:, 10:20, 30:40] = (230, 0, 0)
    frames[:, 0, 0, 0] = np.arange(4)  # each frame its own, so order is checked
    path = tmp_path / "frames.rrd"
    write_recording(path, "frames-only", "frames", default_blueprint(()),
                    lambda rec: log_frames(rec, frames, 0.05))
    rec = read_recording(path)
    assert rec.frames.tobytes() == frames.tobytes()
    assert rec.spec is None and rec.truth is None
    assert (rec.camera.width_px, rec.camera.height_px, rec.camera.px_per_m) == (120, 64, 100.0)
    assert rec.camera.top_y_m == pytest.approx(0.64)
    assert rec.frame_period_s == pytest.approx(0.05, abs=1e-9)


@pytest.mark.parametrize(
    ("make", "problem"),
    [
        (None, "does not exist"),
        (lambda p: p.write_text("not a recording\n"), "not a readable Rerun .rrd file"),
        (lambda p: p.write_bytes(b""), "not a readable Rerun .rrd file"),
        (write_without_images, "no camera/image frames"),
    ],
)
def test_unreadable_recordings_raise_one_line(make, problem, tmp_path: Path):
    path = tmp_path / "in.rrd"
    if make is not None:
        make(path)
    with pytest.raises(ImitateError) as err:
        read_recording(path)
    message = str(err.value)
    assert problem in message and str(path) in message and "\n" not in message


@pytest.mark.parametrize("cut", [truncate, cut_at_message, partial(cut_at_message, into_header=8),
                                 cut_footer], ids=["half", "at-a-message", "in-a-header", "footer"])
def test_truncated_recording_raises(cut, demo, tmp_path: Path):
    path, _ = demo
    cut_path = tmp_path / "cut.rrd"
    cut(path, cut_path)
    with pytest.raises(ImitateError, match="cut short") as err:
        read_recording(cut_path)
    assert "\n" not in str(err.value)
