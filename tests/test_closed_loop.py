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
