"""The hand found by background subtraction where the learned segmenter misses it."""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np

from observe.background import CALIBRATION_FRAMES, CALIBRATION_STEP, HandSearch
from observe.records import Detection, FrameDetections


def _washed_out_frames(t_n: int = 40, seed: int = 0):
    """A pale grey hand (radius 7 px) crossing back and forth, 40 frames each way, a sky that
    brightens by 30% until it clips, with a saturated static item and Gaussian noise; and the
    hand's true centres."""
    rng = np.random.default_rng(seed)
    frames, centres = [], []
    for t in range(t_n):
        gain = 1.0 + 0.3 * t / (t_n - 1)
        img = np.full((120, 200, 3), 235.0)
        cv2.rectangle(img, (150, 90), (165, 105), (255, 0, 255), -1)
        u = t % 80 if t % 80 < 40 else 79 - t % 80  # across and back
        centre = (30.0 + 3.0 * u, 50.0 + 0.5 * u)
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
    assert HandSearch(frames).fill(every) == every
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


def test_a_hand_read_beyond_where_it_can_have_moved_is_not_the_hand():
    """On washed-out frames the segmenter may read a distractor as the hand, far from where the
    hand was: the blob by background subtraction near there is taken instead, or, where none
    shows, the hand is unseen; a hand seen again far away after long enough unseen is kept."""
    frames, centres = _washed_out_frames()
    spot = (185.0, 15.0)  # a fixed place the hand never comes near (over 100 px away)
    misread = range(20, 25)
    dets = tuple(FrameDetections((), _hand(spot if t in misread else centres[t]))
                 for t in range(len(frames)))
    filled = HandSearch(frames).fill(dets)
    assert [filled[t] for t in range(len(frames)) if t not in misread] == [
        dets[t] for t in range(len(frames)) if t not in misread]
    found = np.array([filled[t].agent.xy_px for t in misread])
    assert np.abs(found - centres[list(misread)]).max() < 2.0
    # the hand itself gone from those frames (painted over brighter than the sky): nothing
    # shows it, so it is unseen there
    hidden = frames.copy()
    for t in misread:
        cv2.circle(hidden[t], (round(centres[t][0]), round(centres[t][1])), 10, (255, 255, 255),
                   -1)
    gone = HandSearch(hidden).fill(dets)
    assert all(gone[t].agent is None for t in misread)
    # nowhere to be seen for 30 frames, then 120 px from where the picture had it: the hand
    # can have moved that far meanwhile, so it is kept
    away = range(5, 35)
    unseen = frames.copy()
    for t in away:
        cv2.circle(unseen[t], (round(centres[t][0]), round(centres[t][1])), 10, (255, 255, 255),
                   -1)
    late = tuple(FrameDetections((), None) if t in away else
                 FrameDetections((), _hand((centres[t][0] + 120.0 * (t >= 35), centres[t][1])))
                 for t in range(len(frames)))
    back = HandSearch(unseen).fill(late)
    assert all(back[t].agent is None for t in away)
    assert back[35].agent.xy_px == late[35].agent.xy_px
