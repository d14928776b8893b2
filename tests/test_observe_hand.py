"""The hand found by background subtraction where the learned segmenter misses it."""

from __future__ import annotations

import math

import cv2
import numpy as np

from observe.background import CALIBRATION_FRAMES, CALIBRATION_STEP, HandSearch
from observe.records import Detection, FrameDetections


def _washed_out_frames(t_n: int = 40, seed: int = 0):
    """A pale grey hand (radius 7 px) crossing a sky that brightens by 30% until it clips,
    with a saturated static item and Gaussian noise; and the hand's true centres."""
    rng = np.random.default_rng(seed)
    frames, centres = [], []
    for t in range(t_n):
        gain = 1.0 + 0.3 * t / (t_n - 1)
        img = np.full((120, 200, 3), 235.0)
        cv2.rectangle(img, (150, 90), (165, 105), (255, 0, 255), -1)
        centre = (30.0 + 117.0 * t / (t_n - 1), 50.0 + 19.5 * t / (t_n - 1))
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
    filled = tuple(HandSearch(frames).fill(dets))
    assert all(filled[t] is dets[t] for t in range(seen))
    found = np.array([d.agent.xy_px for d in filled[seen:]])
    assert np.abs(found - centres[seen:]).max() < 2.0
    assert all(d.agent.colour == "hand" for d in filled[seen:])
    # deterministic, and nothing to do where every frame (or none) shows a hand
    again = tuple(HandSearch(frames).fill(dets))
    assert [d.agent.xy_px for d in again[seen:]] == [d.agent.xy_px for d in filled[seen:]]
    # frames searched before, in any order, give the same hands
    ahead = HandSearch(frames)
    for t in reversed(range(seen, len(frames))):
        ahead.look(t)
    assert [d.agent.xy_px for d in tuple(ahead.fill(dets))[seen:]] == [
        d.agent.xy_px for d in filled[seen:]]
    every = tuple(FrameDetections((), _hand(c)) for c in centres)
    assert all(a is b for a, b in zip(HandSearch(frames).fill(every), every, strict=True))
    none = tuple(FrameDetections((), None) for _ in centres)
    assert all(a is b for a, b in zip(HandSearch(frames).fill(none), none, strict=True))


def test_the_hand_search_gives_frames_out_as_they_come():
    """Once the first hands have calibrated the blob offset, each frame's detections come out
    before the next frame's go in (tracking follows them while the network works on later
    frames); a hand missed before the first one seen is found too."""
    t_n = 4 * CALIBRATION_STEP * CALIBRATION_FRAMES
    frames, centres = _washed_out_frames(t_n)
    missed = set(range(3)) | set(range(t_n // 2, t_n))
    dets = [FrameDetections((), None if t in missed else _hand(centres[t])) for t in range(t_n)]
    taken = 0

    def coming():
        nonlocal taken
        for d in dets:
            taken += 1
            yield d

    out = []
    for d in HandSearch(frames).fill(coming()):
        out.append(d)
        if len(out) > 3 + CALIBRATION_STEP * CALIBRATION_FRAMES:
            assert taken == len(out)
    assert len(out) == t_n
    found = np.array([out[t].agent.xy_px for t in sorted(missed)])
    assert np.abs(found - centres[sorted(missed)]).max() < 2.0
