"""Behaviour mapping details: one object's behaviour leaves the others alone, exploring starts,
the library as the search's guide, and the speedup arithmetic."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from behaviours.encoding import (
    FIRST_FLOOR_CODE,
    FLOOR_CODE_SHAPE,
    GOAL_BIN,
    GOAL_MISSED,
    GOAL_THERE,
    N_CODES,
    N_GENERIC_ACTIONS,
    N_GOALS,
    N_PUSHES,
    SPOILED,
    ModelActions,
    goal_code,
    relative_encoding,
)
from behaviours.evaluation import (
    Imitation,
    Speedup,
    execute_behaviour,
    measure_speedup,
    speedup_ratios,
)
from behaviours.instances import (
    BehaviourInstance,
    behaviour_instances,
    best_stop,
    items_stop_reward,
    own_states,
    own_stop_reward,
)
from behaviours.library import Library, LibraryEntry, Table, library_proposals, observed_goal
from behaviours.roles import GUIDE, PERFORMER
from behaviours.run import BehaviourConfig
from behaviours.sarsa import (
    MISSED_END,
    Instance,
    SarsaConfig,
    SarsaResult,
    concrete_problem,
    sarsa,
)
from behaviours.training import map_behaviours, train_library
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


def test_the_best_stop_is_searched_through_the_allowed_states_only():
    successors = np.array([[1], [2], [3], [3]])  # a chain 0 -> 1 -> 2 -> 3
    stop_reward = np.array([-1.0, -0.5, -0.9, 0.0])
    config = SarsaConfig(step_cost=0.01, max_steps=5)
    assert best_stop(successors, 0, stop_reward, config) == 3
    allowed = np.array([True, True, False, True])  # 3 lies beyond a disallowed state
    assert best_stop(successors, 0, stop_reward, config, allowed) == 1


def test_exploring_starts_train_where_the_demonstration_did_not_start():
    chain = np.stack([np.maximum(np.arange(7) - 1, 0), np.minimum(np.arange(7) + 1, 6)], axis=1)
    reward = -np.abs(np.arange(7) - 3.0)
    config = SarsaConfig(episodes=200, max_steps=1)
    fixed = sarsa(concrete_problem(Instance(chain, 0, reward)), config, np.random.default_rng(0))
    spread = sarsa(concrete_problem(Instance(chain, 0, reward, np.array([5, 6]))), config,
                   np.random.default_rng(0))
    assert fixed.visits[6].sum() == 0 and fixed.visits[0].sum() > 0
    assert spread.visits[6].sum() > 0 and spread.visits[0].sum() == 0


def test_a_performer_is_paid_for_reaching_the_ends_items_alone():
    model = small_model([[0, 1, 2], [3, 1, 2], [0, 5, 2], [3, 5, 2], [2, 4, 2]])
    reward = np.array([-0.5, -0.2, -0.4, -0.1, -0.05])
    inst = BehaviourInstance(0, 0, "ball", "rolling", 0, start=0, end=3, stop_reward=reward,
                             moves_items=True)
    paid = items_stop_reward(model, inst)
    assert paid[2] == paid[3] == 0.0, "the end's items, wherever the cart is"
    assert paid[[0, 1, 4]].tolist() == [MISSED_END] * 3, "D's preference (state 4) is not paid"
    scaled = replace(inst, stop_reward=10 * reward - 3)
    assert np.array_equal(items_stop_reward(model, scaled), paid), "the same in every D scale"


def test_a_table_backs_off_where_it_met_a_code_rarely():
    own = Table(np.full((3, 2), 1.0), np.array([[0, 0], [3, 2], [20, 0]]))
    general = Table(np.full((3, 2), 2.0), np.array([[1, 2], [9, 9], [30, 30]]))
    mixed = own.backed_off(general, 10)
    assert mixed.q[:, 0].tolist() == [2.0, 2.0, 1.0]
    assert mixed.visits.tolist() == [[1, 2], [9, 9], [20, 0]]
    never = Table(np.full((3, 2), 2.0), np.zeros((3, 2), dtype=int))
    assert np.array_equal(own.backed_off(never, 10).q, own.q), "nothing better to read"


@pytest.fixture(scope="module")
def layout(tmp_path_factory):
    return first_layout(tmp_path_factory, n_objects=1)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """A layout with two items."""
    return first_layout(tmp_path_factory, n_objects=2)


def first_layout(tmp_path_factory, n_objects: int):
    cache = tmp_path_factory.mktemp("models")
    layouts, _ = solvable_layouts("clean", 0, 1, n_objects, InternalModelConfig(n_locations=5),
                                  cache)
    return layouts[0]


def test_mirrored_pushes_swap_left_and_right_of_the_internal_models_pushes(layout):
    names = layout.model.action_names
    by_name = ModelActions.of(layout.model)
    assert len(by_name.pushes) == N_PUSHES and len(set(by_name.pushes.tolist())) == N_PUSHES
    swap = {"left": "right", "right": "left"}
    for a, m in zip(by_name.pushes, by_name.mirrored_pushes, strict=True):
        kind, side, distance = names[a].split("_")
        assert kind == "push" and names[m] == f"push_{swap[side]}_{distance}"
    assert [names[a] for a in by_name.move_to] == [f"move_{loc}"
                                                    for loc in range(layout.model.n_locations)]


def floor_fields(codes: np.ndarray) -> dict[str, np.ndarray]:
    """The (dc, db, in_bin, others, goal) fields of floor codes, dc and db centred on 0."""
    dc, db, in_bin, others, goal = np.unravel_index(codes - FIRST_FLOOR_CODE, FLOOR_CODE_SHAPE)
    return {"dc": dc - FLOOR_CODE_SHAPE[0] // 2, "db": db - FLOOR_CODE_SHAPE[1] // 2,
            "in_bin": in_bin, "others": others, "goal": goal}


def test_the_performer_reads_every_state_as_if_the_bin_lay_to_the_left(pair):
    spec, model = pair.spec, pair.model
    codes, actions = relative_encoding(spec, model, 0, model.n_locations, model.start, PERFORMER)
    by_name = ModelActions.of(model)
    pushes = actions[:, 4:]
    mirrored = (pushes == by_name.mirrored_pushes).all(axis=1)
    assert ((pushes == by_name.pushes).all(axis=1) | mirrored).all()
    spacing = model.locations_x_m[1] - model.locations_x_m[0]
    bin_loc = (model.bin_x_m - model.locations_x_m[0]) / spacing
    own = model.states[:, 1] < model.n_locations  # the item is on the floor, so it is the focus
    place = model.states[own, 1]
    to_bin = (place[:, None] - bin_loc[None, :])
    nearest = to_bin[np.arange(len(place)), np.abs(to_bin).argmin(axis=1)]
    assert (nearest < 0).any() and (nearest > 0).any(), "the item is met on both sides"
    assert (mirrored[own] == (nearest < 0)).all()
    left = actions[own][:, :4]
    assert (left[nearest < 0][:, 0] >= left[nearest < 0][:, 3]).all(), (
        "mirrored, the first drive aims right of the item")
    floor = codes >= FIRST_FLOOR_CODE
    assert floor.any() and (floor_fields(codes[floor])["db"] >= 0).all(), (
        "the focus never reads as left of its bin")
    guide, _ = relative_encoding(spec, model, 0, model.n_locations, model.start, GUIDE)
    assert (floor_fields(guide[guide >= FIRST_FLOOR_CODE])["db"] < 0).any(), (
        "unmirrored, the guide does")


def test_the_performer_codes_alike_every_state_where_another_item_left_its_place(pair):
    model = pair.model
    codes, _ = relative_encoding(pair.spec, model, 0, model.n_locations, model.start, PERFORMER)
    moved = model.states[:, 2] != model.states[model.start, 2]
    assert moved.any() and (codes[moved] == SPOILED).all() and (codes[~moved] != SPOILED).all()
    guide, _ = relative_encoding(pair.spec, model, 0, model.n_locations, model.start, GUIDE)
    assert (guide != SPOILED).all(), "the guide does not tell them apart"


def table_for(best: int, visited: bool = True) -> Table:
    """A table whose greedy action is `best` in every code (STOP if best == N_GENERIC_ACTIONS)."""
    q = np.zeros((N_CODES, N_GENERIC_ACTIONS + 1))
    q[:, best] = 1.0
    return Table(q, np.full(q.shape, int(visited)))


def entry_for(label: str, shape: str, best: int, visited: bool = True) -> LibraryEntry:
    """An entry whose guide takes `best` everywhere and whose performer always pushes left
    first (action 4), so a test can tell which table the search reads."""
    return LibraryEntry(label, shape, table_for(4), table_for(best, visited), 1, (0,))


def test_library_proposes_its_policies_actions_where_it_knows_the_behaviour(layout):
    spec, model, observed = layout.spec, layout.model, layout.observed
    track = match_items(spec, observed)[0]
    label = Behaviour(int(observed.behaviour[0, track])).name
    shape = spec.objects[0].shape
    _, actions = relative_encoding(spec, model, 0, 0, model.start, GUIDE)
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
    assert goal_code(n + 1, n + 1, n) == GOAL_THERE
    assert goal_code(n, 3, n) == GOAL_MISSED, "binned, an item meant for the floor is lost"
    assert goal_code(n, n + 1, n) == GOAL_MISSED, "so is one in the other bin"
    assert goal_code(5, n + 1, n) == GOAL_BIN
    offsets = [goal_code(5, g, n) for g in (3, 4, 6, 7)]
    assert len(set(offsets) | {GOAL_THERE, GOAL_MISSED, GOAL_BIN}) == N_GOALS, (
        "each offset has its own code")
    assert goal_code(5, 0, n) == goal_code(5, 3, n) and goal_code(5, 9, n) == goal_code(5, 7, n)


def test_the_same_state_codes_apart_toward_different_goals(layout):
    spec, model = layout.spec, layout.model
    there, _ = relative_encoding(spec, model, 0, int(model.states[model.start, 1]),
                                 model.start, PERFORMER)
    into_bin, _ = relative_encoding(spec, model, 0, model.n_locations, model.start, PERFORMER)
    on_floor = model.states[:, 1] < model.n_locations
    assert (there[on_floor] != into_bin[on_floor]).all()
    assert (there[~on_floor] != into_bin[~on_floor]).all(), (
        "binned, the item has reached the one goal and missed the other")


def test_the_guide_codes_every_goal_alike_once_the_item_is_binned(layout):
    spec, model = layout.spec, layout.model
    there, _ = relative_encoding(spec, model, 0, int(model.states[model.start, 1]),
                                 model.start, GUIDE)
    into_bin, _ = relative_encoding(spec, model, 0, model.n_locations, model.start, GUIDE)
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


def test_the_same_seed_trains_the_same_library(layout):
    cost = np.random.default_rng(0).random((layout.model.n_states, layout.observed.n_slices))
    config = BehaviourConfig(generic_episodes=300, sarsa=SarsaConfig(episodes=300))
    instances = [i for i in behaviour_instances(0, layout, cost, config.sarsa) if i.changes_state]
    assert instances

    def tables(seed: int) -> list[np.ndarray]:
        library = train_library([layout], instances,
                                replace(config.sarsa, episodes=config.generic_episodes),
                                config.backoff_visits, np.random.default_rng(seed))
        return [a for e in library.entries for t in (e.perform, e.guide) for a in (t.q, t.visits)]

    same, again, other = tables(7), tables(7), tables(8)
    assert all(np.array_equal(a, b) for a, b in zip(same, again, strict=True))
    assert not all(np.array_equal(a, b) for a, b in zip(same, other, strict=True))


def test_the_same_generator_maps_the_same_behaviours(layout):
    cost = np.random.default_rng(0).random((layout.model.n_states, layout.observed.n_slices))
    config = SarsaConfig(episodes=300)
    instances = behaviour_instances(0, layout, cost, config)[:2]
    assert instances

    def mapped(seed: int) -> list[np.ndarray]:
        return [a for lb in map_behaviours([layout], instances, config,
                                           np.random.default_rng(seed))
                for a in (lb.result.q, lb.result.returns)]

    same, again, other = mapped(3), mapped(3), mapped(4)
    assert all(np.array_equal(a, b) for a, b in zip(same, again, strict=True))
    assert not all(np.array_equal(a, b) for a, b in zip(same, other, strict=True))


def test_both_imitations_of_a_speedup_start_from_the_same_generator_states(layout):
    """With nothing in the library to guide the search, imitating with it is imitating without
    it, step for step: the two learn from the same D and the same noise."""
    speedup = measure_speedup(layout, Library(()), 3, 1, np.random.default_rng(5),
                              torch.Generator().manual_seed(5))
    assert speedup.without == speedup.with_library and speedup.without.nodes > 0
