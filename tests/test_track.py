"""Tracking through carrying, occlusion and into bins; fitting; the CLEAR-MOT/IDF1 scores."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from observe.metrics import tracking_scores
from observe.pipeline import observe_frames
from observe.track import LEARNED_TRACKING, fit_circle, fit_square, track
from world.controllers import hand_to, hand_wait
from world.demonstrator import run_demonstration
from world.episode import run_episode
from world.errors import ImitateError
from world.generate import generate_scene
from world.spec import BinSpec, HandSpec, ObjectSpec, SceneSpec
from world.visuals import with_visuals


def _carry_script(physics, rng):
    """Pick up the first object, carry it over the first bin, drop it."""
    spec = physics.spec
    obj = spec.objects[0]
    x, y = physics.xy_m[0]
    yield from hand_to(physics, x, 1.9, 1.2)
    yield from hand_to(physics, x, y + obj.radius_m + 0.6 * spec.hand.radius_m, 0.6)
    physics.grasp(0)
    yield from hand_to(physics, x, 1.9, 0.8)
    yield from hand_to(physics, spec.bins[0].x_m, 1.9, 1.2)
    yield from hand_to(physics, spec.bins[0].x_m, 1.3, 0.6)
    physics.release()
    yield from hand_wait(physics, 0.3)
    yield from hand_to(physics, 3.5, 2.0, 1.2)


@pytest.fixture(scope="module")
def episode():
    spec = SceneSpec(
        "clean",
        (BinSpec("b_red", "red", 1.0),),
        (
            ObjectSpec("ball", "ball", "green", 2.0, 0.88),
            ObjectSpec("twin", "ball", "green", 2.6, 0.88),
            ObjectSpec("block", "block", "green", 3.0, 0.88, size_m=0.14),
            ObjectSpec("other", "block", "blue", 0.5, 0.88),
        ),
        hand=HandSpec(x_m=2.5, y_m=2.0),
    ).validate()
    return run_episode(spec, "hand", _carry_script, seed=3)


def test_one_track_per_object_kept_through_the_carry_and_into_the_bin(episode):
    tracks = track(episode.frames, episode.camera, episode.frame_period_s)
    assert tracks.n_tracks == 4
    assert sorted(zip(tracks.colour, tracks.shape, strict=True)) == sorted(
        zip(episode.truth.colours, episode.truth.shapes, strict=True))
    uv = episode.camera.to_px(episode.truth.xy_m)
    first = np.argmin(np.linalg.norm(tracks.xy_px[0][:, None] - uv[0][None], axis=2), axis=1)
    carried = int(np.flatnonzero(first == 0)[0])
    seen = tracks.visible[:, carried] & episode.truth.visible()[:, 0]
    err = np.linalg.norm(tracks.xy_px[seen, carried] - uv[seen, 0], axis=1)
    assert err.max() < 3.0 and err.mean() < 0.5
    assert episode.truth.grasped[:, 0].sum() > 20
    assert tracks.in_bin[-1, carried] == 0
    assert (tracks.in_bin[-1, np.arange(4) != carried] == -1).all()
    assert tracks.bins[0].colour == "red"
    assert np.isfinite(tracks.agent_xy_px).all(axis=1).mean() > 0.9
    assert tracks.size_px[carried] == pytest.approx(16.0, abs=1.0)


def test_scores_of_perception_on_this_episode(episode):
    tracks = track(episode.frames, episode.camera, episode.frame_period_s)
    s = tracking_scores(tracks, episode.truth, episode.camera)
    assert s.mota >= 0.99 and s.idf1 >= 0.99
    assert s.id_switches == 0
    assert s.position_error_px < 0.5


def _truth_tracks(episode):
    """Tracks made from the truth itself, for checking the scores."""
    tracks = track(episode.frames[:1], episode.camera, episode.frame_period_s)
    uv = episode.camera.to_px(episode.truth.xy_m)
    vis = episode.truth.visible()
    xy = np.where(vis[..., None], uv, np.nan)
    n = uv.shape[1]
    return replace(
        tracks, track_ids=tuple(range(n)), colour=episode.truth.colours,
        shape=episode.truth.shapes, size_px=np.ones(n), xy_px=xy,
        angle_rad=np.where(vis, episode.truth.angle_rad, np.nan), visible=vis,
        partial=np.zeros_like(vis), in_bin=episode.truth.bin_index.copy(),
        agent_xy_px=np.full((len(uv), 2), np.nan),
    )


def test_perfect_tracks_score_one_and_a_swap_counts_two_switches(episode):
    perfect = _truth_tracks(episode)
    s = tracking_scores(perfect, episode.truth, episode.camera)
    assert (s.mota, s.idf1, s.id_switches, s.misses, s.false_positives) == (1.0, 1.0, 0, 0, 0)
    assert s.position_error_px == pytest.approx(0.0, abs=1e-9)
    half = perfect.n_frames // 2
    xy = perfect.xy_px.copy()
    xy[half:, [1, 2]] = xy[half:, [2, 1]]
    vis = perfect.visible.copy()
    vis[half:, [1, 2]] = vis[half:, [2, 1]]
    swapped = replace(perfect, xy_px=xy, visible=vis)
    s = tracking_scores(swapped, episode.truth, episode.camera)
    assert s.id_switches == 2
    assert s.idf1 < 0.9
    dropped = perfect.xy_px.copy()
    dropped[:, 3] = np.nan
    s = tracking_scores(replace(perfect, xy_px=dropped, visible=np.isfinite(dropped[..., 0])),
                        episode.truth, episode.camera)
    assert s.misses == int(episode.truth.visible()[:, 3].sum())
    assert s.mota == pytest.approx(0.75, abs=0.05)


def test_scores_need_the_same_frames(episode):
    tracks = track(episode.frames[:5], episode.camera, episode.frame_period_s)
    with pytest.raises(ImitateError, match="frames"):
        tracking_scores(tracks, episode.truth, episode.camera)


def test_fits_recover_centres_from_part_of_an_outline():
    rng = np.random.default_rng(0)
    a = rng.uniform(-0.3 * math.pi, 1.2 * math.pi, 60)
    pts = np.column_stack([50.2 + 7.5 * np.cos(a), 30.7 + 7.5 * np.sin(a)])
    centre, r = fit_circle(pts)
    assert np.allclose(centre, [50.2, 30.7], atol=1e-6) and r == pytest.approx(7.5)
    side, half = 15.0, 7.0
    s = np.linspace(-half, half, 15)
    bottom = np.column_stack([s, np.full_like(s, half)])
    left = np.column_stack([np.full(8, -half), np.linspace(0, half, 8)])
    right = left * [-1, 1]
    square = np.concatenate([bottom, left, right]) + [20.0, 40.0]
    assert np.allclose(fit_square(square, side, 0.0), [20.0, 40.0], atol=1e-9)
    assert fit_square(square[:3], side, 0.0) is None


def test_empty_input_is_an_error(episode):
    with pytest.raises(ImitateError, match="frames"):
        track(episode.frames[:0], episode.camera, episode.frame_period_s)
    with pytest.raises(ImitateError, match="frame_period_s"):
        track(episode.frames[:2], episode.camera, 0.0)


def test_a_pile_of_one_colour_in_a_bin_keeps_one_track_per_object():
    """Sort seed 13: four cyan objects (balls and blocks) end piled in the cyan bin, touching.
    Cutting the pile's blob by the tracks that entered it keeps every identity (a cut by the
    blob's shape alone scored MOTA 0.89, IDF1 0.77 here)."""
    spec = generate_scene("sort", 13, 5)
    episode = run_demonstration(spec, 13)
    tracks = track(episode.frames, episode.camera, episode.frame_period_s)
    assert tracks.n_tracks == 5
    s = tracking_scores(tracks, episode.truth, episode.camera)
    assert s.id_switches == 0 and s.misses == 0 and s.false_positives == 0
    assert s.position_error_px < 0.5
    cyan_bin = [b.colour for b in tracks.bins].index("cyan")
    assert (tracks.in_bin[-1] == cyan_bin).sum() == 4


def _cross_script(physics, rng):
    """Carry the first ball right, just over its twin (a few mm above it), to the bin."""
    spec = physics.spec
    a, b = spec.objects[0], spec.objects[1]
    x, y = physics.xy_m[0]
    yield from hand_to(physics, x, 1.9, 1.2)
    yield from hand_to(physics, x, y + a.radius_m + 0.6 * spec.hand.radius_m, 0.6)
    physics.grasp(0)
    low = b.y_m + b.radius_m + a.radius_m + 0.006
    yield from hand_to(physics, x, low + a.radius_m + 0.6 * spec.hand.radius_m, 0.5)
    yield from hand_to(physics, b.x_m + 0.4, low + a.radius_m + 0.6 * spec.hand.radius_m, 0.7)
    yield from hand_to(physics, spec.bins[0].x_m, 1.4, 1.0)
    physics.release()
    yield from hand_wait(physics, 0.5)
    yield from hand_to(physics, 3.6, 2.0, 1.2)


def _crossing_scene() -> SceneSpec:
    return SceneSpec(
        "clean",
        (BinSpec("b_red", "red", 3.4),),
        (ObjectSpec("mover", "ball", "green", 1.2, 0.88),
         ObjectSpec("twin", "ball", "green", 2.2, 0.88)),
        hand=HandSpec(x_m=1.0, y_m=2.0),
    ).validate()


def test_identity_kept_through_a_same_colour_crossing():
    """Two green balls of one size: the carried one passes just over its resting twin (their
    blobs touch, the hand's fingers clip the carried one); each keeps its track."""
    spec = _crossing_scene()
    episode = run_episode(spec, "hand", _cross_script, seed=1)
    xy = episode.camera.to_px(episode.truth.xy_m)
    gap = np.linalg.norm(xy[:, 0] - xy[:, 1], axis=1) - spec.objects[0].size_m * 100
    assert gap.min() < 1.5  # they do pass within a pixel or so of each other
    tracks = track(episode.frames, episode.camera, episode.frame_period_s)
    s = tracking_scores(tracks, episode.truth, episode.camera)
    assert tracks.n_tracks == 2
    assert s.id_switches == 0 and s.false_positives == 0
    assert s.idf1 > 0.97


@pytest.mark.parametrize("visuals", ["noisy", "hard"])
def test_identity_kept_through_the_crossing_on_hard_pictures(visuals):
    """The same crossing seen through camera noise, blur, drift (and for `hard` texture and
    green distractors), perceived by the learned segmenter: no identity switch, and both
    balls followed in nearly every frame."""
    spec = with_visuals(_crossing_scene(), visuals)
    episode = run_episode(spec, "hand", _cross_script, seed=1)
    obs = observe_frames(episode.frames, episode.camera, episode.frame_period_s, "learned")
    s = tracking_scores(obs.tracks, episode.truth, episode.camera)
    assert s.id_switches == 0
    assert s.misses <= 0.02 * s.targets


def _ball(xy, area=200.0, partial=False):
    from observe.records import Detection

    size = 2.0 * math.sqrt(area / math.pi)
    return Detection("green", "ball", xy, math.nan, size, area,
                     (int(xy[0] - size / 2), int(xy[1] - size / 2), int(size), int(size)),
                     partial)


def _blob(area_px=600.0):
    """A green blob of `area_px` (its masks left empty): detections that share it are pieces
    of it, and one smaller than it is not a whole view."""
    from observe.records import Blob

    return Blob("green", np.zeros((1, 1), np.uint8), np.zeros((1, 1), np.uint8), 0, 0,
                np.zeros((1, 1, 2), np.int32), area_px)


def _copies(tracks, xy, partial=None, colours=None):
    """A record of copies of a one-track record's item at positions `xy` (T, K, 2), seen
    where finite, clipped where `partial` (none by default), in `colours` (default its own)."""
    k_n = xy.shape[1]
    visible = np.isfinite(xy[..., 0])
    return replace(tracks, track_ids=tuple(range(k_n)),
                   colour=colours or tracks.colour * k_n, shape=tracks.shape * k_n,
                   size_px=np.repeat(tracks.size_px, k_n), xy_px=xy,
                   angle_rad=np.full(visible.shape, np.nan), visible=visible,
                   partial=np.zeros_like(visible) if partial is None else partial,
                   in_bin=np.full(visible.shape, -1))


def _floor_bins():
    """One green bin, whose floor line lies at v = 167.5 px."""
    from observe.records import BinObservation

    return (BinObservation("green", 56.0, 89.0, 167.5, 245.0, 0.56, 0.9, 0.82, 0.04),)


def _hand(xy):
    from observe.records import Detection

    return Detection("hand", "agent", xy, math.nan, 30.0, 600.0,
                     (int(xy[0]) - 15, int(xy[1]) - 15, 30, 30))


def test_specks_far_smaller_than_the_items_are_not_tracks(episode):
    """On learned pictures a track whose size is under 0.45 of the largest track's (a speck,
    or a distractor smaller than any item could be) is dropped, while an item of half the
    largest size stays."""
    from observe.records import FrameDetections

    frames = [FrameDetections((_ball((100.0, 100.0)), _ball((200.0, 100.0), 50.0),
                               _ball((150.0 + t, 150.0), 10.0),
                               _ball((250.0, 50.0 + t), 32.0)), None) for t in range(30)]
    assert track(frames, episode.camera, episode.frame_period_s).n_tracks == 4
    tracks = track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)
    assert tracks.n_tracks == 2
    assert sorted(np.round(tracks.size_px)) == [8, 16]


def test_a_big_track_of_a_few_frames_does_not_make_the_items_specks(episode):
    """On learned pictures specks are judged against the items' size, which the tracks seen
    in most frames give: a big blob tracked for the last few frames (a pile of items read as
    one) does not get the items, less than half its size, dropped as specks."""
    from observe.records import FrameDetections

    frames = [FrameDetections((_ball((100.0, 100.0)), _ball((200.0, 100.0), 150.0)) + (
        (_ball((300.0, 200.0), 2000.0),) if t >= 50 else ()), None) for t in range(60)]
    tracks = track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)
    assert tracks.n_tracks == 3
    assert tracks.visible[:, :2].all()
    assert sorted(np.round(tracks.size_px)) == [14, 16, 50]


def test_a_track_never_seen_whole_is_not_an_item(episode):
    """On learned pictures a track whose every view is a piece of a larger blob (never the
    whole of what was seen there: a fragment) is dropped; classic tracking keeps it."""
    from observe.records import FrameDetections

    def piece(t):
        blob = _blob()
        return replace(_ball((200.0 + 3.0 * t, 150.0)), blob=blob)

    frames = [FrameDetections((_ball((100.0, 100.0)), piece(t)), None) for t in range(30)]
    assert track(frames, episode.camera, episode.frame_period_s).n_tracks == 2
    tracks = track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)
    assert tracks.n_tracks == 1
    assert np.allclose(tracks.xy_px[:, 0], (100.0, 100.0))


def test_a_track_seen_only_now_and_then_is_not_an_item(episode):
    """On learned pictures a track seen in one frame of three over its life (a distractor the
    segmenter takes for an item now and then, wandering with whatever it is given) is dropped,
    even though it moves; an item seen in every frame stays. Classic tracking keeps both."""
    from observe.records import FrameDetections

    frames = [FrameDetections((_ball((100.0, 100.0)),) + (
        (replace(_ball((200.0 + 2.0 * t, 150.0)), colour="red"),) if t % 3 == 0 else ()), None)
        for t in range(60)]
    assert track(frames, episode.camera, episode.frame_period_s).n_tracks == 2
    tracks = track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)
    assert tracks.n_tracks == 1 and tracks.colour == ("green",)
    assert tracks.visible[:, 0].all()


def test_a_track_resting_in_mid_air_away_from_the_hand_is_not_seen_there(episode):
    """A track still for a second high above the floor line while the hand travels elsewhere
    sits on a distractor (no item rests unsupported): those frames are left unseen. Resting on
    the floor, or held still by a still hand, it stays seen; without bins nothing changes."""
    from observe.records import FrameDetections
    from observe.track import drop_floating_rests

    def tracks_of(ball_y, hand):
        frames = [FrameDetections((_ball((200.0, ball_y)),), _hand(hand(t))) for t in range(60)]
        return track(frames, episode.camera, episode.frame_period_s, _floor_bins(),
                     LEARNED_TRACKING)

    def moving(t):
        return (100.0 + 4.0 * t, 60.0)

    floating = tracks_of(80.0, moving)
    assert floating.visible.all()
    dropped = drop_floating_rests(floating)
    assert not dropped.visible.any() and np.isnan(dropped.xy_px).all()
    assert drop_floating_rests(tracks_of(159.0, moving)).visible.all()
    assert drop_floating_rests(tracks_of(80.0, lambda t: (200.0, 62.0))).visible.all()
    assert drop_floating_rests(replace(floating, bins=())).visible.all()


def test_a_distractor_read_in_pieces_or_low_in_mid_air_is_not_seen_there(episode):
    """A distractor the segmenter reads in pieces puts its track's centre up to 4 px either
    side of one spot, and one may hang just over two of the track's sizes above the floor
    line: those rests are left unseen too (before, only a track still within 2 px and three
    sizes up was). A ball at rest on the floor, jittering alike, stays seen."""
    from observe.records import FrameDetections
    from observe.track import drop_floating_rests

    size = _ball((0.0, 0.0)).size_px

    def tracks_of(ball_y, jitter_px):
        frames = [FrameDetections((_ball((200.0 + jitter_px * math.sin(t), ball_y)),),
                                  _hand((100.0 + 4.0 * t, 60.0))) for t in range(60)]
        return track(frames, episode.camera, episode.frame_period_s, _floor_bins(),
                     LEARNED_TRACKING)

    for ball_y, jitter_px in ((80.0, 4.0), (167.5 - 2.2 * size, 0.0)):
        floating = tracks_of(ball_y, jitter_px)
        assert floating.visible.all()
        assert not drop_floating_rests(floating).visible.any(), (ball_y, jitter_px)
    assert drop_floating_rests(tracks_of(159.0, 4.0)).visible.all()


def test_an_item_hidden_in_the_hand_is_reported_moving_with_it(episode):
    """On learned pictures an item carried out of sight has its track follow the hand
    (clipped) instead of leaving a gap, and pick up its detections again when it shows."""
    from observe.records import FrameDetections

    frames = []
    for t in range(40):
        hand = (100.0 + 3.0 * t, 80.0)
        seen = t < 10 or t >= 30
        item = _ball((hand[0], hand[1] + 20.0), partial=t >= 8) if seen else None
        frames.append(FrameDetections((item,) if item else (), _hand(hand)))
    tracks = track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)
    assert tracks.n_tracks == 1
    hidden = slice(10, 30)
    assert np.isfinite(tracks.xy_px[hidden, 0, 0]).all() and tracks.partial[hidden, 0].all()
    expected = np.array([[100.0 + 3.0 * t, 100.0] for t in range(10, 30)])
    assert np.abs(tracks.xy_px[hidden, 0] - expected).max() < 4.0


def test_an_item_found_again_in_two_pieces_keeps_one_track(episode):
    """An item lost for a few frames comes back far from where its track expected it, broken
    in two by noise: the larger piece re-identifies the lost track and the smaller, within
    the item's size of it, is a fragment of that item, not a new object (which would then
    wander with the item's noisy pieces)."""
    from observe.records import FrameDetections

    frames = [FrameDetections((_ball((50.0, 100.0)),), None) for _ in range(10)]
    frames += [FrameDetections((), None) for _ in range(5)]
    for t in range(30):
        x = 120.0 + 2.0 * t
        piece = (_ball((x + 4.0, 103.0), 40.0),) if t % 2 == 0 else ()
        frames.append(FrameDetections((_ball((x, 100.0), 160.0),) + piece, None))
    tracks = track(frames, episode.camera, episode.frame_period_s)
    assert tracks.n_tracks == 1
    assert np.allclose(tracks.xy_px[15:, 0, 0], 120.0 + 2.0 * np.arange(30))


def test_a_specks_track_does_not_take_over_an_item_that_comes_to_rest_on_it(episode):
    """On learned pictures a track of a speck (or of a small distractor) is not handed an
    item many times its area: the item, lost for a few frames and then resting where the
    speck was (covering it), goes back to its own track instead of continuing as the speck's
    track, which is later dropped as too small. Classic tracking hands it to the speck."""
    from observe.records import FrameDetections

    speck = _ball((200.0, 100.0), 10.0)
    frames = [FrameDetections((_ball((100.0 + 4.0 * t, 100.0)), speck), None) for t in range(20)]
    frames += [FrameDetections((speck,), None) for _ in range(5)]
    frames += [FrameDetections((_ball((201.0, 100.0)),), None) for _ in range(35)]
    tracks = track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)
    assert tracks.n_tracks == 1
    assert tracks.visible[25:, 0].all() and np.allclose(tracks.xy_px[25:, 0], (201.0, 100.0))
    assert not track(frames, episode.camera, episode.frame_period_s).visible[25:, 0].any()


def test_a_piece_of_a_blob_starts_no_track_that_takes_an_item_over(episode):
    """On learned pictures a track started on a piece of a blob (a speck never seen whole:
    noise, the hand's fringe) takes nothing over `max_area_ratio` times the largest piece it
    took: an item that comes to rest by it stays with its own track, and the speck's track
    is dropped (never seen whole). Before, such a track had no bound (nor has classic
    tracking): the speck's track, nearer, takes the item, whose life is split over two."""
    from observe.records import FrameDetections

    blob = _blob()
    speck = replace(_ball((214.0, 100.0), 6.0), blob=blob)
    frames = [FrameDetections((_ball((100.0 + 4.0 * t, 100.0), 300.0),), None)
              for t in range(20)]
    frames += [FrameDetections((_ball((100.0 + 4.0 * t, 100.0), 300.0), speck), None)
               for t in range(20, 25)]
    frames += [FrameDetections((_ball((210.0, 100.0), 300.0),), None) for _ in range(20)]
    tracks = track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)
    assert tracks.n_tracks == 1
    assert tracks.visible[:, 0].all() and np.allclose(tracks.xy_px[25:, 0], (210.0, 100.0))
    classic = track(frames, episode.camera, episode.frame_period_s)
    assert classic.n_tracks == 2 and not classic.visible[25:, 0].any()


def test_a_wrong_cut_of_a_tracked_pile_starts_no_new_track(episode):
    """On learned pictures two tracked items that come to touch form one blob, which the
    detector may cut into three; the middle piece is part of the tracked pile, not a new
    object, so no third track starts there (which would then take the whole pile once it
    is seen as one detection). Classic tracking starts one."""
    from observe.records import FrameDetections

    frames = [FrameDetections((_ball((100.0, 100.0)), _ball((124.0, 100.0))), None)
              for _ in range(30)]
    for _ in range(15):
        blob = _blob()
        frames.append(FrameDetections(tuple(replace(_ball((x, 100.0), 150.0), blob=blob)
                                            for x in (100.0, 112.0, 124.0)), None))
    frames += [FrameDetections((_ball((112.0, 100.0), 600.0),), None) for _ in range(15)]
    assert track(frames, episode.camera, episode.frame_period_s).n_tracks == 3
    tracks = track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)
    assert tracks.n_tracks == 2
    assert tracks.visible[:45].all()


def test_a_track_left_with_glimpses_is_not_an_item(episode):
    """A track that a later stage leaves unseen in places (`drop_floating_rests`) and that is
    then seen in under `min_seen_frac` of its span is dropped, as the tracker drops one; a
    track seen in half its span or more stays."""
    from observe.records import FrameDetections
    from observe.track import drop_flickering

    frames = [FrameDetections((_ball((100.0, 100.0)), replace(_ball((200.0 + 2.0 * t, 150.0)),
                                                                  colour="red")), None)
              for t in range(60)]
    tracks = track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)
    assert tracks.n_tracks == 2
    for unseen, kept in ((range(10, 45), ("green",)), (range(10, 35), ("green", "red"))):
        visible = tracks.visible.copy()
        visible[list(unseen), 1] = False
        cut = replace(tracks, visible=visible,
                      xy_px=np.where(visible[..., None], tracks.xy_px, np.nan))
        assert drop_flickering(cut, LEARNED_TRACKING.min_seen_frac).colour == kept
    assert drop_flickering(tracks, LEARNED_TRACKING.min_seen_frac) is tracks


def test_an_item_life_split_over_two_tracks_is_joined(episode):
    """Where the tracker lost an item and started a new track on it, the two tracks are one:
    same colour, seen apart, the second showing within the gate of where the first was last
    seen. A restart too far away, two look-alikes seen together, a pair of another colour and
    a track that could continue either of two others are left as they are."""
    from observe.records import FrameDetections
    from observe.track import stitch_split_lives

    def one_ball(xy):
        frames = [FrameDetections((_ball(xy(t)),), None) for t in range(60)]
        return track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)

    def split(tracks, parts, colours=None, shift_px=0.0):
        """One track's frames cut into parts (frame ranges), each part a track of its own."""
        xy = np.full((tracks.n_frames, len(parts), 2), np.nan)
        for k, part in enumerate(parts):
            xy[part, k] = tracks.xy_px[part, 0] + (shift_px if k else 0.0)
        return _copies(tracks, xy, colours=colours)

    whole = one_ball(lambda t: (100.0 + 2.0 * t, 150.0))
    assert whole.n_tracks == 1 and whole.visible.all()
    halves = [range(0, 30), range(31, 60)]
    joined = stitch_split_lives(split(whole, halves), LEARNED_TRACKING)
    assert joined.n_tracks == 1
    assert joined.visible[:, 0].sum() == 59
    np.testing.assert_array_equal(joined.xy_px[halves[1], 0], whole.xy_px[halves[1], 0])
    for apart in (split(whole, halves, shift_px=40.0), split(whole, halves, ("green", "red")),
                  split(whole, [range(0, 30), range(31, 60), range(31, 60)], shift_px=1.0)):
        assert stitch_split_lives(apart, LEARNED_TRACKING) is apart
    frames = [FrameDetections((_ball((100.0 + 2.0 * t, 150.0)), _ball((260.0 - 2.0 * t, 150.0))),
                              None) for t in range(60)]
    twins = track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)
    assert twins.n_tracks == 2
    assert stitch_split_lives(twins, LEARNED_TRACKING) is twins


def test_a_tail_gone_on_with_the_agent_is_cut_and_the_item_life_joined(episode):
    """At a release the item's track may take a piece of the agent's fringe and go on with
    the agent (clipped), while the item starts a new track where it was let go. From that
    start on, the first track's tail, seen clear of the agent in under `CLEAR_SEEN_FRAC` of
    its frames, is cut, and the item's two tracks are then one life (`stitch_split_lives`).
    A tail seen clear often enough, or a new track that starts far away, cuts nothing."""
    from observe.records import FrameDetections
    from observe.track import CLEAR_SEEN_FRAC, cut_agent_tails, stitch_split_lives

    frames = [FrameDetections((_ball((100.0 + 2.0 * t, 150.0)),), None) for t in range(60)]
    item = track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)
    assert item.n_tracks == 1 and item.visible.all()

    def released(shift_px=0.0, clear_frames=0):
        """Track 0: the item to frame 29, then 20 px above it, clipped but for `clear_frames`
        (the agent's fringe); track 1: the item from frame 30 on, `shift_px` away."""
        xy = np.repeat(item.xy_px, 2, axis=1)
        xy[30:, 0, 1] -= 20.0
        xy[:30, 1] = np.nan
        xy[30:, 1, 0] += shift_px
        partial = np.zeros((60, 2), bool)
        partial[30 + clear_frames:, 0] = True
        return _copies(item, xy, partial)

    cut = cut_agent_tails(released(), LEARNED_TRACKING)
    assert cut.visible[:30, 0].all() and not cut.visible[30:, 0].any()
    joined = stitch_split_lives(cut, LEARNED_TRACKING)
    assert joined.n_tracks == 1 and joined.visible.all()
    np.testing.assert_array_equal(joined.xy_px[:, 0], item.xy_px[:, 0])
    assert stitch_split_lives(released(), LEARNED_TRACKING).n_tracks == 2  # seen together
    for kept in (released(clear_frames=int(CLEAR_SEEN_FRAC * 30) + 1), released(shift_px=40.0)):
        assert cut_agent_tails(kept, LEARNED_TRACKING) is kept


def test_a_track_seen_almost_only_clipped_by_the_agent_is_dropped(episode):
    """A track seen clear of the agent in under `CLEAR_SEEN_FRAC` of its frames is the agent's
    fringe and is dropped; an item the agent holds for half its frames stays."""
    from observe.records import FrameDetections
    from observe.track import CLEAR_SEEN_FRAC, drop_agent_fringe

    frames = [FrameDetections((_ball((100.0, 100.0)), replace(_ball((200.0 + 2.0 * t, 150.0)),
                                                                  colour="red")), None)
              for t in range(60)]
    tracks = track(frames, episode.camera, episode.frame_period_s, config=LEARNED_TRACKING)
    assert tracks.n_tracks == 2 and not tracks.partial.any()
    assert drop_agent_fringe(tracks) is tracks
    clear_frames = int(CLEAR_SEEN_FRAC * 60)
    for clipped, kept in ((range(0, 60 - clear_frames + 1), ("green",)),
                          (range(0, 60 - clear_frames), ("green", "red")),
                          (range(0, 30), ("green", "red"))):
        partial = tracks.partial.copy()
        partial[list(clipped), 1] = True
        assert drop_agent_fringe(replace(tracks, partial=partial)).colour == kept
