"""Features, the distance network, policy execution and the reward-driven learning loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from correspond.config import InternalModelConfig, LearnConfig
from correspond.distance import DistanceNet
from correspond.execute import execute_policy, task_reward
from correspond.features import match_items
from correspond.internal_model import build_internal_model
from correspond.learn import Demonstration, Learner, learn
from observe.fluents import fluents_from_tracks
from observe.model import demonstration_model
from observe.segment import segment_fluents
from observe.track import track
from world.demonstrator import run_demonstration
from world.errors import ImitateError
from world.spec import BinSpec, ObjectSpec, PusherSpec, SceneSpec


@pytest.fixture(scope="module")
def demo() -> Demonstration:
    spec = SceneSpec(
        task="clean",
        bins=(BinSpec("bin_red", "red", 2.0),),
        objects=(ObjectSpec("ball", "ball", "blue", 1.3, 0.8805, 0.16),),
        pusher=PusherSpec(x_m=0.6),
    ).validate()
    episode = run_demonstration(spec, 0)
    tracks = track(episode.frames, episode.camera, episode.frame_period_s)
    observed = demonstration_model(segment_fluents(fluents_from_tracks(tracks)))
    model = build_internal_model(spec, InternalModelConfig(n_locations=6), np.random.default_rng(0))
    return Demonstration.build(spec, model, observed)


def test_items_are_matched_to_tracks_by_look(demo):
    match = match_items(demo.spec, demo.observed)
    assert demo.observed.object_names[match[0]].startswith("blue_ball")


def test_distance_is_non_negative_seeded_and_batched(demo):
    fs = demo.features
    a = DistanceNet(fs.pair_size, torch.Generator().manual_seed(3)).matrix(fs)
    b = DistanceNet(fs.pair_size, torch.Generator().manual_seed(3)).matrix(fs)
    c = DistanceNet(fs.pair_size, torch.Generator().manual_seed(4)).matrix(fs)
    assert a.shape == (demo.model.n_states, demo.observed.n_slices)
    assert (a >= 0).all() and np.array_equal(a, b) and not np.array_equal(a, c)
    net = DistanceNet(fs.pair_size, torch.Generator().manual_seed(3))
    s = np.array([0, 1, 2])
    j = np.array([0, 0, 1])
    assert np.allclose(net.pairs(fs, s, j).detach().numpy(), a[s, j], atol=1e-6)


def test_reward_is_zero_only_when_every_item_is_in_a_goal_bin(demo):
    spec = demo.spec
    assert task_reward(spec, np.array([[2.0, 0.3]]), np.array([0])) == 0.0
    # Euclidean, from the item resting on the floor to the bin's opening (thesis ch. 7).
    assert task_reward(spec, np.array([[1.3, 0.88]]), np.array([-1])) == pytest.approx(
        -np.hypot(0.7, spec.objects[0].radius_m))


def test_pushing_the_ball_right_into_the_pit_earns_reward_zero(demo):
    names = demo.model.action_names
    episode, reward = execute_policy(demo.spec, demo.model, [names.index("push_right_2")] * 2, 0)
    assert reward == 0.0 and episode.success
    assert episode.agent == "pusher" and episode.frames.shape[0] == episode.n_frames


def test_learning_is_deterministic_and_records_each_iteration(demo):
    config = LearnConfig(iterations=4)
    runs = []
    for _ in range(2):
        rng, gen = np.random.default_rng(5), torch.Generator().manual_seed(5)
        _, history = learn([demo], config, rng, gen)
        runs.append([(r.current_reward, r.new_reward, r.nodes_expanded) for r in history])
    assert runs[0] == runs[1]
    assert len(runs[0]) == 4 and all(r[2] > 0 for r in runs[0])


@pytest.mark.parametrize("update", ["thesis", "ranking", "mmp"])
def test_an_update_makes_the_better_policy_cheaper_than_the_worse(demo, update):
    learner = Learner([demo], LearnConfig(update=update, step_fraction=1.0),
                      np.random.default_rng(0), torch.Generator().manual_seed(0))
    current = learner.search(0, noisy=False)
    for _ in range(50):
        new = learner.search(0, noisy=True)
        if new.path != current.path:
            break
    else:
        pytest.fail("exploration never found another path")
    fs = demo.features

    def path_cost(result):
        p = np.array(result.path)
        return float(learner.net.pairs(fs, p[:, 0], p[:, 1]).detach().sum())

    before = path_cost(new) - path_cost(current)
    # Pretend the explored policy earned more: D must move toward it.
    learner.update((current,), (new,), np.array([-1.0]), np.array([0.0]))
    after = path_cost(new) - path_cost(current)
    assert after < before


def test_mmp_steps_shrink_the_reference_paths_margin_violation(demo):
    from correspond.search import astar, loss_augmented_cost

    config = LearnConfig(update="mmp", margin=0.1)
    learner = Learner([demo], config, np.random.default_rng(0), torch.Generator().manual_seed(0))
    current = learner.search(0, noisy=False)
    reference = next(r for r in (learner.search(0, noisy=True) for _ in range(50))
                     if r.path != current.path)
    fs, model = demo.features, demo.model

    def violation() -> float:
        """sum of D over the reference minus the cheapest loss-augmented path: >= 0, and 0
        exactly when the reference beats every path by its loss."""
        cost = learner.cost_matrix(fs)
        ref = np.array(reference.path)
        worst = astar(model.successors, loss_augmented_cost(cost, reference.path, 0.1),
                      model.start)
        return float(cost[ref[:, 0], ref[:, 1]].sum()) - worst.cost

    before = violation()
    assert before > 0.0
    learner.update((current,), (reference,), np.array([-1.0]), np.array([0.0]))
    assert violation() < before
    assert learner.search(0, noisy=False).path != current.path, "D now prefers another path"
    still = Learner([demo], replace(config, train_steps=1), np.random.default_rng(0),
                    torch.Generator().manual_seed(0))
    still.update((current,), (reference,), np.array([-1.0]), np.array([0.0]))
    assert still.search(0, noisy=False).path == current.path, "one small step is not enough"


def test_the_ablations_of_d(demo):
    fs = demo.features
    n_items = fs.item_x_int.shape[1]
    plain = Learner([demo], LearnConfig(difference_features=False), np.random.default_rng(0),
                    torch.Generator().manual_seed(0))
    assert plain.net.hidden.in_features == fs.pair_size - 2 * n_items
    assert plain.cost_matrix(fs).shape == (demo.model.n_states, demo.observed.n_slices)

    fixed = Learner([demo], LearnConfig(update="none"), np.random.default_rng(0),
                    torch.Generator().manual_seed(0))
    before = fixed.cost_matrix(fs)
    fixed.step(0)
    assert np.array_equal(fixed.cost_matrix(fs), before), "a fixed D never moves"

    hand = Learner([demo], LearnConfig(update="none", distance="hand"),
                   np.random.default_rng(0), torch.Generator().manual_seed(0))
    expected = np.abs(fs.item_x_int[:, None, :] - fs.item_x_obs[None, :, :]).sum(axis=2)
    assert np.allclose(hand.cost_matrix(fs), expected, atol=1e-5)
    with pytest.raises(ImitateError, match="update='none'"):
        LearnConfig(distance="hand").validate()


def test_bad_learning_config_is_rejected(demo):
    with pytest.raises(ImitateError, match="update='gradient'"):
        LearnConfig(update="gradient").validate()
    with pytest.raises(ImitateError, match="at least one demonstration"):
        Learner([], LearnConfig(), np.random.default_rng(0), torch.Generator())


def test_proposals_lead_only_the_first_guided_iterations(demo):
    asked_in: list[int] = []
    done: list[int] = []

    def proposals(s: int, j: int) -> list[int] | None:
        asked_in.append(len(done))
        return None

    guided = replace(demo, proposals=proposals)
    learn([guided], LearnConfig(iterations=3), np.random.default_rng(0),
          torch.Generator().manual_seed(0), on_iteration=lambda r: done.append(r.iteration),
          guided_iterations=1)
    assert asked_in and set(asked_in) == {0}
    asked_in.clear()
    done.clear()
    learn([guided], LearnConfig(iterations=3), np.random.default_rng(0),
          torch.Generator().manual_seed(0), on_iteration=lambda r: done.append(r.iteration))
    assert set(asked_in) == {0, 1, 2}


def test_a_policy_run_without_rendering_earns_the_same_reward(demo):
    actions = tuple(range(demo.model.successors.shape[1]))[:6]
    drawn, reward = execute_policy(demo.spec, demo.model, actions, 0)
    blind, same = execute_policy(demo.spec, demo.model, actions, 0, render=False)
    assert same == reward and blind.n_frames == drawn.n_frames > 1
    assert blind.frames.shape[0] == 0 and drawn.frames.shape[0] == drawn.n_frames
    assert np.array_equal(blind.truth.xy_m, drawn.truth.xy_m)


def test_the_layer_heuristic_finds_paths_as_cheap_settling_fewer_nodes(demo):
    plain, led = (Learner([demo], LearnConfig(layer_heuristic=h), np.random.default_rng(0),
                          torch.Generator().manual_seed(0)).search(0, noisy=False)
                  for h in (False, True))
    assert led.cost == pytest.approx(plain.cost)
    assert led.nodes_expanded <= plain.nodes_expanded
