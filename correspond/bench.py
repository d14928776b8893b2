"""Speed figures for `imitate bench`: the search at the thesis's scale, one learning iteration."""

from __future__ import annotations

import time

import numpy as np
import torch

from correspond.config import InternalModelConfig, LearnConfig, default_cache_dir
from correspond.learn import Learner
from correspond.run import solvable_layouts
from correspond.search import astar

THESIS_STATES = 13_000
THESIS_ACTIONS = 14
OBSERVED_STATES = 30


def astar_seconds(quick: bool) -> float:
    """Seconds for one A* (h = 0) over a 13,000-state, 14-action model against 30 observed
    states. The graph has the thesis's size and a floor-location structure (drives change the
    cart's place, pushes move one item by one or two places), with uniform random node costs:
    a hard case, as no cheap corridor guides the search. Exploring a real model of this size
    takes tens of minutes, so the search is timed on this graph."""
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


def learn_iteration_seconds(quick: bool) -> float:
    """Seconds for one learning iteration (two searches, two executions in the physics) on a
    `clean` layout with 2 items; the first iteration, so both policies are executed."""
    torch.set_num_threads(1)
    layouts, _ = solvable_layouts(
        "clean", 1, 1, 1 if quick else 2, InternalModelConfig(n_locations=6 if quick else 10),
        default_cache_dir(),
    )
    learner = Learner([layouts[0].as_demonstration()], LearnConfig(), np.random.default_rng(0),
                      torch.Generator().manual_seed(0))
    start = time.perf_counter()
    learner.step(0)
    return time.perf_counter() - start
