"""The distance updates and the ablations of D side by side (issue 18 items 2 and 3); prints a
markdown table and writes nothing else (JSON rows on stderr as they come).

    python benchmarks/update_ablations.py [--seeds 10] [--iterations 30] [--variants ...]

For each of the first N `clean` layouts with 2 items (from seed 0) the pusher can solve at all,
each variant learns D from the one demonstration as `imitate run` does (at most `--iterations`,
stopping after 3 solved in a row; the same initial weights and exploration stream per layout
for every variant) and executes the result open loop:

- `thesis`, `ranking`, `mmp`: the three updates (`LearnConfig.update`);
- `no-differences`: `thesis` with D given both feature vectors only, not the per-item
  differences (`LearnConfig.difference_features=False`);
- `random`: the seeded initial D, never updated (`update="none"`);
- `hand`: the summed |x_int - x_obs| over the items, nothing learned (`distance="hand"`).
A fixed D searches the same plan every iteration, so the two fixed variants run one iteration:
they solve a layout at iteration 0 or never.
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

VARIANTS = {
    "thesis": {"update": "thesis"},
    "ranking": {"update": "ranking"},
    "mmp": {"update": "mmp"},
    "no-differences": {"update": "thesis", "difference_features": False},
    "random": {"update": "none"},
    "hand": {"update": "none", "distance": "hand"},
}


def summary(name: str, rows: list[dict]) -> dict:
    firsts = [r["first_zero_iteration"] for r in rows if r["first_zero_iteration"] is not None]
    return {
        "variant": name,
        "success": sum(r["final_reward"] == 0.0 for r in rows) / len(rows),
        "reached_zero": f"{len(firsts)}/{len(rows)}",
        "mean_iterations_to_zero": round(float(np.mean(firsts)), 2) if firsts else None,
        "mean_final_reward": round(float(np.mean([r["final_reward"] for r in rows])), 4),
        "seconds": round(sum(r["seconds"] for r in rows), 1),
    }


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--iterations", type=int, default=30)
    p.add_argument("--variants", nargs="+", choices=tuple(VARIANTS), default=tuple(VARIANTS))
    a = p.parse_args()
    torch.set_num_threads(1)
    layouts, skipped = solvable_layouts("clean", 0, a.seeds, 2, InternalModelConfig(),
                                        default_cache_dir())
    results = []
    for name in a.variants:
        fields = VARIANTS[name]
        iterations = 1 if fields["update"] == "none" else a.iterations
        config = LearnConfig(iterations=iterations, stop_after_solved=3, **fields).validate()
        rows = []
        for layout in layouts:
            start = time.perf_counter()
            learner, history = learn([layout.as_demonstration()], config,
                                     np.random.default_rng(layout.seed),
                                     torch.Generator().manual_seed(layout.seed))
            final = run_policy(learner, layout, keep_episode=False)
            rows.append({
                "variant": name, "seed": layout.seed, "iterations": len(history),
                "first_zero_iteration": next(
                    (r.iteration for r in history if r.current_reward == 0.0), None),
                "final_reward": round(final.reward, 4) + 0.0,
                "seconds": round(time.perf_counter() - start, 1),
            })
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
        results.append(summary(name, rows))
        print(json.dumps(results[-1]), file=sys.stderr, flush=True)
    print(f"clean, 2 items, seeds {[lo.seed for lo in layouts]} (unsolvable, skipped: "
          f"{skipped}), at most {a.iterations} iterations\n")
    print("| variant | success | reached reward 0 | mean iterations to reward 0 | "
          "mean final reward | seconds |")
    print("| --- | --- | --- | --- | --- | --- |")
    for r in results:
        print(f"| {r['variant']} | {r['success']:.0%} | {r['reached_zero']} | "
              f"{r['mean_iterations_to_zero']} | {r['mean_final_reward']} | {r['seconds']} |")


if __name__ == "__main__":
    main()
