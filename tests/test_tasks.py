"""The task registry and its fourth task, `clear-left`: every item right of the arena's middle.

The registry is the only place that knows a task by name; `clear-left` proves that a task whose
goal is a region, not a bin, is one new entry: the hand demonstrates it, success and reward are
judged on items' x and bin index (so the pusher's internal states are judged alike), and the
pusher's body solves its layouts in the physics and learns to imitate it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from correspond.config import InternalModelConfig, LearnConfig
from correspond.execute import execute_policy, task_reward
from correspond.internal_model import build_internal_model
from correspond.learn import learn
from correspond.run import pusher_can_solve, run_policy, solvable_layouts
from imitate.cli import main
from world.demonstrator import run_demonstration
from world.errors import SceneError
from world.generate import generate_scene
from world.spec import BinSpec, ObjectSpec, PusherSpec, SceneSpec
from world.tasks import TASKS, first_pit_ahead, task_named

CLEAR = task_named("clear-left")
MID_M = 2.0  # the default arena is 4 m wide
SMALL_CAMERA = {"width_px": 64, "height_px": 40}  # the hand's success does not need pixels


def one_item_scene(item_x_m: float, cart_x_m: float, bin_x_m: float = 3.3) -> SceneSpec:
    return SceneSpec(
        task="clear-left",
        bins=(BinSpec("bin_red", "red", bin_x_m),),
        objects=(ObjectSpec("block", "block", "blue", item_x_m, 0.8805, 0.16),),
        pusher=PusherSpec(x_m=cart_x_m),
    ).validate()


def test_an_unknown_task_names_itself_and_every_registered_one():
    with pytest.raises(SceneError) as err:
        task_named("juggle")
    assert "'juggle'" in str(err.value)
    assert all(name in str(err.value) for name in TASKS)
    with pytest.raises(SceneError, match="'juggle'"):
        generate_scene("juggle", 0, 2)
    assert TASKS[:3] == ("clean", "sort", "throw") and "clear-left" in TASKS


@pytest.mark.parametrize("command", ["demo", "run", "learn", "behaviours"])
def test_every_command_offers_the_registered_tasks(command, capsys):
    assert main([command, "--task", "juggle", "--seed", "0"]) == 2
    err = capsys.readouterr().err
    assert all(name in err for name in TASKS), err


def test_clear_left_is_judged_on_x_and_bin_with_the_bins_centre():
    spec = one_item_scene(1.0, 0.5, bin_x_m=1.5)
    spec = replace(
        spec,
        objects=(*spec.objects, replace(spec.objects[0], name="b2", x_m=3.3)),
        bins=(*spec.bins, BinSpec("bin_cyan", "cyan", 1.95), BinSpec("bin_green", "green", 2.6)),
    ).validate()
    x = np.array([[2.4, 3.3], [1.9, 3.3], [2.05, 3.3], [1.4, 1.0], [2.55, 3.3]])
    bins = np.array([[-1, -1], [-1, -1], [1, -1], [0, -1], [2, -1]])
    done = CLEAR.done(spec, x, bins)
    # An item in the bin that straddles the middle counts at the bin's centre (1.95 m), left.
    assert done.tolist() == [[True, True], [False, True], [False, True], [False, False],
                             [True, True]]
    assert CLEAR.success(spec, x, bins).tolist() == [True, False, False, False, True]
    rewards = [CLEAR.reward(spec, xi, bi) for xi, bi in zip(x, bins, strict=True)]
    assert rewards == pytest.approx([0.0, -0.1, -0.05, -(0.5 + 1.0), 0.0])


def test_clear_left_reward_is_zero_exactly_when_every_item_is_right_of_the_middle():
    spec = generate_scene("clear-left", 3, 3)
    rng = np.random.default_rng(0)
    for _ in range(300):
        xy = np.column_stack([rng.uniform(0.1, 3.9, 3), np.full(3, 0.9)])
        bins = np.full(3, -1)
        reward = task_reward(spec, xy, bins)
        assert (reward == 0.0) == bool(CLEAR.success(spec, xy[:, 0], bins))
        assert reward == pytest.approx(-np.clip(MID_M - xy[:, 0], 0, None).sum())


def test_clear_left_rejects_a_target_bin_naming_the_object():
    spec = one_item_scene(1.0, 0.5)
    bad = replace(spec, objects=(replace(spec.objects[0], target_bin="bin_red"),))
    with pytest.raises(SceneError, match="'block'.*target_bin"):
        bad.validate()


def test_the_hand_clears_the_left_half_on_20_of_20_seeds():
    for seed in range(20):
        spec = generate_scene("clear-left", seed, 2).with_camera(**SMALL_CAMERA)
        started_left = np.array([o.x_m < MID_M for o in spec.objects])
        assert started_left.any(), seed
        episode = run_demonstration(spec, seed)
        assert episode.success, seed
        carried = episode.truth.grasped.any(axis=0)
        assert (carried == started_left).all(), (seed, carried, started_left)
        assert (episode.truth.xy_m[-1, :, 0] >= MID_M).all(), seed


def test_a_crowded_right_half_still_takes_every_item():
    for seed in (0, 1):
        spec = generate_scene("clear-left", seed, 10).with_camera(**SMALL_CAMERA)
        assert run_demonstration(spec, seed).success, seed


def test_pusher_layouts_have_the_cart_left_of_what_it_must_push():
    for seed in range(20):
        spec = generate_scene("clear-left", seed, 3, for_pusher=True)
        for o in spec.objects:
            if o.x_m < MID_M:
                assert o.x_m > spec.pusher.x_m, (seed, o.name)
                k = first_pit_ahead(spec, o.x_m)
                assert k is None or spec.bins[k].x_m >= MID_M, (seed, o.name)
    plain = [generate_scene("clear-left", s, 3) for s in range(20)]
    assert any(CLEAR.for_pusher(spec) is None for spec in plain), (
        "the hand's layouts include ones the pusher could not solve")


def test_the_pusher_pushes_an_item_across_the_middle_and_its_model_knows_it():
    config = InternalModelConfig(n_locations=6)
    spec = one_item_scene(1.6, 0.5)
    model = build_internal_model(spec, config, np.random.default_rng(0))
    assert pusher_can_solve(spec, model)
    episode, reward = execute_policy(spec, model, [model.action_names.index("move_5")], 0)
    assert reward == 0.0 and episode.success
    assert episode.truth.xy_m[-1, 0, 0] >= MID_M
    walled_in = one_item_scene(0.3, 1.5)
    assert not pusher_can_solve(walled_in, build_internal_model(walled_in, config,
                                                                np.random.default_rng(0)))
    assert CLEAR.for_pusher(walled_in) is None


def test_the_pusher_learns_to_imitate_clear_left(tmp_path):
    layouts, _ = solvable_layouts("clear-left", 0, 1, 2, InternalModelConfig(n_locations=10),
                                  tmp_path)
    layout = layouts[0]
    assert run_demonstration(layout.spec, layout.seed).success
    learner, history = learn([layout.as_demonstration()], LearnConfig(iterations=10),
                             np.random.default_rng(0), torch.Generator().manual_seed(0))
    assert history[0].current_reward < 0.0
    assert run_policy(learner, layout).reward == 0.0


def test_bin_task_reward_is_the_euclidean_distance_to_the_nearest_goal_bin():
    spec = SceneSpec(
        task="sort",
        bins=(BinSpec("bin_red", "red", 1.0, depth_m=0.6), BinSpec("bin_blue", "blue", 3.0)),
        objects=(ObjectSpec("a", "ball", "red", 2.0, 0.9, 0.2),
                 ObjectSpec("b", "block", "blue", 0.5, 0.9, 0.16)),
        pusher=PusherSpec(x_m=1.6),
    ).validate()
    sort = task_named("sort")
    ra, rb = spec.objects[0].radius_m, spec.objects[1].radius_m
    # a on the floor 1 m from its bin; b in bin_red (its bottom 0.6 m down), 2.5 m from its own.
    d = sort.distance_m(spec, np.array([2.0, 0.5]), np.array([-1, 0]))
    np.testing.assert_allclose(d, [np.hypot(1.0, ra), np.hypot(2.5, 0.6 - rb)])
    assert sort.reward(spec, np.array([2.0, 0.5]), np.array([-1, 0])) == pytest.approx(-d.sum())
    assert sort.reward(spec, np.array([1.0, 3.0]), np.array([0, 1])) == 0.0
    # clean: any bin counts, the nearest one by Euclidean distance.
    clean = task_named("clean")
    d = clean.distance_m(replace(spec, task="clean"), np.array([2.2, 0.5]), np.array([-1, -1]))
    np.testing.assert_allclose(d, [np.hypot(0.8, ra), np.hypot(0.5, rb)])
