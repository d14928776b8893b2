"""Speed figures for `imitate bench`: the search and one learning iteration, on a synthetic graph
of the thesis's size, on a standard layout, and on a real model of the thesis's scale; and the
internal model's exploration rate in simulations per second."""

from __future__ import annotations

import time
from functools import cache

import numpy as np
import torch

from correspond.config import InternalModelConfig, LearnConfig, default_cache_dir
from correspond.internal_model import build_internal_model
from correspond.learn import Learner
from correspond.presets import PRESETS, layout_family
from correspond.run import Layout, solvable_layouts
from correspond.search import astar, layer_min_heuristic
from world.engine import Engine, EngineConfig
from world.generate import generate_scene

THESIS_STATES = 13_000
THESIS_ACTIONS = 14
OBSERVED_STATES = 30
THESIS_SEED = 0
BUILD_WORKERS = 2  # the model is built (once, then cached) in parallel; only its use is timed


def astar_seconds(quick: bool) -> float:
    """Seconds for one A* (h = 0) over a synthetic 13,000-state, 14-action graph against 30
    observed states: a floor-location structure (drives change the cart's place, pushes move
    one item by one or two places) with uniform random node costs, so no cheap corridor guides
    the search. `astar_thesis_seconds` times the search on a real model of that size."""
    rng = np.random.default_rng(0)
    n = 300 if quick else THESIS_STATES
    successors = np.empty((n, THESIS_ACTIONS), dtype=np.int64)
    states = np.arange(n)
    for a in range(THESIS_ACTIONS):
        if a < 10:
            successors[:, a] = (states // 10) * 10 + a
        else:
            step = (1, -1, 10, -10)[a - 10] * 10
            successors[:, a] = np.clip(states + step, 0, n - 1)
    cost = rng.random((n, OBSERVED_STATES))
    start = time.perf_counter()
    astar(successors, cost, 0)
    return time.perf_counter() - start


def model_simulations_per_second(quick: bool) -> float:
    """(state, action) trials per second of one internal-model build in this process, from an
    empty cache: a 3-item `clean` layout (seed 0, 10 locations, 2,038 trials; quick: 1 item,
    6 locations)."""
    n_objects, n_locations = (1, 6) if quick else (3, 10)
    spec = generate_scene("clean", THESIS_SEED, n_objects, for_pusher=True)
    start = time.perf_counter()
    model = build_internal_model(spec, InternalModelConfig(n_locations=n_locations),
                                 np.random.default_rng(THESIS_SEED),
                                 engine=Engine(EngineConfig()))
    return model.simulations / (time.perf_counter() - start)


def learn_iteration_seconds(quick: bool) -> float:
    """Seconds for one learning iteration (two searches, two executions in the physics) on a
    `clean` layout with 2 items; the first iteration, so both policies are executed."""
    layouts, _ = solvable_layouts(
        "clean", 1, 1, 1 if quick else 2, InternalModelConfig(n_locations=6 if quick else 10),
        default_cache_dir(),
    )
    return _first_iteration_seconds(layouts[0])


@cache
def thesis_layout(quick: bool) -> Layout:
    """The thesis preset's first solvable layout from `THESIS_SEED`: its demonstration seen
    from the frames, and the pusher's model of it (13,000+ states; built on `BUILD_WORKERS`
    workers the first time, then read from the cache). Quick: a one-item standard layout."""
    if quick:
        layouts, _ = solvable_layouts("clean", 1, 1, 1, InternalModelConfig(n_locations=6),
                                      default_cache_dir())
        return layouts[0]
    n_objects, config, settings = layout_family("thesis", None, None)
    with Engine(EngineConfig(workers=BUILD_WORKERS)):
        layouts, _ = solvable_layouts("clean", THESIS_SEED, 1, n_objects, config,
                                      default_cache_dir(), settings=settings)
    return layouts[0]


THESIS_LEARNING = LearnConfig(layer_heuristic=PRESETS["thesis"].layer_heuristic)


def astar_thesis_seconds(quick: bool) -> float:
    """Seconds for one A* under an untrained D over the thesis-scale model of a real layout
    against its observed demonstration, as the preset's learning runs it (led by the
    layer-minimum heuristic; D, its matrix, the heuristic's table and the model's edges are not
    timed)."""
    layout = thesis_layout(quick)
    torch.set_num_threads(1)
    demo = layout.as_demonstration()
    net = Learner([demo], THESIS_LEARNING, np.random.default_rng(0),
                  torch.Generator().manual_seed(0)).net
    cost = net.matrix(demo.features)
    heuristic = layer_min_heuristic(cost) if THESIS_LEARNING.layer_heuristic else None
    edges = demo.model.edges  # built once per model, as learning keeps it
    start = time.perf_counter()
    astar(demo.model.successors, cost, demo.model.start, heuristic=heuristic, edges=edges)
    return time.perf_counter() - start


def learn_iteration_thesis_seconds(quick: bool) -> float:
    """`learn_iteration_seconds` on the thesis-scale layout of `astar_thesis_seconds`, with the
    preset's learning config."""
    return _first_iteration_seconds(thesis_layout(quick), THESIS_LEARNING)


def _first_iteration_seconds(layout: Layout, config: LearnConfig | None = None) -> float:
    torch.set_num_threads(1)
    learner = Learner([layout.as_demonstration()], config or LearnConfig(),
                      np.random.default_rng(0), torch.Generator().manual_seed(0))
    start = time.perf_counter()
    learner.step(0)
    return time.perf_counter() - start
