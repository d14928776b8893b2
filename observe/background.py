"""The hand where the learned segmenter misses it, found by background subtraction.

On hard pictures the brightness drift can wash the sky out until the pale grey hand barely
stands off it, and the segmenter misses the hand for seconds at a time (a carry cannot be
read without it). What still shows it is that it is darker than the static background there
and unsaturated (the items and distractors are saturated colours). The background is the
per-pixel median of frames spread over the episode, each first mapped onto a common
brightness and contrast by a least-squares gain and offset (the drift scales whole frames);
each frame without a hand is compared with the background mapped onto its own brightness.
The hand is the blob nearest to where it was last seen, its centre shifted by the median
offset between such blobs and the segmenter's hand where both are found. A hand the segmenter
finds further from where the hand was last than it can have moved since is a misreading (on
washed-out frames it reads a ring distractor's pale inside as palm): the blob near where the
hand was is taken instead, or the hand is unseen in that frame.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import replace

import cv2
import numpy as np

from observe.records import Detection, FrameDetections

BACKGROUND_FRAMES = 48  # frames spread over the episode for the median background
SAMPLE_STEP = 7  # every this-many-th pixel fits a frame's gain and offset
BLUR_PX = 5  # box filter over the difference and the saturation: noise averages out
HAND_DARKER_GREY = 14.0  # the hand is at least this much darker than the background ...
HAND_MAX_SATURATION = 40.0  # ... and no more saturated than this (items are far more)
HAND_AREA_PX = (40, 600)  # blob areas a hand can have
HAND_GATE_PX = 40.0  # the hand is at most this far from where it was last seen ...
HAND_GATE_PER_FRAME_PX = 10.0  # ... plus this per frame since (blobs beyond are not it)
CALIBRATION_FRAMES = 24  # frames showing the hand that fix its offset from the blobs ...
CALIBRATION_STEP = 8  # ... every this-many-th of the first ones


def _fit_gain(grey: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """Gain and offset (a, b) with grey ~ a * ref + b over a fixed pixel sample."""
    x = ref.ravel()[::SAMPLE_STEP].astype(np.float64)
    y = grey.ravel()[::SAMPLE_STEP].astype(np.float64)
    x_mean, y_mean = x.mean(), y.mean()
    dx = x - x_mean
    spread = float(np.square(dx).sum())  # not `dx @ dx`: BLAS threads stall on a busy machine
    if spread <= 0.0:
        return 1.0, 0.0
    a = float((dx * (y - y_mean)).sum()) / spread
    return (a, float(y_mean - a * x_mean)) if abs(a) > 1e-3 else (1.0, 0.0)


def _grey(planes: Sequence[np.ndarray]) -> np.ndarray:
    """The mean of a frame's three channel planes (`cv2.split`), float32: as
    `frame.mean(axis=2, dtype=np.float32)`, which, reducing a length-3 axis, is several times
    slower."""
    r, g, b = planes
    total = np.add(r, g, dtype=np.float32)
    total += b
    total /= np.float32(3)
    return total


def _saturation(planes: Sequence[np.ndarray]) -> np.ndarray:
    """max - min over a frame's three channel planes, float32."""
    r, g, b = planes
    return cv2.subtract(cv2.max(cv2.max(r, g), b), cv2.min(cv2.min(r, g), b)).astype(np.float32)


def _background(frames: np.ndarray) -> np.ndarray:
    idx = np.unique(np.linspace(0, len(frames) - 1, min(len(frames), BACKGROUND_FRAMES))
                    .astype(int))
    greys = np.stack([_grey(cv2.split(frames[t])) for t in idx])
    ref = np.median(greys, axis=0)
    norm = []
    for g in greys:
        a, b = _fit_gain(g, ref)
        norm.append((g - b) / a)
    return np.median(np.stack(norm), axis=0).astype(np.float32)


def _hand_blobs(frame: np.ndarray, bg: np.ndarray) -> list[tuple[float, float, int, tuple]]:
    """Blobs (centre x, centre y, area, bbox) darker than the background and unsaturated."""
    planes = cv2.split(frame)
    g = _grey(planes)
    a, b = _fit_gain(g, bg)
    darker = cv2.blur(a * bg + b - g, (BLUR_PX, BLUR_PX))
    sat = cv2.blur(_saturation(planes), (BLUR_PX, BLUR_PX))
    mask = ((darker > HAND_DARKER_GREY) & (sat < HAND_MAX_SATURATION)).astype(np.uint8)
    x0, y0, w, h = cv2.boundingRect(mask)  # labelling only the box that holds every pixel
    if not w:
        return []
    n, _, stats, centres = cv2.connectedComponentsWithStats(mask[y0 : y0 + h, x0 : x0 + w],
                                                            connectivity=8)
    lo, hi = HAND_AREA_PX
    return [(float(centres[i][0]) + x0, float(centres[i][1]) + y0,
             int(stats[i, cv2.CC_STAT_AREA]),
             (int(stats[i, 0]) + x0, int(stats[i, 1]) + y0, int(stats[i, 2]), int(stats[i, 3])))
            for i in range(1, n) if lo <= stats[i, cv2.CC_STAT_AREA] <= hi]


def _gate_px(frames: int) -> float:
    """How far the hand can be from where it was seen `frames` frames before."""
    return HAND_GATE_PX + HAND_GATE_PER_FRAME_PX * frames


def _nearest(blobs, xy, gate_px):
    best = min(blobs, key=lambda b: np.hypot(b[0] - xy[0], b[1] - xy[1]), default=None)
    if best is None or np.hypot(best[0] - xy[0], best[1] - xy[1]) > gate_px:
        return None
    return best


class HandSearch:
    """The hand where the segmenter found none. `stream` fills it in as detections come (while
    the network works on later ones), each frame's as soon as it is final; `fill` does it for
    a whole sequence. The background is made at the first search."""

    def __init__(self, frames: np.ndarray):
        self._frames = frames
        self._bg: np.ndarray | None = None
        self._blobs: dict[int, list] = {}

    def look(self, t: int) -> list[tuple[float, float, int, tuple]]:
        """Frame t's hand-like blobs (`_hand_blobs`), found once."""
        if t not in self._blobs:
            if self._bg is None:
                self._bg = _background(self._frames)
            self._blobs[t] = _hand_blobs(self._frames[t], self._bg)
        return self._blobs[t]

    def fill(self, detections: tuple[FrameDetections, ...]) -> tuple[FrameDetections, ...]:
        """Detections (T) with a hand found where the segmenter found none or misread it (its
        hand further from the last than the hand can have moved: the blob near the last, else
        none); unchanged where no frame shows a hand (a pusher scene)."""
        if not any(d.agent is not None and d.agent.colour == "hand" for d in detections):
            return detections
        return tuple(self.stream(detections))

    def stream(self, detections: Iterable[FrameDetections]) -> Iterator[FrameDetections]:
        """`fill` as the detections come, in order. The offset between the blobs and the
        segmenter's hand is the median over every `CALIBRATION_STEP`-th of the first
        `CALIBRATION_FRAMES * CALIBRATION_STEP` frames that show the hand, so a frame without
        the hand waits until that many have come (or the input ends); a pusher scene's frames
        do not wait."""
        frames = iter(detections)
        pending: list[tuple[int, FrameDetections]] = []
        seen: list[tuple[int, tuple[float, float]]] = []
        shift: tuple[float, float] | None = None
        last: tuple[float, float] | None = None
        last_t = -1

        def release() -> Iterator[FrameDetections]:
            nonlocal shift, last, last_t
            for u, d in pending:
                misread = (d.agent is not None and last is not None
                           and math.dist(d.agent.xy_px, last) > _gate_px(u - last_t))
                if (d.agent is None or misread) and seen:
                    shift = self._shift(seen) if shift is None else shift
                    d = self._filled(u, replace(d, agent=None) if misread else d, shift, seen[0],
                                     last, last_t)
                if d.agent is not None:
                    last, last_t = d.agent.xy_px, u
                yield d
            pending.clear()

        for t, dets in enumerate(frames):
            if dets.agent is not None and dets.agent.colour != "hand":  # a pusher scene
                yield from (d for _, d in pending)
                yield dets
                yield from frames
                return
            if dets.agent is not None:
                seen.append((t, dets.agent.xy_px))
            pending.append((t, dets))
            if len(seen) >= CALIBRATION_FRAMES * CALIBRATION_STEP:
                yield from release()
        yield from release()

    def _shift(self, seen: list[tuple[int, tuple[float, float]]]) -> tuple[float, float]:
        """The median offset from the blobs to the segmenter's hand over the calibration
        frames; none when no blob is found there."""
        shifts = []
        for t, (x, y) in seen[: CALIBRATION_FRAMES * CALIBRATION_STEP : CALIBRATION_STEP]:
            blob = _nearest(self.look(t), (x, y), HAND_GATE_PX)
            if blob is not None:
                shifts.append((x - blob[0], y - blob[1]))
        dx, dy = np.median(shifts, axis=0) if shifts else (0.0, 0.0)
        return float(dx), float(dy)

    def _filled(self, t: int, dets: FrameDetections, shift: tuple[float, float],
                first: tuple[int, tuple[float, float]], last: tuple[float, float] | None,
                last_t: int) -> FrameDetections:
        """Frame t's detections (without a hand) with the blob nearest where the hand was last
        (or, before the segmenter's first hand, where that one is) as the hand."""
        if last is None:
            ref, gap = first[1], first[0] - t
        else:
            ref, gap = last, t - last_t
        dx, dy = shift
        blob = _nearest(self.look(t), (ref[0] - dx, ref[1] - dy), _gate_px(gap))
        if blob is None:
            return dets
        xy = (blob[0] + dx, blob[1] + dy)
        return replace(dets, agent=Detection("hand", "agent", xy, float("nan"),
                                             float(np.sqrt(blob[2])), float(blob[2]), blob[3]))
