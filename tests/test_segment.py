"""Behaviour segmentation from kinematics against the truth's labels on real demonstrations."""

import importlib.util
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from observe.fluents import fluents_from_tracks
from observe.segment import (
    SegmentConfig,
    change_points,
    changepoint_f1,
    frame_accuracy,
    kinematic_facts,
    match_tracks,
    segment_fluents,
)
from world.demonstrator import run_demonstration
from world.errors import ImitateError
from world.generate import generate_scene
from world.vocabulary import Behaviour

_BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "segmentation_scores.py"
_spec = importlib.util.spec_from_file_location("segmentation_scores", _BENCH)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


@pytest.fixture(scope="module", params=[("clean", 4), ("throw", 2)])
def demo(request):
    task, seed = request.param
    ep = run_demonstration(generate_scene(task, seed, 2), seed)
    return ep, segment_fluents(fluents_from_tracks(bench.tracks_from_truth(ep)))


def test_labels_agree_with_truth_from_truth_tracks(demo):
    ep, seg = demo
    assert frame_accuracy(seg.labels, ep.truth.label) >= 0.95
    assert changepoint_f1(seg.labels, ep.truth.label, tol=3) >= 0.85


def test_each_item_is_carried_dropped_and_ends_in_a_bin(demo):
    ep, seg = demo
    for k in range(seg.labels.shape[1]):
        order = [s.label for s in seg.segments[k]]
        assert order[0] == Behaviour.resting and order[-1] == Behaviour.in_bin
        c = order.index(Behaviour.carried)
        assert order[c + 1] == Behaviour.falling and Behaviour.bouncing in order[c + 2 :]
        # n behaviours give n + 1 states, the last at the final frame, in the bin
        assert len(seg.states[k]) == len(seg.segments[k]) + 1
        assert seg.state_frames[k][-1] == ep.n_frames - 1 and seg.states[k][-1][6] >= 0


def test_release_and_landing_are_found_within_tolerance(demo):
    ep, seg = demo
    facts = kinematic_facts(fluents_from_tracks(bench.tracks_from_truth(ep)))
    for k in range(seg.labels.shape[1]):
        truth_fall = np.flatnonzero(ep.truth.label[:, k] == Behaviour.falling)[0]
        seen_fall = np.flatnonzero(facts.falling[:, k])[0]
        assert abs(int(seen_fall) - int(truth_fall)) <= 2
        truth_impact = np.flatnonzero(ep.truth.label[:, k] == Behaviour.bouncing)[0]
        assert abs(int(np.flatnonzero(facts.impact[:, k])[0]) - int(truth_impact)) <= 1


def test_scene_scores_count_unmatched_objects(demo):
    ep, _ = demo
    counts = bench.score_scene(bench.tracks_from_truth(ep), ep, tol=3)
    assert counts["frames"] == ep.n_frames * len(ep.spec.objects)
    assert counts["right"] / counts["frames"] >= 0.95
    assert 0 < counts["tp"] <= min(counts["pred"], counts["true"])


def test_changepoint_f1_uses_the_tolerance_and_one_to_one_matching():
    truth = np.array([0] * 10 + [1] * 10 + [2] * 10)
    assert change_points(truth).tolist() == [10, 20]
    near = np.array([0] * 12 + [1] * 10 + [2] * 8)  # both 2 frames late
    far = np.array([0] * 14 + [1] * 10 + [2] * 6)  # both 4 frames late
    assert changepoint_f1(near, truth, tol=3) == 1.0
    assert changepoint_f1(far, truth, tol=3) == 0.0
    double = np.array([0] * 10 + [1] + [3] + [1] * 8 + [2] * 10)  # two changes near one
    assert changepoint_f1(double, truth, tol=3) == pytest.approx(2 * 2 / (4 + 2))
    assert frame_accuracy(near, truth) == pytest.approx(26 / 30)
    with pytest.raises(ImitateError, match="shape"):
        frame_accuracy(near[:5], truth)


def test_tracks_match_truth_objects_by_position():
    rng = np.random.default_rng(0)
    truth = rng.uniform(0, 3, size=(20, 3, 2))
    order = [2, 0, 1]
    tracks = truth[:, order] + rng.normal(0, 0.01, truth[:, order].shape)
    tracks[5:9, 1] = np.nan
    assert sorted(match_tracks(tracks, truth)) == [(0, 2), (1, 0), (2, 1)]


def test_a_noisy_item_at_rest_is_held_still_until_it_moves():
    """Rest runs: jitter of a still item stays inside the run; the run ends within a few
    frames of the item starting to move, and the moving part is not held."""
    from observe.segment import rest_runs

    rng = np.random.default_rng(0)
    sigma = 0.01
    p = np.zeros((120, 2))
    p[60:, 0] = 0.02 * np.arange(60)  # 2 cm per frame from frame 60
    p += rng.normal(0.0, sigma, p.shape)
    runs = rest_runs(p, 3.5 * sigma, 8)
    assert runs[0][0] == 0 and 58 <= runs[0][1] <= 63
    assert all(b <= 63 for _, b in runs)
    assert rest_runs(p, 0.0, 8) == []


def _drop(release: int, throw_vx_mps: float = 0.0, sigma_m: float = 0.005, seed: int = 0):
    """An item held 0.1 m below a hand that comes to rest at 1 m (or swings at
    `throw_vx_mps`), let go at frame `release`, in free flight after; positions with
    Gaussian noise of `sigma_m`."""
    dt, t_n = 1 / 30, 60
    t = np.arange(t_n)
    hand = np.stack([throw_vx_mps * t * dt, np.full(t_n, 1.0)], axis=1)
    item = hand - [0.0, 0.1]
    s = np.clip(t - (release - 1), 0, None)[:, None] * dt
    v = np.array([throw_vx_mps, 0.0])
    free = hand[release - 1] - [0.0, 0.1] + v * s + 0.5 * np.array([0.0, -9.81]) * s * s
    item = np.where((t >= release)[:, None], free, item)
    noisy = item + np.random.default_rng(seed).normal(0.0, sigma_m, item.shape)
    return noisy, hand, dt


@pytest.mark.parametrize("throw_vx_mps", [0.0, 1.5])
def test_a_noisy_release_is_dated_where_the_flight_begins(throw_vx_mps):
    from observe.segment import release_onset

    for seed in range(5):
        item, hand, dt = _drop(30, throw_vx_mps, seed=seed)
        # the offset test ends the carry late on noisy tracks: the fit must date it back
        assert abs(release_onset(item, hand, 36, 9.81, dt, 12) - 30) <= 1
    item, hand, dt = _drop(30, throw_vx_mps, sigma_m=0.0)
    assert release_onset(item, hand, 36, 9.81, dt, 12) == 30
    # without a hand in the window there is nothing to fit: the end stays
    hand[20:40] = np.nan
    assert release_onset(item, hand, 36, 9.81, dt, 12) == 36


def test_a_noisy_grasp_is_where_the_descending_hand_stops():
    from observe.segment import SegmentConfig, _grasp_offset

    # descends 2.4 cm a frame until frame 8, is still from frame 9 (the grasp), lifts
    y = np.concatenate([1.2 - 0.024 * np.arange(8), np.full(5, 1.2 - 0.024 * 8),
                        1.2 - 0.024 * 8 + 0.03 * np.arange(1, 15)])
    hand = np.stack([np.zeros_like(y), y], axis=1)
    step = np.zeros(len(y))
    step[1:] = np.linalg.norm(np.diff(hand, axis=0), axis=1)
    cfg = SegmentConfig()
    assert _grasp_offset(hand, step, cfg, noisy=True) == 9
    # measured from the run's first frame, the descent itself reads as the lift
    assert _grasp_offset(hand, step, cfg, noisy=False) == 0


def test_a_noisy_item_rests_until_the_hand_grasps_it():
    from observe.segment import _before_grasp

    # jitter of a few millimetres under the reaching hand, then carried from frame 20; an
    # item 5 cm away at frame 5 had moved there
    rng = np.random.default_rng(1)
    p = np.zeros((30, 1, 2)) + rng.normal(0.0, 0.004, (30, 1, 2))
    p[:5, 0, 0] += 0.05
    carried = np.zeros((30, 1), dtype=bool)
    carried[20:, 0] = True
    before = _before_grasp(p, carried, 0.02)
    assert before[5:20, 0].all() and not before[:5, 0].any() and not before[20:, 0].any()


def _bounce_fluents(sigma_m: float, seed: int = 0, restitution: float = 0.45,
                    stick_mps: float = 0.2):
    """A ball (0.14 m) dropped from 1 m onto the floor, `restitution` (rebounds slower than
    `stick_mps` stop dead), seen at 30 frames/s with Gaussian position noise of `sigma_m`."""
    from observe.fluents import Fluents

    dt, t_n, r = 1 / 30, 90, 0.07
    y, vy, ys = 1.0, 0.0, []
    for _ in range(t_n):
        ys.append(y)
        vy -= 9.81 * dt
        y += vy * dt
        if y < r:
            y, vy = r + (r - y) * restitution, -vy * restitution
            vy = vy if abs(vy) >= stick_mps else 0.0
    p = np.stack([np.full(t_n, 2.0), np.array(ys)], axis=1)
    p += np.random.default_rng(seed).normal(0.0, sigma_m, p.shape)
    z = np.zeros((t_n, 1))
    return Fluents((0,), ("green",), ("ball",), np.array([0.14]), dt, p[:, None, 0],
                   p[:, None, 1], z, z, z, z, np.ones((t_n, 1), bool), np.zeros((t_n, 1), bool),
                   p[:, None, :], z, "none", np.full((t_n, 2), np.nan), np.zeros((t_n, 2)), ())


def test_a_noisy_bounce_lasts_as_long_as_the_clean_one():
    """Smoothing a noisy track carries a rebound's velocity through zero over a few frames,
    which must not read as the item settling: the bounce from the first impact ends within a
    few frames of where the noise-free track's does."""
    from observe.fluents import finite_runs

    clean = finite_runs(kinematic_facts(_bounce_fluents(0.0)).bouncing[:, 0])
    assert len(clean) == 1
    for seed in range(4):
        runs = finite_runs(kinematic_facts(_bounce_fluents(0.0015, seed)).bouncing[:, 0])
        assert len(runs) == 1 and abs(runs[0][0] - clean[0][0]) <= 3
        assert abs(runs[0][1] - clean[0][1]) <= 5


def _set_down_fluents(seed: int, sigma_m: float = 0.0015):
    """A hand grasps an item (0.14 m block) resting on the floor at x 1 m (still over frames
    10-20), lifts it 0.4 m (to frame 40), carries it to x 2 m (to frame 60), lowers it gently onto
    the floor (to frame 80), holds still over it until frame 95 and lifts away; the item stays
    where it was put. Positions with Gaussian noise of `sigma_m`."""
    from observe.fluents import Fluents

    dt, t_n = 1 / 30, 140
    t = np.arange(t_n)
    def ramp(a, b):  # 0 before frame a, 1 after b, easing in and out between
        x = np.clip((t - a) / (b - a), 0.0, 1.0)
        return x * x * (3.0 - 2.0 * x)

    item = np.stack([1.0 + ramp(40, 60), 0.47 + 0.4 * (ramp(20, 40) - ramp(60, 80))], axis=1)
    hand = item + [0.0, 0.12]
    hand[:, 1] += 0.4 * ramp(95, 115)
    hand[:10, 1] += 0.3 * (1 - t[:10] / 10)
    rng = np.random.default_rng(seed)
    item = item + rng.normal(0, sigma_m, (t_n, 2))
    hand = hand + rng.normal(0, sigma_m, (t_n, 2))
    z = np.zeros((t_n, 1))
    return Fluents((0,), ("green",), ("block",), np.array([0.14]), dt, item[:, None, 0],
                   item[:, None, 1], z, z, z, z, np.ones((t_n, 1), bool),
                   np.zeros((t_n, 1), bool), item[:, None, :], z, "hand", hand,
                   np.zeros((t_n, 2)), ())


def test_a_noisy_item_set_down_is_let_go_part_way_through_the_hands_pause():
    """The hand lowers the item onto the floor (frame 80), holds still and lifts away (frame
    95): on a noisy track the offset test holds the carry until the hand moves off, and the
    item's arrival on the floor is not the release either; the carry ends
    `set_down_release_frac` (0.4) of the way through the hand's still stretch (86), and the
    item rests from there on while the hand leaves."""
    from observe.fluents import finite_runs
    from observe.segment import set_down

    frac = SegmentConfig().set_down_release_frac
    for seed in range(3):
        fl = _set_down_fluents(seed)
        runs = finite_runs(kinematic_facts(fl).carried[:, 0])
        assert len(runs) == 1 and abs(runs[0][1] - 86) <= 1
        labels = segment_fluents(fl).labels[:, 0]
        assert (labels[95:] == Behaviour.resting).all()
    fl = _set_down_fluents(0)
    hand_y = fl.agent_xy_m[:, 1]
    start, release, lift = set_down(30, 92, fl.raw_xy_m[:, 0], hand_y, 20, 5, 0.02, frac)
    assert abs(start - 80) <= 2 and abs(release - 86) <= 2 and 95 <= lift <= 99  # eases in
    # an item that falls away once the hand stops was dropped, not set down
    dropped = fl.raw_xy_m[:, 0].copy()
    dropped[90:, 1] -= 0.3
    assert set_down(30, 92, dropped, hand_y, 20, 5, 0.02, frac) is None
    # a long pause (descent ends at 80, lift at 105) with the carry ended at the lift: the
    # fit still reaches back to the descent, and lets go 0.4 of the way through (frame 90)
    u = np.arange(140)
    long_y = np.where(u < 80, 1.0 + 0.02 * (80 - u), np.where(u < 105, 1.0, 1.0 + 0.02 * (u - 105)))
    assert set_down(10, 104, np.zeros((140, 2)), long_y, 20, 5, 0.02, frac) == (80, 90, 105)
    assert set_down(10, 104, np.zeros((140, 2)), long_y, 20, 5, 0.02, 0.0)[1] == 80
    # a hand not seen enough to fit finds nothing
    assert set_down(30, 92, fl.raw_xy_m[:, 0], np.full(140, np.nan), 20, 5, 0.02, frac) is None


def test_learned_tracks_of_clean_pictures_are_read_as_noisy():
    """On clean pictures the learned segmenter's outlines repeat exactly while an item rests
    and move with its reading while it moves: its tracks' median noise reads 0, and read as
    noise-free their jitter makes twice the truth's change points. The learned path reads
    them as noisy (`LEARNED_SEGMENTING`)."""
    from observe.pipeline import observe_frames, segmentation_scores
    from observe.segment import LEARNED_SEGMENTING, measurement_noise

    ep = run_demonstration(generate_scene("clean", 2, 3), 2)
    obs = observe_frames(ep.frames, ep.camera, ep.frame_period_s, "learned")
    assert (measurement_noise(obs.fluents.raw_xy_m) < SegmentConfig().noisy_position_m).any()
    assert LEARNED_SEGMENTING.min_noise_m > SegmentConfig().noisy_position_m
    seen = segmentation_scores(obs, ep.truth.xy_m, ep.truth.label)
    assert seen.changepoint_f1 >= 0.85 and seen.frame_accuracy >= 0.98
    as_clean = replace(obs, segments=segment_fluents(obs.fluents))
    assert segmentation_scores(as_clean, ep.truth.xy_m, ep.truth.label).changepoint_f1 < 0.6


def test_auto_takes_the_learned_segmenter_from_light_noise_on():
    """From camera noise sigma 3 the colour thresholds miss behaviour changes that the
    learned segmenter finds; `auto` takes the thresholds on clean frames (as good there, and
    faster) and the learned segmenter from sigma 3."""
    from observe.pipeline import choose_perception, observe_frames, segmentation_scores

    spec = generate_scene("throw", 2, 3)
    ep = run_demonstration(spec.with_camera(noise_sigma=3.0), 2)
    f1 = {p: segmentation_scores(observe_frames(ep.frames, ep.camera, ep.frame_period_s, p),
                                 ep.truth.xy_m, ep.truth.label).changepoint_f1
          for p in ("classic", "learned")}
    assert f1["learned"] >= f1["classic"] + 0.1
    assert choose_perception(ep.frames[0], "auto") == "learned"
    clean = run_demonstration(spec, 2).frames[0]
    assert choose_perception(clean, "auto") == "classic"


def test_the_demonstrators_set_downs_are_let_go_where_it_lets_go():
    """clear-left's hand lowers each item it moves slowly onto the floor, lets go on arrival,
    pauses and lifts: on the items' own positions, each carry that set its item down ends
    within 2 frames of the truth's release, and within 1 on average (let go mid-way through
    the hand's still stretch, they end 2-4 frames late)."""
    from observe.fluents import finite_runs

    offsets = []
    for seed in range(4):
        ep = run_demonstration(generate_scene("clear-left", seed, 3), seed)
        carried = kinematic_facts(fluents_from_tracks(bench.tracks_from_truth(ep))).carried
        truth = ep.truth.label == Behaviour.carried
        for k in range(truth.shape[1]):
            ends = [b for _, b in finite_runs(truth[:, k])]
            seen = [b for _, b in finite_runs(carried[:, k])]
            assert len(seen) == len(ends)
            offsets.extend(b - e for b, e in zip(seen, ends, strict=True))
    assert len(offsets) >= 5
    assert max(abs(o) for o in offsets) <= 2 and np.mean(np.abs(offsets)) <= 1.0


def test_an_item_set_down_falls_lands_and_rests_through_the_label_cleaning():
    """After the hand lets go of an item it set down, the item falls for its drop's free-fall
    time (at least a frame), moves on the floor for `landing_frames` (a block slides, a ball
    rolls) and rests: runs shorter than the label cleaning that the release justifies, kept
    through it (without the rule the carry runs straight into rest), on noise-free tracks as
    on noisy ones."""
    from observe.fluents import finite_runs
    from observe.segment import SegmentConfig, fall_frames

    for shape, moving in (("block", Behaviour.sliding), ("ball", Behaviour.rolling)):
        for seed, sigma_m in ((0, 0.0), (0, 0.0015), (1, 0.0015), (2, 0.0015)):
            fl = replace(_set_down_fluents(seed, sigma_m), shape=(shape,))
            end = finite_runs(kinematic_facts(fl).carried[:, 0])[0][1]
            labels = segment_fluents(fl).labels[:, 0]
            assert labels[end - 1] == Behaviour.carried
            assert labels[end : end + 3].tolist() == [Behaviour.falling, moving, moving]
            assert (labels[end + 3 :] == Behaviour.resting).all()
            three = segment_fluents(fl, replace(SegmentConfig(), landing_frames=3)).labels[:, 0]
            assert (three[end + 1 : end + 4] == moving).all() and three[end + 4] == 0
    # the fall lasts sqrt(2 h / g): 10 cm held above where it rests is 4 frames at 30 /s
    t = np.arange(60)
    hand = np.where(t < 30, 1.2, 1.2 + 0.02 * (t - 30)).astype(float)
    item = np.where(t < 30, 1.0, 0.9)
    assert fall_frames(item, hand, 0, (20, 25, 30), 5, 9.81, 1 / 30) == 4
    assert fall_frames(np.where(t < 30, 1.0, 1.0), hand, 0, (20, 25, 30), 5, 9.81, 1 / 30) == 1
    assert fall_frames(item, np.full(60, np.nan), 0, (20, 25, 30), 5, 9.81, 1 / 30) == 1


def test_a_noisy_grasp_is_dated_mid_way_between_the_hands_arrival_and_its_lift():
    """The hand settles over the item (frame 10), closes, pauses and lifts it (frame 20); seen
    with 1.5 cm of noise, as the hard pictures' hand is, its frame-to-frame steps never look
    still, but its descend / hold / rise fit does: the carry starts mid-way (15-16; the lift
    eases in)."""
    from observe.fluents import finite_runs
    from observe.segment import hold_fit

    for seed in range(4):
        fl = _set_down_fluents(seed)
        hand = fl.agent_xy_m + np.random.default_rng(10 + seed).normal(0.0, 0.015, (140, 2))
        runs = finite_runs(kinematic_facts(replace(fl, agent_xy_m=hand)).carried[:, 0])
        assert len(runs) == 1 and runs[0][0] in (15, 16)
    y = np.concatenate([np.linspace(1.0, 0.5, 11), np.full(9, 0.5), np.linspace(0.5, 0.9, 10)])
    assert hold_fit(y) == (10, 20)
    y[::3] = np.nan
    assert hold_fit(y) == (10, 20)
    assert hold_fit(np.full(30, np.nan)) is None


def test_a_noisy_impact_is_dated_where_the_velocity_jumps():
    """A ball dropped onto the floor seen with 3-5 mm of noise: the two-parabola fit on the
    raw positions finds the first impact on the frame the noise-free track's kink shows it
    (smoothing first spreads the kink and dates it several frames early, or loses it)."""
    from observe.segment import kink_impacts

    first = np.flatnonzero(kinematic_facts(_bounce_fluents(0.0)).impact[:, 0])[0]
    for sigma_m in (0.003, 0.005):
        for seed in range(4):
            found = np.flatnonzero(kinematic_facts(_bounce_fluents(sigma_m, seed)).impact[:, 0])
            assert len(found) and abs(found[0] - first) <= 1
    # straight free flight has no kink; a gap in the window hides one
    dt = 1 / 30
    t = np.arange(60)[:, None] * dt
    flight = np.concatenate([1.0 * t, 2.0 + 3.0 * t - 4.905 * t * t], axis=1)[:, None, :]
    assert not kink_impacts(flight, dt, 10, 0.45).any()
    fl = _bounce_fluents(0.003)
    raw = fl.raw_xy_m.copy()
    assert kink_impacts(raw, dt, 10, 0.45)[first - 1 : first + 2].any()
    raw[first, 0] = np.nan
    assert not kink_impacts(raw, dt, 10, 0.45)[first - 1 : first + 2].any()


def test_a_short_noisy_bounce_outlasts_the_label_cleaning():
    """A dead landing (one small hop, 6 bouncing frames on the noise-free track) seen with
    2 mm of noise: the settling it needs keeps its bounce at least as long as the shortest
    label run kept on noisy tracks, so the bounce is not cleaned away, and it ends within 4
    frames of the noise-free one."""
    from observe.fluents import finite_runs

    bouncing = [finite_runs(segment_fluents(_bounce_fluents(s, seed, 0.15, 0.5)).labels[:, 0]
                            == Behaviour.bouncing) for s, seed in [(0.0, 0)] + [(0.002, i)
                                                                        for i in range(4)]]
    (clean,), noisy = bouncing[0], bouncing[1:]
    for runs in noisy:
        assert len(runs) == 1 and runs[0][0] == clean[0] and 0 <= runs[0][1] - clean[1] <= 4


def test_an_item_lying_in_a_pit_takes_no_impact_from_a_piles_misreadings():
    """A ball dropped into a bin's pit keeps the impact it lands with, but once it has lain
    there, a track that jumps between it and a blob 6 cm lower (a pile read as one) makes no
    impact of it (without the rule it makes one at the first jump back)."""
    from observe.fluents import BinGeometry
    from observe.segment import SegmentConfig

    first = np.flatnonzero(kinematic_facts(_bounce_fluents(0.0)).impact[:, 0])[0]
    for seed in range(3):
        fl = _bounce_fluents(0.002, seed)
        raw = fl.raw_xy_m.copy()
        for a in range(60, 90, 8):
            raw[a : a + 4, 0, 1] -= 0.06
        fl = replace(fl, raw_xy_m=raw, y_m=raw[..., 1],
                     bins=(BinGeometry("green", 1.7, 2.3, 0.5, -0.1),))
        assert np.flatnonzero(kinematic_facts(fl).impact[:, 0]).tolist() == [first]
        never = replace(SegmentConfig(), bin_settled_frames=10_000)
        assert np.flatnonzero(kinematic_facts(fl, never).impact[:, 0]).max() > 55


def test_an_item_let_go_flies_until_its_first_impact():
    """From the end of a carry the item flies to its first impact (whatever contact a noisy
    frame suggests), but for an item set down, one whose impact comes after `max_frames`, and
    after the impact."""
    from observe.segment import _flights

    t_n = 60
    carried = np.zeros((t_n, 3), dtype=bool)
    impact = np.zeros((t_n, 3), dtype=bool)
    carried[5:20] = True
    impact[31, 0] = impact[45, 0] = True  # track 0: let go at 20, lands at 31, bounces at 45
    impact[31, 1] = True  # track 1: set down at 20
    impact[55, 2] = True  # track 2: no impact within 30 frames of the release
    flight = _flights(carried, impact, [(1, 20, 2)], 30)
    assert np.flatnonzero(flight[:, 0]).tolist() == list(range(20, 31))
    assert not flight[:, 1].any() and not flight[:, 2].any()


def _resting_block_fluents(seed: int, wobble_rad: float, sigma_m: float = 0.0015):
    """A block (0.14 m) lying still on the floor for 120 frames, seen with Gaussian position
    noise of `sigma_m` and an angle reading that wobbles by `wobble_rad` over 40 frames (as a
    misread outline's angle does) plus 0.01 rad of noise."""
    from observe.fluents import Fluents

    dt, t_n = 1 / 30, 120
    rng = np.random.default_rng(seed)
    p = np.array([2.0, 0.07]) + rng.normal(0.0, sigma_m, (t_n, 2))
    angle = (wobble_rad * np.sin(2 * np.pi * np.arange(t_n) / 40)
             + rng.normal(0.0, 0.01, t_n))[:, None]
    z = np.zeros((t_n, 1))
    return Fluents((0,), ("green",), ("block",), np.array([0.14]), dt, p[:, None, 0],
                   p[:, None, 1], angle, z, z, z, np.ones((t_n, 1), bool),
                   np.zeros((t_n, 1), bool), p[:, None, :], angle, "none",
                   np.full((t_n, 2), np.nan), np.zeros((t_n, 2)), ())


def test_a_noisy_item_at_rest_does_not_turn():
    """An item whose noisy position is held at rest is held still in angle too: a wobbling
    angle reading (0.94 rad/s at its fastest, above `REST_OMEGA_RADPS`) must not make a
    resting block slide, while the same wobble on an item that moves is kept."""
    from observe.segment import segment_fluents

    for seed in range(3):
        fl = _resting_block_fluents(seed, 0.15)
        assert (segment_fluents(fl).labels[:, 0] == Behaviour.resting).all()
        assert np.abs(kinematic_facts(fl).omega_radps[:, 0]).max() == 0.0
        moving = replace(fl, raw_xy_m=fl.raw_xy_m + np.stack(
            [0.01 * np.arange(fl.n_frames), np.zeros(fl.n_frames)], axis=1)[:, None, :])
        assert np.abs(kinematic_facts(moving).omega_radps[:, 0]).max() > 0.3


def _throw_fluents(seed: int, sigma_m: float = 0.004):
    """A hand holds a ball (0.1 m) still, lifts it, swings it at 8 m/s^2 up to (0.8, 2.2) m/s,
    lets go and brakes as hard (as `world.controllers.hand_throw` does); the ball flies
    from the release. Positions of both with Gaussian noise of `sigma_m`. Returns the
    fluents and the first free frame."""
    from observe.fluents import Fluents

    dt, t_n = 1 / 30, 120
    v_release = np.array([0.8, 2.2])
    speed = float(np.hypot(*v_release))
    frames = int(np.ceil(speed / (8.0 * dt)))
    t = np.arange(t_n)
    ramp = np.clip(np.minimum(t - 39, 40 + 2 * frames - 1 - t), 0, None) / frames
    v = ramp[:, None] * v_release + np.where((t >= 20) & (t < 40), 0.6, 0.0)[:, None] * [0, 1]
    hand = np.array([1.0, 0.6]) + np.cumsum(np.vstack([[0.0, 0.0], v[1:]]) * dt, axis=0)
    release = 40 + frames
    s = (t - (release - 1))[:, None] * dt
    flight = hand[release - 1] - [0.0, 0.12] + v_release * s + 0.5 * np.array([0, -9.81]) * s * s
    item = np.where((t >= release)[:, None], flight, hand - [0.0, 0.12])
    rng = np.random.default_rng(seed)
    item = item + rng.normal(0.0, sigma_m, item.shape)
    hand = hand + rng.normal(0.0, sigma_m, hand.shape)
    z = np.zeros((t_n, 1))
    return Fluents((0,), ("green",), ("ball",), np.array([0.1]), dt, item[:, None, 0],
                   item[:, None, 1], z, z, z, z, np.ones((t_n, 1), bool),
                   np.zeros((t_n, 1), bool), item[:, None, :], z, "hand", hand,
                   np.zeros((t_n, 2)), ()), release


def test_a_noisy_throw_is_dated_where_the_flight_begins():
    """The release fit reads the smoothed hand, whose smoothing rounds off a throw's peak
    speed: it dates the release a frame late (the unsmoothed hand gives it exactly), which
    `release_lead_frames` takes back."""
    from observe.fluents import finite_runs
    from observe.segment import SegmentConfig

    for seed in range(6):
        fl, release = _throw_fluents(seed)
        ends = [finite_runs(kinematic_facts(fl, SegmentConfig(release_lead_frames=lead))
                            .carried[:, 0])[-1][1] for lead in (1, 0)]
        assert ends == [release, release + 1]
