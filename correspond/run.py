"""The correspondence stage end to end: demonstrate, observe from frames, model, learn, execute.

This is what `imitate learn` runs; it holds the order of things, the algorithms live in the
modules it calls.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from correspond.config import InternalModelConfig, LearnConfig
from correspond.execute import execute_policy, execute_replanning
from correspond.internal_model import InternalModel, cached_internal_model
from correspond.learn import Demonstration, IterationRecord, Learner, learn
from correspond.search import astar, layer_min_heuristic
from observe.model import DemonstrationModel
from observe.pipeline import observe_frames
from world.demonstrator import run_demonstration
from world.episode import Episode
from world.errors import ImitateError
from world.generate import STANDARD_LAYOUT, LayoutSettings, generate_scene
from world.spec import SceneSpec
from world.tasks import task_named

TRANSFER_SEED_OFFSET = 100_000
MAX_LAYOUT_TRIES = 10


@dataclass(frozen=True)
class Layout:
    """One layout the robot learns from (or is tested on): scene, what the hand showed, what
    perception made of it, and the robot's own model of the scene."""

    seed: int
    spec: SceneSpec
    demonstration: Episode | None  # kept only where it is logged: its frames are large
    observed: DemonstrationModel
    model: InternalModel

    def as_demonstration(self) -> Demonstration:
        return Demonstration.build(self.spec, self.model, self.observed)


@dataclass(frozen=True)
class Execution:
    seed: int
    actions: tuple[int, ...]
    episode: Episode | None  # kept only where it is logged
    reward: float
    replans: int = 0  # closed loop: how often the rest of the plan was searched again

    @property
    def success(self) -> bool:
        return self.reward == 0.0


@dataclass(frozen=True)
class LearnOutcome:
    layouts: tuple[Layout, ...]
    skipped_seeds: tuple[int, ...]
    history: tuple[IterationRecord, ...]
    final: tuple[Execution, ...]
    transfer: tuple[Execution, ...]
    learner: Learner


def pusher_can_solve(spec: SceneSpec, model: InternalModel) -> bool:
    """Some state of the robot's own model has every item at its goal, as the task judges the
    places' x (a bin's centre for a bin) and bins."""
    places = model.states[:, 1:].astype(np.int64)
    bins = np.where(places >= model.n_locations, places - model.n_locations, -1)
    return bool(task_named(spec.task).success(spec, model.place_x_m(places), bins).any())


def explored_model(spec: SceneSpec, seed: int, config: InternalModelConfig, cache_dir: Path,
                   progress: Callable[[int, int], None] | None = None) -> InternalModel:
    """The pusher's internal model of the layout of `seed` (cached). Its exploration noise comes
    from the layout's own seed, like its scene and its demonstration, and not from the command's
    generator: the cache keys a model by scene and config alone, so a model must be the same
    whichever command explored it."""
    return cached_internal_model(spec, config, np.random.default_rng(seed), cache_dir, progress)


def solvable_layouts(
    task: str,
    first_seed: int,
    count: int,
    n_objects: int,
    config: InternalModelConfig,
    cache_dir: Path,
    progress: Callable[[int], None] | None = None,
    settings: LayoutSettings = STANDARD_LAYOUT,
) -> tuple[list[Layout], list[int]]:
    """`count` layouts from consecutive seeds, skipping those the pusher cannot solve at all
    (its own explored model holds no goal state: e.g. an item walled in on the wrong side).
    Each demonstration's frames are dropped once perceived."""
    layouts, skipped = [], []
    seed = first_seed
    while len(layouts) < count:
        if len(skipped) > MAX_LAYOUT_TRIES * count:
            raise ImitateError(
                f"only {len(layouts)} of {count} layouts from seed {first_seed} are solvable by "
                "the pusher; try another seed or fewer objects"
            )
        spec = generate_scene(task, seed, n_objects, for_pusher=True, settings=settings)
        model = explored_model(spec, seed, config, cache_dir)
        if pusher_can_solve(spec, model):
            episode = run_demonstration(spec, seed)
            observed = observe_frames(episode.frames, episode.camera, episode.frame_period_s).model
            layouts.append(Layout(seed, spec, None, observed, model))
            if progress is not None:
                progress(len(layouts))
        else:
            skipped.append(seed)
        seed += 1
    return layouts, skipped


def run_policy(learner: Learner, layout: Layout, keep_episode: bool = True,
               closed_loop: bool | None = None) -> Execution:
    """Exploit the current D on a layout (searched as the learner searches) and execute the
    result in the physics, open loop or (`closed_loop`, by default the config's) replanning
    from the state read back; the episode is drawn and kept only if `keep_episode`."""
    demo = layout.as_demonstration()
    cost = learner.cost_matrix(demo.features)
    heuristic = layer_min_heuristic(cost) if learner.config.layer_heuristic else None
    model = demo.model
    result = astar(model.successors, cost, model.start, heuristic=heuristic)
    if learner.config.closed_loop if closed_loop is None else closed_loop:
        run = execute_replanning(
            layout.spec, model, result,
            lambda s, j: astar(model.successors, cost, s, heuristic=heuristic, start_index=j),
            layout.seed, render=keep_episode)
        return Execution(layout.seed, run.actions, run.episode if keep_episode else None,
                         run.reward, run.replans)
    episode, reward = execute_policy(layout.spec, layout.model, result.robot_actions, layout.seed,
                                     render=keep_episode)
    return Execution(layout.seed, result.robot_actions, episode if keep_episode else None, reward)


def learn_task(
    task: str,
    seed: int,
    n_demos: int,
    n_objects: int,
    learn_config: LearnConfig,
    model_config: InternalModelConfig,
    cache_dir: Path,
    rng: np.random.Generator,
    torch_generator: torch.Generator,
    n_transfer: int = 0,
    on_layout: Callable[[int], None] | None = None,
    on_iteration: Callable[[IterationRecord], None] | None = None,
    settings: LayoutSettings = STANDARD_LAYOUT,
) -> LearnOutcome:
    """Layouts from consecutive seeds from `seed`, D learned on all of them together (its
    exploration noise from `rng`, its initial weights from `torch_generator`), each executed;
    then D on `n_transfer` unseen layouts, without training."""
    layouts, skipped = solvable_layouts(task, seed, n_demos, n_objects, model_config, cache_dir,
                                        on_layout, settings)
    demos = [layout.as_demonstration() for layout in layouts]
    learner, history = learn(demos, learn_config, rng, torch_generator, on_iteration)
    final = tuple(run_policy(learner, layout) for layout in layouts)
    transfer: tuple[Execution, ...] = ()
    if n_transfer:
        unseen, more_skipped = solvable_layouts(
            task, seed + TRANSFER_SEED_OFFSET, n_transfer, n_objects, model_config, cache_dir,
            settings=settings,
        )
        skipped += more_skipped
        transfer = tuple(run_policy(learner, layout, keep_episode=False) for layout in unseen)
    return LearnOutcome(tuple(layouts), tuple(skipped), tuple(history), final, transfer, learner)
