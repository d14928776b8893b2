"""Cross-task transfer (the thesis's next step): is a distance D learned on `clean` any good
for `throw` and `sort`, without retraining? Prints JSON (progress lines on stderr).

    python benchmarks/transfer.py [--targets throw sort] [--train 5] [--test 10] \\
        [--iterations 30] [--test-seed 1000] [--json OUT.json]

D is learned (at most --iterations, stopping after 3 solved in a row) on the first --train
layouts from seed 0 that the pusher can solve, all together, once on `clean` and once on each
target task. Each D is then used, without training, on the first --test solvable layouts of
each target task from --test-seed (none of them trained on): A* under D maps the target's own
perceived demonstration onto the pusher's internal model, and the policy runs in the physics.
A layout counts as solved at reward 0. Every D starts from the same seeded weights.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import torch

from correspond.config import InternalModelConfig, LearnConfig, default_cache_dir
from correspond.learn import learn
from correspond.run import run_policy, solvable_layouts
from world.files import write_json_atomic

N_OBJECTS = 2
SOURCE = "clean"


def trained(task: str, n: int, iterations: int, config: InternalModelConfig) -> tuple:
    """D learned on the first `n` solvable layouts of `task`, and how learning went."""
    start = time.perf_counter()
    layouts, _ = solvable_layouts(task, 0, n, N_OBJECTS, config, default_cache_dir())
    learner, history = learn([layout.as_demonstration() for layout in layouts],
                             LearnConfig(iterations=iterations, stop_after_solved=3),
                             np.random.default_rng(0), torch.Generator().manual_seed(0))
    info = {"task": task, "layouts": [layout.seed for layout in layouts],
            "iterations": len(history),
            "final_train_reward": round(history[-1].current_reward, 4),
            "seconds": round(time.perf_counter() - start, 1)}
    print(json.dumps({"trained": info}), file=sys.stderr, flush=True)
    return learner, info


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--targets", nargs="+", default=["throw", "sort"])
    p.add_argument("--train", type=int, default=5)
    p.add_argument("--test", type=int, default=10)
    p.add_argument("--iterations", type=int, default=30)
    p.add_argument("--test-seed", type=int, default=1000)
    p.add_argument("--json", default=None, help="also write the result to this file")
    a = p.parse_args()
    config = InternalModelConfig()
    sources = {SOURCE: trained(SOURCE, a.train, a.iterations, config)}
    for task in a.targets:
        sources.setdefault(task, trained(task, a.train, a.iterations, config))
    results = []
    for task in a.targets:
        tests, skipped = solvable_layouts(task, a.test_seed, a.test, N_OBJECTS, config,
                                          default_cache_dir())
        for source in dict.fromkeys((SOURCE, task)):
            learner = sources[source][0]
            runs = [run_policy(learner, layout, keep_episode=False) for layout in tests]
            row = {"target": task, "d_learned_on": source,
                   "solved": sum(r.success for r in runs), "layouts": len(runs),
                   "success_rate": sum(r.success for r in runs) / len(runs),
                   "mean_reward": round(float(np.mean([r.reward for r in runs])), 4),
                   "seeds": [r.seed for r in runs],
                   "rewards": [round(r.reward, 4) + 0.0 for r in runs],
                   "skipped_unsolvable_seeds": [u.seed for u in skipped]}
            results.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    out = {"objects": N_OBJECTS, "train_layouts": a.train, "iterations": a.iterations,
           "trained": {k: v[1] for k, v in sources.items()}, "results": results}
    if a.json:
        write_json_atomic(a.json, out)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
