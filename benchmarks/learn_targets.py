"""Measure issue 4's learning targets; prints JSON.

    python benchmarks/learn_targets.py single [--seeds 10] [--update thesis|ranking|mmp]
    python benchmarks/learn_targets.py batch [--demos 10] [--transfer 10]
    python benchmarks/learn_targets.py sort [--seeds 10]

`single`: one clean demonstration with 2 items per layout, for the first N layouts (from seed 0)
the pusher can solve at all; reports the iteration at which exploitation first earns reward 0.
`batch`: K demonstrations learned together (thesis Fig. 7.2), then transfer to unseen layouts.
`sort`: like single, for `sort` with 2 items (with 3, the pusher can solve almost none of
the hand's sort layouts).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import torch

from correspond.config import UPDATES, InternalModelConfig, LearnConfig, default_cache_dir
from correspond.learn import learn
from correspond.run import learn_task, run_policy, solvable_layouts

CACHE = default_cache_dir()


def single(task: str, n_objects: int, n_seeds: int, update: str, iterations: int,
           rng: np.random.Generator, torch_generator: torch.Generator) -> dict:
    layouts, skipped = solvable_layouts(task, 0, n_seeds, n_objects, InternalModelConfig(), CACHE)
    rows = []
    for layout, layout_rng in zip(layouts, rng.spawn(len(layouts)), strict=True):
        start = time.perf_counter()
        config = LearnConfig(iterations=iterations, update=update, stop_after_solved=3)
        learner, history = learn([layout.as_demonstration()], config, layout_rng,
                                 torch_generator)
        first = next((r.iteration for r in history if r.current_reward == 0.0), None)
        final = run_policy(learner, layout)
        rows.append({"seed": layout.seed, "internal_states": layout.model.n_states,
                     "first_zero_iteration": first, "final_reward": round(final.reward, 4),
                     "seconds": round(time.perf_counter() - start, 1)})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    solved = sum(r["first_zero_iteration"] is not None for r in rows)
    return {"task": task, "objects": n_objects, "update": update, "layouts": rows,
            "skipped_unsolvable_seeds": [u.seed for u in skipped],
            "reached_zero": f"{solved}/{len(rows)}"}


def batch(n_demos: int, n_transfer: int, update: str, iterations: int,
          rng: np.random.Generator, torch_generator: torch.Generator) -> dict:
    start = time.perf_counter()
    outcome = learn_task("clean", 0, n_demos, 2, LearnConfig(iterations=iterations, update=update),
                         InternalModelConfig(), CACHE, rng, torch_generator,
                         n_transfer=n_transfer)
    curve = [round(r.current_reward, 4) for r in outcome.history]
    return {
        "update": update,
        "demos": [layout.seed for layout in outcome.layouts],
        "mean_reward_curve": curve,
        "final_solved_fraction": sum(e.success for e in outcome.final) / len(outcome.final),
        "transfer_solved_fraction": (
            sum(e.success for e in outcome.transfer) / len(outcome.transfer)
            if outcome.transfer else None
        ),
        "seconds": round(time.perf_counter() - start, 1),
    }


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("what", choices=("single", "batch", "sort"))
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--demos", type=int, default=10)
    p.add_argument("--transfer", type=int, default=10)
    p.add_argument("--iterations", type=int, default=100)
    p.add_argument("--update", choices=UPDATES, default="thesis")
    a = p.parse_args()
    rng, torch_generator = np.random.default_rng(0), torch.Generator().manual_seed(0)
    if a.what == "single":
        out = single("clean", 2, a.seeds, a.update, a.iterations, rng, torch_generator)
    elif a.what == "sort":
        out = single("sort", 2, a.seeds, a.update, a.iterations, rng, torch_generator)
    else:
        out = batch(a.demos, a.transfer, a.update, a.iterations, rng, torch_generator)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
