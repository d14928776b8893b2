"""Multi-object tracking with persistent ids: frames (or detections) -> `Tracks`.

Association is a Hungarian assignment (`scipy.optimize.linear_sum_assignment`) of detections to
tracks, gated by colour, shape and distance to a constant-velocity prediction. The world has a
fixed set of objects, so a track never dies: one hidden under the hand is predicted to move
with the hand (the only occluder) and, with `coast_frames`, is reported there as clipped; a
detection nobody claims is first given to an unclaimed track of its colour and shape
(re-identification) before it may start a new track; with `fragment_size_frac`, never when it
was cut from a blob whose other parts item-sized tracks took (a pile of tracked items).

At the end, tracks that never moved and were seen only now and then are dropped: static
shapes that flicker in and out of detection (distractors), not objects; with
`fragment_size_frac`, so are tracks that much smaller than the largest of the tracks seen
in half the frames or more (items stay in view; a generated scene's items differ in size by
at most a factor of 2): specks, torn-off outline pieces and the smaller distractors;
and tracks never seen whole (every view of them a piece of a larger blob): items start
apart and in view, so such a track is a fragment of one.
With `min_seen_frac`, tracks seen in too few of the frames between their first and last view
are dropped too: items are seen whenever in view, a distractor taken for one flickers.

Objects clipped by the hand are measured by fitting the track's known size to the outline
points that border the background (not the hand): a circle for balls, a square for blocks.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass, field, replace
from itertools import combinations, permutations
from typing import ClassVar

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from observe.detect import IncrementalDetector, ShapeSeed, detect_bins, split_blob
from observe.records import BinObservation, Blob, Detection, FrameDetections, Tracks
from world.camera import CameraModel
from world.errors import ImitateError
from world.fields import Rule, Rules, check_fields

INVALID = 1e9
SIZE_SAMPLES = 31
BLOB_MARGIN_FRAC = 0.25  # a track predicted this far outside a blob (times its size) ...
BLOB_MARGIN_PX = 2.0  # ... plus this may still be in it
BLOB_OUTSIDE_COST = 0.02  # area-error equivalent of taking a track predicted outside
BLOB_MAX_AREA_RATIO = 1.4  # a blob bigger than its tracks' areas allow holds an unknown
FRAGMENT_FRAC = 0.75  # closer to a claimed same-colour detection than this times its size
PHANTOM_STILL_PX = 3.0  # a track whose points all lie this close (or half its size) ...
PHANTOM_SEEN_FRAC = 0.5  # ... and that was seen in fewer of its frames is dropped
ITEM_SEEN_FRAC = 0.5  # a track seen in this fraction of the frames is an item's
FLOAT_REST_FRAMES = 30  # a track still (within `FLOAT_STILL_PX`: a distractor read in pieces
FLOAT_STILL_PX = 5.0  # puts its centre 4 px either side of one spot) this many frames ...
FLOAT_HEIGHT_SIZES = 2.0  # ... this many of its sizes above the floor line ...
FLOAT_HAND_SIZES = 3.0  # ... with the hand seen and never this close is on no item
STITCH_OVERLAP_FRAC = 0.2  # two tracks seen together in at most this share of the
STITCH_OVERLAP_SIZES = 1.5  # fewer one's frames, this many sizes apart (median) then ...
STITCH_SIZE_RATIO = 1.5  # ... and of sizes within this ratio may be one item's life
CLEAR_SEEN_FRAC = 0.25  # a track seen clear of the agent in fewer of its frames is its fringe


@dataclass(frozen=True)
class TrackConfig:
    """Gates in pixels: `gate_px + gate_size_frac * size + gate_speed_frac * speed`, growing
    by `gate_growth_px` per missed frame (capped at `max_growth_frames`). A detection whose
    shape class differs from the track's costs `shape_penalty_px` more (shape is the least
    reliable cue: a tilted block in flight can look round for a frame). With `max_area_ratio`
    a detection many times larger than a track's known area (for a track never seen whole,
    than the largest piece of a blob it took) is not its object: the track of a speck or a
    small distractor does not take over an item that passes it or comes to rest beside it
    (smaller detections stay allowed: items show in part, hidden or half-seen).
    `max_area_ratio`, `coast_frames`, `fragment_size_frac` and `min_seen_frac` are for
    pictures where items hide and fragments and flickering distractors appear
    (`LEARNED_TRACKING`)."""

    gate_px: float = 6.0
    gate_size_frac: float = 0.6
    gate_speed_frac: float = 1.0
    gate_growth_px: float = 3.0
    max_growth_frames: int = 10
    shape_penalty_px: float = 8.0
    max_area_ratio: float = 0.0
    coast_frames: int = 0
    fragment_size_frac: float = 0.0
    min_seen_frac: float = 0.0

    FIELDS: ClassVar[Rules] = {
        "gate_px": Rule(0.0, 1000.0, "px"),
        "gate_size_frac": Rule(0.0, 100.0),
        "gate_speed_frac": Rule(0.0, 100.0),
        "gate_growth_px": Rule(0.0, 1000.0, "px"),
        "max_growth_frames": Rule(0, 10_000),
        "shape_penalty_px": Rule(0.0, 1000.0, "px"),
        "max_area_ratio": Rule(0.0, 1000.0, doc="a detection more than this many times a "
                               "track's known area is not its object (0: any area)"),
        "coast_frames": Rule(0, 10_000, doc="frames an item hidden in the hand is reported "
                             "where the hand takes it (0: left unseen)"),
        "fragment_size_frac": Rule(0.0, 1.0, doc="tracks under this fraction of the largest "
                                   "item track's size are dropped (0: none)"),
        "min_seen_frac": Rule(0.0, 1.0, doc="tracks seen (or coasted in the hand) in fewer "
                              "than this fraction of the frames from their first to their last "
                              "view are dropped (0: none)"),
    }

    def validate(self) -> TrackConfig:
        check_fields(self)
        return self

    def gate(self, size_px: float, speed_px: float, missed_frames: int) -> float:
        """The gate (px) of a track of `size_px` moving `speed_px` a frame, unseen for
        `missed_frames`."""
        return (self.gate_px + self.gate_size_frac * size_px + self.gate_speed_frac * speed_px
                + self.gate_growth_px * min(max(missed_frames, 0), self.max_growth_frames))


@dataclass
class _Track:
    """Mutable tracker state of one object (plain floats: K is small, numpy calls cost more)."""

    colour: str
    shape: str
    x: float
    y: float
    last_frame: int
    vx: float = 0.0
    vy: float = 0.0
    areas: list[float] = field(default_factory=list)
    area: float = 0.0
    piece_area: float = 0.0  # the largest piece of a blob it took (not clipped, not whole)
    size: float = 0.0  # ball diameter or block side from the median area; 0 before a clean view
    ball_votes: int = 0
    votes: int = 0
    angle: float = math.nan
    carry_offset: tuple[float, float] | None = None
    rows: dict[int, tuple[float, float, float, bool]] = field(default_factory=dict)

    def add_whole(self, det: Detection) -> None:
        """A clean, whole view: a vote for its shape class and, among the first
        `SIZE_SAMPLES`, an area sample (the size is the median area's)."""
        self.votes += 1
        self.ball_votes += det.shape == "ball"
        self.shape = "ball" if 2 * self.ball_votes > self.votes else "block"
        if len(self.areas) < SIZE_SAMPLES:
            self.areas.append(det.area_px)
            self.area = float(np.median(self.areas))
        self.size = (2.0 * math.sqrt(self.area / math.pi) if self.shape == "ball"
                     else math.sqrt(self.area))


def fit_circle(points: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Least-squares circle (Kasa) through (N, 2) points: centre and radius, or None."""
    if len(points) < 6:
        return None
    x, y = points[:, 0], points[:, 1]
    a = np.column_stack([x, y, np.ones_like(x)])
    sol, *_ = np.linalg.lstsq(a, x * x + y * y, rcond=None)
    cx, cy = 0.5 * sol[0], 0.5 * sol[1]
    r2 = sol[2] + cx * cx + cy * cy
    if r2 <= 0:
        return None
    return np.array([cx, cy]), math.sqrt(r2)


def fit_square(points: np.ndarray, side_px: float, angle_rad: float) -> np.ndarray | None:
    """Centre of a square of known side and world angle from outline points on some of its
    edges: per axis, the midpoint of two seen edges, or one seen edge less half a side."""
    if len(points) < 4:
        return None
    phi = -angle_rad  # image angle
    c, s = math.cos(phi), math.sin(phi)
    rot = np.array([[c, s], [-s, c]])
    local = points @ rot.T
    half = 0.5 * (side_px - 1.0)
    need = max(2, int(0.25 * side_px))
    centre = np.empty(2)
    for d in range(2):
        q = local[:, d]
        lo, hi = q.min(), q.max()
        lo_seen = np.count_nonzero(q <= lo + 0.75) >= need
        hi_seen = np.count_nonzero(q >= hi - 0.75) >= need
        if lo_seen and hi_seen and hi - lo > half:
            centre[d] = 0.5 * (lo + hi)
        elif hi_seen:
            centre[d] = hi - half
        elif lo_seen:
            centre[d] = lo + half
        else:
            return None
    return centre @ rot


def refine_partial(det: Detection, shape: str, size_px: float, angle_rad: float
                   ) -> Detection:
    """Re-measure a detection clipped by the agent with the track's known shape and size."""
    if det.edge_px is None or size_px <= 0:
        return det
    centre = None
    if shape == "ball":
        fit = fit_circle(det.edge_px)
        if fit is not None and abs(2.0 * fit[1] + 1.0 - size_px) < 0.25 * size_px:
            centre = fit[0]
    elif math.isfinite(angle_rad):
        centre = fit_square(det.edge_px, size_px, angle_rad)
    if centre is None:
        return replace(det, shape=shape)
    angle = det.angle_rad
    if shape == "ball" and det.marker_xy_px is not None:
        mx, my = det.marker_xy_px
        angle = math.atan2(-(my - centre[1]), mx - centre[0])
    return replace(det, shape=shape, xy_px=(float(centre[0]), float(centre[1])),
                   angle_rad=angle)


class Tracker:
    """Frame-by-frame association; `finish` turns the state into a `Tracks` record."""

    def __init__(self, camera: CameraModel, bins: tuple[BinObservation, ...],
                 frame_period_s: float, config: TrackConfig | None = None):
        if not frame_period_s > 0:
            raise ImitateError(f"frame_period_s={frame_period_s!r} must be positive, e.g. 1/30")
        self.camera = camera
        self.bins = bins
        self.frame_period_s = float(frame_period_s)
        self.cfg = (config or TrackConfig()).validate()
        self.tracks: list[_Track] = []
        self.agent_rows: list[tuple[float, float]] = []
        self.agent_kind = "none"
        self.frame = 0
        self._last_dets: FrameDetections | None = None
        self._last_matched: dict[int, Detection] = {}
        self._split_cache: dict[int, tuple[Blob, tuple[int, ...], tuple[Detection, ...]]] = {}

    def _predict(self, tr: _Track, agent: tuple[float, float] | None) -> tuple[float, float]:
        gap = self.frame - tr.last_frame
        if gap > 1 and tr.carry_offset is not None and agent is not None:
            return agent[0] + tr.carry_offset[0], agent[1] + tr.carry_offset[1]
        g = min(gap, 3)
        return tr.x + tr.vx * g, tr.y + tr.vy * g

    def _gate(self, tr: _Track) -> float:
        return self.cfg.gate(tr.size, math.hypot(tr.vx, tr.vy), self.frame - tr.last_frame - 1)

    def _resplit(self, objs: tuple[Detection, ...], agent: tuple[float, float] | None
                 ) -> tuple[Detection, ...]:
        """Re-cut every blob that the tracks predicted inside it explain better than the
        detector's own cut: the subset of those tracks whose summed known areas best match the
        blob's area says how many objects it holds, and their predicted poses seed the cut."""
        blobs: dict[int, list[int]] = {}
        for j, d in enumerate(objs):
            if d.blob is not None:
                blobs.setdefault(id(d.blob), []).append(j)
        if not blobs or not self.tracks:
            return objs
        cache, self._split_cache = self._split_cache, {}
        by_colour: dict[str, list[tuple[int, tuple[float, float], float]]] = {}
        for i, tr in enumerate(self.tracks):
            if tr.size > 0:
                by_colour.setdefault(tr.colour, []).append(
                    (i, self._predict(tr, agent), BLOB_MARGIN_FRAC * tr.size + BLOB_MARGIN_PX))
        taken: set[int] = set()
        out: list[Detection] = [d for d in objs if d.blob is None]
        for members in blobs.values():
            blob = objs[members[0]].blob
            preds = _near_box(blob, by_colour.get(blob.colour, ()), taken)
            if len(members) == 1 and len(preds) <= 1:  # one object seen, at most one expected
                taken.update(i for i, _ in preds)
                out.append(objs[members[0]])
                continue
            chosen = self._tracks_in(blob, preds)
            old = cache.get(id(blob))
            if old is not None and old[0] is blob and old[1] == chosen:
                parts = old[2]
            elif len(chosen) >= 2:
                seeds = [ShapeSeed(self.tracks[i].shape, self.tracks[i].size,
                                   self._predict(self.tracks[i], agent), self.tracks[i].angle)
                         for i in chosen]
                parts = tuple(split_blob(blob, seeds))
            elif len(chosen) == 1 and len(members) > 1:
                parts = tuple(split_blob(blob, [ShapeSeed(
                    self.tracks[chosen[0]].shape, self.tracks[chosen[0]].size,
                    self._predict(self.tracks[chosen[0]], agent), math.nan)]))
            else:
                parts = tuple(objs[j] for j in members)
            taken.update(chosen)
            self._split_cache[id(blob)] = (blob, chosen, parts)
            out.extend(parts)
        return tuple(out)

    def _tracks_in(self, blob: Blob, preds: list[tuple[int, tuple[float, float]]]
                   ) -> tuple[int, ...]:
        """Tracks of the blob's colour predicted inside it (or near its outline) whose known
        areas best add up to the blob's area; () when even they leave much of it unexplained
        (a blob may look smaller than its objects: noise, occlusion). For a blob the
        agent clips: all those tracks when there are at least two."""
        near, depth = [], []
        for i, (px, py) in preds:
            tr = self.tracks[i]
            dist = cv2.pointPolygonTest(blob.contour, (float(px), float(py)), True)
            if dist >= -(BLOB_MARGIN_FRAC * tr.size + BLOB_MARGIN_PX):
                near.append(i)
                depth.append(dist)
        if blob.partial:  # part of the blob is hidden: its area says nothing
            return tuple(near) if len(near) >= 2 else ()
        if not near:
            return ()
        areas = [self.tracks[i].area for i in near]
        best, best_cost, best_area = (), math.inf, 0.0
        for n in range(1, len(near) + 1):
            for subset in combinations(range(len(near)), n):
                area = sum(areas[a] for a in subset)
                inside = sum(1 for a in subset if depth[a] > 0)
                cost = abs(blob.area_px - area) / blob.area_px + BLOB_OUTSIDE_COST * (n - inside)
                if cost < best_cost:
                    best, best_cost, best_area = tuple(near[a] for a in subset), cost, area
        return best if blob.area_px <= BLOB_MAX_AREA_RATIO * best_area else ()

    def _associate(self, objs: tuple[Detection, ...], agent: tuple[float, float] | None
                   ) -> dict[int, Detection]:
        """Hungarian assignment within the gates, then re-identification, then new tracks
    (never from a fragment of a detection a track already took, re-identified ones included)."""
        objs = self._resplit(objs, agent)
        tracks = self.tracks
        matched: dict[int, Detection] = {}
        used: set[int] = set()
        if tracks and objs:
            penalty = self.cfg.shape_penalty_px
            cost = []
            for tr in tracks:
                px, py = self._predict(tr, agent)
                gate = self._gate(tr)
                row = []
                for d in objs:
                    dist = math.hypot(d.xy_px[0] - px, d.xy_px[1] - py)
                    if dist >= gate or d.colour != tr.colour or not self._area_fits(tr, d):
                        row.append(INVALID)
                    else:
                        row.append(dist + (penalty if not d.partial and d.shape != tr.shape
                                           else 0.0))
                cost.append(row)
            c = np.array(cost)
            for i, j in zip(*linear_sum_assignment(c), strict=True):
                if c[i, j] < INVALID:
                    matched[int(i)] = objs[j]
                    used.add(int(j))
        claimed = list(matched.items())
        for j, d in enumerate(objs):
            if j in used or d.partial or _fragment_of(d, claimed, tracks):
                continue
            free = [i for i, tr in enumerate(tracks) if i not in matched
                    and tr.colour == d.colour and self._area_fits(tr, d)]
            if free:
                i = min(free, key=lambda i: math.hypot(tracks[i].x - d.xy_px[0],
                                                       tracks[i].y - d.xy_px[1]))
            elif self._in_a_tracked_pile(d, claimed):
                continue
            else:
                tracks.append(_Track(d.colour, d.shape, d.xy_px[0], d.xy_px[1], self.frame))
                i = len(tracks) - 1
            matched[i] = d
            claimed.append((i, d))
        return matched

    def _in_a_tracked_pile(self, d: Detection, claimed: list[tuple[int, Detection]]) -> bool:
        """With `fragment_size_frac`, whether a detection was cut from a blob that item-sized
        tracks (not under `fragment_size_frac` of the largest) already took other parts of: a
        piece of a pile of tracked items that the cut got wrong, not a new object (items do
        not appear in the middle of a pile)."""
        if self.cfg.fragment_size_frac <= 0 or d.blob is None:
            return False
        least = self.cfg.fragment_size_frac * max((tr.size for tr in self.tracks), default=0.0)
        return any(m.blob is d.blob and self.tracks[i].size >= least > 0 for i, m in claimed)

    def _area_fits(self, tr: _Track, d: Detection) -> bool:
        """Whether the detection is at most `max_area_ratio` times the track's known area or,
        for a track never seen whole, the largest piece of a blob it took (a fragment's or a
        speck's track: items start apart and in view). A track starts on an unclipped view,
        so it has one or the other."""
        ratio = self.cfg.max_area_ratio
        return ratio <= 0 or d.area_px <= ratio * (tr.area or tr.piece_area)

    def update(self, dets: FrameDetections) -> None:
        agent = None if dets.agent is None else dets.agent.xy_px
        if dets.agent is not None:
            self.agent_kind = dets.agent.colour
        prev_agent = self.agent_rows[-1] if self.agent_rows else None
        self.agent_rows.append((math.nan, math.nan) if agent is None else agent)
        if dets is self._last_dets:
            matched = {i: d for i, d in self._last_matched.items()}
        else:
            matched = self._associate(dets.objects, agent)
        self._last_dets, self._last_matched = dets, matched
        for i, tr in enumerate(self.tracks):
            d = matched.get(i)
            if d is None:
                if tr.last_frame == self.frame - 1:
                    near = (prev_agent is not None and math.isfinite(prev_agent[0])
                            and math.hypot(tr.x - prev_agent[0], tr.y - prev_agent[1])
                            < tr.size + 20.0)
                    tr.carry_offset = ((tr.x - prev_agent[0], tr.y - prev_agent[1]) if near
                                       else None)
                if (tr.carry_offset is not None and agent is not None
                        and self.frame - tr.last_frame <= self.cfg.coast_frames):
                    x, y = self._predict(tr, agent)
                    tr.rows[self.frame] = (x, y, math.nan, True)
                continue
            if d.partial:
                d = refine_partial(d, tr.shape, tr.size, tr.angle)
            elif d.blob is None or d.area_px >= d.blob.area_px - 0.5:
                tr.add_whole(d)
            else:
                tr.piece_area = max(tr.piece_area, d.area_px)
            x, y = d.xy_px
            gap = self.frame - tr.last_frame
            if gap > 0:
                tr.vx, tr.vy = (x - tr.x) / gap, (y - tr.y) / gap
            tr.x, tr.y, tr.last_frame = x, y, self.frame
            if math.isfinite(d.angle_rad):
                tr.angle = d.angle_rad
            tr.carry_offset = None
            tr.rows[self.frame] = (x, y, d.angle_rad, d.partial)
        self.frame += 1

    def _phantom(self, tr: _Track) -> bool:
        """A track that never moved and was seen in under `PHANTOM_SEEN_FRAC` of the frames
        since it started: a static shape flickering in and out of detection (a distractor),
        not one of the world's objects, which are seen whenever nothing hides them."""
        if not tr.rows:
            return True
        pts = np.array([r[:2] for r in tr.rows.values()])
        spread = float(np.linalg.norm(pts - np.median(pts, axis=0), axis=1).max())
        span = self.frame - min(tr.rows)
        return (spread < max(PHANTOM_STILL_PX, 0.5 * tr.size)
                and len(tr.rows) < PHANTOM_SEEN_FRAC * span)

    def _flickers(self, tr: _Track) -> bool:
        """A track seen in fewer than `min_seen_frac` of the frames from its first view to its
        last: the world's items are seen (or coasted in the hand) whenever in view, while a
        distractor or look-alike the segmenter takes for an item only now and then comes and
        goes, and may then wander off with an item another track lost."""
        return not _seen_enough(tr.rows, self.cfg.min_seen_frac)

    def _item_size(self) -> float:
        """The size fragments are judged against: the largest of the tracks seen in at least
        `ITEM_SEEN_FRAC` of the frames (items stay in view; a pile seen as one blob for a few
        frames is not one of them), or of all tracks when none was."""
        lasting = [tr.size for tr in self.tracks if len(tr.rows) >= ITEM_SEEN_FRAC * self.frame]
        return max(lasting or [tr.size for tr in self.tracks], default=0.0)

    def finish(self) -> Tracks:
        least = self.cfg.fragment_size_frac * self._item_size()
        kept = [tr for tr in self.tracks if not self._phantom(tr) and not self._flickers(tr)
                and tr.size >= least]
        t_n, k_n = self.frame, len(kept)
        xy = np.full((t_n, k_n, 2), np.nan)
        angle = np.full((t_n, k_n), np.nan)
        partial = np.zeros((t_n, k_n), bool)
        for k, tr in enumerate(kept):
            for t, (x, y, a, p) in tr.rows.items():
                xy[t, k] = (x, y)
                angle[t, k] = a
                partial[t, k] = p
        visible = np.isfinite(xy[..., 0])
        in_bin = _in_bins(xy, self.bins)
        return Tracks(
            track_ids=tuple(range(k_n)),
            colour=tuple(tr.colour for tr in kept),
            shape=tuple(tr.shape for tr in kept),
            size_px=np.array([tr.size for tr in kept], dtype=np.float64),
            xy_px=xy,
            angle_rad=angle,
            visible=visible,
            partial=partial,
            in_bin=in_bin,
            agent=self.agent_kind,
            agent_xy_px=np.array(self.agent_rows, dtype=np.float64).reshape(t_n, 2),
            frame_period_s=self.frame_period_s,
            camera=self.camera,
            bins=self.bins,
        )


# The learned segmenter's pictures: items vanish in the hand and specks become tracks.
LEARNED_TRACKING = TrackConfig(max_area_ratio=4.0, coast_frames=90, fragment_size_frac=0.45,
                               min_seen_frac=0.5)


def _fragment_of(d: Detection, claimed: list[tuple[int, Detection]], tracks: list[_Track]
                 ) -> bool:
    """A detection that lies within `FRAGMENT_FRAC` of its size of one a same-colour track
    already took is a piece of that object (the hand cut it), not another object."""
    for i, m in claimed:
        tr = tracks[i]
        if tr.colour == d.colour and tr.size > 0 and math.hypot(
                d.xy_px[0] - m.xy_px[0], d.xy_px[1] - m.xy_px[1]) < FRAGMENT_FRAC * tr.size:
            return True
    return False


def _near_box(blob: Blob, preds: Iterable[tuple[int, tuple[float, float], float]],
              taken: set[int]) -> list[tuple[int, tuple[float, float]]]:
    """The tracks (index, predicted centre, margin) not yet given to a blob that are
    predicted within their margin of the blob's bounding box."""
    h, w = blob.mask.shape
    return [(i, (px, py)) for i, (px, py), m in preds if i not in taken
            and blob.x0 - m <= px <= blob.x0 + w + m and blob.y0 - m <= py <= blob.y0 + h + m]


def _in_bins(xy_px: np.ndarray, bins: tuple[BinObservation, ...]) -> np.ndarray:
    """(T, K) index of the bin holding each track's last seen position (T, K, 2), or -1."""
    in_bin = np.full(xy_px.shape[:2], -1, np.int8)
    last = _forward_fill(xy_px)
    for b_i, b in enumerate(bins):
        in_bin[b.contains_px(last)] = b_i
    return in_bin


def drop_floating_rests(tracks: Tracks) -> Tracks:
    """The tracks less the stretches where they rest in mid-air: still for `FLOAT_REST_FRAMES`
    with the centre more than `FLOAT_HEIGHT_SIZES` of the track's sizes above the floor line
    while the hand, seen, is not holding it: stays `FLOAT_HAND_SIZES` sizes or more away, or
    travels that far while the track stays put. No item rests
    unsupported, so such a track was handed a static distractor as its item passed by (a
    carried item hides in the hand and the distractor is the nearest match); those frames
    are left unseen. Unchanged without bins (no floor line)."""
    from observe.segment import rest_runs

    if not tracks.bins:
        return tracks
    floor_v_px = min(b.floor_v_px for b in tracks.bins)
    visible = tracks.visible.copy()
    for k in range(tracks.n_tracks):
        seen = np.flatnonzero(visible[:, k])
        size = max(float(tracks.size_px[k]), 1.0)
        if len(seen) < FLOAT_REST_FRAMES:
            continue
        pts = tracks.xy_px[seen, k]
        for a, b in rest_runs(pts, FLOAT_STILL_PX, FLOAT_REST_FRAMES):
            frames = seen[a:b]
            hand = tracks.agent_xy_px[frames]
            ok = np.isfinite(hand[:, 0])
            if floor_v_px - pts[a:b, 1].mean() <= FLOAT_HEIGHT_SIZES * size or not ok.any():
                continue
            away = np.linalg.norm(hand[ok] - pts[a:b][ok], axis=1).min()
            travel = float(np.hypot(*np.ptp(hand[ok], axis=0)))
            if max(away, travel) >= FLOAT_HAND_SIZES * size:
                visible[frames, k] = False
    return _seen_only(tracks, visible)


def _seen_only(tracks: Tracks, visible: np.ndarray) -> Tracks:
    """The tracks seen only where `visible` (T, K) is (a subset of where they were seen):
    positions, angles and bins cleared elsewhere; the same record when nothing is cleared."""
    if (visible == tracks.visible).all():
        return tracks
    xy = np.where(visible[..., None], tracks.xy_px, np.nan)
    return replace(tracks, xy_px=xy, angle_rad=np.where(visible, tracks.angle_rad, np.nan),
                   visible=visible, partial=tracks.partial & visible,
                   in_bin=_in_bins(xy, tracks.bins))


def _seen_enough(frames: Collection[int], min_seen_frac: float) -> bool:
    """Whether a track seen in `frames` (frame indices) was seen in at least `min_seen_frac`
    of the frames from its first view to its last."""
    return bool(frames) and len(frames) >= min_seen_frac * (max(frames) - min(frames) + 1)


def drop_flickering(tracks: Tracks, min_seen_frac: float) -> Tracks:
    """The tracks seen in at least `min_seen_frac` of the frames from their first view to their
    last: the tracker's own test (`TrackConfig.min_seen_frac`) again, for tracks that a later
    stage left unseen in places (`drop_floating_rests`), of which only glimpses may remain."""
    keep = [_seen_enough(np.flatnonzero(tracks.visible[:, k]).tolist(), min_seen_frac)
            for k in range(tracks.n_tracks)]
    return tracks if all(keep) else keep_tracks(tracks, keep)


def _one_life(tracks: Tracks, a: int, b: int, cfg: TrackConfig) -> bool:
    """Whether tracks `a` and `b` may be one item whose track was lost and started again: the
    same colour, sizes within `STITCH_SIZE_RATIO`, seen together in at most
    `STITCH_OVERLAP_FRAC` of the fewer one's frames and then within `STITCH_OVERLAP_SIZES`
    sizes, and wherever the view passes from one to the other, the second shows within the
    tracker's gate (`TrackConfig.gate`, at rest, growing with the frames between) of where the
    first was last seen."""
    sizes = tracks.size_px[[a, b]]
    if tracks.colour[a] != tracks.colour[b] or sizes.max() > STITCH_SIZE_RATIO * sizes.min():
        return False
    va, vb = tracks.visible[:, a], tracks.visible[:, b]
    both = va & vb
    if both.sum() > STITCH_OVERLAP_FRAC * min(va.sum(), vb.sum()):
        return False
    xy, size = tracks.xy_px, float(sizes.max())
    apart = np.linalg.norm(xy[both, a] - xy[both, b], axis=-1)
    if both.any() and np.median(apart) > STITCH_OVERLAP_SIZES * size:
        return False
    alone = np.flatnonzero(va ^ vb)
    passes = alone[1:][va[alone[1:]] != va[alone[:-1]]]
    for i, j in zip(alone[np.searchsorted(alone, passes) - 1], passes, strict=True):
        src, dst = (a, b) if va[i] else (b, a)
        if np.linalg.norm(xy[j, dst] - xy[i, src]) > cfg.gate(size, 0.0, j - i - 1):
            return False
    return len(passes) > 0


def cut_agent_tails(tracks: Tracks, cfg: TrackConfig) -> Tracks:
    """The tracks less each one's tail that, from the frame another track of its colour starts
    within the tracker's gate (at rest) of where it was last seen, is seen clear of the agent
    in under `CLEAR_SEEN_FRAC` of its frames. At a release the item's track can take a piece
    of the agent's fringe in the item's colour and go on with the agent, while the item, let
    go, starts a new track; `stitch_split_lives` can then join the item's two tracks."""
    visible = tracks.visible.copy()
    clear = tracks.visible & ~tracks.partial
    xy = tracks.xy_px
    for a, b in permutations(range(tracks.n_tracks), 2):
        if tracks.colour[a] != tracks.colour[b]:
            continue
        start = int(np.argmax(tracks.visible[:, b]))
        seen = np.flatnonzero(visible[:, a])
        before, after = seen[seen < start], seen[seen >= start]
        if (not len(before) or not len(after)
                or clear[after, a].sum() >= CLEAR_SEEN_FRAC * len(after)):
            continue
        size = float(max(tracks.size_px[a], tracks.size_px[b]))
        last = before[-1]
        if np.linalg.norm(xy[start, b] - xy[last, a]) <= cfg.gate(size, 0.0, start - last - 1):
            visible[after, a] = False
    return _seen_only(tracks, visible)


def stitch_split_lives(tracks: Tracks, cfg: TrackConfig) -> Tracks:
    """The tracks with each item's life that the tracker split over two tracks joined into
    one (`_one_life`), the one seen longer taking the other's frames where it was unseen.
    Only pairs where neither track could be joined to any other are joined: two look-alikes
    in view together are seen together, and an ambiguous pair is left as it is."""
    pairs = [(a, b) for a, b in combinations(range(tracks.n_tracks), 2)
             if _one_life(tracks, a, b, cfg)]
    ends = [k for pair in pairs for k in pair]
    pairs = [(a, b) for a, b in pairs if ends.count(a) == ends.count(b) == 1]
    if not pairs:
        return tracks
    xy, angle = tracks.xy_px.copy(), tracks.angle_rad.copy()
    visible, partial = tracks.visible.copy(), tracks.partial.copy()
    keep = [True] * tracks.n_tracks
    for a, b in pairs:
        base, other = (a, b) if visible[:, a].sum() >= visible[:, b].sum() else (b, a)
        fill = visible[:, other] & ~visible[:, base]
        xy[fill, base], angle[fill, base] = xy[fill, other], angle[fill, other]
        partial[fill, base], visible[fill, base] = partial[fill, other], True
        keep[other] = False
    joined = replace(tracks, xy_px=xy, angle_rad=angle, visible=visible, partial=partial,
                     in_bin=_in_bins(xy, tracks.bins))
    return keep_tracks(joined, keep)


def drop_agent_fringe(tracks: Tracks) -> Tracks:
    """The tracks seen clear of the agent (not `partial`) in at least `CLEAR_SEEN_FRAC` of the
    frames they are seen in. A track seen almost only clipped by the agent is its fringe: agent
    pixels the segmenter gave an item's colour, or a distractor it passes over. An item is
    clipped only while the agent holds or pushes it, and lies clear for most of its life (on
    the diagnosis scenes at least 46% of its frames; the fringe tracks there 2-13%)."""
    seen = tracks.visible.sum(axis=0)
    clear = (tracks.visible & ~tracks.partial).sum(axis=0)
    keep = (clear >= CLEAR_SEEN_FRAC * seen).tolist()
    return tracks if all(keep) else keep_tracks(tracks, keep)


def _forward_fill(xy: np.ndarray) -> np.ndarray:
    """(T, K, 2): each NaN row replaced by the last observed position (NaN before the first)."""
    ok = np.isfinite(xy[..., 0])
    idx = np.where(ok, np.arange(len(xy))[:, None], 0)
    np.maximum.accumulate(idx, axis=0, out=idx)
    out = np.take_along_axis(xy, idx[..., None], axis=0)
    out[~np.maximum.accumulate(ok, axis=0)] = np.nan
    return out


def track(source: np.ndarray | Sequence[FrameDetections] | Iterable[FrameDetections],
          camera: CameraModel, frame_period_s: float,
          bins: tuple[BinObservation, ...] | None = None,
          config: TrackConfig | None = None) -> Tracks:
    """Track objects through frames (T, H, W, 3) uint8 RGB, or through per-frame detections.
    Bins are found in the first frame when not given."""
    if isinstance(source, np.ndarray):
        if source.ndim != 4 or source.shape[0] == 0:
            raise ImitateError(
                f"frames must be a non-empty (T, H, W, 3) uint8 array, got shape {source.shape}"
            )
        if bins is None:
            bins = detect_bins(source[0], camera)
        detector = IncrementalDetector()
        source = (detector.detect(f) for f in source)
    tracker = Tracker(camera, bins or (), frame_period_s, config)
    for dets in source:
        tracker.update(dets)
    if tracker.frame == 0:
        raise ImitateError("no frames to track; the input holds no frames")
    return tracker.finish()


def keep_tracks(tracks: Tracks, keep: Sequence[bool]) -> Tracks:
    """The tracks where `keep` is True, renumbered from 0."""
    idx = [k for k, ok in enumerate(keep) if ok]
    return replace(
        tracks, track_ids=tuple(range(len(idx))),
        colour=tuple(tracks.colour[k] for k in idx), shape=tuple(tracks.shape[k] for k in idx),
        size_px=tracks.size_px[idx], xy_px=tracks.xy_px[:, idx], angle_rad=tracks.angle_rad[:, idx],
        visible=tracks.visible[:, idx], partial=tracks.partial[:, idx],
        in_bin=tracks.in_bin[:, idx])
