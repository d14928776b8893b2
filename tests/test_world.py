"""World: validation, determinism, the scripted demonstrator, the pusher, truth labels, masks."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from world.camera import CameraModel
from world.controllers import ControlError, pusher_push, pusher_to
from world.demonstrator import run_demonstration
from world.episode import run_episode
from world.errors import SceneError
from world.generate import generate_scene
from world.physics import Physics
from world.render import MARKER_RGB, Renderer
from world.spec import (
    PALETTE_RGB,
    BinSpec,
    ObjectSpec,
    PhysicsConfig,
    PusherSpec,
    SceneSpec,
    load_scene,
    scene_from_dict,
)
from world.vocabulary import Behaviour

FLOOR_Y = 0.8


def one_ball_scene(x_m: float = 1.55, y_m: float = FLOOR_Y + 0.0805, **pusher) -> SceneSpec:
    return SceneSpec(
        task="clean",
        bins=(BinSpec("bin_red", "red", 2.0),),
        objects=(ObjectSpec("ball", "ball", "blue", x_m, y_m, 0.16),),
        pusher=PusherSpec(**pusher) if pusher else PusherSpec(x_m=0.6),
    ).validate()


def label_sequence(labels: np.ndarray) -> list[str]:
    """Collapse a per-frame label column into its run order."""
    runs = [int(labels[0])] + [int(b) for a, b in zip(labels, labels[1:], strict=False) if a != b]
    return [Behaviour(x).name for x in runs]


# -- validation ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda s: replace(s, task="juggle"), "task='juggle' is unknown"),
        (lambda s: replace(s, objects=s.objects + (replace(s.objects[0], name="b2"),)),
         "overlap"),
        (lambda s: replace(s, objects=(replace(s.objects[0], x_m=0.02),)), "inside a wall"),
        (lambda s: replace(s, objects=(replace(s.objects[0], x_m=4.5),)), "outside the arena"),
        (lambda s: replace(s, objects=(replace(s.objects[0], y_m=0.5),)), "inside the floor"),
        (lambda s: replace(s, objects=(replace(s.objects[0], size_m=-0.1),)),
         r"objects\[0\]\.size_m=-0\.1 is outside \[0\.04, 0\.3\] m"),
        (lambda s: replace(s, objects=(replace(s.objects[0], mass_kg=0.0),)),
         r"objects\[0\]\.mass_kg=0\.0 is outside \[0\.01, 10\] kg"),
        (lambda s: replace(s, objects=(replace(s.objects[0], colour="teal"),)),
         r"objects\[0\]\.colour='teal' is unknown"),
        (lambda s: replace(s, bins=(replace(s.bins[0], width_m=0.5),)),
         "pusher cannot drive over"),
        (lambda s: replace(s, objects=(replace(s.objects[0], target_bin="bin_blue"),)),
         "does not exist"),
        (lambda s: replace(s, physics=PhysicsConfig(substep_s=1 / 100)), "whole multiple"),
        (lambda s: replace(s, bins=()), "bins=\\[\\] holds 0 entries"),
    ],
)
def test_invalid_scenes_are_rejected_with_a_precise_message(change, message):
    with pytest.raises(SceneError, match=message):
        change(one_ball_scene()).validate()


def test_sort_needs_a_bin_of_each_item_colour():
    spec = replace(one_ball_scene(), task="sort")
    with pytest.raises(SceneError, match="needs a bin of colour 'blue'"):
        spec.validate()


def test_pusher_overlapping_an_item_is_rejected_when_it_drives():
    spec = one_ball_scene(x_m=0.7)
    with pytest.raises(SceneError, match="overlaps object 'ball'"):
        Physics(spec, "pusher")


def test_scene_files_round_trip_through_json_and_toml(tmp_path):
    spec = generate_scene("sort", 3, 3)
    path = tmp_path / "scene.json"
    path.write_text(spec.to_json())
    assert load_scene(path) == spec
    toml = tmp_path / "scene.toml"
    toml.write_text(
        'task = "clean"\n[[bins]]\nname = "b"\ncolour = "green"\nx_m = 2.0\n'
        '[[objects]]\nname = "o"\nshape = "block"\ncolour = "red"\nx_m = 1.0\ny_m = 0.9\n'
    )
    loaded = load_scene(toml)
    assert loaded.objects[0].shape == "block" and loaded.bins[0].colour == "green"


def test_scene_files_with_unknown_keys_or_bad_syntax_are_rejected(tmp_path):
    data = json.loads(generate_scene("clean", 0, 2).to_json())
    data["objects"][0]["colour_name"] = "red"
    with pytest.raises(SceneError, match="unknown keys \\['colour_name'\\]"):
        scene_from_dict(data)
    bad = tmp_path / "bad.toml"
    bad.write_text("task = \n")
    with pytest.raises(SceneError, match="not valid toml"):
        load_scene(bad)
    with pytest.raises(SceneError, match="does not exist"):
        load_scene(tmp_path / "missing.json")


def test_generator_rejects_bad_arguments():
    with pytest.raises(SceneError, match="n_objects=0"):
        generate_scene("clean", 0, 0)
    with pytest.raises(SceneError, match="unknown"):
        generate_scene("stack", 0, 2)


# -- determinism -----------------------------------------------------------------------------
def test_same_seed_gives_identical_frames_and_truth():
    a = run_demonstration(generate_scene("throw", 7, 2), 7)
    b = run_demonstration(generate_scene("throw", 7, 2), 7)
    assert a.frames.tobytes() == b.frames.tobytes()
    assert a.masks.tobytes() == b.masks.tobytes()
    for field in ("xy_m", "v_mps", "angle_rad", "label", "contacts", "visible_frac"):
        assert getattr(a.truth, field).tobytes() == getattr(b.truth, field).tobytes(), field
    assert a.truth.events == b.truth.events


def test_another_seed_gives_another_scene_and_run():
    a, b = generate_scene("clean", 1, 3), generate_scene("clean", 2, 3)
    assert a != b
    noisy = a.with_camera(noise_sigma=8.0)

    def still(physics, rng):
        yield

    ra, rb = run_episode(noisy, None, still, 1), run_episode(noisy, None, still, 2)
    assert ra.frames[0].tobytes() != rb.frames[0].tobytes()


# -- demonstrator ----------------------------------------------------------------------------
@pytest.mark.parametrize("task", ["clean", "sort", "throw"])
def test_scripted_demonstrator_succeeds_on_20_seeds(task):
    failures = []
    for seed in range(20):
        episode = run_demonstration(generate_scene(task, seed, 3), seed)
        if not episode.success:
            failures.append(seed)
        assert episode.truth.grasped.any(axis=0).all(), "every item is carried at some point"
    assert failures == []


def test_throw_items_fly_and_bounce_before_settling_in_the_bin():
    episode = run_demonstration(generate_scene("throw", 4, 2), 4)
    for i in range(2):
        seq = label_sequence(episode.truth.label[:, i])
        k = seq.index("carried")
        assert seq[k + 1 : k + 4] == ["falling", "bouncing", "in_bin"], seq


def test_hand_respects_its_speed_bound():
    episode = run_demonstration(generate_scene("clean", 5, 2), 5)
    speed = np.linalg.norm(episode.truth.agent_v_mps, axis=1)
    assert speed.max() <= episode.spec.hand.max_speed_mps + 1e-9
    accel = np.linalg.norm(np.diff(episode.truth.agent_v_mps, axis=0), axis=1)
    assert (accel / episode.frame_period_s).max() <= episode.spec.hand.max_accel_mps2 + 1e-6


# -- pusher ----------------------------------------------------------------------------------
@pytest.mark.parametrize("side", [1, -1])
@pytest.mark.parametrize("shape", ["ball", "block"])
def test_pusher_pushes_an_item_into_the_pit_from_either_side(side, shape):
    bin_x = 2.0
    item_x = bin_x - side * 0.45
    spec = SceneSpec(
        task="clean",
        bins=(BinSpec("bin_red", "red", bin_x),),
        objects=(ObjectSpec("item", shape, "blue", item_x, FLOOR_Y + 0.0805, 0.16),),
        pusher=PusherSpec(x_m=item_x - side * 0.8),
    ).validate()

    def script(physics, rng):
        yield from pusher_push(physics, 0, side, 1.0)

    episode = run_episode(spec, "pusher", script, 0)
    assert episode.success
    seq = label_sequence(episode.truth.label[:, 0])
    assert seq[0] == "resting" and seq[1] == "pushed" and seq[-1] == "in_bin"
    cart_x = episode.truth.agent_xy_m[:, 0]
    assert np.all((cart_x - bin_x) * side < 0), "the cart pushed from its own side only"


def test_pusher_drives_over_a_pit():
    spec = one_ball_scene(x_m=3.3)

    def script(physics, rng):
        yield from pusher_to(physics, 2.6)

    episode = run_episode(spec, "pusher", script, 0)
    assert abs(episode.truth.agent_xy_m[-1, 0] - 2.6) < 0.01
    assert abs(episode.truth.agent_xy_m[:, 1] - episode.truth.agent_xy_m[0, 1]).max() < 0.01


def test_pushing_from_the_wrong_side_is_a_control_error():
    spec = one_ball_scene()

    def script(physics, rng):
        yield from pusher_push(physics, 0, -1, 0.3)

    with pytest.raises(ControlError, match="wrong side"):
        run_episode(spec, "pusher", script, 0)


# -- truth labels ----------------------------------------------------------------------------
def test_a_dropped_ball_falls_then_bounces_then_rests():
    spec = one_ball_scene(x_m=1.2, y_m=FLOOR_Y + 0.9)

    def script(physics, rng):
        for _ in range(90):
            yield

    episode = run_episode(spec, None, script, 0)
    seq = label_sequence(episode.truth.label[1:, 0])
    assert seq == ["falling", "bouncing", "resting"], seq
    assert episode.truth.events and episode.truth.events[0].b == "static"


def test_a_ball_pushed_by_the_cart_is_pushed_then_rolling():
    spec = replace(one_ball_scene(x_m=1.4), bins=(BinSpec("bin_red", "red", 3.4),)).validate()

    def script(physics, rng):
        yield from pusher_push(physics, 0, 1, 0.4)

    episode = run_episode(spec, "pusher", script, 0)
    seq = label_sequence(episode.truth.label[:, 0])
    assert seq == ["resting", "pushed", "rolling", "resting"], seq


# -- rendering -------------------------------------------------------------------------------
def test_rendered_masks_match_drawn_pixels():
    episode = run_demonstration(generate_scene("sort", 11, 3), 11)
    spec = episode.spec
    for t in range(0, episode.n_frames, 37):
        rgb, mask = episode.frames[t], episode.masks[t]
        for i, o in enumerate(spec.objects):
            colour = np.array(PALETTE_RGB[o.colour])
            pixels = rgb[mask == i + 1]
            is_colour = (pixels == colour).all(axis=1)
            is_marker = (pixels == MARKER_RGB).all(axis=1) if o.shape == "ball" else False
            assert (is_colour | is_marker).all(), (t, o.name)
            same_colour = [j for j, p in enumerate(spec.objects) if p.colour == o.colour]
            drawn = (rgb == colour).all(axis=2)
            assert np.isin(mask[drawn], [j + 1 for j in same_colour]).all(), (t, o.name)
        assert (mask == len(spec.objects) + 1).any(), "the hand is in the mask"


def test_camera_model_round_trips_and_matches_the_drawing():
    cam = CameraModel.for_arena(4.0, 2.5, 400, 250)
    xy = np.array([[0.0, 0.0], [1.234, 2.1], [4.0, 2.5]])
    assert np.allclose(cam.to_m(cam.to_px(xy)), xy)
    assert np.allclose(cam.to_px([[0.005, 2.495]]), [[0.0, 0.0]])
    spec = one_ball_scene(x_m=1.2345)
    physics = Physics(spec, None)
    _, mask = Renderer(spec).render(physics)
    v, u = np.nonzero(mask == 1)
    centre = cam.to_px(physics.xy_m[0])
    assert abs(u.mean() - centre[0]) < 0.1 and abs(v.mean() - centre[1]) < 0.1


def test_camera_effects_change_frames_but_not_masks():
    clean = run_demonstration(generate_scene("clean", 3, 1), 3)
    noisy = run_demonstration(generate_scene("clean", 3, 1).with_camera(noise_sigma=8.0,
                                                                          blur_sigma_px=1.0), 3)
    assert clean.masks.tobytes() == noisy.masks.tobytes()
    diff = noisy.frames.astype(float) - clean.frames
    assert 4.0 < diff.std() < 12.0


@pytest.mark.parametrize("task", ["clean", "sort"])
def test_pusher_layouts_put_a_goal_pit_ahead_of_every_item(task):
    from world.tasks import first_pit_ahead, task_named

    goal_bins = task_named(task).goal_bins
    for seed in range(10):
        spec = generate_scene(task, seed, 2, for_pusher=True)
        for o, goals in zip(spec.objects, goal_bins(spec), strict=True):
            assert first_pit_ahead(spec, o.x_m) in goals, (seed, o.name)
    plain = [generate_scene("sort", s, 3) for s in range(10)]
    assert not all(
        first_pit_ahead(spec, o.x_m) in goals
        for spec in plain
        for o, goals in zip(spec.objects, task_named("sort").goal_bins(spec), strict=True)
    ), "the hand's layouts include ones the pusher could not solve"


def test_sort_layouts_are_the_hands_own_and_unsolvable_ones_say_why():
    from world.tasks import task_named

    sort = task_named("sort")
    # A layout the pusher can solve is a layout the hand demonstrates, unchanged.
    spec = generate_scene("sort", 9, 2, for_pusher=True)
    assert sort.pusher_blocker(spec) is None and sort.for_pusher(spec) == spec
    whys = [sort.pusher_blocker(generate_scene("sort", s, 2)) for s in range(40)]
    assert any(w is None for w in whys)
    assert any(w is not None and "lies behind" in w for w in whys)
    assert any(w is not None and "has no bin on its" in w for w in whys)
    blocked = next(generate_scene("sort", s, 2) for s, w in enumerate(whys) if w is not None)
    assert sort.for_pusher(blocked) is None  # refused, not recoloured
    # Three items: almost no draw puts every item's bin first ahead of it, and the error says so.
    with pytest.raises(SceneError, match="the pusher's body can solve.*the last: "):
        generate_scene("sort", 0, 3, for_pusher=True)
