"""Regression tests on the committed reference recordings (recordings/, see its README.md).

Perception runs again on the frames each recording holds (not a fresh simulation) and must
reproduce what the recording holds: the same tracks (ids, 'colour shape' labels, frames seen,
pixel centres within `POSITION_TOL_PX`: perception is deterministic, the file stores float32),
the same behaviour segment starts, the same demonstration table and the same scores against
the recorded truth, which must meet the floors below. One scene is regenerated and compared
with `rerun rrd compare --unordered` (chunks reach the file in an order the SDK's threads decide;
the data must be equal, the order need not be).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from observe.io import read_recording
from observe.log import scores_dict
from observe.pipeline import observe_frames, score
from observe.recorded import read_perception
from observe.stage_log import model_markdown
from world.errors import ImitateError

RECORDINGS = Path(__file__).resolve().parents[1] / "recordings"
RERUN = str(Path(sys.executable).with_name("rerun"))
POSITION_TOL_PX = 0.05
MOTA_FLOOR = 0.95
POSITION_ERROR_CEILING_PX = 1.0
FRAME_ACCURACY_FLOOR = 0.9
CHANGEPOINT_F1_FLOOR = 0.75
REGENERATED = "throw_seed1"  # the cheapest scene to simulate again


def _load_maker():
    spec = importlib.util.spec_from_file_location("make_recordings",
                                                  RECORDINGS / "make_recordings.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


MAKER = _load_maker()


@pytest.fixture(scope="module", params=MAKER.SCENES, ids=lambda s: s.name)
def replay(request):
    """A committed recording, perception run again on its frames, and what it recorded."""
    path = RECORDINGS / request.param.file_name
    assert path.is_file(), f"{path} is missing: run python recordings/make_recordings.py"
    recorded = read_recording(path)
    obs = observe_frames(recorded.frames, recorded.camera, recorded.frame_period_s)
    return path, recorded, obs, read_perception(path)


def test_every_committed_recording_is_a_listed_scene():
    listed = {s.file_name for s in MAKER.SCENES}
    assert {p.name for p in RECORDINGS.glob("*.rrd")} == listed


def test_recording_verifies(replay):
    path = replay[0]
    done = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_tracks_match_the_recorded_ones(replay):
    _, recorded, obs, perceived = replay
    tracks = obs.tracks
    assert perceived.n_frames == recorded.n_frames == tracks.n_frames
    assert perceived.track_ids == tracks.track_ids
    assert perceived.track_labels == tuple(
        f"{c} {s}" for c, s in zip(tracks.colour, tracks.shape, strict=True))
    assert np.array_equal(perceived.visible, tracks.visible)
    seen = tracks.visible
    np.testing.assert_allclose(perceived.xy_px[seen], tracks.xy_px[seen], rtol=0,
                               atol=POSITION_TOL_PX)


def test_behaviour_segments_match_the_recorded_ones(replay):
    _, _, obs, perceived = replay
    fresh = tuple(tuple((s.start_frame, s.label.name) for s in segs)
                  for segs in obs.segments.segments)
    assert perceived.segment_starts == fresh
    assert all(starts and starts[0][0] == 0 for starts in fresh)


def test_demonstration_table_matches_the_recorded_one(replay):
    _, _, obs, perceived = replay
    assert perceived.model_text is not None
    assert model_markdown(obs.model) == perceived.model_text


def test_scores_against_recorded_truth_meet_floors_and_match(replay):
    _, recorded, obs, perceived = replay
    scores = score(obs, recorded.truth.xy_px, recorded.truth.labels)
    assert scores_dict(scores) == perceived.scores
    t, s = scores.tracking, scores.segmentation
    assert t.mota >= MOTA_FLOOR and t.id_switches == 0
    assert t.position_error_px < POSITION_ERROR_CEILING_PX
    assert s.frame_accuracy >= FRAME_ACCURACY_FLOOR
    assert s.changepoint_f1 >= CHANGEPOINT_F1_FLOOR


def test_regenerated_scene_equals_the_committed_one(tmp_path: Path):
    scene = MAKER.scene_named(REGENERATED)
    fresh = MAKER.make(scene, tmp_path)
    committed = RECORDINGS / scene.file_name
    done = subprocess.run([RERUN, "rrd", "compare", "--unordered", str(fresh), str(committed)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    other = RECORDINGS / MAKER.SCENES[0].file_name
    differs = subprocess.run([RERUN, "rrd", "compare", "--unordered", str(fresh), str(other)],
                             capture_output=True, text=True)
    assert differs.returncode != 0


def test_reading_perception_from_a_file_without_it_fails(tmp_path: Path):
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not a recording")
    with pytest.raises(ImitateError, match="junk.rrd"):
        read_perception(junk)
    with pytest.raises(ImitateError, match="no such file"):
        read_perception(tmp_path / "missing.rrd")
