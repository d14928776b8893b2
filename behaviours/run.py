"""The behaviours stage end to end (thesis ch. 6): what `imitate behaviours` runs.

1. Layouts of a task (demonstration, perception, internal model) and one learned D.
2. Behaviour instances: for object k, every change of its state between slices j and j + 1
   (label = the behaviour it leaves slice j with). The start internal state is the A* state
   mapping under D at slice j (the last path node at j); stopping in s pays -D(s, j + 1). The
   end internal state is the best STOP state: max over s within `max_steps` of the start of
   -D(s, j + 1) - step_cost * steps.
3. SARSA per instance; its greedy policy runs in the physics from the start state placed in
   pymunk, and succeeds if every item ends where the end state has it (in the same bin, or on
   the floor within half a location spacing of its place).
4. Generic policies per (label, shape) trained over the demonstration layouts, tested on unseen
   layouts; they form the library.
5. Library speedup on a new layout: imitating its demonstration by chaining the library's
   policies over its observed behaviours, against learning D from scratch.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from behaviours.library import (
    GenericInstance,
    Library,
    LibraryEntry,
    generic_problem,
    load_library,
    relative_encoding,
    save_library,
)
from behaviours.sarsa import (
    Instance,
    Rollout,
    SarsaConfig,
    SarsaResult,
    concrete_problem,
    greedy_rollout,
    sarsa,
)
from correspond.config import InternalModelConfig, LearnConfig
from correspond.execute import execute_policy
from correspond.features import match_items
from correspond.internal_model import InternalModel, Simulator
from correspond.learn import Learner, learn
from correspond.run import Layout, solvable_layouts
from correspond.search import astar
from world.episode import Episode
from world.errors import ImitateError
from world.vocabulary import Behaviour

UNSEEN_SEED_OFFSET = 200_000
NEW_SEED_OFFSET = 300_000


@dataclass(frozen=True)
class BehaviourConfig:
    n_objects: int = 2
    n_locations: int = 10
    d_layouts: int = 2  # layouts D is learned on (the first ones)
    d_iterations: int = 30
    n_unseen: int = 10
    sarsa: SarsaConfig = field(default_factory=SarsaConfig)
    generic_episodes: int = 20000

    def validate(self) -> BehaviourConfig:
        if not 1 <= self.n_objects <= 3:
            raise ImitateError(f"n_objects={self.n_objects} is outside [1, 3]")
        if not 1 <= self.d_layouts <= 10:
            raise ImitateError(f"d_layouts={self.d_layouts} is outside [1, 10]")
        if not 0 <= self.n_unseen <= 100:
            raise ImitateError(f"n_unseen={self.n_unseen} is outside [0, 100]")
        InternalModelConfig(n_locations=self.n_locations).validate()
        self.sarsa.validate()
        return self


@dataclass(frozen=True)
class BehaviourInstance:
    layout: int  # index into the layouts
    item: int  # spec order
    shape: str
    label: str
    start_slice: int
    start: int  # internal state
    end: int  # the best STOP state
    stop_reward: np.ndarray = field(repr=False)  # (S,) -D(s, start_slice + 1)


@dataclass(frozen=True)
class Attempt:
    """A policy for one instance executed in the physics."""

    rollout: Rollout
    episode: Episode = field(repr=False)
    reached: bool
    optimal: bool  # the policy stopped in the best STOP state


def mapped_states(model: InternalModel, cost: np.ndarray) -> np.ndarray:
    """(J,) the internal state the A* mapping holds when the demonstration leaves slice j."""
    path = astar(model.successors, cost, model.start).path
    mapping = np.empty(cost.shape[1], dtype=np.int64)
    for s, j in path:
        mapping[j] = s
    return mapping


def best_stop(successors: np.ndarray, start: int, stop_reward: np.ndarray,
              config: SarsaConfig) -> int:
    """The state maximising stop_reward - step_cost * depth within max_steps (BFS)."""
    depth = {start: 0}
    queue = deque([start])
    while queue:
        s = queue.popleft()
        if depth[s] == config.max_steps:
            continue
        for t in successors[s].tolist():
            if t not in depth:
                depth[t] = depth[s] + 1
                queue.append(t)
    return max(depth, key=lambda s: (stop_reward[s] - config.step_cost * depth[s], -depth[s]))


def behaviour_instances(k: int, layout: Layout, cost: np.ndarray,
                        config: SarsaConfig) -> list[BehaviourInstance]:
    observed, model = layout.observed, layout.model
    mapping = mapped_states(model, cost)
    track_of = match_items(layout.spec, observed)
    out = []
    for item, track in enumerate(track_of):
        for j in range(observed.n_slices - 1):
            code = int(observed.behaviour[j, track])
            if observed.state_index[j + 1, track] == observed.state_index[j, track] or code < 0:
                continue
            stop_reward = -cost[:, j + 1]
            start = int(mapping[j])
            out.append(BehaviourInstance(
                layout=k, item=item, shape=layout.spec.objects[item].shape,
                label=Behaviour(code).name, start_slice=j, start=start,
                end=best_stop(model.successors, start, stop_reward, config),
                stop_reward=stop_reward,
            ))
    return out


def items_match(model: InternalModel, state: int, xy_m: np.ndarray, bins: np.ndarray) -> bool:
    """Every item where the internal state has it: same bin, or on the floor within half a
    location spacing of its place."""
    n = model.n_locations
    half = 0.5 * float(model.locations_x_m[1] - model.locations_x_m[0])
    for i, place in enumerate(model.states[state, 1:].tolist()):
        if place >= n:
            if int(bins[i]) != place - n:
                return False
        elif int(bins[i]) >= 0 or abs(float(xy_m[i, 0]) - model.locations_x_m[place]) > half:
            return False
    return True


class Executor:
    """Runs action sequences in the physics from a placed internal state; physics is
    deterministic, so each (layout, start, actions) runs once."""

    def __init__(self, layouts: list[Layout]):
        self.layouts = layouts
        self._done: dict[tuple[int, int, tuple[int, ...]], Episode] = {}

    def run(self, k: int, start: int, actions: tuple[int, ...]) -> Episode:
        key = (k, start, actions)
        if key not in self._done:
            layout = self.layouts[k]
            model = layout.model
            placed = Simulator(layout.spec, model.locations_x_m).scene_at(
                tuple(model.states[start].tolist()), np.zeros(model.states.shape[1]))
            self._done[key] = execute_policy(placed, model, actions, layout.seed)[0]
        return self._done[key]

    def attempt(self, inst: BehaviourInstance, rollout: Rollout) -> Attempt:
        episode = self.run(inst.layout, inst.start, rollout.actions)
        model = self.layouts[inst.layout].model
        reached = items_match(model, inst.end, episode.truth.xy_m[-1], episode.truth.bin_index[-1])
        return Attempt(rollout, episode, reached, rollout.states[-1] == inst.end)


@dataclass(frozen=True)
class LearnedBehaviour:
    instance: BehaviourInstance
    result: SarsaResult = field(repr=False)
    attempt: Attempt


@dataclass(frozen=True)
class GenericTest:
    seed: int
    instances: tuple[BehaviourInstance, ...]
    attempts: tuple[Attempt, ...]

    @property
    def success(self) -> bool:
        return bool(self.attempts) and all(a.reached for a in self.attempts)


@dataclass(frozen=True)
class Speedup:
    seed: int
    nodes_without: int
    iterations_without: int | None
    nodes_with: int
    iterations_with: int | None
    library_reward: float
    library_actions: tuple[int, ...]

    @property
    def ratio(self) -> float | None:
        if self.iterations_without is None or self.iterations_with is None:
            return None
        return self.nodes_without / max(1, self.nodes_with)


@dataclass(frozen=True)
class BehaviourOutcome:
    task: str
    seed: int
    config: BehaviourConfig
    layouts: tuple[Layout, ...]
    learned: tuple[LearnedBehaviour, ...]
    library: Library
    generic: tuple[GenericTest, ...]
    speedup: Speedup


def learn_distance(layouts: list[Layout], config: BehaviourConfig, seed: int) -> Learner:
    learner, _ = learn([layout.as_demonstration() for layout in layouts],
                       LearnConfig(iterations=config.d_iterations, stop_after_solved=3),
                       np.random.default_rng(seed), torch.Generator().manual_seed(seed))
    return learner


def generic_instances(layouts: list[Layout], instances: list[BehaviourInstance]):
    """Each instance with its layout's relative encoding (cached per layout and item)."""
    cache: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    out = []
    for inst in instances:
        layout = layouts[inst.layout]
        key = (inst.layout, inst.item)
        if key not in cache:
            cache[key] = relative_encoding(layout.spec, layout.model, inst.item)
        codes, actions = cache[key]
        out.append(GenericInstance(
            Instance(layout.model.successors, inst.start, inst.stop_reward), codes, actions))
    return out


def train_library(layouts: list[Layout], instances: list[BehaviourInstance],
                  config: BehaviourConfig, rng: np.random.Generator) -> Library:
    entries = []
    for key in sorted({(i.label, i.shape) for i in instances}):
        group = [i for i in instances if (i.label, i.shape) == key]
        problem = generic_problem(generic_instances(layouts, group))
        generic_config = SarsaConfig(**{**config.sarsa.__dict__,
                                        "episodes": config.generic_episodes})
        result = sarsa(problem, generic_config, rng)
        seeds = tuple(sorted({layouts[i.layout].seed for i in group}))
        entries.append(LibraryEntry(key[0], key[1], result.q, result.visits, len(group), seeds))
    return Library(tuple(entries))


def test_generic(layouts: list[Layout], instances: list[BehaviourInstance], library: Library,
                 config: BehaviourConfig) -> tuple[GenericTest, ...]:
    executor = Executor(layouts)
    tests = []
    for k, layout in enumerate(layouts):
        mine = [i for i in instances if i.layout == k and library.get(i.label, i.shape)]
        attempts = []
        for inst, g in zip(mine, generic_instances(layouts, mine), strict=True):
            entry = library.get(inst.label, inst.shape)
            rollout = greedy_rollout(generic_problem([g]), entry.as_result(), 0,
                                     config.sarsa.max_steps)
            attempts.append(executor.attempt(inst, rollout))
        tests.append(GenericTest(layout.seed, tuple(mine), tuple(attempts)))
    return tuple(tests)


def library_policy(layout: Layout, library: Library, max_steps: int) -> tuple[tuple[int, ...], int]:
    """Imitate a demonstration by chaining the library's policies over its observed behaviours,
    in slice order, from the model's start: (actions, states visited = policy expansions)."""
    observed, model = layout.observed, layout.model
    track_of = match_items(layout.spec, observed)
    segments = []
    for item, track in enumerate(track_of):
        for j in range(observed.n_slices - 1):
            code = int(observed.behaviour[j, track])
            if code >= 0 and observed.state_index[j + 1, track] != observed.state_index[j, track]:
                segments.append((j, item, Behaviour(code).name))
    s, actions, expanded = model.start, [], 0
    for _, item, label in sorted(segments):
        entry = library.get(label, layout.spec.objects[item].shape)
        if entry is None:
            continue
        codes, table = relative_encoding(layout.spec, model, item)
        g = GenericInstance(Instance(model.successors, s, np.zeros(model.n_states)), codes, table)
        rollout = greedy_rollout(generic_problem([g]), entry.as_result(), 0, max_steps)
        expanded += len(rollout.states)
        actions += rollout.actions
        s = rollout.states[-1]
    return tuple(actions), expanded


def measure_speedup(layout: Layout, library: Library, config: BehaviourConfig) -> Speedup:
    """Nodes expanded and iterations until the executed policy earns reward 0: learning D from
    scratch (A* with h = 0, both searches per iteration) against the library's policy first,
    falling back to learning if it does not earn 0."""
    _, history = learn([layout.as_demonstration()],
                             LearnConfig(iterations=config.d_iterations, stop_after_solved=1),
                             np.random.default_rng(layout.seed),
                             torch.Generator().manual_seed(layout.seed))
    first = next((r.iteration for r in history if r.current_reward == 0.0), None)
    upto = history if first is None else history[: first + 1]
    nodes_without = sum(r.nodes_expanded for r in upto)
    iterations_without = None if first is None else first + 1
    actions, expanded = library_policy(layout, library, config.sarsa.max_steps)
    reward = execute_policy(layout.spec, layout.model, actions, layout.seed)[1]
    if reward == 0.0:
        nodes_with, iterations_with = expanded, 1
    else:
        nodes_with = expanded + nodes_without
        iterations_with = None if first is None else 1 + iterations_without
    return Speedup(layout.seed, nodes_without, iterations_without, nodes_with, iterations_with,
                   reward, actions)


def run_behaviours(
    task: str, seed: int, n_demos: int, config: BehaviourConfig, cache_dir: Path,
    library_dir: Path, progress: Callable[[str], None] | None = None,
) -> BehaviourOutcome:
    config.validate()
    say = progress or (lambda text: None)
    model_config = InternalModelConfig(n_locations=config.n_locations)
    say("demonstrate, observe, explore")
    layouts, _ = solvable_layouts(task, seed, n_demos, config.n_objects, model_config, cache_dir)
    say("learn D")
    learner = learn_distance(layouts[: config.d_layouts], config, seed)
    rng = np.random.default_rng(seed)

    def instances_of(some: list[Layout]) -> list[BehaviourInstance]:
        out = []
        for k, layout in enumerate(some):
            cost = learner.net.matrix(layout.as_demonstration().features)
            out += behaviour_instances(k, layout, cost, config.sarsa)
        return out

    instances = instances_of(layouts)
    say(f"SARSA on {len(instances)} behaviour instances")
    executor = Executor(layouts)
    learned = []
    for inst in instances:
        problem = concrete_problem(
            Instance(layouts[inst.layout].model.successors, inst.start, inst.stop_reward))
        result = sarsa(problem, config.sarsa, rng)
        rollout = greedy_rollout(problem, result, 0, config.sarsa.max_steps)
        learned.append(LearnedBehaviour(inst, result, executor.attempt(inst, rollout)))
    say("generic policies")
    saved = save_library(train_library(layouts, instances, config, rng), library_dir)
    library = load_library(saved.parent)
    generic: tuple[GenericTest, ...] = ()
    if config.n_unseen:
        unseen, _ = solvable_layouts(task, seed + UNSEEN_SEED_OFFSET, config.n_unseen,
                                     config.n_objects, model_config, cache_dir)
        generic = test_generic(unseen, instances_of(unseen), library, config)
    say("library speedup")
    new, _ = solvable_layouts(task, seed + NEW_SEED_OFFSET, 1, config.n_objects, model_config,
                              cache_dir)
    speedup = measure_speedup(new[0], library, config)
    return BehaviourOutcome(task, seed, config, tuple(layouts), tuple(learned), library,
                            generic, speedup)
