"""Detection from rendered frames: colours, shapes, sub-pixel centres, angles, splits, bins."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy import ndimage

from observe.detect import (
    Detector,
    IncrementalDetector,
    ShapeSeed,
    _distances,
    detect_bins,
    detect_frame,
    noise_sigma,
    split_blob,
)
from world.errors import ImitateError
from world.physics import Physics
from world.render import Renderer, apply_effects
from world.spec import BinSpec, HandSpec, ObjectSpec, SceneSpec

HAND_AWAY = HandSpec(x_m=3.5, y_m=2.0)


def _scene(objects, hand=HAND_AWAY) -> SceneSpec:
    bins = (BinSpec("b_red", "red", 1.0), BinSpec("b_blue", "blue", 3.0))
    return SceneSpec("clean", bins, tuple(objects), hand=hand).validate()


def _render(spec: SceneSpec):
    physics = Physics(spec, "hand")
    rgb, _ = Renderer(spec).render(physics)
    return rgb, Renderer(spec).camera


def _nearest(dets, uv):
    return min(dets, key=lambda d: math.hypot(d.xy_px[0] - uv[0], d.xy_px[1] - uv[1]))


def test_objects_come_out_with_colour_shape_centre_and_angle():
    objs = [
        ObjectSpec("a", "ball", "green", 1.5, 0.88, angle_rad=0.7),
        ObjectSpec("b", "block", "yellow", 2.0, 0.88, angle_rad=0.3),
        ObjectSpec("c", "ball", "magenta", 2.5, 1.6, size_m=0.12, angle_rad=-2.0),
        ObjectSpec("d", "block", "cyan", 0.5, 1.5, size_m=0.2, angle_rad=-0.6),
    ]
    spec = _scene(objs)
    rgb, cam = _render(spec)
    dets = detect_frame(rgb, cam).objects
    assert len(dets) == len(objs)
    for o in objs:
        uv = cam.to_px(np.array([o.x_m, o.y_m]))
        d = _nearest(dets, uv)
        assert (d.colour, d.shape) == (o.colour, o.shape)
        assert math.hypot(d.xy_px[0] - uv[0], d.xy_px[1] - uv[1]) < 0.3
        assert d.size_px == pytest.approx(o.size_m * cam.px_per_m, rel=0.08)
        period = 2 * math.pi if o.shape == "ball" else math.pi / 2
        err = (d.angle_rad - o.angle_rad + period / 2) % period - period / 2
        assert abs(err) < 0.12
        assert not d.partial


def test_touching_objects_of_one_colour_are_separate_detections():
    objs = [
        ObjectSpec("a", "ball", "red", 1.6, 0.88),
        ObjectSpec("b", "ball", "red", 1.7605, 0.88),
        ObjectSpec("c", "ball", "red", 1.9210, 0.88),
    ]
    rgb, cam = _render(_scene(objs))
    dets = detect_frame(rgb, cam).objects
    assert len(dets) == 3
    for o in objs:
        uv = cam.to_px(np.array([o.x_m, o.y_m]))
        d = _nearest(dets, uv)
        assert math.hypot(d.xy_px[0] - uv[0], d.xy_px[1] - uv[1]) < 0.6


def test_touching_objects_of_different_colours_are_split_by_hue():
    objs = [ObjectSpec("a", "ball", "red", 1.6, 0.88), ObjectSpec("b", "ball", "blue", 1.761, 0.88)]
    rgb, cam = _render(_scene(objs))
    dets = detect_frame(rgb, cam).objects
    assert sorted(d.colour for d in dets) == ["blue", "red"]


def test_bins_and_agent_are_found_and_bins_are_not_objects():
    spec = _scene([ObjectSpec("a", "ball", "red", 2.0, 0.88)], hand=HandSpec(x_m=1.2, y_m=1.9))
    rgb, cam = _render(spec)
    bins = detect_bins(rgb, cam)
    assert [b.colour for b in bins] == ["red", "blue"]
    for seen, b in zip(bins, spec.bins, strict=True):
        assert seen.left_m == pytest.approx(b.left_m, abs=0.015)
        assert seen.right_m == pytest.approx(b.right_m, abs=0.015)
        assert seen.floor_y_m == pytest.approx(spec.arena.floor_y_m, abs=0.015)
    fd = detect_frame(rgb, cam, bins)
    assert len(fd.objects) == 1
    hand_uv = cam.to_px(np.array([1.2, 1.9]))
    assert fd.agent is not None and fd.agent.colour == "hand"
    assert np.hypot(*(np.array(fd.agent.xy_px) - hand_uv)) < 0.5


def test_object_clipped_by_the_hand_is_partial():
    spec = _scene([ObjectSpec("a", "ball", "green", 2.0, 0.88)],
                  hand=HandSpec(x_m=2.0, y_m=0.88 + 0.08 + 0.6 * 0.07))
    rgb, cam = _render(spec)
    (d,) = detect_frame(rgb, cam).objects
    assert d.partial and d.edge_px is not None and len(d.edge_px) > 10


def test_incremental_detection_equals_full_detection():
    spec = _scene([ObjectSpec("a", "ball", "green", 1.5, 0.88),
                   ObjectSpec("b", "block", "red", 2.2, 0.88)])
    physics = Physics(spec, "hand")
    renderer = Renderer(spec)
    inc, full = IncrementalDetector(), Detector()
    physics.set_hand_velocity(-1.0, -0.8)
    for _ in range(25):
        rgb, _ = renderer.render(physics, with_mask=False)
        a, b = inc.detect(rgb), full.detect(rgb)
        key = sorted((d.colour, d.shape, round(d.xy_px[0], 6), round(d.xy_px[1], 6))
                     for d in a.objects)
        assert key == sorted((d.colour, d.shape, round(d.xy_px[0], 6), round(d.xy_px[1], 6))
                             for d in b.objects)
        assert (a.agent is None) == (b.agent is None)
        if a.agent is not None:
            assert a.agent.xy_px == pytest.approx(b.agent.xy_px)
        physics.step_frame()


def test_bad_frame_is_rejected():
    with pytest.raises(ImitateError, match="uint8 RGB"):
        detect_frame(np.zeros((10, 10), np.uint8))


def test_a_pile_of_one_colour_is_cut_by_the_objects_the_tracker_expects():
    """A 2x2 pile of touching red balls fills its box like one object; seeded with the
    known shapes and sizes at positions 2 px off, the cut recovers every centre."""
    r, gap = 0.06, 0.001
    objs = [
        ObjectSpec("a", "ball", "red", 1.6, 0.86, size_m=2 * r),
        ObjectSpec("b", "ball", "red", 1.6 + 2 * r + gap, 0.86, size_m=2 * r, angle_rad=2.0),
        ObjectSpec("c", "ball", "red", 1.6, 0.86 + 2 * r + gap, size_m=2 * r, angle_rad=-1.0),
        ObjectSpec("d", "ball", "red", 1.6 + 1.8 * r + gap, 0.86 + 1.8 * r + gap,
                   size_m=1.6 * r, angle_rad=1.0),
    ]
    rgb, cam = _render(_scene(objs))
    (blob_det,) = {id(d.blob): d for d in Detector().detect(rgb).objects}.values()
    blob = blob_det.blob
    rng = np.random.default_rng(1)
    seeds = []
    for o in objs:
        uv = cam.to_px(np.array([o.x_m, o.y_m])) + rng.uniform(-2.0, 2.0, 2)
        seeds.append(ShapeSeed(o.shape, o.size_m * cam.px_per_m, (uv[0], uv[1]), 0.0))
    parts = split_blob(blob, seeds)
    assert len(parts) == 4
    for o, d in zip(objs, parts, strict=True):
        uv = cam.to_px(np.array([o.x_m, o.y_m]))
        assert math.hypot(d.xy_px[0] - uv[0], d.xy_px[1] - uv[1]) < 0.5
        assert d.shape == o.shape and d.blob is blob


def test_noisy_frames_give_the_same_objects():
    """Camera noise sigma 8 plus blur: the frame is found noisy and filtered, and the same
    objects come out (no specks, no split by the blurred marker, bins found). Shape classes
    are not asserted: on noisy frames a small ball can look square (the tracker votes)."""
    objs = [
        ObjectSpec("a", "ball", "green", 1.5, 0.88, angle_rad=-1.4),
        ObjectSpec("b", "block", "yellow", 2.0, 0.88),
        ObjectSpec("c", "ball", "red", 2.6, 0.86, size_m=0.12, angle_rad=-1.6),
    ]
    spec = _scene(objs).with_camera(noise_sigma=8.0, blur_sigma_px=1.0)
    physics = Physics(spec, "hand")
    renderer = Renderer(spec)
    rgb, _ = renderer.render(physics)
    noisy = apply_effects(rgb, spec.camera, np.random.default_rng(0))
    assert noise_sigma(noisy) == pytest.approx(8.0, rel=0.2) and noise_sigma(rgb) == 0.0
    det = Detector()
    dets = det.detect(noisy).objects
    assert det.noisy
    assert sorted(d.colour for d in dets) == sorted(o.colour for o in objs)
    for o in objs:
        uv = renderer.camera.to_px(np.array([o.x_m, o.y_m]))
        d = _nearest(dets, uv)
        assert math.hypot(d.xy_px[0] - uv[0], d.xy_px[1] - uv[1]) < 1.5
    assert [b.colour for b in detect_bins(noisy, renderer.camera)] == ["red", "blue"]


def test_the_fast_distance_transform_is_scipys_exact_one():
    """`_distances` (OpenCV's transform snapped to roots of whole numbers) equals scipy's
    exact Euclidean transform, bit for bit, on piles of discs and turned squares cut to their
    bounding box (touching every border) or not, and on a region with no zero pixel."""
    rng = np.random.default_rng(5)
    for _ in range(400):
        h, w = (int(v) for v in rng.integers(3, 90, 2))
        mask = np.zeros((h, w), np.uint8)
        for _ in range(int(rng.integers(1, 5))):
            centre = rng.uniform(0, [w, h])
            if rng.random() < 0.5:
                cv2.circle(mask, tuple(int(v) for v in centre), int(rng.integers(1, 25)), 255, -1)
            else:
                side = float(rng.uniform(2, 30))
                corners = cv2.boxPoints((tuple(centre), (side, side), float(rng.uniform(0, 90))))
                cv2.fillPoly(mask, [corners.astype(np.int32)], 255)
        x, y, bw, bh = cv2.boundingRect(mask)
        if rng.random() < 0.5 and bw:
            mask = mask[y : y + bh, x : x + bw].copy()
        exact = ndimage.distance_transform_edt(mask > 0).astype(np.float32)
        assert np.array_equal(_distances(mask), exact)
    full = np.full((6, 9), 255, np.uint8)
    assert np.array_equal(_distances(full), ndimage.distance_transform_edt(full > 0)
                          .astype(np.float32))
