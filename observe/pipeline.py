"""The observe stage end to end: frames and camera model -> detections, tracks, fluents, behaviour
segments and the time-sliced demonstration model; and its scores against recorded truth.

This module holds the order of things and the timing of each stage; the algorithms live in
the stage modules it calls. Scoring uses truth as a recording holds it (pixel points where at
least a third of an object is visible, behaviour labels per frame), never a live simulation.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from observe.detect import IncrementalDetector, detect_bins, noise_sigma
from observe.dtw import DtwResult, dtw
from observe.fluents import Fluents, fluents_from_tracks
from observe.metrics import TrackingScores, tracking_scores
from observe.model import DemonstrationModel, demonstration_model
from observe.records import PERCEPTION, BinObservation, FrameDetections, Tracks
from observe.segment import (
    LEARNED_SEGMENTING,
    Segments,
    changepoint_counts,
    f1_from_counts,
    match_tracks,
    segment_fluents,
)
from observe.track import (
    LEARNED_TRACKING,
    cut_agent_tails,
    drop_agent_fringe,
    drop_flickering,
    drop_floating_rests,
    keep_tracks,
    stitch_split_lives,
    track,
)
from world.camera import CameraModel
from world.errors import ImitateError

STAGES = ("detect", "track", "fluents", "segment", "model")
# `auto` takes the learned segmenter above this much pixel noise: the classic path's
# change-point F1 falls from its clean 0.847 at sigma 2 to 0.72 at sigma 3 (seeds 500-501,
# 3620-3622), where the learned path reads 0.87-0.89; below, the thresholds are several times
# faster.
AUTO_LEARNED_SIGMA = 2.5
CHANGEPOINT_TOL_FRAMES = 3
ALIGN_BAND_FRAMES = 15
MIN_FRAME_PX = 32  # the smallest camera side a scene allows (world.spec.CameraConfig)


@dataclass(frozen=True)
class Observation:
    """Everything perception made of one sequence of frames, and the seconds each stage took
    (`stage_seconds` keys are `STAGES`)."""

    bins: tuple[BinObservation, ...]
    detections: tuple[FrameDetections, ...]
    tracks: Tracks
    fluents: Fluents
    segments: Segments
    model: DemonstrationModel
    stage_seconds: dict[str, float]
    perception: str = "classic"  # the segmentation that ran: 'classic' or 'learned'

    @property
    def n_frames(self) -> int:
        return self.tracks.n_frames

    @property
    def seconds(self) -> float:
        return float(sum(self.stage_seconds.values()))


@dataclass(frozen=True)
class SegmentationScores:
    """Frame label accuracy over every truth object's frames (an object no track matches
    counts all wrong) and change-point F1 within `tol_frames` (unmatched tracks' change points
    count as false, unmatched objects' as missed)."""

    frame_accuracy: float
    changepoint_f1: float
    tol_frames: int
    changepoints_true: int
    changepoints_pred: int
    changepoints_matched: int


@dataclass(frozen=True)
class Scores:
    tracking: TrackingScores
    segmentation: SegmentationScores | None  # None without truth labels


@dataclass(frozen=True)
class PointTruth:
    """Truth positions in metres (T, N, 2), NaN where an object is not a target: the part of
    `world.truth.Truth` that `observe.metrics.tracking_scores` reads. A recording logs an
    object only where at least a third of it shows, so every logged point is a target."""

    xy_m: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.xy_m.shape[0])

    def visible(self) -> np.ndarray:
        return np.isfinite(self.xy_m[..., 0])


def choose_perception(first_frame: np.ndarray, perception: str) -> str:
    """'classic' or 'learned': `auto` takes the learned segmenter where the first frame's
    pixel noise exceeds `AUTO_LEARNED_SIGMA` grey levels."""
    if perception not in PERCEPTION:
        raise ImitateError(f"perception={perception!r} is unknown; choose one of "
                           f"{', '.join(PERCEPTION)}")
    if perception != "auto":
        return perception
    return "learned" if noise_sigma(first_frame) > AUTO_LEARNED_SIGMA else "classic"


def detect_classic(frames: Iterable[np.ndarray], camera: CameraModel
                   ) -> tuple[tuple[BinObservation, ...], tuple[FrameDetections, ...]]:
    """Bins (from the first frame) and per-frame detections by colour thresholds, each
    (H, W, 3) uint8 RGB frame read as it comes, so a stream needs no frame kept."""
    detector = IncrementalDetector()
    bins: tuple[BinObservation, ...] = ()
    detections = []
    for frame in frames:
        if not detections:
            bins = detect_bins(frame, camera)
        detections.append(detector.detect(frame))
    return bins, tuple(detections)


def detect_all(frames: np.ndarray, camera: CameraModel, perception: str,
               weights: Path | None = None
               ) -> tuple[tuple[BinObservation, ...], tuple[FrameDetections, ...]]:
    """Bins and per-frame detections, by colour thresholds (`classic`, one thread) or on the
    canonical renderings of the learned segmenter (`learned`, torch imported only then; the
    network shares its batches with a helper process and the hand is added where it missed it,
    `observe.learned.detect_learned`)."""
    if perception == "classic":
        return detect_classic(frames, camera)
    from observe.learned import detect_learned, load_weights

    return detect_learned(load_weights(weights, frames.shape[2], frames.shape[1]), frames,
                          camera)


def drop_learned_strays(tracks: Tracks, frames: np.ndarray) -> Tracks:
    """On the learned path, the tracks less those of static distractors
    (`observe.learned.still_decoys`: the segmenter takes some for items, and a static track is
    what noise averaging over the episode shows clearly), less the frames where a track
    rests in mid-air on a distractor it was handed (`observe.track.drop_floating_rests`), less
    the tracks then seen too seldom (`observe.track.drop_flickering`), less the tails where a
    track went on with the agent while its item started a new track
    (`observe.track.cut_agent_tails`), with each item's life that the tracker split over two
    tracks joined (`observe.track.stitch_split_lives`), and less the tracks seen almost only
    clipped by the agent (`observe.track.drop_agent_fringe`)."""
    from observe.learned import still_decoys

    kept = keep_tracks(tracks, [not d for d in still_decoys(tracks, frames)])
    seen = drop_flickering(drop_floating_rests(kept), LEARNED_TRACKING.min_seen_frac)
    cut = cut_agent_tails(seen, LEARNED_TRACKING)
    return drop_agent_fringe(stitch_split_lives(cut, LEARNED_TRACKING))


def detect_and_track(frames: np.ndarray, camera: CameraModel, frame_period_s: float,
                     perception: str, weights: Path | None = None
                     ) -> tuple[tuple[BinObservation, ...], tuple[FrameDetections, ...], Tracks,
                                dict[str, float]]:
    """Bins, detections, tracks and the seconds spent detecting and tracking (`detect` and
    `track`), by `perception` ('classic' or 'learned'). On the learned path the tracker takes
    each frame's detections as they come (`observe.learned.learned_detections`), while the
    network works on later frames, and the tracks are less the strays
    (`drop_learned_strays`)."""
    seconds = {"detect": 0.0, "track": 0.0}
    start = time.perf_counter()
    if perception == "classic":
        bins, detections = detect_classic(frames, camera)
        seconds["detect"], start = _lap(start)
        tracks = track(detections, camera, frame_period_s, bins)
        seconds["track"], _ = _lap(start)
        return bins, detections, tracks, seconds
    from observe.learned import learned_detections, load_weights

    net = load_weights(weights, frames.shape[2], frames.shape[1])
    kept: list[FrameDetections] = []
    with _no_gc(), learned_detections(net, frames, camera) as (bins, stream):
        seconds["detect"] = time.perf_counter() - start  # the weights and the first batch
        tracks = track(_timed(stream, kept, seconds), camera, frame_period_s, bins,
                       LEARNED_TRACKING)
    tracks = drop_learned_strays(tracks, frames)
    seconds["track"] = time.perf_counter() - start - seconds["detect"]
    return bins, tuple(kept), tracks, seconds


@contextmanager
def _no_gc() -> Iterator[None]:
    """The garbage collector paused (and restored after): while the tracker and the reader take
    turns, its passes over the growing heap of detections cost the learned path about a tenth
    of its time (8 of 8 alternating pairs); nothing there needs it, as reference counting frees
    the detections and the tracker's state (a collection after a run finds 8 objects)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _timed(stream: Iterator[FrameDetections], kept: list[FrameDetections],
           seconds: dict[str, float]) -> Iterator[FrameDetections]:
    """The stream's detections, each kept in `kept` and the time spent making it added to
    `seconds["detect"]`."""
    while True:
        start = time.perf_counter()
        dets = next(stream, None)
        seconds["detect"] += time.perf_counter() - start
        if dets is None:
            return
        kept.append(dets)
        yield dets


def check_frames(frames: np.ndarray, camera: CameraModel) -> None:
    """Frames perception can read: (T, H, W, 3) uint8 RGB, large enough, the camera's size."""
    if not (isinstance(frames, np.ndarray) and frames.ndim == 4 and frames.shape[0] > 0
            and frames.shape[3] == 3 and frames.dtype == np.uint8):
        raise ImitateError(
            f"frames must be a non-empty (T, H, W, 3) uint8 RGB array, got "
            f"{getattr(frames, 'shape', None)} {getattr(frames, 'dtype', type(frames).__name__)}"
        )
    if min(frames.shape[1:3]) < MIN_FRAME_PX:
        raise ImitateError(
            f"frames of {frames.shape[2]}x{frames.shape[1]} px are too small for perception; "
            f"give frames of at least {MIN_FRAME_PX}x{MIN_FRAME_PX} px (as a scene's camera has)"
        )
    if (frames.shape[2], frames.shape[1]) != (camera.width_px, camera.height_px):
        raise ImitateError(
            f"frames are {frames.shape[2]}x{frames.shape[1]} px but the camera model is "
            f"{camera.width_px}x{camera.height_px} px; use the camera the frames came from"
        )


def observe_frames(frames: np.ndarray, camera: CameraModel, frame_period_s: float,
                   perception: str = "classic", weights: Path | None = None) -> Observation:
    """Frames (T, H, W, 3) uint8 RGB and the camera model -> the observation, stage by stage.
    `perception` picks the segmentation (`PERCEPTION`); `weights` the learned one's file
    (default: the shipped weights)."""
    check_frames(frames, camera)
    chosen = choose_perception(frames[0], perception)
    bins, detections, tracks, seconds = detect_and_track(frames, camera, frame_period_s, chosen,
                                                         weights)
    return _observed(bins, detections, tracks, camera, seconds, chosen)


def observe_stream(frames: Iterable[np.ndarray], camera: CameraModel, frame_period_s: float
                   ) -> Observation:
    """`observe_frames` with the `classic` segmentation, each (H, W, 3) uint8 RGB frame detected
    as it comes and none kept: the memory of one frame, whatever the episode's length."""
    def checked(stream: Iterable[np.ndarray]) -> Iterator[np.ndarray]:
        for t, frame in enumerate(stream):
            if t == 0:
                check_frames(frame[None], camera)
            yield frame

    seconds: dict[str, float] = {}
    start = time.perf_counter()
    bins, detections = detect_classic(checked(frames), camera)
    if not detections:
        raise ImitateError("the frame stream is empty; perception needs at least one frame")
    seconds["detect"], start = _lap(start)
    tracks = track(detections, camera, frame_period_s, bins)
    seconds["track"], _ = _lap(start)
    return _observed(bins, detections, tracks, camera, seconds, "classic")


def _observed(bins: tuple[BinObservation, ...], detections: tuple[FrameDetections, ...],
              tracks: Tracks, camera: CameraModel, seconds: dict[str, float], chosen: str
              ) -> Observation:
    """The stages after tracking (`seconds` has detection's and tracking's): fluents,
    segments, the demonstration model."""
    if not tracks.track_ids:
        raise ImitateError(
            f"no object was found in the {len(detections)} frames of {camera.width_px}x"
            f"{camera.height_px} px: perception needs items in view; observe frames of a scene "
            "with items, e.g. a recording written by `imitate demo`"
        )
    start = time.perf_counter()
    fluents = fluents_from_tracks(tracks)
    seconds["fluents"], start = _lap(start)
    segments = segment_fluents(fluents, LEARNED_SEGMENTING if chosen == "learned" else None)
    seconds["segment"], start = _lap(start)
    model = demonstration_model(segments)
    seconds["model"], _ = _lap(start)
    return Observation(bins, detections, tracks, fluents, segments, model, seconds, chosen)


def _lap(start: float) -> tuple[float, float]:
    now = time.perf_counter()
    return now - start, now


def segmentation_scores(observation: Observation, truth_xy_m: np.ndarray,
                        truth_labels: np.ndarray, tol_frames: int = CHANGEPOINT_TOL_FRAMES
                        ) -> SegmentationScores:
    """Perceived labels against truth labels (T, N), tracks paired with truth objects by
    Hungarian matching on mean distance (`observe.segment.match_tracks`)."""
    labels = observation.segments.labels
    if truth_labels.shape[0] != labels.shape[0]:
        raise ImitateError(
            f"truth labels cover {truth_labels.shape[0]} frames, perception {labels.shape[0]}; "
            "score against the truth of the same recording"
        )
    tracks = observation.tracks
    pairs = match_tracks(tracks.camera.to_m(tracks.xy_px), truth_xy_m)
    right = tp = n_pred = n_true = 0
    for k, n in pairs:
        right += int((labels[:, k] == truth_labels[:, n]).sum())
        a, b, c = changepoint_counts(labels[:, k], truth_labels[:, n], tol_frames)
        tp, n_pred, n_true = tp + a, n_pred + b, n_true + c
    for k in set(range(labels.shape[1])) - {k for k, _ in pairs}:
        n_pred += int((np.diff(labels[:, k]) != 0).sum())
    for n in set(range(truth_labels.shape[1])) - {n for _, n in pairs}:
        n_true += int((np.diff(truth_labels[:, n]) != 0).sum())
    total = truth_labels.size
    return SegmentationScores(
        frame_accuracy=right / total if total else float("nan"),
        changepoint_f1=f1_from_counts(tp, n_pred, n_true),
        tol_frames=tol_frames,
        changepoints_true=n_true,
        changepoints_pred=n_pred,
        changepoints_matched=tp,
    )


def score(observation: Observation, truth_points_px: np.ndarray,
          truth_labels: np.ndarray | None) -> Scores:
    """Tracking (MOTA, IDF1, ID switches, position error) against truth pixel points (T, N, 2),
    NaN where an object was not logged; segmentation against truth labels (T, N) when given."""
    points = np.asarray(truth_points_px, dtype=np.float64)
    if points.ndim != 3 or points.shape[2] != 2:
        raise ImitateError(f"truth points must be (T, N, 2) pixels, got shape {points.shape}")
    camera = observation.tracks.camera
    xy_m = camera.to_m(points)
    tracking = tracking_scores(observation.tracks, PointTruth(xy_m), camera)
    segmentation = None
    if truth_labels is not None:
        segmentation = segmentation_scores(observation, xy_m, np.asarray(truth_labels))
    return Scores(tracking, segmentation)


def _fill_nearest(values: np.ndarray) -> np.ndarray:
    """(T, D) with each NaN replaced by the last finite value before it, or the first after."""
    out = values.copy()
    for d in range(out.shape[1]):
        col = out[:, d]
        ok = np.flatnonzero(np.isfinite(col))
        if ok.size:
            pos = np.clip(np.searchsorted(ok, np.arange(len(col)), side="right") - 1, 0, None)
            col[:] = col[ok[pos]]
    return out


def truth_alignment(observation: Observation, truth_points_px: np.ndarray,
                    band_frames: int = ALIGN_BAND_FRAMES) -> DtwResult | None:
    """DTW of the perceived x, y fluents of the tracks matched to truth objects against those
    objects' truth positions, frame by frame (metres, gaps held at the nearest sample): a path
    on the diagonal means perception keeps the truth's timing. None when nothing matches."""
    camera = observation.tracks.camera
    truth_xy_m = camera.to_m(np.asarray(truth_points_px, dtype=np.float64))
    tracks = observation.tracks
    pairs = match_tracks(camera.to_m(tracks.xy_px), truth_xy_m)
    pairs = [(k, n) for k, n in pairs if np.isfinite(observation.fluents.x_m[:, k]).any()]
    if not pairs:
        return None
    fl = observation.fluents
    perceived = np.concatenate([np.stack([fl.x_m[:, k], fl.y_m[:, k]], axis=1)
                                for k, _ in pairs], axis=1)
    truth = np.concatenate([truth_xy_m[:, n] for _, n in pairs], axis=1)
    return dtw(_fill_nearest(perceived), _fill_nearest(truth), band=band_frames)
