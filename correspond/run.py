"""The correspondence stage end to end: demonstrate, observe from frames, model, learn, execute.

This is what `imitate learn` runs; it holds the order of things, the algorithms live in the
modules it calls.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch

from correspond.config import InternalModelConfig, LearnConfig
from correspond.execute import execute_policy, execute_replanning
from correspond.internal_model import InternalModel, cached_internal_model
from correspond.learn import Demonstration, IterationRecord, Learner, learn
from correspond.search import astar, layer_min_heuristic
from observe.model import DemonstrationModel, synchronise
from observe.pipeline import observe_stream
from world.demonstrator import repeated_streams
from world.episode import Episode
from world.errors import ImitateError
from world.fields import Rule, Rules, check_fields
from world.generate import STANDARD_LAYOUT, LayoutSettings, generate_scene
from world.spec import SceneSpec
from world.tasks import task_named

TRANSFER_SEED_OFFSET = 100_000
MAX_LAYOUT_TRIES = 10
MAX_REPEATS = 10


@dataclass(frozen=True)
class DemoConfig:
    """How each layout is demonstrated and seen: `repeats` demonstrations by the hand (the
    first with the layout's seed, the others with their own, in the same item order), each
    perceived from its frames and synchronised by DTW into one model
    (`observe.model.synchronise`); camera noise on their frames (the robot's own model and
    execution are not seen through the camera)."""

    repeats: int = 1
    noise_sigma: float = 0.0
    impulse_fraction: float = 0.0

    FIELDS: ClassVar[Rules] = {
        "repeats": Rule(1, MAX_REPEATS, doc="demonstrations of each layout, synchronised"),
        "noise_sigma": Rule(0.0, 64.0, "grey levels", doc="camera Gaussian noise sigma"),
        "impulse_fraction": Rule(0.0, 0.1, doc="camera impulse noise fraction"),
    }

    def validate(self) -> DemoConfig:
        check_fields(self)
        return self


DEFAULT_DEMO = DemoConfig()


def seen_spec(spec: SceneSpec, demo: DemoConfig) -> SceneSpec:
    """The layout as the camera shows its demonstrations: with `demo`'s camera noise."""
    demo.validate()
    if demo.noise_sigma or demo.impulse_fraction:
        return spec.with_camera(noise_sigma=demo.noise_sigma,
                                impulse_fraction=demo.impulse_fraction)
    return spec


def merge_repeats(models: Sequence[DemonstrationModel], spec: SceneSpec | None = None
                  ) -> tuple[DemonstrationModel, tuple[float | None, ...]]:
    """Perceived repeats of one layout -> one model (`observe.model.synchronise`) and each
    repeat's DTW cost against the reference repeat. Only repeats that show the same items (by
    colour and shape) are synchronised: those most repeats agree on among the repeats that
    show every item of `spec` (the robot knows its own scene's items, as `match_items` does),
    else among all. A repeat left out (noise made perception lose, add or misread an item in
    it) has cost None."""
    if len(models) == 1:
        return models[0], (0.0,)
    looks = [tuple(sorted(n.rsplit("_", 1)[0] for n in m.object_names)) for m in models]
    candidates = list(range(len(models)))
    if spec is not None:
        wanted = Counter(f"{o.colour}_{o.shape}" for o in spec.objects)
        showing = [r for r in candidates
                   if not wanted - Counter(looks[r])]  # every item of the scene seen
        candidates = showing or candidates
    common = max((looks[r] for r in candidates),
                 key=lambda look: sum(looks[r] == look for r in candidates))
    kept = [r for r in candidates if looks[r] == common]
    costs: list[float | None] = [None] * len(models)
    if len(kept) == 1:
        costs[kept[0]] = 0.0
        return models[kept[0]], tuple(costs)
    synced = synchronise([models[r] for r in kept])
    for r, c in zip(kept, synced.reference_costs, strict=True):
        costs[r] = c
    return synced.model, tuple(costs)


def observe_layout(spec: SceneSpec, seed: int, demo: DemoConfig = DEFAULT_DEMO
                   ) -> tuple[DemonstrationModel, tuple[float | None, ...]]:
    """`demo.repeats` demonstrations of the layout, each perceived frame by frame as it is drawn
    (no frame kept), merged (`merge_repeats`)."""
    models = [observe_stream((f.image for f in stream), stream.camera,
                             stream.spec.physics.frame_period_s).model
              for stream in repeated_streams(seen_spec(spec, demo), seed, demo.repeats)]
    return merge_repeats(models, spec)


@dataclass(frozen=True)
class Layout:
    """One layout the robot learns from (or is tested on): scene, what the hand showed, what
    perception made of it, and the robot's own model of the scene."""

    seed: int
    spec: SceneSpec
    demonstration: Episode | None  # kept only where it is logged: its frames are large
    observed: DemonstrationModel
    model: InternalModel
    dtw_costs: tuple[float | None, ...] = (0.0,)  # per repeat, against the reference repeat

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
class Unsolvable:
    """A layout the pusher's body cannot solve, and why (`unsolvable_reason`)."""

    seed: int
    why: str


@dataclass(frozen=True)
class LearnOutcome:
    layouts: tuple[Layout, ...]
    skipped: tuple[Unsolvable, ...]
    history: tuple[IterationRecord, ...]
    final: tuple[Execution, ...]
    transfer: tuple[Execution, ...]
    learner: Learner

    @property
    def skipped_seeds(self) -> tuple[int, ...]:
        return tuple(u.seed for u in self.skipped)


def pusher_can_solve(spec: SceneSpec, model: InternalModel) -> bool:
    """Some state of the robot's own model has every item at its goal, as the task judges the
    places' x (a bin's centre for a bin) and bins."""
    places = model.states[:, 1:].astype(np.int64)
    bins = np.where(places >= model.n_locations, places - model.n_locations, -1)
    return bool(task_named(spec.task).success(spec, model.place_x_m(places), bins).any())


def unsolvable_reason(spec: SceneSpec, model: InternalModel) -> str | None:
    """None if some state of the pusher's own model has every item at its goal; else why not,
    in one line: the task's reason (`Task.pusher_blocker`, e.g. an item whose goal bin lies
    behind another bin), or what the model shows."""
    if pusher_can_solve(spec, model):
        return None
    return task_named(spec.task).pusher_blocker(spec) or (
        f"the pusher's own model of it ({model.n_states} states explored) holds no state with "
        "every item at its goal")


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
    demo: DemoConfig = DEFAULT_DEMO,
) -> tuple[list[Layout], list[Unsolvable]]:
    """`count` layouts from consecutive seeds, skipping those the pusher cannot solve at all
    (its own explored model holds no goal state: e.g. an item walled in on the wrong side;
    each skipped one with why), each demonstrated and seen as `demo` says. Each
    demonstration's frames are dropped once perceived."""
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
        why = unsolvable_reason(spec, model)
        if why is None:
            observed, costs = observe_layout(spec, seed, demo)
            layouts.append(Layout(seed, spec, None, observed, model, costs))
            if progress is not None:
                progress(len(layouts))
        else:
            skipped.append(Unsolvable(seed, why))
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
    result = astar(model.successors, cost, model.start, heuristic=heuristic, edges=model.edges)
    if learner.config.closed_loop if closed_loop is None else closed_loop:
        run = execute_replanning(
            layout.spec, model, result,
            lambda s, j: astar(model.successors, cost, s, heuristic=heuristic, start_index=j,
                               edges=model.edges),
            layout.seed, render=keep_episode, as_png=keep_episode)
        return Execution(layout.seed, run.actions, run.episode if keep_episode else None,
                         run.reward, run.replans)
    episode, reward = execute_policy(layout.spec, layout.model, result.robot_actions, layout.seed,
                                     render=keep_episode, as_png=keep_episode)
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
    demo: DemoConfig = DEFAULT_DEMO,
) -> LearnOutcome:
    """Layouts from consecutive seeds from `seed` (each demonstrated as `demo` says), D learned
    on all of them together (its exploration noise from `rng`, its initial weights from
    `torch_generator`), each executed; then D on `n_transfer` unseen layouts, without
    training."""
    layouts, skipped = solvable_layouts(task, seed, n_demos, n_objects, model_config, cache_dir,
                                        on_layout, settings, demo)
    demos = [layout.as_demonstration() for layout in layouts]
    learner, history = learn(demos, learn_config, rng, torch_generator, on_iteration)
    final = tuple(run_policy(learner, layout) for layout in layouts)
    transfer: tuple[Execution, ...] = ()
    if n_transfer:
        unseen, more_skipped = solvable_layouts(
            task, seed + TRANSFER_SEED_OFFSET, n_transfer, n_objects, model_config, cache_dir,
            settings=settings, demo=demo,
        )
        skipped += more_skipped
        transfer = tuple(run_policy(learner, layout, keep_episode=False) for layout in unseen)
    return LearnOutcome(tuple(layouts), tuple(skipped), tuple(history), final, transfer, learner)
