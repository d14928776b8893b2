"""Closed-loop execution: a state-to-action policy run in the physics, reading the internal
state back after every action."""

from __future__ import annotations

import numpy as np
import pytest

from correspond.config import InternalModelConfig
from correspond.execute import execute_closed_loop
from correspond.internal_model import Simulator
from correspond.run import solvable_layouts


@pytest.fixture(scope="module")
def layout(tmp_path_factory):
    cache = tmp_path_factory.mktemp("models")
    layouts, _ = solvable_layouts("clean", 0, 1, 1, InternalModelConfig(n_locations=5), cache)
    return layouts[0]


def placed(layout, state: int):
    model = layout.model
    return Simulator(layout.spec, model.locations_x_m).scene_at(
        tuple(model.states[state].tolist()), np.zeros(model.states.shape[1]))


def sure_drive(model, s: int) -> int:
    """A drive from s that the model says moves only the cart, every trial."""
    n = model.n_locations
    for a in range(n):
        t = model.successors[s, a]
        if (t != s and model.probabilities[s, a] == 1.0 and model.states[t, 0] == a
                and (model.states[t, 1:] == model.states[s, 1:]).all()):
            return a
    raise AssertionError("no sure drive from the start state")


def test_stop_at_once_runs_no_action(layout):
    model = layout.model
    run = execute_closed_loop(placed(layout, model.start), model, model.start, lambda s: None,
                              12, 0)
    assert run.states == (model.start,) and run.actions == ()
    x0 = run.episode.truth.xy_m[0, 0, 0]
    assert abs(run.episode.truth.xy_m[-1, 0, 0] - x0) < 0.01


def test_the_state_is_read_back_from_the_physics_after_each_action(layout):
    model, start = layout.model, layout.model.start
    a = sure_drive(model, start)
    after = int(model.successors[start, a])
    seen = []

    def policy(s: int) -> int | None:
        seen.append(s)
        return a if s == start else None

    run = execute_closed_loop(placed(layout, start), model, start, policy, 12, 0)
    assert seen == [start, after]
    assert run.states == (start, after) and run.actions == (a,)
    cart_x = run.episode.truth.agent_xy_m[-1, 0]
    assert abs(cart_x - model.cart_x_m[a]) < 0.05


def test_a_cycle_or_the_step_limit_ends_the_run(layout):
    model, start = layout.model, layout.model.start
    a = sure_drive(model, start)
    run = execute_closed_loop(placed(layout, start), model, start, lambda s: a, 12, 0)
    assert run.states == (start, int(model.successors[start, a])) and run.actions == (a, a)
    limited = execute_closed_loop(placed(layout, start), model, start, lambda s: a, 1, 0)
    assert limited.actions == (a,)


def test_same_policy_same_run(layout):
    model, start = layout.model, layout.model.start
    a = sure_drive(model, start)
    runs = [execute_closed_loop(placed(layout, start), model, start,
                                lambda s: a if s == start else None, 12, 3) for _ in range(2)]
    assert runs[0].states == runs[1].states
    assert runs[0].episode.frames.tobytes() == runs[1].episode.frames.tobytes()


def goal_states(layout) -> np.ndarray:
    from world.tasks import task_named

    model, spec = layout.model, layout.spec
    places = model.states[:, 1:].astype(np.int64)
    bins = np.where(places >= model.n_locations, places - model.n_locations, -1)
    return task_named(spec.task).success(spec, model.place_x_m(places), bins)


def test_a_surprise_is_searched_again_from_the_state_read_back_and_still_reaches_the_goal(layout):
    from dataclasses import replace

    from correspond.execute import execute_policy, execute_replanning
    from correspond.search import astar

    model, start = layout.model, layout.model.start
    goal = goal_states(layout)
    # The robot believes that one drive from the start, which truly leads to a state that is
    # neither the start nor a goal (and leaves an item out in the physics), reaches a goal state
    # that truly takes more than one action: a wrong belief, and the only one-action plan.
    bad = next(a for a in range(model.n_locations)
               if model.successors[start, a] not in (start, -1)
               and not goal[model.successors[start, a]]
               and execute_policy(layout.spec, model, (a,), 0, render=False)[1] < 0.0)
    truly = int(model.successors[start, bad])
    target = next(int(g) for g in np.flatnonzero(goal) if g not in model.successors[start])
    believed = model.successors.copy()
    believed[start, bad] = target
    # Any state may stand at the first two observed indices, only the target at the last.
    cost = np.ones((model.n_states, 3))
    cost[:, :2] = 0.0
    cost[target, 2] = 0.0
    plan = astar(believed, cost, start)
    assert plan.robot_actions == (bad,)

    _, open_reward = execute_policy(layout.spec, model, plan.robot_actions, 0, render=False)
    assert open_reward < 0.0
    searched = []

    def replan(s: int, j: int):
        searched.append((s, j))
        return astar(believed, cost, s, start_index=j)

    run = execute_replanning(layout.spec, replace(model, successors=believed), plan, replan, 0,
                             render=False)
    assert searched[0] == (truly, plan.path[plan.actions.index(bad)][1]), (
        "searched again from the state read back, at the index the surprise started from")
    assert run.replans >= 1 and run.states[0] == truly
    assert run.actions[0] == bad and len(run.actions) > 1
    assert run.reward == 0.0, "every item in its bin once the world has settled"


def test_a_plan_the_physics_follows_is_not_searched_again(layout):
    from correspond.execute import execute_policy, execute_replanning
    from correspond.search import astar

    model = layout.model
    cost = np.zeros((model.n_states, 3))
    cost[~goal_states(layout), 2] = 1.0
    plan = astar(model.successors, cost, model.start)
    assert plan.robot_actions

    def replan(s: int, j: int):
        raise AssertionError(f"searched again from {(s, j)}")

    run = execute_replanning(layout.spec, model, plan, replan, 0, render=False)
    _, open_reward = execute_policy(layout.spec, model, plan.robot_actions, 0, render=False)
    assert run.replans == 0 and run.actions == plan.robot_actions
    assert run.reward == open_reward == 0.0
