"""Run a policy with the pusher in the real physics: a sequence of internal-model actions
(open loop), a state-to-action policy that reads the internal state back from the physics
after every action (closed loop), or a searched plan that is searched again from the state read
back wherever the physics did not do what the plan expected (closed loop with replanning)."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from itertools import islice

import numpy as np

from correspond.internal_model import (
    ACTION_TIMEOUT_S,
    SETTLE_S,
    InternalModel,
    Simulator,
    primitive,
    settled,
)
from correspond.search import STAY, SearchResult
from world.controllers import ControlError
from world.episode import Episode, run_episode
from world.physics import Physics
from world.spec import SceneSpec
from world.tasks import task_named

MAX_REPLANS = 20  # searches again per run at most; beyond it the last plan runs to its end
Replan = Callable[[int, int], SearchResult]  # (internal state, observed index) -> plan from there


def task_reward(spec: SceneSpec, xy_m: np.ndarray, bin_index: np.ndarray) -> float:
    """The scene's task's reward for items at `xy_m` (N, 2) with `bin_index` (N,): minus the
    summed horizontal distance of items to their goal, 0 when every item is there (thesis
    ch. 7; `world.tasks.Task.reward`)."""
    return task_named(spec.task).reward(spec, xy_m[:, 0], bin_index)


def run_and_settle(physics: Physics, action: int, cart_x_m: np.ndarray,
                   spacing: float) -> Iterator[None]:
    """An episode script's steps for one primitive: run it (at most `ACTION_TIMEOUT_S`; a
    primitive that cannot run ends at once), then let the world settle (at most `SETTLE_S`),
    as the internal model's exploration does."""
    rate = physics.spec.physics.frame_rate_hz
    try:
        yield from islice(primitive(physics, action, cart_x_m, spacing),
                          int(ACTION_TIMEOUT_S * rate))
    except ControlError:
        pass
    for _ in range(int(SETTLE_S * rate)):
        if settled(physics):
            break
        yield


def execute_policy(
    spec: SceneSpec, model: InternalModel, actions: Sequence[int], seed: int,
    render: bool = True, as_png: bool = False,
) -> tuple[Episode, float]:
    """The pusher carries out `actions` from the scene's start; a primitive that cannot run
    from where things ended up (e.g. no item on that side) is skipped, as it would fail.
    Without `render` the episode has no frames (the reward is the same); with `as_png` it keeps
    them as PNG files only (`world.episode.run_episode`)."""
    spacing = float(model.locations_x_m[1] - model.locations_x_m[0])
    names = model.action_names

    def script(physics: Physics, rng: np.random.Generator) -> Iterator[None]:
        for a in actions:
            if not 0 <= a < len(names):
                raise ValueError(f"action {a} is outside [0, {len(names) - 1}]")
            try:
                yield from primitive(physics, int(a), model.cart_x_m, spacing)
            except ControlError:
                continue

    episode = run_episode(spec, "pusher", script, seed, render=render, as_png=as_png)
    truth = episode.truth
    return episode, task_reward(spec, truth.xy_m[-1], truth.bin_index[-1])


@dataclass(frozen=True)
class ClosedLoopRun:
    """A policy run in the physics, state by state: states[0] is the start, states[i + 1] the
    internal state read back after actions[i]; `episode` is None where it was not kept."""

    episode: Episode | None = field(repr=False)
    states: tuple[int, ...]
    actions: tuple[int, ...]
    final: tuple[int, ...]  # the discrete state (cart, places) once the world has settled


def execute_closed_loop(
    spec: SceneSpec, model: InternalModel, start: int,
    policy: Callable[[int], int | None], max_steps: int, seed: int, keep_episode: bool = True,
) -> ClosedLoopRun:
    """From `spec` (the canonical placement of internal state `start`), ask `policy` for an
    action (None is STOP), run it, let the world settle, snap the physics to the grid as the
    internal model does, and ask again from the state read back. It ends at STOP, after
    `max_steps` actions, or when the state read back is unknown to the model or already visited
    (in a deterministic model a cycle only repeats itself). `final` reads the settled world
    the same way, so it can be compared with an internal state."""
    sim = Simulator(spec, model.locations_x_m)
    spacing = float(model.locations_x_m[1] - model.locations_x_m[0])
    states, actions = [start], []

    def script(physics: Physics, rng: np.random.Generator) -> Iterator[None]:
        s = start
        for _ in range(max_steps):
            a = policy(s)
            if a is None:
                return
            actions.append(a)
            yield from run_and_settle(physics, a, model.cart_x_m, spacing)
            s = model.index.get(sim.snap(physics), -1)
            if s < 0 or s in states:
                return
            states.append(s)

    episode = run_episode(spec, "pusher", script, seed)
    truth = episode.truth
    final = sim.read(truth.xy_m[-1], truth.bin_index[-1], float(truth.agent_xy_m[-1, 0]))
    return ClosedLoopRun(episode if keep_episode else None, tuple(states), tuple(actions), final)


@dataclass(frozen=True)
class ReplanningRun:
    """A plan carried out closed loop: `actions` as executed, `states[i]` the internal state
    read back after actions[i] (-1 where the model does not hold it), `replans` how many times
    the rest was searched again, `reward` the task's reward once the world has settled."""

    episode: Episode = field(repr=False)
    actions: tuple[int, ...]
    states: tuple[int, ...]
    replans: int
    reward: float


def plan_steps(plan: SearchResult) -> list[tuple[int, int, int]]:
    """The robot's steps of `plan` as (action, internal state expected after it, observed index
    of the node it starts from); stays are dropped."""
    return [(a, t, j) for a, (_, j), (t, _) in zip(plan.actions, plan.path[:-1], plan.path[1:],
                                                   strict=True) if a != STAY]


def execute_replanning(
    spec: SceneSpec, model: InternalModel, plan: SearchResult, replan: Replan, seed: int,
    render: bool = True, max_replans: int = MAX_REPLANS, as_png: bool = False,
) -> ReplanningRun:
    """Carry out `plan` (a search from the scene's start) in the physics, closed loop: after
    each primitive the world settles (at most `SETTLE_S`) and is snapped to the grid as the
    internal model does; where the state read back is not the one the plan expected, the rest is
    searched again by `replan(state read back, observed index the action started from)` (from
    there every move the plan could have made is open, and the demonstration never runs out) and
    that plan is followed instead. A state the model does not hold cannot be searched from: the plan
    goes on as it was. A primitive that cannot run is skipped, as in open loop."""
    sim = Simulator(spec, model.locations_x_m)
    spacing = float(model.locations_x_m[1] - model.locations_x_m[0])
    actions: list[int] = []
    states: list[int] = []
    replans = 0

    def script(physics: Physics, rng: np.random.Generator) -> Iterator[None]:
        nonlocal replans
        steps = plan_steps(plan)
        while steps:
            a, expected, j = steps.pop(0)
            actions.append(a)
            yield from run_and_settle(physics, a, model.cart_x_m, spacing)
            s = model.index.get(sim.snap(physics), -1)
            states.append(s)
            if s != expected and s >= 0 and replans < max_replans:
                replans += 1
                steps = plan_steps(replan(s, j))

    episode = run_episode(spec, "pusher", script, seed, render=render, as_png=as_png)
    truth = episode.truth
    reward = task_reward(spec, truth.xy_m[-1], truth.bin_index[-1])
    return ReplanningRun(episode, tuple(actions), tuple(states), replans, reward)
