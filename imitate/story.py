"""The whole pipeline on one layout, as `imitate run` tells it: demonstration, perception from
the frames, correspondence learning, the pusher's execution, behaviour mapping; and the one
recording that shows every stage with a default layout.

This module holds the order of things, the timing of each stage and the report; the algorithms
live in the stage packages it calls.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from itertools import islice
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import torch

from behaviours.instances import layout_instances
from behaviours.log import CURVES_PATH, POLICIES_PATH, ROLLOUTS_PATH, log_learned
from behaviours.report import kind_counts
from behaviours.sarsa import SarsaConfig
from behaviours.training import LearnedBehaviour, map_behaviours
from correspond.config import MAX_ITEMS, InternalModelConfig, LearnConfig
from correspond.learn import IterationRecord, Learner, learn
from correspond.log import (
    EXECUTION_PATH,
    FINAL_MAPPING_PATH,
    log_execution,
    log_final,
    log_internal_model,
    log_iteration,
    log_reward_series,
    reward_views,
    search_views,
)
from correspond.run import (
    MAX_REPEATS,
    Execution,
    Layout,
    explored_model,
    merge_repeats,
    run_policy,
    unsolvable_reason,
)
from observe.io import recorded_truth
from observe.log import camera_overlay, log_observation, observe_report
from observe.pipeline import Observation, Scores, observe_frames, score, truth_alignment
from observe.records import PERCEPTION
from observe.stage_log import BEHAVIOURS_PATH as OBSERVED_BEHAVIOURS_PATH
from observe.stage_log import FLUENTS_PATH, MODEL_PATH
from world.demonstrator import repeated_demonstrations, run_demonstration
from world.errors import ImitateError
from world.fields import Rule, Rules, check_fields
from world.files import AtomicFiles
from world.generate import generate_scene
from world.record import BEHAVIOURS_PATH, log_episode, recording_id, write_recording
from world.tasks import TASKS
from world.visuals import VISUALS, with_visuals

RUN_CONFIG_PATH = "run/config"


class UnsolvableLayout(ImitateError):
    """The pusher's own model of the layout holds no goal state: no policy can succeed."""


@dataclass(frozen=True)
class StoryConfig:
    task: str = "clean"
    seed: int = 0
    n_objects: int = 2
    visuals: str = "clean"
    perception: str = "auto"
    learn: LearnConfig = field(default_factory=lambda: LearnConfig(iterations=30,
                                                                   stop_after_solved=3))
    model: InternalModelConfig = field(default_factory=InternalModelConfig)
    sarsa: SarsaConfig = field(default_factory=lambda: SarsaConfig(episodes=2000))
    repeats: int = 1  # demonstrations of the layout, synchronised (correspond.run.DemoConfig)

    FIELDS: ClassVar[Rules] = {
        "task": Rule(choices=TASKS),
        "seed": Rule(0),
        "n_objects": Rule(1, MAX_ITEMS),
        "visuals": Rule(choices=VISUALS),
        "perception": Rule(choices=PERCEPTION),
        "learn": Rule(),
        "model": Rule(),
        "sarsa": Rule(),
        "repeats": Rule(1, MAX_REPEATS),
    }

    def validate(self) -> StoryConfig:
        check_fields(self)
        self.learn.validate()
        self.model.validate()
        self.sarsa.validate()
        return self


@dataclass(frozen=True)
class BehaviourStage:
    """The behaviours stage on the one layout: a SARSA policy per observed behaviour, executed
    in the physics. `layouts` is what `behaviours.log.log_learned` reads."""

    layouts: tuple[Layout, ...]
    learned: tuple[LearnedBehaviour, ...]


@dataclass(frozen=True)
class Story:
    config: StoryConfig
    layout: Layout
    observation: Observation
    scores: Scores
    history: tuple[IterationRecord, ...]
    learner: Learner = field(repr=False)
    execution: Execution
    behaviours: BehaviourStage
    stage_seconds: dict[str, float]

    @property
    def success(self) -> bool:
        return self.execution.success


@dataclass(frozen=True)
class Progress:
    """Observers of the long stages (all optional): frames simulated, internal states explored
    (done, queued), each learning iteration, each behaviour instance learned (done, total)."""

    on_frame: Callable[[int], None] | None = None
    on_explore: Callable[[int, int], None] | None = None
    on_iteration: Callable[[IterationRecord], None] | None = None
    on_behaviour: Callable[[int, int], None] | None = None
    on_stage: Callable[[str], None] | None = None


def run_story(config: StoryConfig, cache_dir: Path, rng: np.random.Generator,
              torch_generator: torch.Generator, progress: Progress | None = None) -> Story:
    """The five stages in order, timed, learning and behaviours each drawing from their own
    child of `rng` (D's initial weights from `torch_generator`); raises `UnsolvableLayout` if
    the pusher's own model of the scene holds no goal state (no policy could succeed: another
    seed is needed)."""
    config.validate()
    p = progress or Progress()
    say = p.on_stage or (lambda name: None)
    seconds: dict[str, float] = {}
    start = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal start
        now = time.perf_counter()
        seconds[name] = now - start
        start = now

    say("demonstrate")
    spec = with_visuals(generate_scene(config.task, config.seed, config.n_objects,
                                       for_pusher=True), config.visuals)
    episode = run_demonstration(spec, config.seed, progress=p.on_frame)
    lap("demonstrate")
    say("observe")
    obs = observe_frames(episode.frames, episode.camera, episode.frame_period_s,
                         config.perception)
    truth = recorded_truth(episode)
    scores = score(obs, truth.xy_px, truth.labels)
    repeats = [obs.model] + [
        observe_frames(e.frames, e.camera, e.frame_period_s, config.perception).model
        for e in islice(repeated_demonstrations(spec, config.seed, config.repeats, episode), 1,
                        None)]
    observed, dtw_costs = merge_repeats(repeats, spec)
    lap("observe")
    say("model")
    model = explored_model(spec, config.seed, config.model, cache_dir, p.on_explore)
    layout = Layout(config.seed, spec, episode, observed, model, dtw_costs)
    why = unsolvable_reason(spec, model)
    if why is not None:
        raise UnsolvableLayout(f"seed {config.seed}: {why}, so no policy can succeed on this "
                               f"{config.task} layout; try another --seed")
    lap("model")
    say("learn")
    learn_rng, behaviours_rng = rng.spawn(2)
    learner, history = learn([layout.as_demonstration()], config.learn, learn_rng,
                             torch_generator, p.on_iteration)
    lap("learn")
    say("execute")
    execution = run_policy(learner, layout)
    lap("execute")
    say("behaviours")
    learned = map_behaviours((layout,), layout_instances((layout,), learner, config.sarsa),
                             config.sarsa, behaviours_rng, p.on_behaviour)
    behaviours = BehaviourStage((layout,), learned)
    lap("behaviours")
    return Story(config, layout, obs, scores, tuple(history), learner, execution, behaviours,
                 seconds)


def story_report(story: Story, record_s: float, out: Path, wall_s: float) -> dict[str, Any]:
    """The report of `imitate run --report` (README): each stage's key results and seconds,
    `record_s` the recording's."""
    layout, ex = story.layout, story.execution
    learned = story.behaviours.learned
    history = story.history
    return {
        "task": story.config.task,
        "seed": story.config.seed,
        "objects": story.config.n_objects,
        "demonstration": {"frames": layout.demonstration.n_frames,
                          "success": layout.demonstration.success},
        "observe": observe_report(story.observation, story.scores),
        "repeats": story.config.repeats,
        "dtw_costs": [None if c is None else round(c, 6) for c in layout.dtw_costs],
        "internal_states": layout.model.n_states,
        "iterations": len(history),
        "rewards": [round(r.current_reward, 6) for r in history],
        "first_zero_iteration": next(
            (r.iteration for r in history if r.current_reward == 0.0), None),
        "execution": {"actions": [layout.model.action_names[a] for a in ex.actions],
                      "frames": ex.episode.n_frames, "reward": round(ex.reward, 6) + 0.0,
                      "closed_loop": story.config.learn.closed_loop, "replans": ex.replans},
        "behaviours": {"instances": len(learned),
                       "reached": sum(lb.attempt.reached for lb in learned),
                       **kind_counts(learned),
                       "optimal": sum(lb.attempt.optimal for lb in learned),
                       "labels": [f"{lb.instance.label}/{lb.instance.shape}" for lb in learned]},
        "final_reward": round(ex.reward, 6) + 0.0,
        "success": story.success,
        "stage_seconds": {**{k: round(v, 3) for k, v in story.stage_seconds.items()},
                          "record": round(record_s, 3)},
        "wall_s": round(wall_s, 2),
        "out": str(out),
    }


def story_config_dict(story: Story) -> dict:
    c = story.config
    extra = {} if c.repeats == 1 else {"repeats": c.repeats}
    return {"task": c.task, "seed": c.seed, "objects": c.n_objects, "learn": asdict(c.learn),
            "model": asdict(c.model), "sarsa": asdict(c.sarsa),
            "scene": story.layout.spec.to_dict(), **extra}


def log_story(rec: rr.RecordingStream, story: Story) -> None:
    """Every stage at its docs/design.md paths: the demonstration's frames and truth, perception,
    the internal model, each learning iteration, the pusher's execution, the behaviours."""
    layout = story.layout
    rec.log(RUN_CONFIG_PATH, rr.TextDocument(json.dumps(story_config_dict(story), indent=2,
                                                     sort_keys=True)), static=True)
    log_episode(layout.demonstration, rec)
    truth = recorded_truth(layout.demonstration)
    log_observation(rec, story.observation, story.scores,
                    truth_alignment(story.observation, truth.xy_px))
    rec.reset_time()
    log_internal_model(rec, 0, layout.model)
    log_reward_series(rec)
    for record in story.history:
        log_iteration(rec, record, (layout.model,))
    rec.reset_time()
    log_final(rec, story.history, (layout.model,))
    log_execution(rec, 0, story.execution)
    rec.reset_time()
    for k, lb in enumerate(story.behaviours.learned):
        log_learned(rec, story.behaviours.layouts, k, lb)


def story_blueprint(track_ids: tuple[int, ...]) -> rrb.Blueprint:
    """Left: the camera frame with tracks over the fluent plots. Middle: the behaviour logs and
    the demonstration table. Right: the reward curve, the search tree, the pusher's execution
    and the behaviour policies."""

    def fluents(axis: str) -> list[str]:
        return [f"/{FLUENTS_PATH}/{tid}/{axis}" for tid in track_ids]

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                camera_overlay("demonstration: camera + tracks", with_truth=False),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="fluent x (m)", origin="/", contents=fluents("x")),
                    rrb.TimeSeriesView(name="fluent y (m)", origin="/", contents=fluents("y")),
                ),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                rrb.Tabs(
                    rrb.TextLogView(name="perceived behaviours",
                                    origin=f"/{OBSERVED_BEHAVIOURS_PATH}"),
                    rrb.TextLogView(name="truth behaviours", origin=f"/{BEHAVIOURS_PATH}"),
                ),
                rrb.Tabs(
                    rrb.TextDocumentView(name="demonstration model", origin=f"/{MODEL_PATH}"),
                    rrb.TextDocumentView(name="state mapping (last iteration)",
                                         origin=f"/{FINAL_MAPPING_PATH}/0"),
                    rrb.TextDocumentView(name="perception scores", origin="/observe/scores"),
                    rrb.TextDocumentView(name="run config", origin=f"/{RUN_CONFIG_PATH}"),
                ),
            ),
            rrb.Vertical(
                reward_views(),
                search_views(),
                rrb.Tabs(
                    rrb.Spatial2DView(name="pusher execution",
                                      origin=f"/{EXECUTION_PATH}/0"),
                    rrb.TimeSeriesView(name="SARSA returns", origin=f"/{CURVES_PATH}"),
                    rrb.Spatial2DView(name="behaviour rollout 0",
                                      origin=f"/{ROLLOUTS_PATH}/0"),
                    rrb.TextDocumentView(name="behaviour policy 0",
                                         origin=f"/{POLICIES_PATH}/0"),
                ),
            ),
            column_shares=[3, 2, 3],
        ),
        collapse_panels=True,
    )


def story_recording_id(config: StoryConfig) -> str:
    extra = (() if config.visuals == "clean" else (config.visuals,)) + (
        () if config.perception == "auto" else (config.perception,))
    return recording_id("run", config.task, config.seed, config.n_objects, *extra)


def write_story(path: Path, story: Story, files: AtomicFiles | None = None) -> Path:
    c = story.config
    return write_recording(path, story_recording_id(c), f"run {c.task} seed {c.seed}",
                           story_blueprint(story.observation.tracks.track_ids),
                           lambda rec: log_story(rec, story), files)
