"""Time slicing into the demonstration model, checked against the thesis's Table 4.1."""

import numpy as np
import pytest

from observe.model import demonstration_model, model_from_events, time_slice
from observe.segment import STATE_FEATURES, Segments
from world.errors import ImitateError
from world.vocabulary import Behaviour

# Figure 4.3 / Table 4.1: each object's change times and the states it enters.
THESIS_EVENTS = {
    "Object1": ([2.1, 5.2, 7.8, 9.2], ["S1", "S2", "S4", "S6"]),
    "Object2": ([2.1, 6.7, 9.2], ["S2", "S3", "S4"]),
    "Object3": ([2.1, 5.2, 7.8, 9.2], ["S1", "S2", "S8", "S9"]),
}
TABLE_4_1 = [
    ["Objects", "Time (2.1)", "Time (5.2)", "Time (6.7)", "Time (7.8)", "Time (9.2)"],
    ["Object1", "S1", "S2", "S2", "S4", "S6"],
    ["Object2", "S2", "S2", "S3", "S3", "S4"],
    ["Object3", "S1", "S2", "S2", "S8", "S9"],
]


def test_table_4_1_is_rebuilt_from_its_event_times():
    names = list(THESIS_EVENTS)
    model = model_from_events(
        names, [THESIS_EVENTS[n][0] for n in names], [THESIS_EVENTS[n][1] for n in names]
    )
    np.testing.assert_allclose(model.slice_times_s, [2.1, 5.2, 6.7, 7.8, 9.2])
    assert model.as_table() == TABLE_4_1
    # Object 1 has no change at 6.7: it keeps the state it entered at 5.2.
    assert model.state_index[2, 0] == model.state_index[1, 0] == 1
    assert "| Object2 | S2 | S2 | S3 | S3 | S4 |" in model.as_markdown()


def test_an_object_keeps_its_state_until_its_next_change():
    slices, index = time_slice(["a", "b"], [[0.0, 3.0], [0.0, 1.0, 2.0]],
                               [["A1", "A2"], ["B1", "B2", "B3"]])
    np.testing.assert_allclose(slices, [0.0, 1.0, 2.0, 3.0])
    assert index.tolist() == [[0, 0], [0, 1], [0, 2], [1, 2]]


def test_bad_event_lists_are_refused():
    with pytest.raises(ImitateError, match="must not decrease"):
        time_slice(["a"], [[2.0, 1.0]], [["S1", "S2"]])
    with pytest.raises(ImitateError, match="change times"):
        time_slice(["a"], [[1.0]], [["S1", "S2"]])


def _segments(labels: np.ndarray) -> Segments:
    from observe.segment import segments_from_labels

    t_n, k_n = labels.shape
    segs = segments_from_labels(labels, tuple(range(k_n)))
    frames = tuple(np.array([s.start_frame for s in sk] + [t_n - 1]) for sk in segs)
    states = tuple(
        np.stack([np.full(len(STATE_FEATURES), 100.0 * k + f) for f in fr])
        for k, fr in enumerate(frames)
    )
    return Segments(
        track_ids=tuple(range(k_n)), colour=("red", "blue")[:k_n], shape=("ball", "block")[:k_n],
        frame_period_s=0.1, labels=labels, segments=segs, states=states, state_frames=frames,
        agent_xy_m=np.stack([np.arange(t_n) * 0.01, np.ones(t_n)], axis=1),
    )


def test_demonstration_model_from_segments_slices_on_every_change():
    r, c, f, b, i = (Behaviour.resting, Behaviour.carried, Behaviour.falling,
                     Behaviour.bouncing, Behaviour.in_bin)
    a = [r] * 3 + [c] * 4 + [f] * 2 + [i] * 3
    o = [r] * 8 + [b] * 4
    labels = np.array([a, o], dtype=np.int8).T
    seg = _segments(labels)
    assert len(seg.segments[0]) == 4 and len(seg.states[0]) == 5  # n behaviours, n + 1 states
    model = demonstration_model(seg)
    assert model.slice_frames.tolist() == [0, 3, 7, 8, 9, 11]
    assert [row[1:] for row in model.as_table()[1:]] == [
        ["S1", "S2", "S3", "S3", "S4", "S5"],
        ["S1", "S1", "S1", "S2", "S2", "S3"],
    ]
    # Held states carry the features of the state entered at the object's last change.
    assert model.features[2, 1, 0] == 0.0 + 100.0 and model.features[3, 1, 0] == 108.0
    np.testing.assert_allclose(model.agent_xy_m[:, 0], [0.0, 0.03, 0.07, 0.08, 0.09, 0.11])
    assert model.behaviour[1, 0] == c and model.behaviour[3, 1] == b


def test_stages_are_logged_at_the_design_paths(tmp_path):
    import rerun as rr
    from rerun.chunk import RrdReader

    from observe.dtw import dtw
    from observe.stage_log import log_dtw, log_model, log_segments

    r, c = Behaviour.resting, Behaviour.carried
    seg = _segments(np.array([[r] * 3 + [c] * 3, [r] * 6], dtype=np.int8).T)
    model = demonstration_model(seg)
    path = tmp_path / "stages.rrd"
    rec = rr.RecordingStream(application_id="imitate", recording_id="test",
                             batcher_config=rr.ChunkBatcherConfig.NEVER())
    rec.save(path)
    log_segments(rec, seg)
    log_model(rec, model)
    log_dtw(rec, dtw(np.arange(5.0), np.arange(7.0) * 0.7, band=2), "demo")
    rec.flush()
    rec.disconnect()
    texts: dict[str, list] = {}
    for chunk in RrdReader(path).store().stream():
        batch = chunk.to_record_batch()
        found = texts.setdefault(chunk.entity_path, [])
        for n in ("TextLog:text", "TextDocument:text"):
            if n in batch.schema.names:
                found.extend(str(t[0] if isinstance(t, list) else t)
                             for t in batch.column(n).to_pylist())
    assert {"/observe/behaviours/0", "/observe/behaviours/1", "/observe/model",
            "/observe/dtw/demo/cost", "/observe/dtw/demo/path"} <= set(texts)
    assert [t.split()[0] for t in texts["/observe/behaviours/0"]] == ["resting", "carried"]
    assert "| red_ball_0 | S1 (resting) | S2 (carried) | S3 (carried) |" in (
        texts["/observe/model"][0]
    )


def test_synchronise_picks_the_medoid_and_scores_executions():
    from observe.model import score_against, synchronise

    r, c, i = Behaviour.resting, Behaviour.carried, Behaviour.in_bin

    def model(shift: int, scale: float):
        labels = np.array([[r] * (3 + shift) + [c] * 4 + [i] * 3], dtype=np.int8).T
        seg = _segments(labels)
        states = (seg.states[0] * scale,)
        return demonstration_model(Segments(**{**seg.__dict__, "states": states}))

    models = [model(0, 1.0), model(1, 1.02), model(2, 1.5)]
    synced = synchronise(models, band=3)
    cost, aligned = synced.costs, synced.model
    assert cost.shape == (3, 3) and np.allclose(cost, cost.T) and (np.diag(cost) == 0).all()
    assert synced.reference == 1
    assert aligned.slice_frames.tolist() == models[1].slice_frames.tolist()  # the medoid
    assert score_against(aligned, models[0]) < score_against(aligned, models[2])
