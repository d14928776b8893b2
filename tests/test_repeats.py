"""Repeated demonstrations of one layout: the hand varies its timing but keeps its plan, and
DTW synchronises the perceived repeats into one demonstration model."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from correspond.run import merge_repeats
from imitate.cli import main
from observe.model import BIN_FEATURE, DemonstrationModel, pair_objects, synchronise
from observe.pipeline import observe_frames, observe_stream
from world.demonstrator import end_bins, grasp_order, repeated_demonstrations, repeated_streams
from world.errors import ImitateError
from world.generate import generate_scene


@pytest.fixture(scope="module")
def episodes():
    spec = generate_scene("clean", 0, 2, for_pusher=True)
    return list(repeated_demonstrations(spec, 0, 2))


@pytest.fixture(scope="module")
def perceived(episodes) -> DemonstrationModel:
    e = episodes[0]
    return observe_frames(e.frames, e.camera, e.frame_period_s).model


def slowed(model: DemonstrationModel, factor: int) -> DemonstrationModel:
    """The same demonstration `factor` times slower: every slice held `factor` times, with its
    objects listed in reverse order and other track ids (another perception of it)."""
    idx = np.repeat(np.arange(model.n_slices), factor)
    rev = np.arange(len(model.object_names))[::-1]
    names = tuple(n.rsplit("_", 1)[0] + f"_{7 + k}" for k, n in
                  enumerate(model.object_names[i] for i in rev))
    features = model.features[idx][:, rev].copy()
    features[:, :, -1] *= factor
    return replace(
        model, object_names=names,
        slice_times_s=np.arange(len(idx)) * (model.slice_times_s[-1] / max(1, len(idx) - 1)),
        slice_frames=model.slice_frames[idx] * factor,
        state_index=model.state_index[idx][:, rev],
        state_names=tuple(tuple(model.state_names[s][i] for i in rev) for s in idx),
        features=features, behaviour=model.behaviour[idx][:, rev],
        agent_xy_m=model.agent_xy_m[idx],
    )


def test_streamed_repeats_are_seen_as_the_held_ones(episodes):
    """Perceiving each frame as it is drawn (no frame kept, as learning does) gives the
    observation of the whole episode held in memory, repeat by repeat."""
    streams = repeated_streams(episodes[0].spec, 0, 2)
    for held, stream in zip(episodes, streams, strict=True):
        seen = observe_stream((f.image for f in stream), stream.camera,
                              stream.spec.physics.frame_period_s)
        whole = observe_frames(held.frames, held.camera, held.frame_period_s)
        assert stream.outcome().n_frames == held.n_frames
        np.testing.assert_array_equal(seen.tracks.xy_px, whole.tracks.xy_px)
        np.testing.assert_array_equal(seen.segments.labels, whole.segments.labels)
        np.testing.assert_array_equal(seen.model.features, whole.model.features)
        assert seen.bins == whole.bins


def test_an_empty_stream_is_refused(episodes):
    with pytest.raises(ImitateError, match="stream is empty"):
        observe_stream(iter(()), episodes[0].camera, episodes[0].frame_period_s)


def test_repeats_keep_the_plan_and_vary_the_timing(episodes):
    first, second = episodes
    assert first.success and second.success
    assert grasp_order(second) == grasp_order(first)
    assert end_bins(second) == end_bins(first)
    assert second.n_frames != first.n_frames  # its own speeds and pauses
    again = list(repeated_demonstrations(first.spec, 0, 2, first=first))[1]
    np.testing.assert_array_equal(again.truth.xy_m, second.truth.xy_m)
    np.testing.assert_array_equal(again.frames, second.frames)


def test_a_slowed_down_copy_synchronises_to_cost_zero_and_the_same_states(perceived):
    copy = slowed(perceived, 3)
    synced = synchronise([perceived, copy])
    assert synced.costs[0, 1] == pytest.approx(0.0, abs=1e-9)
    assert synced.reference == 0
    # The copy lists its objects in reverse order: pairing by look puts them back.
    assert synced.pairing[1].tolist() == list(range(len(perceived.object_names)))[::-1]
    np.testing.assert_allclose(synced.model.features[:, :, :BIN_FEATURE + 1],
                               perceived.features[:, :, :BIN_FEATURE + 1])
    np.testing.assert_array_equal(synced.model.behaviour, perceived.behaviour)
    assert synced.model.object_names == perceived.object_names
    # Against the slowed copy as reference, the merged model holds each state three times.
    synced = synchronise([copy, perceived])
    assert synced.costs[0, 1] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(synced.model.behaviour, copy.behaviour)
    np.testing.assert_allclose(synced.model.features[:, :, :2], copy.features[:, :, :2])


def test_one_misread_repeat_is_outvoted(perceived):
    wrong = perceived.features.copy()
    s = perceived.n_slices // 2
    wrong[s, :, BIN_FEATURE] = 5.0
    wrong[s, :, 0] += 0.3
    misread = replace(perceived, features=wrong,
                      behaviour=np.where(np.arange(perceived.n_slices)[:, None] == s, 2,
                                         perceived.behaviour).astype(np.int8))
    synced = synchronise([misread, slowed(perceived, 2), perceived])
    assert synced.reference != 0  # the odd one out is not the medoid
    np.testing.assert_allclose(synced.model.features[:, :, BIN_FEATURE],
                               perceived.features[:, :, BIN_FEATURE])
    np.testing.assert_array_equal(synced.model.behaviour, perceived.behaviour)
    np.testing.assert_allclose(synced.model.features[:, :, 0], perceived.features[:, :, 0])
    alone = synchronise([misread, perceived])  # two repeats: a tie keeps the reference's
    ref = (misread, perceived)[alone.reference]
    np.testing.assert_array_equal(alone.model.behaviour, ref.behaviour)


def test_repeats_that_show_other_items_are_refused_or_left_out(perceived, episodes):
    fewer = replace(perceived, object_names=perceived.object_names[:1],
                    state_index=perceived.state_index[:, :1],
                    state_names=tuple(r[:1] for r in perceived.state_names),
                    features=perceived.features[:, :1], behaviour=perceived.behaviour[:, :1])
    with pytest.raises(ImitateError, match="perception lost or added an item"):
        pair_objects(perceived, fewer)
    model, costs = merge_repeats([perceived, fewer, slowed(perceived, 2)])
    assert costs[1] is None and costs[0] == pytest.approx(0.0, abs=1e-9)
    assert model.object_names == perceived.object_names
    # Most repeats lost an item: alone, they win; told the scene's items, the one that saw
    # every item is kept.
    model, costs = merge_repeats([fewer, perceived, fewer])
    assert costs[1] is None and model.object_names == fewer.object_names
    model, costs = merge_repeats([fewer, perceived, fewer], episodes[0].spec)
    assert costs == (None, 0.0, None) and model.object_names == perceived.object_names
    with pytest.raises(ImitateError, match="at least one"):
        synchronise([])


def test_learn_with_repeats_reports_their_dtw_costs(tmp_path):
    out, report = tmp_path / "learn.rrd", tmp_path / "learn.json"
    code = main([
        "learn", "--task", "clean", "--seed", "1", "--objects", "1", "--locations", "5",
        "--iterations", "2", "--repeats", "2", "--cache", str(tmp_path / "cache"),
        "--out", str(out), "--report", str(report),
    ])
    data = json.loads(report.read_text())
    assert code == (0 if data["success"] else 1)
    assert data["repeats"] == 2
    assert len(data["dtw_costs"]) == 1 and len(data["dtw_costs"][0]) == 2
    assert all(c is not None and c >= 0 for c in data["dtw_costs"][0])
    assert min(data["dtw_costs"][0]) == 0.0  # the reference against itself


def test_bad_repeats_are_refused_in_one_line(tmp_path, capsys):
    code = main(["learn", "--task", "clean", "--seed", "0", "--repeats", "0",
                 "--out", str(tmp_path / "x.rrd"), "--report", str(tmp_path / "x.json")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--repeats" in err[0] and "[1, 10]" in err[0]
    assert not (tmp_path / "x.rrd").exists()


def test_positions_missed_at_some_slices_still_synchronise(perceived):
    gappy = perceived.features.copy()
    gappy[1:3, 0, :2] = np.nan
    missed = replace(perceived, features=gappy)
    synced = synchronise([perceived, missed, slowed(perceived, 2)])
    assert np.isfinite(synced.costs).all()
    np.testing.assert_allclose(synced.model.features[:, :, :2], perceived.features[:, :, :2])
