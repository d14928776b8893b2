"""The hand found by background subtraction where the learned segmenter misses it."""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np

from observe.background import CALIBRATION_FRAMES, CALIBRATION_STEP, HandSearch
from observe.records import Detection, FrameDetections


def _washed_out_frames(t_n: int = 40, seed: int = 0):
    """A pale grey hand (radius 7 px) crossing, every 40 frames, a sky that brightens by 30%
    until it clips, with a saturated static item and Gaussian noise; and the hand's true
    centres."""
    rng = np.random.default_rng(seed)
    frames, centres = [], []
    for t in range(t_n):
        gain = 1.0 + 0.3 * t / (t_n - 1)
        img = np.full((120, 200, 3), 235.0)
        cv2.rectangle(img, (150, 90), (165, 105), (255, 0, 255), -1)
        centre = (30.0 + 3.0 * (t % 40), 50.0 + 0.5 * (t % 40))  # across, then again
        cv2.circle(img, (round(centre[0]), round(centre[1])), 7, (175, 175, 175), -1)
        img = np.clip(img * gain + rng.normal(0.0, 8.0, img.shape), 0, 255)
        frames.append(cv2.blur(img, (3, 3)).astype(np.uint8))
        centres.append(centre)
    return np.stack(frames), np.array(centres)


def _hand(xy):
    return Detection("hand", "agent", (float(xy[0]), float(xy[1])), math.nan, 14.0, 150.0,
                     (int(xy[0]) - 7, int(xy[1]) - 7, 14, 14))


def test_a_missed_hand_is_found_against_the_drifting_background():
    frames, centres = _washed_out_frames()
    seen = 10  # the segmenter finds the hand in the first frames only
    dets = tuple(FrameDetections((), _hand(centres[t]) if t < seen else None)
                 for t in range(len(frames)))
    filled = HandSearch(frames).fill(dets)
    assert all(filled[t] is dets[t] for t in range(seen))
    found = np.array([d.agent.xy_px for d in filled[seen:]])
    assert np.abs(found - centres[seen:]).max() < 2.0
    assert all(d.agent.colour == "hand" for d in filled[seen:])
    # deterministic, and nothing to do where every frame (or none) shows a hand
    again = HandSearch(frames).fill(dets)
    assert [d.agent.xy_px for d in again[seen:]] == [d.agent.xy_px for d in filled[seen:]]
    # frames searched ahead, in any order, as `detect_learned` does, give the same hands
    ahead = HandSearch(frames)
    for t in reversed(range(seen, len(frames))):
        ahead.look(t)
    assert [d.agent.xy_px for d in ahead.fill(dets)[seen:]] == [d.agent.xy_px
                                                                 for d in filled[seen:]]
    every = tuple(FrameDetections((), _hand(c)) for c in centres)
    assert HandSearch(frames).fill(every) is every
    none = tuple(FrameDetections((), None) for _ in centres)
    assert HandSearch(frames).fill(none) is none


def test_the_stream_fills_the_hand_as_the_detections_come():
    """`stream` gives `fill`'s detections, a frame as soon as its hand is final: once the
    calibration frames have come (not at the end of the input); a pusher scene's at once."""
    calibration = CALIBRATION_FRAMES * CALIBRATION_STEP
    frames, centres = _washed_out_frames(calibration + 30)
    dets = tuple(FrameDetections((), _hand(c) if t < calibration or t % 3 else None)
                 for t, c in enumerate(centres))
    taken = []

    def coming():
        for t, d in enumerate(dets):
            taken.append(t)
            yield d

    stream = HandSearch(frames).stream(coming())
    first = next(stream)
    assert first is dets[0] and len(taken) == calibration
    rest = [first, *stream]
    filled = HandSearch(frames).fill(dets)
    assert [repr(d) for d in rest] == [repr(d) for d in filled]
    assert sum(d.agent is None for d in dets) > 5 and all(d.agent is not None for d in filled)
    pusher = tuple(FrameDetections((), replace(_hand(c), colour="pusher") if t == 0 else None)
                   for t, c in enumerate(centres))
    taken.clear()
    dets = pusher
    stream = HandSearch(frames).stream(coming())
    assert next(stream) is pusher[0] and len(taken) == 1
    assert list(stream) == list(pusher[1:])
