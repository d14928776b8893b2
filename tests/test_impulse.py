"""Impulse camera noise (dead and hot pixels): the render option, `imitate demo --impulse`, and
perception's handling of it (found on the first frame, median-filtered away)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from imitate.cli import main
from observe.detect import NOISY_IMPULSE_FRACTION, Detector, impulse_fraction, is_noisy
from world.episode import run_episode
from world.errors import SceneError
from world.generate import generate_scene
from world.render import add_impulse_noise, apply_effects
from world.spec import CameraConfig, scene_from_dict


def _still(physics, rng):
    yield


def _frame(spec, seed: int) -> np.ndarray:
    return run_episode(spec, None, _still, seed).frames[0]


def test_same_seed_same_frames_and_another_seed_other_pixels():
    spec = generate_scene("clean", 1, 2).with_camera(impulse_fraction=0.01)
    a, b, c = _frame(spec, 3), _frame(spec, 3), _frame(spec, 4)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()


@pytest.mark.parametrize("fraction", [0.001, 0.005, 0.05])
def test_corrupted_pixel_fraction_is_the_requested_one(fraction: float):
    clean = np.full((250, 400, 3), 128, np.uint8)
    img = apply_effects(clean, CameraConfig(impulse_fraction=fraction), np.random.default_rng(0))
    changed = (img != clean).any(axis=2)
    assert changed.mean() == pytest.approx(fraction, abs=1e-5)  # round(fraction * pixels)
    levels = img[changed]
    assert set(np.unique(levels)) <= {0, 255}
    assert (levels.min(axis=1) == levels.max(axis=1)).all()  # all channels alike
    black = (levels[:, 0] == 0).mean()
    assert 0.3 < black < 0.7
    assert (clean == 128).all()  # the input is left alone


def test_impulses_only_where_the_fraction_asks_and_in_place():
    img = np.zeros((10, 10, 3), np.uint8)
    add_impulse_noise(img, 0.0, np.random.default_rng(0))
    assert not img.any()
    add_impulse_noise(img, 0.1, np.random.default_rng(0))
    assert ((img == 255).all(axis=2)).sum() <= 10


@pytest.mark.parametrize("bad", [-0.01, 0.2, 1.0])
def test_bad_fraction_names_the_value_and_the_range(bad: float):
    spec = generate_scene("clean", 1, 2)
    with pytest.raises(SceneError, match=rf"impulse_fraction={bad!r} is outside \[0, 0\.1\]"):
        spec.with_camera(impulse_fraction=bad)


def test_scene_json_omits_a_zero_fraction_and_round_trips_another():
    spec = generate_scene("sort", 2, 2)
    assert "impulse_fraction" not in spec.to_dict()["camera"]
    noisy = spec.with_camera(impulse_fraction=0.003)
    assert noisy.to_dict()["camera"]["impulse_fraction"] == 0.003
    assert scene_from_dict(json.loads(noisy.to_json())) == noisy
    assert scene_from_dict(json.loads(spec.to_json())) == spec


@pytest.mark.parametrize(("value", "problem"), [("0.5", "[0, 0.1]"), ("x", "not a number")])
def test_demo_rejects_a_bad_impulse_in_one_line(value, problem, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = main(["demo", "--task", "clean", "--seed", "0", "--impulse", value,
                 "--out", "demo.rrd"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "--impulse" in err and problem in err, err
    assert list(tmp_path.iterdir()) == []


def test_impulse_frames_are_found_and_filtered_clean_ones_are_not():
    spec = generate_scene("clean", 0, 2, for_pusher=True)
    clean = _frame(spec, 0)
    noisy = _frame(spec.with_camera(impulse_fraction=0.003), 0)
    assert impulse_fraction(clean) < NOISY_IMPULSE_FRACTION / 3
    assert impulse_fraction(noisy) > 2 * NOISY_IMPULSE_FRACTION
    assert not is_noisy(clean) and is_noisy(noisy)
    found = Detector().detect(noisy).objects
    expected = Detector().detect(clean).objects
    assert sorted((d.colour, d.shape) for d in found) == sorted(
        (d.colour, d.shape) for d in expected) == [("cyan", "block"), ("magenta", "ball")]
    by_colour = sorted(found, key=lambda d: d.colour), sorted(expected, key=lambda d: d.colour)
    for d, e in zip(*by_colour, strict=True):
        assert np.hypot(*np.subtract(d.xy_px, e.xy_px)) < 0.5
