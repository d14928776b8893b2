"""Behaviour mapping details: one object's behaviour leaves the others alone, exploring starts,
the library as the search's guide, and the speedup arithmetic."""

from __future__ import annotations

import numpy as np
import pytest

from behaviours.library import (
    GOAL_BIN,
    GOAL_THERE,
    N_CODES,
    N_GENERIC_ACTIONS,
    Library,
    LibraryEntry,
    goal_code,
    library_proposals,
    observed_goal,
    relative_encoding,
)
from behaviours.run import (
    BehaviourInstance,
    Imitation,
    Speedup,
    execute_behaviour,
    own_states,
    own_stop_reward,
    speedup_ratios,
)
from behaviours.sarsa import Instance, SarsaConfig, SarsaResult, concrete_problem, sarsa
from correspond.config import InternalModelConfig
from correspond.features import match_items
from correspond.internal_model import InternalModel
from correspond.run import solvable_layouts
from observe.segment import STATE_FEATURES
from world.vocabulary import Behaviour


def small_model(states: list[list[int]]) -> InternalModel:
    n = len(states)
    return InternalModel(
        locations_x_m=np.linspace(0.2, 1.8, 5), cart_x_m=np.linspace(0.2, 1.8, 5),
        bin_x_m=np.array([1.0]), object_names=("a", "b"), action_names=("move_0",),
        states=np.array(states, dtype=np.int16), successors=np.zeros((n, 1), dtype=np.int32),
        probabilities=np.ones((n, 1), dtype=np.float32), start=0, simulations=0)


def test_moving_another_item_pays_less_than_any_own_state():
    model = small_model([[0, 1, 2], [3, 1, 2], [0, 5, 2], [0, 1, 4], [2, 5, 5]])
    assert own_states(model, 0, item=0).tolist() == [0, 1, 2]
    assert own_states(model, 0, item=1).tolist() == [0, 1, 3]
    cost = np.array([0.5, 0.4, 0.1, 0.0, 0.2])
    reward = own_stop_reward(model, 0, 0, cost)
    assert reward[:3].tolist() == [-0.5, -0.4, -0.1]
    assert reward[3] < reward[:3].min() and reward[4] < reward[:3].min()


def test_exploring_starts_train_where_the_demonstration_did_not_start():
    chain = np.stack([np.maximum(np.arange(7) - 1, 0), np.minimum(np.arange(7) + 1, 6)], axis=1)
    reward = -np.abs(np.arange(7) - 3.0)
    config = SarsaConfig(episodes=200, max_steps=1)
    fixed = sarsa(concrete_problem(Instance(chain, 0, reward)), config, np.random.default_rng(0))
    spread = sarsa(concrete_problem(Instance(chain, 0, reward, np.array([5, 6]))), config,
                   np.random.default_rng(0))
    assert fixed.visits[6].sum() == 0 and fixed.visits[0].sum() > 0
    assert spread.visits[6].sum() > 0 and spread.visits[0].sum() == 0


@pytest.fixture(scope="module")
def layout(tmp_path_factory):
    cache = tmp_path_factory.mktemp("models")
    layouts, _ = solvable_layouts("clean", 0, 1, 1, InternalModelConfig(n_locations=5), cache)
    return layouts[0]


def entry_for(label: str, shape: str, best: int, visited: bool = True) -> LibraryEntry:
    """A policy whose greedy action is `best` in every code (STOP if best == N_GENERIC_ACTIONS)."""
    q = np.zeros((N_CODES, N_GENERIC_ACTIONS + 1))
    q[:, best] = 1.0
    visits = np.full(q.shape, int(visited))
    return LibraryEntry(label, shape, q, visits, 1, (0,))


def test_library_proposes_its_policies_actions_where_it_knows_the_behaviour(layout):
    spec, model, observed = layout.spec, layout.model, layout.observed
    track = match_items(spec, observed)[0]
    label = Behaviour(int(observed.behaviour[0, track])).name
    shape = spec.objects[0].shape
    _, actions = relative_encoding(spec, model, 0, goal=0)
    unknown = [j for j in range(observed.n_slices)
               if Behaviour(int(observed.behaviour[j, track])).name != label]
    push = library_proposals(Library((entry_for(label, shape, 5),)), spec, model, observed)
    for s in range(model.n_states):
        assert push(s, 0) == [int(actions[s, 5])]
        assert all(push(s, j) is None for j in unknown), "an unknown behaviour opens all"
    stop = library_proposals(Library((entry_for(label, shape, N_GENERIC_ACTIONS),)), spec,
                             model, observed)
    assert stop(model.start, 0) == []
    unseen = library_proposals(Library((entry_for(label, shape, 5, visited=False),)), spec,
                               model, observed)
    assert unseen(model.start, 0) is None, "a code never met in training opens all"


def test_goal_code_says_where_the_item_is_to_end():
    n = 10
    assert goal_code(5, 5, n) == GOAL_THERE
    assert goal_code(n, 3, n) == GOAL_THERE, "out of a bin there is nothing left to do"
    assert goal_code(5, n + 1, n) == GOAL_BIN
    offsets = [goal_code(5, g, n) for g in (3, 4, 6, 7)]
    assert len(set(offsets) | {GOAL_THERE, GOAL_BIN}) == 6, "each offset has its own code"
    assert goal_code(5, 0, n) == goal_code(5, 3, n) and goal_code(5, 9, n) == goal_code(5, 7, n)


def test_the_same_state_codes_apart_toward_different_goals(layout):
    spec, model = layout.spec, layout.model
    there, _ = relative_encoding(spec, model, 0, goal=int(model.states[model.start, 1]))
    into_bin, _ = relative_encoding(spec, model, 0, goal=model.n_locations)
    on_floor = model.states[:, 1] < model.n_locations
    assert (there[on_floor] != into_bin[on_floor]).all()
    assert (there[~on_floor] == into_bin[~on_floor]).all(), "the item's goal no longer matters"


def test_observed_goal_is_the_bin_or_the_location_the_item_is_seen_at(layout):
    model, observed = layout.model, layout.observed
    track = int(match_items(layout.spec, observed)[0])
    spacing = model.locations_x_m[1] - model.locations_x_m[0]
    seen_in_bin = observed.features[:, track, STATE_FEATURES.index("bin")] >= 0
    assert seen_in_bin[-1] and not seen_in_bin[0], "the clean demonstration bins the item"
    for j in range(observed.n_slices):
        goal = observed_goal(model, observed, track, j)
        end = min(j + 1, observed.n_slices - 1)
        if seen_in_bin[end]:
            assert goal >= model.n_locations
        else:
            x_m = observed.features[end, track, STATE_FEATURES.index("x_m")]
            assert abs(model.locations_x_m[goal] - x_m) <= spacing / 2


def test_speedup_sums_over_layouts_and_counts_unsolved_cost():
    solved = Speedup(1, Imitation(900, 3, True), Imitation(100, 1, True), 0.0)
    hard = Speedup(2, Imitation(3000, 30, False), Imitation(3200, 30, False), -1.0)
    assert speedup_ratios((solved,)) == (9.0, 3.0)
    nodes, iterations = speedup_ratios((solved, hard))
    assert nodes == pytest.approx(3900 / 3300) and iterations == pytest.approx(33 / 31)
    assert speedup_ratios(()) == (None, None)


def stop_everywhere(model: InternalModel) -> SarsaResult:
    """A policy that never tried anything: STOP in every state."""
    shape = (model.n_states, model.successors.shape[1] + 1)
    return SarsaResult(np.zeros(shape), np.zeros(shape, dtype=np.int64), np.zeros(0), np.zeros(0))


def test_an_instance_is_reached_when_the_items_are_where_its_end_has_them(layout):
    model = layout.model
    start = model.start
    cart_only = next(int(t) for t in model.successors[start]
                     if (model.states[t, 1:] == model.states[start, 1:]).all() and t != start)
    item_moved = next(int(t) for t in model.successors[start]
                      if (model.states[t, 1:] != model.states[start, 1:]).any())
    for end, reached in ((cart_only, True), (item_moved, False)):
        reward = np.zeros(model.n_states)
        inst = BehaviourInstance(0, 0, "ball", "rolling", 0, start, end, reward,
                                 moves_items=end == item_moved)
        problem = concrete_problem(Instance(model.successors, start, reward))
        tried = execute_behaviour(layout, inst, problem, stop_everywhere(model), 12)
        assert tried.run.actions == () and tried.reached is reached
