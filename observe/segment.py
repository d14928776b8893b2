"""Event-driven fluents (thesis ch. 4): each track cut into behaviour segments.

Perception fills the same `world.vocabulary.KinematicFacts` that ground truth fills, but from
kinematics alone, and labels every frame with the same `label_of`:

- contact: the position's second difference departs from free flight (-g dt^2) at this frame
  and the previous one, and so does a wider (3-frame) one that averages pixel noise away; an
  impact counts as contact, the two frames before it do not (they carry its kink).
- impact: a kink in the trajectory (velocity change beyond free flight) where the object's own
  approach speed along the kink's normal exceeds `IMPACT_SPEED_MPS`; on noisy tracks the
  kink is read off the raw positions by a fit of two parabolas that meet at it
  (`kink_impacts`), as smoothing would spread it over its window, and an item that has lain
  in a pit for `bin_settled_frames` takes none (piles jostle and are misread there).
- carried: the hand stays within reach and the hand-to-object offset holds still (looser while
  the hand clips the object), over a run in which the hand travels; the run starts where the
  hand last came to rest before lifting (a grasp needs a still hand). On noisy tracks the
  grasp is the middle of the hand's still stretch between its descent and its lift (the
  hand settles, closes, pauses and lifts), the item rests until the grasp, and the run ends
  at the release a two-regime fit finds (held by the hand, then in free flight), taken
  `release_lead_frames` earlier (the fit reads the smoothed hand, which rounds off a
  throw's peak speed, and so dates the release late). On every
  track a carry that set its item down (still where the hand left it) ends
  `set_down_release_frac` of the way through the hand's still stretch before it lifts away
  (it lowers slowly, lets go on arrival, pauses and lifts: under the hand the offset test
  cannot see the release); from there the item falls
  for the free-fall time of its drop (`fall_frames`), moves on the floor for
  `landing_frames` (a ball rolls, a block slides) and rests while the hand leaves.
- pushed: the object touches the pusher's known body outline.
- falling / bouncing: the truth's state machine (bouncing from an impact until the object has
  been in contact with |vy| < `SETTLE_VY_MPS` for `SETTLE_FRAMES`, on noisy tracks
  `noisy_settle_extra_frames` longer: smoothing carries a rebound's velocity through zero
  over a few frames, where the truth's jumps); falling needs speed above
  `REST_SPEED_MPS`, but from a release (not a set-down) to the item's first impact it
  falls whatever a noisy frame's contact test says. While the hand clips an object its
  position is biased, so contact is assumed before a grasp and not just after a release.
- in_bin: the centre lies in a bin's pit, below the floor line.
- speed and spin for resting / rolling / sliding: the smaller of the backward and forward
  steps (a one-frame jump is not motion), median-filtered; a noisy track is held still in
  position and angle over its rest runs (a misread outline's wobbling angle is not spin).

Labels are cleaned (runs shorter than `min_segment_frames` merge into their neighbour, but for
a set-down's fall and landing, which the release justifies) and cut
into segments; a state (feature values) sits at each change point, so n behaviours give n + 1
states.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
from scipy.ndimage import binary_closing, binary_dilation, maximum_filter1d, median_filter
from scipy.optimize import linear_sum_assignment
from scipy.signal import savgol_filter

from observe.fluents import Fluents, finite_runs
from world.errors import ImitateError
from world.fields import Rule, Rules, check_fields
from world.vocabulary import (
    IMPACT_SPEED_MPS,
    REST_OMEGA_RADPS,
    REST_SPEED_MPS,
    SETTLE_FRAMES,
    SETTLE_VY_MPS,
    Behaviour,
    KinematicFacts,
    label_of,
)

STATE_FEATURES = ("x_m", "y_m", "angle_rad", "vx_mps", "vy_mps", "omega_radps", "bin", "time_s")


@dataclass(frozen=True)
class SegmentConfig:
    """Thresholds for reading contacts, impacts and grasps off trajectories.

    The pusher's body size is the robot's own, known to it. Only a hand carries and only a
    pusher pushes (the fluents say which agent the frames show).
    """

    gravity_mps2: float = 9.81
    free_tol_mps2: float = 4.5
    kink_mps: float = 0.45
    hand_reach_m: float = 0.22
    carry_tol_m: float = 0.002
    carry_tol_partial_m: float = 0.008
    rate_median_frames: int = 5
    carry_gap_frames: int = 3
    hand_still_m: float = 0.0015
    carry_lift_m: float = 0.02
    free_span_frames: int = 3
    release_frames: int = 10
    carry_travel_m: float = 0.05
    pusher_half_width_m: float = 0.4
    pusher_height_m: float = 0.2
    contact_gap_m: float = 0.01
    min_segment_frames: int = 3
    noisy_position_m: float = 0.0005
    noisy_window_frames: int = 7
    noisy_min_segment_frames: int = 7
    rest_radius_sigmas: float = 3.5
    rest_min_frames: int = 8
    release_look_frames: int = 16
    release_lead_frames: int = 1
    grasp_rest_radius_m: float = 0.02
    noisy_settle_extra_frames: int = 3
    set_down_frames: int = 5
    grasp_window_frames: int = 20
    impact_half_frames: int = 10
    bin_settled_frames: int = 15
    landing_frames: int = 2
    flight_frames: int = 30
    set_down_release_frac: float = 0.4
    min_noise_m: float = 0.0

    FIELDS: ClassVar[Rules] = {
        "gravity_mps2": Rule(0.0, 50.0, "m/s^2", open_lo=True),
        "free_tol_mps2": Rule(0.0, 100.0, "m/s^2", open_lo=True),
        "kink_mps": Rule(0.0, 10.0, "m/s", open_lo=True),
        "hand_reach_m": Rule(0.0, 5.0, "m", open_lo=True),
        "carry_tol_m": Rule(0.0, 1.0, "m", open_lo=True),
        "carry_tol_partial_m": Rule(0.0, 1.0, "m", open_lo=True),
        "rate_median_frames": Rule(1, 101),
        "carry_gap_frames": Rule(0, 1000),
        "hand_still_m": Rule(0.0, 1.0, "m"),
        "carry_lift_m": Rule(0.0, 5.0, "m"),
        "free_span_frames": Rule(1, 100),
        "release_frames": Rule(0, 10_000),
        "carry_travel_m": Rule(0.0, 5.0, "m"),
        "pusher_half_width_m": Rule(0.0, 5.0, "m", open_lo=True),
        "pusher_height_m": Rule(0.0, 5.0, "m", open_lo=True),
        "contact_gap_m": Rule(0.0, 1.0, "m"),
        "min_segment_frames": Rule(1, 1000, example="3 (1 keeps every run)"),
        "noisy_position_m": Rule(0.0, 1.0, "m", doc="measurement noise above which a track is "
                                 "smoothed"),
        "noisy_window_frames": Rule(1, 101, doc="the shortest smoothing window on noisy tracks"),
        "noisy_min_segment_frames": Rule(1, 1000, doc="label runs shorter than this merge where "
                                         "tracks are noisy"),
        "rest_radius_sigmas": Rule(0.0, 100.0, doc="a noisy track rests while it stays this "
                                   "many noise sigmas from its run's mean"),
        "rest_min_frames": Rule(1, 10_000, doc="the shortest run held at rest"),
        "release_look_frames": Rule(2, 1000, doc="frames before a noisy carry's end searched "
                                    "for the release"),
        "release_lead_frames": Rule(0, 100, doc="frames a noisy release is dated before the "
                                    "fit's: it reads the smoothed hand, whose smoothing "
                                    "rounds off a throw's peak speed"),
        "noisy_settle_extra_frames": Rule(0, 1000, doc="frames a noisy track must be calm beyond "
                                          "the truth's settling frames to end a bounce"),
        "set_down_frames": Rule(1, 10_000, doc="an item still this many frames past a "
                                "carry's end and the hand's lift was set down"),
        "grasp_window_frames": Rule(3, 1000, doc="frames either side of a noisy carry's "
                                    "start (and end) searched for the hand's still stretch"),
        "impact_half_frames": Rule(2, 100, doc="frames either side of a break that a noisy "
                                   "track's two-parabola impact fit reads"),
        "bin_settled_frames": Rule(1, 10_000, doc="a noisy item this many frames inside a "
                                   "bin's pit takes no new impact"),
        "landing_frames": Rule(0, 1000, doc="frames an item set down moves on the floor "
                               "after its fall before it rests"),
        "flight_frames": Rule(0, 10_000, doc="frames after a release searched for the impact "
                              "that ends the item's flight"),
        "set_down_release_frac": Rule(0.0, 1.0, doc="where in the hand's still stretch an item "
                                      "set down is let go (0 its start, 1 the lift)"),
        "min_noise_m": Rule(0.0, 1.0, "m", doc="the position noise every track is read with "
                            "at least (above `noisy_position_m`: every track is noisy)"),
        "grasp_rest_radius_m": Rule(0.0, 1.0, "m", doc="a noisy item this close to where it "
                                    "is grasped rests until the grasp; an item set down "
                                    "stays this close to where it was let go"),
    }

    def validate(self) -> SegmentConfig:
        check_fields(self)
        return self


# The learned segmenter's tracks: its outlines move with its reading while an item moves (2.7
# mm of second-difference noise on clean frames) but repeat exactly while it rests, so on clean
# frames their median noise reads 0 and pixel jitter would read as motion. They are read as
# noisy at the least noise they show on `hard` frames (0.76 mm over 326 tracks), which leaves
# those as they were.
LEARNED_SEGMENTING = SegmentConfig(min_noise_m=0.00075)


@dataclass(frozen=True)
class Segment:
    """One behaviour of one track over frames [start_frame, end_frame] (inclusive)."""

    track_id: int
    label: Behaviour
    start_frame: int
    end_frame: int


@dataclass(frozen=True)
class Segments:
    """Per-frame labels (T, K) of `Behaviour` codes, the segments, and the states.

    `states[k]` is (n_k + 1, len(STATE_FEATURES)) for track k's n_k segments: row i holds the
    features at segment i's first frame, the last row those at the track's last frame.
    """

    track_ids: tuple[int, ...]
    colour: tuple[str, ...]
    shape: tuple[str, ...]
    frame_period_s: float
    labels: np.ndarray  # (T, K) int8
    segments: tuple[tuple[Segment, ...], ...]  # per track
    states: tuple[np.ndarray, ...]  # per track (n_k + 1, F)
    state_frames: tuple[np.ndarray, ...]  # per track (n_k + 1,) frame of each state
    agent_xy_m: np.ndarray  # (T, 2)

    @property
    def n_frames(self) -> int:
        return self.labels.shape[0]


@dataclass(frozen=True)
class FactArrays:
    """The per-frame facts (T, K) that feed `label_of`, kept for inspection and tests."""

    speed_mps: np.ndarray
    omega_radps: np.ndarray
    slip_mps: np.ndarray
    contact: np.ndarray
    impact: np.ndarray
    carried: np.ndarray
    pushed: np.ndarray
    falling: np.ndarray
    bouncing: np.ndarray
    in_bin: np.ndarray
    bin_index: np.ndarray
    set_down: np.ndarray  # a set-down item's fall and landing, kept through label cleaning
    position_noise_m: float = 0.0  # the noisiest denoised track's (0: none was noisy)


def _fill_nan(values: np.ndarray) -> np.ndarray:
    """Hold the nearest finite sample through NaN runs (time axis 0) so differences stay finite."""
    out = np.array(values, dtype=np.float64)
    ok = np.isfinite(out.reshape(len(out), -1)).all(axis=1)
    if not ok.any():
        return np.zeros_like(out)
    idx = np.flatnonzero(ok)
    pos = np.clip(np.searchsorted(idx, np.arange(len(out))), 0, len(idx) - 1)
    prev = np.clip(pos - 1, 0, len(idx) - 1)
    near = np.where(
        np.abs(idx[pos] - np.arange(len(out))) < np.abs(idx[prev] - np.arange(len(out))),
        idx[pos],
        idx[prev],
    )
    return out[near]


def _second_difference(p: np.ndarray) -> np.ndarray:
    """Centred second difference of (T, ...) along time; zero at both ends."""
    a = np.zeros_like(p)
    a[1:-1] = p[2:] - 2.0 * p[1:-1] + p[:-2]
    return a


def _central_rate(p: np.ndarray, dt: float) -> np.ndarray:
    return np.gradient(p, dt, axis=0) if len(p) > 1 else np.zeros_like(p)


def _calm_rate(p: np.ndarray, dt: float, vector: bool = False) -> np.ndarray:
    """Rate from whichever of the backward and forward steps is smaller: a one-frame jump
    (pixel quantisation, an object settling 0.5 mm onto the floor) does not read as motion,
    while steady motion reads the same either way. `vector`: magnitude of (T, K, 2) steps."""
    step = np.zeros_like(p)
    step[1:] = p[1:] - p[:-1]
    back, fwd = step, np.concatenate([step[1:], step[-1:]], axis=0)
    if vector:
        return np.minimum(np.linalg.norm(back, axis=-1), np.linalg.norm(fwd, axis=-1)) / dt
    return np.where(np.abs(back) < np.abs(fwd), back, fwd) / dt


def _bin_index(fl: Fluents, xy_m: np.ndarray) -> np.ndarray:
    out = np.full(xy_m.shape[:-1], -1, dtype=np.int8)
    for k, b in enumerate(fl.bins):
        out[b.contains(xy_m)] = k
    return out


def _bound_radius(fl: Fluents) -> np.ndarray:
    half = fl.size_m / 2.0
    return np.where(np.array(fl.shape) == "ball", half, half * np.sqrt(2.0))


def _impacts(p: np.ndarray, fl: Fluents, cfg: SegmentConfig) -> np.ndarray:
    """(T, K) impacts: kinks whose approach speed along the kink's normal is fast enough.

    The kink of step t (frame t-1 to t) shows first in the second difference at t-1."""
    dt = fl.frame_period_s
    g = np.array([0.0, -cfg.gravity_mps2 * dt * dt])
    dev = _second_difference(p) - g  # (T, K, 2) metres per frame^2, free flight = 0
    dv = np.linalg.norm(dev, axis=-1) / dt
    normal = dev / np.maximum(np.linalg.norm(dev, axis=-1, keepdims=True), 1e-12)
    w = np.zeros_like(p)
    w[1:] = p[1:] - p[:-1]
    v_pre = w / dt  # velocity over the step into frame t (mid-step)
    kink = dv > cfg.kink_mps
    start = kink & ~np.roll(kink, 1, axis=0)
    start[0] = kink[0]
    impact = np.zeros(kink.shape, dtype=bool)
    t_idx, k_idx = np.nonzero(start)
    for t, k in zip(t_idx, k_idx, strict=True):
        approach = -float(v_pre[t, k] @ normal[t, k])
        if approach > IMPACT_SPEED_MPS and t + 1 < len(p):
            impact[t + 1, k] = True
    return impact


def kink_impacts(raw_xy_m: np.ndarray, dt: float, half_frames: int, kink_mps: float
                 ) -> np.ndarray:
    """(T, K) impacts on noisy tracks, from the measured (T, K, 2) positions: at each frame,
    the least-squares fit over `half_frames` either side of two parabolas that meet there
    (the position is continuous, the velocity may jump) gives the velocities arriving and
    leaving; an impact is where the jump is largest within the window, beyond `kink_mps`,
    and the arriving velocity runs into it faster than `IMPACT_SPEED_MPS`. Smoothing first
    would spread the kink over its window: the fit dates it from the raw samples. Windows
    with a NaN sample find nothing."""
    t_n, k_n = raw_xy_m.shape[:2]
    out = np.zeros((t_n, k_n), dtype=bool)
    w = 2 * half_frames + 1
    if t_n < w + 1:
        return out
    s = np.arange(-half_frames, half_frames + 1, dtype=np.float64)
    before, after = np.minimum(s, 0.0), np.maximum(s, 0.0)
    rows = np.linalg.pinv(np.stack([np.ones_like(s), before, before**2, after, after**2], 1))
    win = np.lib.stride_tricks.sliding_window_view(raw_xy_m, w, axis=0)  # (T-w+1, K, 2, w)
    v_in, v_out = win @ rows[1] / dt, win @ rows[3] / dt  # (T-w+1, K, 2)
    jump = v_out - v_in
    size = np.linalg.norm(jump, axis=-1)
    approach = -(v_in * jump).sum(axis=-1) / np.maximum(size, 1e-12)
    size = np.nan_to_num(size)
    peak = ((size == maximum_filter1d(size, w, axis=0)) & (size > kink_mps)
            & (np.nan_to_num(approach) > IMPACT_SPEED_MPS))
    out[half_frames : half_frames + len(peak)] = peak
    return out


def _settled_in_bin(fl: Fluents, p: np.ndarray, frames: int) -> np.ndarray:
    """(T, K) frames before which the (T, K, 2) positions lay inside a bin's pit for `frames`
    frames or more: what moves a noisy item there is its neighbours jostling it and a pile's
    misreadings, not its own impact (the item's approach speed is nil)."""
    out = np.zeros(p.shape[:2], dtype=bool)
    out[1:] = _frames_since(_bin_index(fl, p) < 0)[:-1] >= frames
    return out


def _frames_since(flags: np.ndarray) -> np.ndarray:
    """(T, K) frames since each track's last True flag at or before t (large if none)."""
    t = np.arange(len(flags))[:, None]
    last = np.maximum.accumulate(np.where(flags, t, -(10**9)), axis=0)
    return t - last


def _grasp_offset(hand_xy_m: np.ndarray, hand_step_m: np.ndarray, cfg: SegmentConfig,
                  noisy: bool = False) -> int:
    """Frames from a carried run's first frame to the grasp: the start of the hand's last
    stationary stretch before it lifts (moves `carry_lift_m` from where the run began). On
    `noisy` tracks the offset test is loose enough that a run can begin while the hand still
    descends onto the item: there the lift is measured from the lowest point the hand has
    reached."""
    origin = np.minimum.accumulate(hand_xy_m[:, 1]) if noisy else None
    if origin is None:
        moved = np.linalg.norm(hand_xy_m - hand_xy_m[0], axis=-1) > cfg.carry_lift_m
    else:
        moved = hand_xy_m[:, 1] - origin > cfg.carry_lift_m
    moved = np.flatnonzero(moved)
    lift = int(moved[0]) if moved.size else len(hand_xy_m)
    still = np.flatnonzero(hand_step_m[:lift] < cfg.hand_still_m)
    if not still.size:
        return 0
    moving = np.flatnonzero(hand_step_m[: still[-1]] >= cfg.hand_still_m)
    return int(moving[-1]) + 1 if moving.size else 0


def release_onset(xy_m: np.ndarray, hand_xy_m: np.ndarray, end: int, gravity_mps2: float,
                  dt: float, look_frames: int) -> int:
    """The first frame free of the hand, for a carry that the offset test ends at `end`: the
    two-regime fit of the object's measured (T, 2) positions over `look_frames` before `end`
    and half as many after, held at a fixed offset from the hand before the release and in
    free flight after it (from the hand's last position and velocity), that leaves the least
    squared error; `end` itself when the frames do not allow a fit. On noisy tracks the
    offset test needs the object several noise widths away before it ends a carry, so it
    ends it late; the fit puts the end where the flight began."""
    t_n = len(xy_m)
    lo, hi = max(end - look_frames, 2), min(end + look_frames // 2, t_n)
    if hi - lo < 4 or not np.isfinite(hand_xy_m[lo - 2 : hi]).all():
        return end
    obs = xy_m[lo:hi]
    ok = np.isfinite(obs).all(axis=1)
    g = np.array([0.0, -gravity_mps2])
    best, best_err = end, np.inf
    for r in range(lo + 2, min(end, hi - 2) + 1):
        pre = slice(0, r - lo)
        held = obs[pre][ok[pre]] - hand_xy_m[lo:r][ok[pre]]
        if len(held) < 2:
            continue
        offset = held.mean(axis=0)
        v = (hand_xy_m[r - 1] - hand_xy_m[r - 2]) / dt
        s = (np.arange(r, hi) - (r - 1))[:, None] * dt
        flight = hand_xy_m[r - 1] + offset + v * s + 0.5 * g * s * s
        post = ok[r - lo :]
        err = (((held - offset) ** 2).sum()
               + ((obs[r - lo :][post] - flight[post]) ** 2).sum())
        if err < best_err:
            best, best_err = r, err
    return best


def hold_fit(y: np.ndarray, min_samples: int = 6) -> tuple[int, int] | None:
    """Breakpoints (b1, b2), b1 <= b2, of the continuous piecewise-linear least-squares fit
    to a (T,) series (NaN samples left out) that moves at one rate up to b1, holds still over
    [b1, b2] and moves at another rate from b2; None when fewer than `min_samples` samples
    are finite. All breakpoint pairs are tried at once: the normal equations' sums come from
    prefix sums (the two rates' columns never overlap), and the fit that explains most of
    the series (y'A (A'A)^-1 A'y, by the Schur complement of the two rate columns) wins."""
    n = len(y)
    ok = np.isfinite(y)
    if ok.sum() < min_samples or n < 5:
        return None
    t = np.arange(n, dtype=np.float64)
    o, yy = ok.astype(np.float64), np.where(ok, y, 0.0)
    c0, c1, c2, d0, d1 = (np.concatenate([[0.0], np.cumsum(v)])
                          for v in (o, o * t, o * t * t, yy, yy * t))
    b = np.arange(2, n - 2, dtype=np.float64)
    i = b.astype(np.int64)
    u1, u2, uy = c1[i] - b * c0[i], c2[i] - 2 * b * c1[i] + b * b * c0[i], d1[i] - b * d0[i]
    r0, r1, r2, e0, e1 = (v[n] - v[i + 1] for v in (c0, c1, c2, d0, d1))
    w1, w2, wy = r1 - b * r0, r2 - 2 * b * r1 + b * b * r0, e1 - b * e0
    gu = np.where(u2 > 1e-9, 1.0 / np.maximum(u2, 1e-9), 0.0)
    gw = np.where(w2 > 1e-9, 1.0 / np.maximum(w2, 1e-9), 0.0)
    p, q = np.triu_indices(len(b))
    rest = c0[n] - u1[p] ** 2 * gu[p] - w1[q] ** 2 * gw[q]
    left = d0[n] - u1[p] * uy[p] * gu[p] - w1[q] * wy[q] * gw[q]
    explained = (uy[p] ** 2 * gu[p] + wy[q] ** 2 * gw[q]
                 + np.where(rest > 1e-9, left**2 / np.maximum(rest, 1e-9), 0.0))
    best = int(np.argmax(explained))
    return int(b[p[best]]), int(b[q[best]])


def grasp_frame(hand_y_m: np.ndarray, start: int, window_frames: int) -> int:
    """The grasp of a noisy carry whose offset test begins near `start`: the middle of the
    hand's still stretch between its descent and its lift (`hold_fit` of the hand's measured
    (T,) height, NaN where unseen, over `window_frames` either side of `start`). The hand
    comes to rest over the item, closes and lifts; the closing itself is not seen, and noise
    blurs where the still stretch begins and ends much less than it blurs single steps.
    `start` when the hand is seen too little to fit."""
    lo = max(start - window_frames, 0)
    fit = hold_fit(hand_y_m[lo : start + window_frames])
    return start if fit is None else lo + (fit[0] + fit[1]) // 2


def set_down(start: int, end: int, xy_m: np.ndarray, hand_y_m: np.ndarray, window_frames: int,
             after_frames: int, radius_m: float, release_frac: float
             ) -> tuple[int, int, int] | None:
    """(hold start, release, lift) of a carry [start, end) that set its item down, or None:
    the hand lowers the item slowly, lets go on arrival, pauses and lifts away, so it is let
    go `release_frac` of the way through the hand's still stretch (`hold_fit` of the hand's
    measured (T,) height, NaN where unseen, from twice `window_frames` before `end` to
    `window_frames` after), whose start the slow last approach blurs (on `hard` clear-left
    scenes the truth's releases lie at a median 0.40 of the fitted stretch, quartiles 0.36
    and 0.45); a set-down item stays there (its (T, 2) position `after_frames` past the
    hand's lift and the carry's end is within `radius_m` of where it was let go), a dropped
    one falls away. The offset test ends such a carry anywhere between the item's arrival
    and the hand's lift (the hand covering the item moves its measured position as it
    settles and leaves, or holds it still), so the fit reaches back a whole stretch further
    than ahead, to the descent."""
    lo = max(end - 2 * window_frames, start + 1)
    fit = hold_fit(hand_y_m[lo : end + window_frames])
    if fit is None:
        return None
    release, lift = lo + fit[0] + int(release_frac * (fit[1] - fit[0])), lo + fit[1]
    after = min(max(lift, end) + after_frames, len(xy_m) - 1)
    if np.linalg.norm(xy_m[after] - xy_m[release]) >= radius_m:
        return None
    return lo + fit[0], release, lift


def fall_frames(item_y_m: np.ndarray, hand_y_m: np.ndarray, start: int, hold: tuple[int, int, int],
                after_frames: int, gravity_mps2: float, dt: float) -> int:
    """Frames a set-down item falls after its release (at least one, the truth's shortest
    fall): the free-fall time sqrt(2 h / g) of its drop h from where the hand held it (the
    hand's height over its still stretch plus the item's median offset from the hand over
    the carry [start, release): the hand covers the item alike all along) to where it rests
    after the hand's lift (the median over `after_frames` from `after_frames` past it).
    `hold` is `set_down`'s; measured (T,) heights, NaN where unseen."""
    h0, release, lift = hold
    rest = item_y_m[lift + after_frames : lift + 2 * after_frames]
    offset = item_y_m[start:release] - hand_y_m[start:release]
    held = hand_y_m[h0:release]
    if not (np.isfinite(rest).any() and np.isfinite(offset).any() and np.isfinite(held).any()):
        return 1
    drop = float(np.nanmedian(held) + np.nanmedian(offset) - np.nanmedian(rest))
    return max(1, round(np.sqrt(2.0 * max(drop, 0.0) / gravity_mps2) / dt))


def _merge_close(runs: list[tuple[int, int]], gap_frames: int) -> list[tuple[int, int]]:
    """Half-open runs with those less than `gap_frames` apart joined."""
    out: list[tuple[int, int]] = []
    for a, b in runs:
        if out and a - out[-1][1] < gap_frames:
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return out


def _carried(p: np.ndarray, fl: Fluents, cfg: SegmentConfig, hand: np.ndarray,
             noisy: bool = False) -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    """(T, K) runs where the hand-object offset holds still within reach and the hand travels
    (`hand`: the agent's positions, (T, 2) m); on `noisy` tracks runs less than
    `release_look_frames` apart are one carry, and each ends where the measured positions
    show the flight begin (`release_onset`) or the hand let go of an item it set down
    (`set_down`); and those set-downs as (track, release, `fall_frames`)."""
    t_n, k_n = p.shape[:2]
    out = np.zeros((t_n, k_n), dtype=bool)
    put_down: list[tuple[int, int, int]] = []
    if fl.agent != "hand" or not np.isfinite(hand).any():
        return out, put_down
    seen = np.isfinite(hand).all(axis=1)
    hand = _fill_nan(hand)
    offset = p - hand[:, None, :]
    near = np.linalg.norm(offset, axis=-1) < cfg.hand_reach_m
    clipped = fl.partial.copy()
    clipped[1:] |= fl.partial[:-1]
    tol = np.where(clipped, cfg.carry_tol_partial_m, cfg.carry_tol_m)
    still = np.zeros((t_n, k_n), dtype=bool)
    still[1:] = np.linalg.norm(offset[1:] - offset[:-1], axis=-1) < tol[1:]
    ok = near & still & seen[:, None]  # a held position of an unseen hand is not a grasp
    hand_step = np.zeros(t_n)
    hand_step[1:] = np.linalg.norm(hand[1:] - hand[:-1], axis=-1)
    ok |= binary_closing(ok, np.ones((cfg.carry_gap_frames + 1, 1), dtype=bool)) & clipped
    for k in range(k_n):
        runs = finite_runs(ok[:, k])
        if noisy:  # a carry the offset test breaks for a few frames is still one carry
            runs = _merge_close(runs, cfg.release_look_frames)
        for a, b in runs:
            travel = np.linalg.norm(hand[a:b] - hand[a], axis=-1).max()
            if travel > cfg.carry_travel_m:
                start = a + _grasp_offset(hand[a:b], hand_step[a:b], cfg, noisy)
                if noisy:
                    start = min(grasp_frame(fl.agent_xy_m[:, 1], start, cfg.grasp_window_frames),
                                b - 1)
                if noisy and b < t_n:
                    b = max(start + 1, release_onset(fl.raw_xy_m[:, k], hand, b,
                                                     cfg.gravity_mps2, fl.frame_period_s,
                                                     cfg.release_look_frames))
                if b < t_n:
                    put = set_down(start, b, p[:, k], fl.agent_xy_m[:, 1],
                                   cfg.grasp_window_frames, cfg.set_down_frames,
                                   cfg.grasp_rest_radius_m, cfg.set_down_release_frac)
                    if put is not None:
                        b = put[1]
                        put_down.append((k, b, fall_frames(
                            fl.raw_xy_m[:, k, 1], fl.agent_xy_m[:, 1], start, put,
                            cfg.set_down_frames, cfg.gravity_mps2, fl.frame_period_s)))
                    elif noisy:
                        b = max(start + 1, b - cfg.release_lead_frames)
                out[start:b, k] = True
    return out, put_down


def _flights(carried: np.ndarray, impact: np.ndarray, put_down: list[tuple[int, int, int]],
             max_frames: int) -> np.ndarray:
    """(T, K) frames from the end of each carry that did not set its item down to the item's
    first impact within `max_frames`: the item flies all the way, whatever contact a noisy
    frame mid-fall suggests (a fall cut into runs shorter than the label cleaning keeps would
    merge back into the carry)."""
    out = np.zeros_like(carried)
    downs = {(k, r) for k, r, _ in put_down}
    for k in range(carried.shape[1]):
        for _, b in finite_runs(carried[:, k]):
            if (k, b) in downs:
                continue
            hits = np.flatnonzero(impact[b : b + max_frames, k])
            if len(hits):
                out[b : b + hits[0], k] = True
    return out


def _before_grasp(p: np.ndarray, carried: np.ndarray, radius_m: float) -> np.ndarray:
    """(T, K) the frames before each carry, back to where the item was last `radius_m` or more
    from where it was grasped: the hand lifts items from rest, and what moves a noisy item's
    position as the hand reaches it is the hand covering part of it."""
    out = np.zeros(carried.shape, dtype=bool)
    for k in range(carried.shape[1]):
        for start, _ in finite_runs(carried[:, k]):
            t = start - 1
            while (t >= 0 and not carried[t, k]
                   and np.linalg.norm(p[t, k] - p[start, k]) < radius_m):
                out[t, k] = True
                t -= 1
    return out


def _after_release(p: np.ndarray, carried: np.ndarray, radius_m: float, min_frames: int
                   ) -> np.ndarray:
    """(T, K) the frames after each carry while the item stays within `radius_m` of where it
    was let go, if it does for `min_frames` at least: what moves a set-down noisy item as
    the hand leaves is the hand uncovering it (a dropped or thrown item leaves at once)."""
    out = np.zeros(carried.shape, dtype=bool)
    t_n = carried.shape[0]
    for k in range(carried.shape[1]):
        for _, end in finite_runs(carried[:, k]):
            t = end
            while (t < t_n and not carried[t, k]
                   and np.linalg.norm(p[t, k] - p[end - 1, k]) < radius_m):
                t += 1
            if t - end >= min_frames:
                out[end:t, k] = True
    return out


def _pushed(p: np.ndarray, fl: Fluents, cfg: SegmentConfig, agent: np.ndarray) -> np.ndarray:
    t_n, k_n = p.shape[:2]
    if fl.agent != "pusher" or not np.isfinite(agent).any():
        return np.zeros((t_n, k_n), dtype=bool)
    body = _fill_nan(agent)
    rb = _bound_radius(fl)[None, :]
    dx = np.abs(p[..., 0] - body[:, None, 0])
    dy = np.abs(p[..., 1] - body[:, None, 1])
    return (dx < cfg.pusher_half_width_m + rb + cfg.contact_gap_m) & (
        dy < cfg.pusher_height_m / 2 + rb + cfg.contact_gap_m
    )


def measurement_noise(raw: np.ndarray) -> np.ndarray:
    """Frame-to-frame noise of each track's measurements (T, K) or (T, K, 2): the median
    absolute second difference (over frames and axes) scaled to a Gaussian sigma (a second
    difference of white noise has sigma sqrt(6)); rest and steady motion add nothing, so
    tracks from clean frames score 0. (K,)"""
    d2 = np.abs(raw[2:] - 2.0 * raw[1:-1] + raw[:-2])
    d2 = d2.reshape(d2.shape[0], d2.shape[1], -1).transpose(1, 0, 2).reshape(d2.shape[1], -1)
    out = np.zeros(d2.shape[0])
    for k, row in enumerate(d2):
        row = row[np.isfinite(row)]
        out[k] = float(np.median(row)) / (0.6745 * np.sqrt(6.0)) if row.size else 0.0
    return out


def smoothing_window(noise: float, rate_tol: float, dt: float, min_frames: int) -> int:
    """The odd window whose linear-fit slope has noise at most a third of `rate_tol` (per
    second) for measurements of `noise` sigma; at least `min_frames`, at most 31."""
    w = (12.0 * noise**2 / (rate_tol * dt / 3.0) ** 2) ** (1.0 / 3.0)
    w = int(np.clip(np.ceil(w), min_frames, 31))
    return w if w % 2 else w + 1


def _smooth_along_time(p: np.ndarray, window: int) -> np.ndarray:
    """Savitzky-Golay (order 2) along axis 0; short series are returned as they are."""
    if len(p) < window:
        return p
    return savgol_filter(p, window, 2, axis=0, mode="interp")


def rest_runs(p: np.ndarray, radius_m: float, min_frames: int) -> list[tuple[int, int]]:
    """Half-open frame runs of at least `min_frames` over which a (T, 2) noisy position
    stays within `radius_m` of the run's mean: an object at rest. Its position is held at
    that mean there, so noise cannot read as motion; it moves again once a sample leaves the
    radius (hysteresis: the radius is wider than the noise, the run's mean firmer than one
    sample)."""
    runs, a, total = [], 0, p[0].copy()
    for t in range(1, len(p) + 1):
        if t < len(p) and np.linalg.norm(p[t] - total / (t - a)) < radius_m:
            total += p[t]
            continue
        if t - a >= min_frames:
            runs.append((a, t))
        if t < len(p):
            a, total = t, p[t].copy()
    return runs


def _denoise_tracks(p: np.ndarray, angle: np.ndarray, fl: Fluents, cfg: SegmentConfig
                    ) -> tuple[np.ndarray, np.ndarray, float, dict[int, list[tuple[int, int]]]]:
    """Positions and angles of the tracks whose measurements are noisy (their noise, at least
    `min_noise_m`, above `noisy_position_m`), smoothed over windows fit to their noise
    (`smoothing_window`; angles median-filtered first: a misread marker is an outlier, not
    noise), both held at their mean over the track's rest runs; the largest position noise
    (m) among them (0 when none); and their rest runs (`rest_runs`) by track."""
    dt = fl.frame_period_s
    pos_noise = np.maximum(measurement_noise(fl.raw_xy_m), cfg.min_noise_m)
    ang_noise = measurement_noise(fl.raw_angle_rad)
    p, angle = p.copy(), angle.copy()
    worst = 0.0
    rests: dict[int, list[tuple[int, int]]] = {}
    for k in np.flatnonzero(pos_noise > cfg.noisy_position_m):
        worst = max(worst, float(pos_noise[k]))
        w = smoothing_window(pos_noise[k], REST_SPEED_MPS, dt, cfg.noisy_window_frames)
        held = rest_runs(p[:, k], cfg.rest_radius_sigmas * pos_noise[k], cfg.rest_min_frames)
        rests[int(k)] = held
        p[:, k] = _smooth_along_time(p[:, k], w)
        for a, b in held:
            p[a:b, k] = p[a:b, k].mean(axis=0)
        w = smoothing_window(ang_noise[k], REST_OMEGA_RADPS, dt, cfg.noisy_window_frames)
        angle[:, k] = _smooth_along_time(median_filter(angle[:, k], w, mode="nearest"), w)
        for a, b in held:  # an item at rest does not turn either
            angle[a:b, k] = angle[a:b, k].mean()
    return p, angle, worst, rests


def kinematic_facts(fl: Fluents, config: SegmentConfig | None = None) -> FactArrays:
    """Fill the label rules' facts for every frame and track from the fluents alone. Where
    a track's positions are noisy (`measurement_noise` above `noisy_position_m`), its
    positions and angles are first smoothed (`_denoise_tracks`) and the carry test's
    tolerances grow with the noise: pixel jitter would otherwise read as motion, spin and lost
    grasps."""
    cfg = (config or SegmentConfig()).validate()
    dt = fl.frame_period_s
    p = np.stack([_fill_nan(fl.raw_xy_m[:, k]) for k in range(fl.n_tracks)], axis=1)
    if p.size == 0:
        p = np.zeros((fl.n_frames, fl.n_tracks, 2))
    angle = np.stack([_fill_nan(fl.raw_angle_rad[:, k]) for k in range(fl.n_tracks)], axis=1)
    p, angle, noise_m, rests = _denoise_tracks(p, angle, fl, cfg)
    agent = fl.agent_xy_m
    if noise_m > 0:
        wide = 3.0 * np.sqrt(2.0) * noise_m
        cfg = replace(cfg, carry_tol_m=max(cfg.carry_tol_m, wide),
                      carry_tol_partial_m=max(cfg.carry_tol_partial_m, 2.0 * wide))
        if np.isfinite(agent).any():
            w = smoothing_window(measurement_noise(agent[:, None])[0], REST_SPEED_MPS, dt,
                                 cfg.noisy_window_frames)
            agent = np.where(np.isfinite(agent), _smooth_along_time(_fill_nan(agent), w),
                             np.nan)
    v = _central_rate(p, dt)
    omega = _calm_rate(angle, dt)
    speed = np.linalg.norm(v, axis=-1)
    speed = np.minimum(speed, _calm_rate(p, dt, vector=True))
    if cfg.rate_median_frames > 1:
        v = median_filter(v, size=(cfg.rate_median_frames, 1, 1), mode="nearest")
        speed = median_filter(speed, size=(cfg.rate_median_frames, 1), mode="nearest")
        omega = median_filter(omega, size=(cfg.rate_median_frames, 1), mode="nearest")
    slip = np.abs(v[..., 0] + omega * fl.size_m[None, :] / 2.0)
    g = np.array([0.0, -cfg.gravity_mps2 * dt * dt])
    off_free = np.linalg.norm(_second_difference(p) - g, axis=-1) / (dt * dt) > cfg.free_tol_mps2
    contact = off_free.copy()
    contact[1:] &= off_free[:-1]
    # A wider second difference averages pixel noise away: free flight must fail it too.
    h = cfg.free_span_frames
    wide = np.zeros_like(p)
    wide[h:-h] = (p[2 * h:] - 2.0 * p[h:-h] + p[: -2 * h]) / (h * h)
    wide[:h], wide[-h:] = wide[h], wide[-h - 1]
    contact &= np.linalg.norm(wide - g, axis=-1) / (dt * dt) > cfg.free_tol_mps2
    own = _impacts(p, fl, cfg)
    if noise_m > 0:
        noisy = sorted(rests)  # the noisy tracks, as `_denoise_tracks` found them
        own[:, noisy] = kink_impacts(fl.raw_xy_m[:, noisy], dt, cfg.impact_half_frames,
                                     cfg.kink_mps) & ~_settled_in_bin(fl, p[:, noisy],
                                                                     cfg.bin_settled_frames)
    carried, put_down = _carried(p, fl, cfg, agent, noisy=noise_m > 0)
    near_clipped = binary_dilation(fl.partial, np.ones((5, 1), dtype=bool))
    own &= ~carried & ~near_clipped
    impact = own
    # Under the hand the position is biased by occlusion: before a grasp, assume the object
    # rests; just after a release, that it flies.
    after_release = _frames_since(carried) <= cfg.release_frames
    contact = np.where(near_clipped, ~after_release, contact)
    # The two frames before an impact carry its kink in their second differences.
    contact[:-1] &= ~impact[1:]
    contact[:-2] &= ~impact[2:]
    contact |= impact
    if noise_m > 0:
        still = (_before_grasp(p, carried, cfg.grasp_rest_radius_m)
                 | _after_release(p, carried, cfg.grasp_rest_radius_m, cfg.set_down_frames))
        speed, omega = np.where(still, 0.0, speed), np.where(still, 0.0, omega)
    pushed = _pushed(p, fl, cfg, agent)
    bins = _bin_index(fl, p)
    t_n, k_n = speed.shape
    bouncing = np.zeros((t_n, k_n), dtype=bool)
    settle_frames = SETTLE_FRAMES + (cfg.noisy_settle_extra_frames if noise_m > 0 else 0)
    state = np.zeros(k_n, dtype=bool)
    calm_run = np.zeros(k_n, dtype=np.int64)
    for t in range(t_n):
        state |= impact[t]
        calm = contact[t] & (np.abs(v[t, :, 1]) < SETTLE_VY_MPS) & ~impact[t]
        calm_run = np.where(calm, calm_run + 1, 0)
        state &= ~(carried[t] | (calm_run >= settle_frames))
        bouncing[t] = state
    falling = ~contact & ~bouncing & ~carried & (speed > REST_SPEED_MPS)
    falling |= _flights(carried, impact, put_down, cfg.flight_frames)
    # A set-down item falls from the release, lands with the speed its fall gave it and moves
    # on the floor for `landing_frames` (rolling or sliding by its shape) before it rests.
    fall, landing = np.zeros_like(carried), np.zeros_like(carried)
    for k, release, n_fall in put_down:
        fall[release : release + n_fall, k] = True
        landing[release + n_fall : release + n_fall + cfg.landing_frames, k] = True
        speed[landing[:, k], k] = cfg.gravity_mps2 * n_fall * dt
    falling = (falling | fall) & ~landing
    bouncing &= ~(fall | landing)
    slip = np.where(landing, 0.0, slip)
    omega = np.where(landing, 0.0, omega)
    return FactArrays(
        speed_mps=speed,
        omega_radps=omega,
        slip_mps=slip,
        contact=contact,
        impact=impact,
        carried=carried,
        pushed=pushed,
        falling=falling,
        bouncing=bouncing,
        in_bin=bins >= 0,
        bin_index=bins,
        set_down=fall | landing,
        position_noise_m=noise_m,
    )


def label_frames(fl: Fluents, facts: FactArrays) -> np.ndarray:
    """(T, K) int8 `Behaviour` codes from the shared rules, one call per frame and track."""
    is_ball = [s == "ball" for s in fl.shape]
    t_n, k_n = facts.speed_mps.shape
    labels = np.zeros((t_n, k_n), dtype=np.int8)
    cols = (
        facts.speed_mps.tolist(), facts.omega_radps.tolist(), facts.slip_mps.tolist(),
        facts.carried.tolist(), facts.pushed.tolist(), facts.falling.tolist(),
        facts.bouncing.tolist(), facts.in_bin.tolist(),
    )
    sp, om, sl, ca, pu, fa, bo, ib = cols
    for t in range(t_n):
        for k in range(k_n):
            labels[t, k] = label_of(
                KinematicFacts(
                    speed_mps=sp[t][k], omega_radps=om[t][k], slip_mps=sl[t][k],
                    is_ball=is_ball[k], carried=ca[t][k], pushed=pu[t][k], falling=fa[t][k],
                    bouncing=bo[t][k], in_bin=ib[t][k],
                )
            )
    return labels


def clean_labels(labels: np.ndarray, min_frames: int, keep: np.ndarray | None = None
                 ) -> np.ndarray:
    """Merge runs shorter than `min_frames` into the preceding run (the first into the next),
    except runs with a frame of the (T, K) `keep` mask."""
    out = labels.copy()
    if min_frames <= 1:
        return out
    for k in range(out.shape[1]):
        col = out[:, k]
        changed = True
        while changed:
            changed = False
            starts = np.flatnonzero(np.diff(col, prepend=col[0] - 1))
            ends = np.append(starts[1:], len(col))
            for a, b in zip(starts, ends, strict=True):
                if b - a < min_frames and len(starts) > 1 and not (
                        keep is not None and keep[a:b, k].any()):
                    col[a:b] = col[a - 1] if a > 0 else col[b]
                    changed = True
                    break
    return out


def _unobserved_to_nearest(labels: np.ndarray, observed: np.ndarray) -> np.ndarray:
    out = labels.copy()
    for k in range(labels.shape[1]):
        ok = observed[:, k]
        if ok.any() and not ok.all():
            col = out[:, k].astype(np.float64)
            col[~ok] = np.nan
            out[:, k] = _fill_nan(col).astype(np.int8)
    return out


def segments_from_labels(labels: np.ndarray, track_ids: tuple[int, ...]):
    """Per track, the runs of one label as `Segment`s (inclusive frame ranges)."""
    out = []
    for k, tid in enumerate(track_ids):
        col = labels[:, k]
        starts = np.flatnonzero(np.diff(col, prepend=np.int16(col[0]) - 1)) if len(col) else []
        ends = np.append(np.asarray(starts)[1:], len(col)) - 1
        out.append(
            tuple(
                Segment(int(tid), Behaviour(int(col[a])), int(a), int(b))
                for a, b in zip(starts, ends, strict=True)
            )
        )
    return tuple(out)


def state_features(fl: Fluents, k: int, frame: int, bin_index: int) -> np.ndarray:
    """Feature vector of track k at `frame`, in `STATE_FEATURES` order."""
    return np.array(
        [
            fl.x_m[frame, k], fl.y_m[frame, k], fl.angle_rad[frame, k], fl.vx_mps[frame, k],
            fl.vy_mps[frame, k], fl.omega_radps[frame, k], float(bin_index),
            frame * fl.frame_period_s,
        ]
    )


def segment_fluents(fl: Fluents, config: SegmentConfig | None = None) -> Segments:
    """Time-driven fluents -> per-frame labels, behaviour segments and the states between
    (label runs shorter than `noisy_min_segment_frames` merge where the tracks are noisy)."""
    cfg = (config or SegmentConfig()).validate()
    facts = kinematic_facts(fl, cfg)
    min_frames = cfg.min_segment_frames if facts.position_noise_m == 0 else max(
        cfg.min_segment_frames, cfg.noisy_min_segment_frames)
    labels = clean_labels(label_frames(fl, facts), min_frames, facts.set_down)
    labels = _unobserved_to_nearest(labels, fl.observed)
    segs = segments_from_labels(labels, fl.track_ids)
    states, frames = [], []
    last = fl.n_frames - 1
    for k, track_segs in enumerate(segs):
        fr = np.array([s.start_frame for s in track_segs] + [last], dtype=np.int64)
        frames.append(fr)
        states.append(
            np.stack([state_features(fl, k, int(f), int(facts.bin_index[f, k])) for f in fr])
            if len(fr) else np.zeros((0, len(STATE_FEATURES)))
        )
    return Segments(
        track_ids=fl.track_ids,
        colour=fl.colour,
        shape=fl.shape,
        frame_period_s=fl.frame_period_s,
        labels=labels,
        segments=segs,
        states=tuple(states),
        state_frames=tuple(frames),
        agent_xy_m=fl.agent_xy_m,
    )


# -- scores against ground truth -------------------------------------------------------------

def match_tracks(track_xy_m: np.ndarray, truth_xy_m: np.ndarray) -> list[tuple[int, int]]:
    """Hungarian matching of K tracks (T, K, 2) to N truth objects (T, N, 2) by mean distance
    over the frames where both are known; pairs (track index, truth index)."""
    k_n, n_n = track_xy_m.shape[1], truth_xy_m.shape[1]
    cost = np.full((k_n, n_n), 1e6)
    for k in range(k_n):
        d = np.linalg.norm(track_xy_m[:, k, None, :] - truth_xy_m, axis=-1)  # (T, N)
        ok = np.isfinite(d)
        n_ok = ok.sum(axis=0)
        mean = np.where(n_ok > 0, np.where(ok, d, 0.0).sum(axis=0) / np.maximum(n_ok, 1), 1e6)
        cost[k] = mean
    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if cost[r, c] < 1e6]


def frame_accuracy(pred: np.ndarray, truth: np.ndarray, start_frame: int = 0) -> float:
    """Fraction of frames (from `start_frame`) whose labels agree; (T,) or (T, M) arrays."""
    p, t = np.asarray(pred)[start_frame:], np.asarray(truth)[start_frame:]
    if p.shape != t.shape:
        raise ImitateError(f"label arrays differ in shape: {p.shape} vs {t.shape}")
    return float((p == t).mean()) if p.size else 1.0


def change_points(labels: np.ndarray, start_frame: int = 0) -> np.ndarray:
    """Frames t > start_frame where a (T,) label series differs from frame t - 1."""
    col = np.asarray(labels)[start_frame:]
    return np.flatnonzero(col[1:] != col[:-1]) + 1 + start_frame


def changepoint_counts(
    pred: np.ndarray, truth: np.ndarray, tol: int = 3, start_frame: int = 0
) -> tuple[int, int, int]:
    """(true positives, predicted, actual) change points of two (T,) series; a predicted one
    matches at most one actual one within `tol` frames (optimal one-to-one assignment)."""
    cp_p, cp_t = change_points(pred, start_frame), change_points(truth, start_frame)
    if cp_p.size == 0 or cp_t.size == 0:
        return 0, int(cp_p.size), int(cp_t.size)
    gap = np.abs(cp_p[:, None] - cp_t[None, :])
    rows, cols = linear_sum_assignment(np.where(gap <= tol, gap, 1e6))
    tp = int((gap[rows, cols] <= tol).sum())
    return tp, int(cp_p.size), int(cp_t.size)


def changepoint_f1(pred: np.ndarray, truth: np.ndarray, tol: int = 3,
                   start_frame: int = 0) -> float:
    """F1 of change points of (T,) or (T, M) label arrays (columns paired), tolerance in frames."""
    p, t = np.atleast_2d(np.asarray(pred).T).T, np.atleast_2d(np.asarray(truth).T).T
    if p.shape != t.shape:
        raise ImitateError(f"label arrays differ in shape: {p.shape} vs {t.shape}")
    tp = n_p = n_t = 0
    for m in range(p.shape[1]):
        a, b, c = changepoint_counts(p[:, m], t[:, m], tol, start_frame)
        tp, n_p, n_t = tp + a, n_p + b, n_t + c
    return f1_from_counts(tp, n_p, n_t)


def f1_from_counts(tp: int, n_pred: int, n_true: int) -> float:
    if n_pred == 0 and n_true == 0:
        return 1.0
    return 2.0 * tp / (n_pred + n_true)
