"""Regression tests on the committed reference recordings (recordings/, see its README.md).

Perception runs again on the frames each recording holds (not a fresh simulation) and must
reproduce what the recording holds: the same tracks (ids, 'colour shape' labels, frames seen,
pixel centres within `POSITION_TOL_PX`: perception is deterministic, the file stores float32),
the same behaviour segment starts, the same demonstration table and the same scores against
the recorded truth, which must meet the floors below. Matching then runs again on that fresh
demonstration model against the recorded internal model with the recorded D weights (float32,
exact): the same A* state mapping and the same policy, exactly, whose recorded reward is 0.
No physics runs for that: the internal model and the reward come from the file. One scene is
regenerated (exploring its internal model afresh, in a temporary cache) and compared with
`rerun rrd compare --unordered` (chunks reach the file in an order the SDK's threads decide;
the data must be equal, the order need not be).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb

from correspond.learn import Demonstration
from correspond.match_log import (
    MODEL_ARRAYS,
    distance_from_weights,
    read_match,
    state_mapping,
)
from correspond.run import pusher_can_solve
from observe.detect import NOISY_IMPULSE_FRACTION, impulse_fraction
from observe.io import read_recording
from observe.log import scores_dict
from observe.pipeline import observe_frames, score
from observe.recorded import read_perception
from observe.stage_log import model_markdown
from world.errors import ImitateError
from world.record import write_recording
from world.tasks import TASKS

RECORDINGS = Path(__file__).resolve().parents[1] / "recordings"
RERUN = str(Path(sys.executable).with_name("rerun"))
POSITION_TOL_PX = 0.05
MOTA_FLOOR = 0.95
POSITION_ERROR_CEILING_PX = 1.0
FRAME_ACCURACY_FLOOR = 0.9
CHANGEPOINT_F1_FLOOR = 0.75
COST_RTOL = 1e-6  # path cost: float32 D values, whose matmul kernels round differently per CPU
SIZE_BUDGET_BYTES = 5_250_000  # 5 MB + per-frame agent data (~65 kB a file) + flushes (~70 kB)
# One recording per bin task fills the budget; clear-left is proven by tests/test_tasks.py.
RECORDED_TASKS = ("clean", "sort", "throw")
REGENERATED = "sort_seed9"  # the cheapest to make again: learning stops after one iteration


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
    return path, recorded, obs, read_perception(path), read_match(path)


def test_every_committed_recording_is_a_listed_scene():
    listed = {s.file_name for s in MAKER.SCENES}
    assert {p.name for p in RECORDINGS.glob("*.rrd")} == listed


def test_scenes_cover_the_recorded_tasks_one_noisy_within_the_size_budget():
    assert sorted({s.task for s in MAKER.SCENES}) == sorted(RECORDED_TASKS)
    assert set(RECORDED_TASKS) <= set(TASKS)
    assert sum(s.noise_sigma is not None or s.impulse_fraction is not None
               for s in MAKER.SCENES) == 1
    sizes = [(RECORDINGS / s.file_name).stat().st_size for s in MAKER.SCENES]
    assert sum(sizes) < SIZE_BUDGET_BYTES


def test_the_noisy_scene_has_impulses_in_its_frames(replay):
    _, recorded, *_ = replay
    fraction = recorded.spec.camera.impulse_fraction
    found = impulse_fraction(recorded.frames[0])
    if fraction:
        assert found > NOISY_IMPULSE_FRACTION
    else:
        assert found < NOISY_IMPULSE_FRACTION


def test_recording_verifies(replay):
    path = replay[0]
    done = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_tracks_match_the_recorded_ones(replay):
    _, recorded, obs, perceived, _ = replay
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
    _, _, obs, perceived, _ = replay
    fresh = tuple(tuple((s.start_frame, s.label.name) for s in segs)
                  for segs in obs.segments.segments)
    assert perceived.segment_starts == fresh
    assert all(starts and starts[0][0] == 0 for starts in fresh)


def test_demonstration_table_matches_the_recorded_one(replay):
    _, _, obs, perceived, _ = replay
    assert perceived.model_text is not None
    assert model_markdown(obs.model) == perceived.model_text


def test_scores_against_recorded_truth_meet_floors_and_match(replay):
    _, recorded, obs, perceived, _ = replay
    scores = score(obs, recorded.truth.xy_px, recorded.truth.labels)
    assert scores_dict(scores) == perceived.scores
    t, s = scores.tracking, scores.segmentation
    assert t.mota >= MOTA_FLOOR and t.id_switches == 0
    assert t.position_error_px < POSITION_ERROR_CEILING_PX
    assert s.frame_accuracy >= FRAME_ACCURACY_FLOOR
    assert s.changepoint_f1 >= CHANGEPOINT_F1_FLOOR


def test_recorded_internal_model_is_whole_and_solvable(replay):
    _, recorded, *_, match = replay
    model = match.model
    n_states, n_actions = model.successors.shape
    assert model.states.shape == (n_states, 1 + len(recorded.spec.objects))
    assert n_actions == len(model.action_names) and 0 <= model.start < n_states
    assert ((model.successors >= 0) & (model.successors < n_states)).all()
    assert model.object_names == tuple(o.name for o in recorded.spec.objects)
    assert {n: getattr(model, n).dtype for n in MODEL_ARRAYS} == {
        n: np.dtype(t) for n, t in MODEL_ARRAYS.items()}
    assert pusher_can_solve(recorded.spec, model)
    assert all(w.dtype == np.float32 for w in match.weights.values())


def test_state_mapping_and_policy_match_the_recorded_ones(replay):
    """Fresh perception's demonstration model, the recorded internal model and D: A* again."""
    _, recorded, obs, _, match = replay
    demo = Demonstration.build(recorded.spec, match.model, obs.model)
    net = distance_from_weights(match.weights, match.config["learn"]["hidden"])
    assert {k: v.numpy().tobytes() for k, v in net.state_dict().items()} == {
        k: v.tobytes() for k, v in match.weights.items()}
    mapping = state_mapping(net, demo)
    assert mapping.path == match.mapping_path
    assert mapping.path[0] == (match.model.start, 0)
    assert mapping.path[-1][1] == obs.model.n_slices - 1
    assert mapping.actions == match.actions
    assert mapping.robot_actions == match.robot_actions
    assert tuple(match.model.action_names[a] for a in mapping.robot_actions) == (
        match.robot_action_names)
    assert mapping.cost == pytest.approx(match.cost, rel=COST_RTOL)
    assert match.reward == 0.0


def test_regenerated_scene_equals_the_committed_one(tmp_path: Path):
    """Made again from scratch, internal model explored in the physics again included."""
    scene = MAKER.scene_named(REGENERATED)
    out, cache = tmp_path / "out", tmp_path / "cache"
    out.mkdir()
    fresh = MAKER.make(scene, out, cache)
    assert len(list(cache.glob("*.npz"))) == 1  # the internal model was built, not loaded
    committed = RECORDINGS / scene.file_name
    done = subprocess.run([RERUN, "rrd", "compare", "--unordered", str(fresh), str(committed)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    again, before = read_match(fresh).model, read_match(committed).model
    for name in MODEL_ARRAYS:
        assert np.array_equal(getattr(again, name), getattr(before, name)), name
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


def test_reading_matching_from_a_file_without_it_fails(tmp_path: Path):
    with pytest.raises(ImitateError, match="no such file"):
        read_match(tmp_path / "missing.rrd")
    bare = tmp_path / "bare.rrd"
    write_recording(bare, "bare", "bare", rrb.Blueprint(),
                    lambda rec: rec.log("world/scene", rr.TextDocument("{}"), static=True))
    with pytest.raises(ImitateError, match=r"bare\.rrd.*lacks correspond/config.*--match"):
        read_match(bare)
