"""`perception_fps` and `perception_learned_fps`: detection and tracking speed, default
resolution, 10 objects; the classic one on one core, the learned one (on `hard` frames) on
two: the network and the canonical rendering shared with a helper process, torch and OpenCV
one thread each."""

from __future__ import annotations

import time
from itertools import islice

import cv2

from observe.detect import detect_bins
from observe.pipeline import detect_and_track
from observe.track import track
from world.demonstrator import demonstration_script, run_demonstration
from world.episode import run_episode
from world.generate import generate_scene
from world.visuals import with_visuals

BENCH_TASK = "clean"
BENCH_OBJECTS = 10
BENCH_SEED = 0
QUICK_FRAMES = 150


def perception_fps(quick: bool) -> float:
    """Frames/s of `observe.track.track` (detection included) over a scripted demonstration's
    frames, rendered beforehand; best of 3 runs (1 when quick, on its first frames)."""
    cv2.setNumThreads(1)
    episode = run_demonstration(generate_scene(BENCH_TASK, BENCH_SEED, BENCH_OBJECTS), BENCH_SEED)
    frames = episode.frames[:QUICK_FRAMES] if quick else episode.frames
    bins = detect_bins(frames[0], episode.camera)
    best = 0.0
    for _ in range(1 if quick else 3):
        start = time.perf_counter()
        track(frames, episode.camera, episode.frame_period_s, bins)
        best = max(best, len(frames) / (time.perf_counter() - start))
    return best


def perception_learned_fps(quick: bool) -> float:
    """Frames/s of the learned path as `observe_frames` runs it (`detect_and_track`: the
    network, the canonical rendering and the detector reading it in batches, which a helper
    process shares; the hand found by background subtraction where the network missed it; the
    tracker taking each frame's detections as they come), over a `hard` demonstration's
    frames: two cores (`taskset -c 0` gives the one-core figure); best of 3 runs (1 when
    quick, on its first frames)."""
    import torch

    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    spec = with_visuals(generate_scene(BENCH_TASK, BENCH_SEED, BENCH_OBJECTS), "hard")
    if quick:
        episode = run_episode(spec, "hand", lambda physics, rng: islice(
            demonstration_script(physics, rng), QUICK_FRAMES - 1), BENCH_SEED)
    else:
        episode = run_demonstration(spec, BENCH_SEED)
    frames = episode.frames
    best = 0.0
    for _ in range(1 if quick else 3):
        start = time.perf_counter()
        detect_and_track(frames, episode.camera, episode.frame_period_s, "learned")
        best = max(best, len(frames) / (time.perf_counter() - start))
    return best
