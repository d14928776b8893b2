"""Tabular SARSA with a STOP action over the pusher's internal MDP (thesis Algorithm 6.1).

A `Problem` holds one or more instances of a behaviour: an internal MDP (`successors`), a start
state and the reward of stopping in each state (minus D against the behaviour's end observed
slice). Every other action costs `step_cost`. Q is indexed by a code of the state: the state
itself for one behaviour in one layout, or a layout-independent code for a generic policy
trained over several layouts (`behaviours.library`); `to_action` maps the policy's action to the
instance's own action. An episode picks an instance (uniformly, seeded), starts at its start
state and ends at STOP; at `max_steps` STOP is forced, so every episode is rewarded. Q starts at
`q_init` (default 0, above every return since all rewards are <= 0, so the greedy choice tries
untried actions; None starts it below every return). From below, the first action tried in a
row stays above the others, and a row met a few dozen times may keep it with its STOP never
tried; `untried_first` makes the training choice take an untried action of the row, while it
has one, before it goes epsilon-greedy. Q(terminal, .) = 0. Epsilon decays
linearly from `epsilon` to `epsilon_final` over the episodes. By default the update is Expected
SARSA (van Seijen et al., 2009): the target averages Q(x', .) over the epsilon-greedy policy
instead of taking the sampled a''s value. It is still on-policy, with the same fixed point, and
far less noisy: with sampled targets the values of the few actions that lead to a better stop
stay dragged down by early exploration while STOP's value is exact (docs/results.md).
The greedy rollout stops where it would revisit a state: in a deterministic MDP a cycle only
adds step costs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from world.errors import ImitateError
from world.fields import Rule, Rules, check_fields

MISSED_END = -1.0  # what a performer's stop away from its end's items pays (behaviours.roles)


@dataclass(frozen=True)
class SarsaConfig:
    episodes: int = 10000
    alpha: float = 0.5
    gamma: float = 1.0
    epsilon: float = 0.3
    epsilon_final: float = 0.02
    step_cost: float = 0.01
    max_steps: int = 12
    q_init: float | None = 0.0  # None: pessimistic (below every return)
    expected: bool = True  # Expected SARSA target; False: the sampled next action's Q
    untried_first: bool = False  # train: an action a row never took before epsilon-greedy

    FIELDS: ClassVar[Rules] = {
        "episodes": Rule(1, 1_000_000),
        "alpha": Rule(0.0, 1.0, open_lo=True),
        "gamma": Rule(0.0, 1.0),
        "epsilon": Rule(0.0, 1.0),
        "epsilon_final": Rule(0.0, 1.0),
        "step_cost": Rule(0.0, 1.0),
        "max_steps": Rule(1, 1000),
        "q_init": Rule(-1000.0, 1000.0),
        "expected": Rule(),
        "untried_first": Rule(),
    }

    def validate(self) -> SarsaConfig:
        check_fields(self)
        if not self.epsilon_final <= self.epsilon:
            raise ImitateError(
                f"epsilon={self.epsilon}, epsilon_final={self.epsilon_final}: need "
                "0 <= epsilon_final <= epsilon <= 1"
            )
        if self.step_cost * self.max_steps >= -MISSED_END:
            raise ImitateError(
                f"step_cost={self.step_cost} x max_steps={self.max_steps} = "
                f"{self.step_cost * self.max_steps:g} must stay below -MISSED_END = {-MISSED_END:g}"
                ", or stopping short of a behaviour's end pays more than reaching it; lower "
                "step_cost or max_steps"
            )
        return self


@dataclass(frozen=True)
class Instance:
    """One behaviour occurrence: the MDP it happens in, where it starts, what stopping pays.
    `starts`, if given, are the states training episodes start from (exploring starts, so a
    generic policy also knows what to do away from the demonstrated start)."""

    successors: np.ndarray  # (S, A) int, the internal model's most likely next states
    start: int
    stop_reward: np.ndarray  # (S,) float, minus D(s, end observed slice)
    starts: np.ndarray | None = None  # (K,) int


Encode = Callable[[int, int], int]  # (instance, internal state) -> Q row
ToAction = Callable[[int, int, int], int]  # (instance, internal state, policy action) -> action


@dataclass(frozen=True)
class Problem:
    instances: tuple[Instance, ...]
    n_codes: int
    n_actions: int  # the policy's actions, STOP excluded (STOP is index n_actions)
    encode: Encode
    to_action: ToAction

    @property
    def stop(self) -> int:
        return self.n_actions


def concrete_problem(instance: Instance) -> Problem:
    """One behaviour in one layout: Q over the internal states and actions themselves."""
    n_states, n_actions = instance.successors.shape
    return Problem((instance,), n_states, n_actions, lambda i, s: s, lambda i, s, a: a)


@dataclass(frozen=True)
class SarsaResult:
    q: np.ndarray  # (n_codes, n_actions + 1); the last column is STOP
    visits: np.ndarray  # (n_codes, n_actions + 1) int, updates of each entry
    returns: np.ndarray  # (episodes,) the return of each training episode: the learning curve
    stop_rewards: np.ndarray  # (episodes,) the reward earned at each episode's STOP


def _choose(q_row: np.ndarray, untried: np.ndarray | None, epsilon: float,
            rng: np.random.Generator) -> int:
    """An action of `untried` (the row's actions never updated) at random if there is one,
    else epsilon-greedy; ties among the best actions are broken at random."""
    if untried is not None and len(untried):
        return int(untried[rng.integers(len(untried))])
    if rng.random() < epsilon:
        return int(rng.integers(len(q_row)))
    best = np.flatnonzero(q_row == q_row.max())
    return int(best[0] if len(best) == 1 else best[rng.integers(len(best))])


def sarsa(problem: Problem, config: SarsaConfig, rng: np.random.Generator) -> SarsaResult:
    """Learn Q by on-policy TD(0): Q(x, a) += alpha [r + gamma E_a' Q(x', a') - Q(x, a)], the
    expectation over the epsilon-greedy policy (`config.expected`) or the sampled a'."""
    config.validate()
    if not problem.instances:
        raise ImitateError("SARSA needs at least one behaviour instance")
    if config.q_init is None:
        worst = min(float(inst.stop_reward.min()) for inst in problem.instances)
        q0 = worst - config.step_cost * (config.max_steps + 1)
    else:
        q0 = config.q_init
    q = np.full((problem.n_codes, problem.n_actions + 1), q0)
    visits = np.zeros(q.shape, dtype=np.int64)

    def untried(x: int) -> np.ndarray | None:
        return np.flatnonzero(visits[x] == 0) if config.untried_first else None

    stop = problem.stop
    returns = np.empty(config.episodes)
    stop_rewards = np.empty(config.episodes)
    for episode in range(config.episodes):
        i = int(rng.integers(len(problem.instances))) if len(problem.instances) > 1 else 0
        inst = problem.instances[i]
        eps = config.epsilon + (config.epsilon_final - config.epsilon) * episode / config.episodes
        s = inst.start if inst.starts is None else int(inst.starts[rng.integers(len(inst.starts))])
        x = problem.encode(i, s)
        a = _choose(q[x], untried(x), eps, rng)
        total = 0.0
        for t in range(config.max_steps + 1):
            if a == stop or t == config.max_steps:
                a = stop
                r = float(inst.stop_reward[s])
                q[x, stop] += config.alpha * (r - q[x, stop])
                visits[x, stop] += 1
                total += r
                stop_rewards[episode] = r
                break
            s2 = int(inst.successors[s, problem.to_action(i, s, a)])
            r = -config.step_cost
            x2 = problem.encode(i, s2)
            a2 = _choose(q[x2], untried(x2), eps, rng)
            row = q[x2]
            ahead = eps * row.mean() + (1.0 - eps) * row.max() if config.expected else row[a2]
            q[x, a] += config.alpha * (r + config.gamma * ahead - q[x, a])
            visits[x, a] += 1
            total += r
            s, x, a = s2, x2, a2
        returns[episode] = total
    return SarsaResult(q, visits, returns, stop_rewards)


class QValues(Protocol):
    """What a greedy policy reads: a SARSA result, or a library's table learned from one."""

    @property
    def q(self) -> np.ndarray: ...  # (n_codes, n_actions + 1); the last column is STOP

    @property
    def visits(self) -> np.ndarray: ...  # (n_codes, n_actions + 1) int


@dataclass(frozen=True)
class Rollout:
    """The greedy policy followed from an instance's start until STOP."""

    states: tuple[int, ...]  # visited internal states, start first, the STOP state last
    actions: tuple[int, ...]  # the instance's own actions taken (STOP excluded)
    stop_reward: float


def greedy_action(q_row: np.ndarray, visits_row: np.ndarray) -> int:
    """The best action among those tried in training (first best on ties, so it is
    reproducible); STOP (the last index) in a state never met in training."""
    if not visits_row.any():
        return len(q_row) - 1
    return int(np.argmax(np.where(visits_row > 0, q_row, -np.inf)))


def greedy_policy(problem: Problem, result: QValues,
                  instance: int = 0) -> Callable[[int], int | None]:
    """The greedy policy in the instance's own terms: internal state -> its action, or None for
    STOP."""

    def policy(s: int) -> int | None:
        x = problem.encode(instance, s)
        a = greedy_action(result.q[x], result.visits[x])
        return None if a == problem.stop else problem.to_action(instance, s, a)

    return policy


def greedy_rollout(
    problem: Problem, result: QValues, instance: int, max_steps: int,
    start: int | None = None,
) -> Rollout:
    """Follow the greedy policy in the model from the instance's start until STOP or
    max_steps."""
    inst = problem.instances[instance]
    policy = greedy_policy(problem, result, instance)
    s = inst.start if start is None else start
    states, actions = [s], []
    for _ in range(max_steps):
        action = policy(s)
        if action is None:
            break
        nxt = int(inst.successors[s, action])
        if nxt in states:
            break
        s = nxt
        states.append(s)
        actions.append(action)
    return Rollout(tuple(states), tuple(actions), float(inst.stop_reward[s]))
