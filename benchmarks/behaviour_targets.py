"""Measure issue 5's behaviour targets; prints the report's headline figures as JSON.

    python benchmarks/behaviour_targets.py [--demos 20] [--unseen 10] [--seed 0] [--d-layouts 5]
        [--new 10]

Targets: behaviour_success >= 0.9 over the instances in the demonstrations (reached: the
settled items, run closed loop, read as the end state); generic policies succeed on >= 80% of
the unseen layouts (every instance there that changes the internal state:
generic_unseen_layouts counts the layouts with at least one; the entries' performers act
there); with the library (its guides leading the search), A* nodes expanded and learning
iterations until reward 0 drop >= 2x on new seeds of clean (library_speedup,
library_iteration_speedup). A new layout that learning never solves within
its 30 iterations counts what it spent there, a lower bound on its cost; `library.new_layouts`
has every layout. Read beside them: changing_* (instances whose end differs from their start),
moving_* (those whose end moves an item, the only ones a STOP cannot reach) and
generic_unseen_optimal (how often a generic policy stops in the instance's best state);
generic_unseen_judged_by says what a generic attempt is judged against;
`generic_unseen` lists every generic attempt, and `library.trained_on` counts each policy's
training instances and those among them that move an item (a policy meets few of those).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from behaviours.report import behaviours_report
from behaviours.run import BehaviourConfig, run_behaviours
from correspond.config import default_cache_dir


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--demos", type=int, default=20)
    p.add_argument("--unseen", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--d-layouts", type=int, default=5, help="layouts D is learned on")
    p.add_argument("--new", type=int, default=10, help="new layouts for the library speedup")
    a = p.parse_args()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as library:
        config = BehaviourConfig(d_layouts=min(a.d_layouts, a.demos), n_unseen=a.unseen,
                                 n_new=a.new)
        outcome = run_behaviours("clean", a.seed, a.demos, config, default_cache_dir(),
                                 Path(library), np.random.default_rng(a.seed),
                                 torch.Generator().manual_seed(a.seed))
    report = behaviours_report(outcome, time.perf_counter() - start)
    keys = ("demos", "behaviour_instances", "behaviour_success", "behaviour_optimal",
            "changing_instances", "changing_success", "moving_instances", "moving_success",
            "generic_unseen_success", "generic_unseen_judged_by", "generic_unseen_layouts",
            "generic_unseen_instance_success", "generic_unseen_optimal",
            "generic_unseen_moving_instances", "generic_unseen_moving_success", "generic_unseen",
            "library_speedup", "library_iteration_speedup", "library", "per_behaviour", "wall_s")
    print(json.dumps({k: report[k] for k in keys}, indent=2))


if __name__ == "__main__":
    main()
