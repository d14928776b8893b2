"""Rerun logging of the correspondence stage (an observer: learning runs without it).

Paths: `correspond/internal_model/<k>` (GraphNodes + GraphEdges, subsampled when large),
`correspond/search/<k>` (the exploitation search tree per iteration, as a graph),
`correspond/mapping/<k>` (internal state -> observed index, a markdown table per iteration),
`correspond/reward/{current,new}` and `correspond/nodes_expanded` (Scalars), all on the
`iteration` timeline; `correspond/execution/<k>/image` the final pusher run's frames on `frame`.
Static copies that every timeline shows (a viewer opens on `frame`, where the `iteration` data
are out of sight): `correspond/final/rewards` (BarChart: exploitation's reward per iteration),
`correspond/final/search/<k>` and `correspond/final/mapping/<k>` (the last iteration's).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from correspond.internal_model import InternalModel
from correspond.learn import IterationRecord
from correspond.run import Execution, LearnOutcome
from correspond.search import LOGGED_TREE_NODES, STAY, SearchResult
from world.episode import png_frame
from world.record import log_agent_columns, recording_id
from world.state import action_names, state_names
from world.tasks import task_named

CONFIG_PATH = "correspond/config"
INTERNAL_MODEL_PATH = "correspond/internal_model"  # /<k>
SEARCH_PATH = "correspond/search"  # /<k>
STATE_MAPPING_PATH = "correspond/mapping"  # /<k>
REWARD_PATH = "correspond/reward"
REWARD_CURRENT_PATH = f"{REWARD_PATH}/current"
REWARD_NEW_PATH = f"{REWARD_PATH}/new"
NODES_EXPANDED_PATH = "correspond/nodes_expanded"
EXECUTION_PATH = "correspond/execution"  # /<k>/image
FINAL_PATH = "correspond/final"
FINAL_REWARDS_PATH = f"{FINAL_PATH}/rewards"
FINAL_SEARCH_PATH = f"{FINAL_PATH}/search"  # /<k>
FINAL_MAPPING_PATH = f"{FINAL_PATH}/mapping"  # /<k>
MAX_GRAPH_NODES = 400


def state_label(model: InternalModel, s: int) -> str:
    cart, *places = model.states[s].tolist()
    n = model.n_locations
    items = ",".join(f"b{p - n}" if p >= n else str(p) for p in places)
    return f"cart {cart} | {items}"


def log_internal_model(rec: rr.RecordingStream, k: int, model: InternalModel) -> None:
    """Breadth-first order is kept, so a subsample shows the part nearest the start."""
    keep = min(model.n_states, MAX_GRAPH_NODES)
    ids = [str(s) for s in range(keep)]
    rec.log(f"{INTERNAL_MODEL_PATH}/{k}",
            rr.GraphNodes(ids, labels=[state_label(model, s) for s in range(keep)]), static=True)
    edges = sorted(
        {(s, int(t)) for s in range(keep) for t in model.successors[s] if t < keep and t != s}
    )
    rec.log(f"{INTERNAL_MODEL_PATH}/{k}",
            rr.GraphEdges([(str(a), str(b)) for a, b in edges], graph_type="directed"),
            static=True)


def mapping_markdown(model: InternalModel, result: SearchResult) -> str:
    lines = ["| step | observed index | internal state | action |", "| --- | --- | --- | --- |"]
    actions = (*result.actions, None)
    for step, ((s, j), a) in enumerate(zip(result.path, actions, strict=True)):
        name = "" if a is None else ("stay" if a == STAY else model.action_names[a])
        state = state_label(model, s).replace("|", "\\|")  # a bare | would end the cell
        lines.append(f"| {step} | {j} | {state} | {name} |")
    return "\n".join(lines)


def log_reward_series(rec: rr.RecordingStream) -> None:
    """Name the two reward curves that `log_iteration` extends (static)."""
    rec.log(REWARD_CURRENT_PATH, rr.SeriesLines(names="current (exploitation)"), static=True)
    rec.log(REWARD_NEW_PATH, rr.SeriesLines(names="new (exploration)"), static=True)


def log_iteration(
    rec: rr.RecordingStream, record: IterationRecord, models: tuple[InternalModel, ...]
) -> None:
    rec.set_time("iteration", sequence=record.iteration)
    rec.log(REWARD_CURRENT_PATH, rr.Scalars(record.current_reward))
    rec.log(REWARD_NEW_PATH, rr.Scalars(record.new_reward))
    rec.log(NODES_EXPANDED_PATH, rr.Scalars(record.nodes_expanded))
    for k, (result, model) in enumerate(zip(record.current, models, strict=True)):
        for archetype in search_graph(model, result):
            rec.log(f"{SEARCH_PATH}/{k}", archetype)
        rec.log(f"{STATE_MAPPING_PATH}/{k}",
                rr.TextDocument(mapping_markdown(model, result), media_type="text/markdown"))


def search_graph(model: InternalModel, result: SearchResult) -> tuple[rr.GraphNodes,
                                                                       rr.GraphEdges]:
    """The search tree as a graph: the path's nodes first (orange), then the rest (grey), at
    most `LOGGED_TREE_NODES`."""
    nodes = list(dict.fromkeys([result.path[0]] + [c for _, c in result.tree]))
    on_path = set(result.path)
    nodes = [n for n in nodes if n in on_path] + [n for n in nodes if n not in on_path]
    nodes = nodes[:LOGGED_TREE_NODES]
    kept = set(nodes)
    return (
        rr.GraphNodes([f"{s}@{j}" for s, j in nodes],
                      labels=[f"{state_label(model, s)} @ {j}" for s, j in nodes],
                      colors=[(230, 80, 0) if n in on_path else (120, 120, 120) for n in nodes]),
        rr.GraphEdges([(f"{p[0]}@{p[1]}", f"{c[0]}@{c[1]}") for p, c in result.tree
                       if p in kept and c in kept], graph_type="directed"),
    )


def log_final(rec: rr.RecordingStream, history: Sequence[IterationRecord],
              models: tuple[InternalModel, ...]) -> None:
    """What learning ended with, static so that every timeline shows it: exploitation's reward
    per iteration as a bar chart, and the last iteration's search trees and state mappings."""
    if not history:
        return
    rec.log(FINAL_REWARDS_PATH, rr.BarChart([r.current_reward for r in history],
                                            abscissa=[r.iteration for r in history]),
            static=True)
    for k, (result, model) in enumerate(zip(history[-1].current, models, strict=True)):
        for archetype in search_graph(model, result):
            rec.log(f"{FINAL_SEARCH_PATH}/{k}", archetype, static=True)
        rec.log(f"{FINAL_MAPPING_PATH}/{k}",
                rr.TextDocument(mapping_markdown(model, result), media_type="text/markdown"),
                static=True)


def log_execution(rec: rr.RecordingStream, k: int, execution: Execution) -> None:
    episode = execution.episode
    pngs = episode.frames_png or tuple(png_frame(f) for f in episode.frames)
    for t, png in enumerate(pngs):
        rec.set_time("frame", sequence=t)
        rec.set_time("time", duration=t * episode.frame_period_s)
        rec.log(f"{EXECUTION_PATH}/{k}/image",
                rr.EncodedImage(contents=png, media_type="image/png"))
    if episode.states is not None and episode.actions is not None:
        spec, truth = episode.spec, episode.truth
        task = task_named(spec.task)
        frames = np.arange(episode.n_frames)
        indexes = [rr.TimeColumn("frame", sequence=frames),
                   rr.TimeColumn("time", duration=frames * episode.frame_period_s)]
        successes = [task.success(spec, truth.xy_m[t, :, 0], truth.bin_index[t]) for t in frames]
        log_agent_columns(rec, f"{EXECUTION_PATH}/{k}", indexes,
                          state_names(spec, "pusher"), episode.states, action_names("pusher"),
                          episode.actions, episode.rewards, np.array(successes))


def log_outcome(rec: rr.RecordingStream, outcome: LearnOutcome) -> None:
    models = tuple(layout.model for layout in outcome.layouts)
    config = {
        "learn": asdict(outcome.learner.config),
        "layouts": [
            {"seed": layout.seed, "internal_states": layout.model.n_states,
             "observed_states": layout.observed.n_slices, "scene": layout.spec.to_dict()}
            for layout in outcome.layouts
        ],
    }
    rec.log(CONFIG_PATH, rr.TextDocument(json.dumps(config, indent=2, sort_keys=True)),
            static=True)
    for k, model in enumerate(models):
        log_internal_model(rec, k, model)
    log_reward_series(rec)
    for record in outcome.history:
        log_iteration(rec, record, models)
    rec.reset_time()
    log_final(rec, outcome.history, models)
    for k, execution in enumerate(outcome.final):
        log_execution(rec, k, execution)


def reward_views() -> rrb.Tabs:
    """The reward per iteration: as a bar chart any timeline shows, and as curves of both
    policies on the `iteration` timeline."""
    return rrb.Tabs(
        rrb.BarChartView(name="reward per iteration", origin=f"/{FINAL_REWARDS_PATH}"),
        rrb.TimeSeriesView(name="rewards (iteration timeline)", origin=f"/{REWARD_PATH}"),
    )


def search_views(k: int = 0) -> rrb.Tabs:
    """Layout k's search: the last iteration's tree (any timeline), the tree per iteration (on
    `iteration`) and the internal model."""
    return rrb.Tabs(
        rrb.GraphView(name="search tree (last iteration)", origin=f"/{FINAL_SEARCH_PATH}/{k}"),
        rrb.GraphView(name="search tree (iteration timeline)", origin=f"/{SEARCH_PATH}/{k}"),
        rrb.GraphView(name="internal model", origin=f"/{INTERNAL_MODEL_PATH}/{k}"),
    )


def learn_blueprint() -> rrb.Blueprint:
    """Reward curve (Fig. 7.1 as a live plot), the search and mapping, the pusher's run."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                reward_views(),
                rrb.Spatial2DView(name="pusher execution", origin=f"/{EXECUTION_PATH}/0"),
            ),
            rrb.Vertical(
                search_views(),
                rrb.TextDocumentView(name="state mapping (last iteration)",
                                     origin=f"/{FINAL_MAPPING_PATH}/0"),
            ),
        ),
        collapse_panels=True,
    )


def learn_recording_id(task: str, seed: int, n_layouts: int) -> str:
    return recording_id("learn", task, seed, n_layouts)
