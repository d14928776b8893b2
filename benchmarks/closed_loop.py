"""Open- against closed-loop execution of the learned policy (issue 18 item 4); prints JSON.

    python benchmarks/closed_loop.py [--seeds 10] [--noise 8] [--iterations 30] [--task clean]

For each of the first N layouts (from seed 0) the pusher can solve at all: the hand's
demonstration filmed with camera noise of sigma `--noise`, perceived from its frames (`auto`
perception), D learned as `imitate run` learns it (at most `--iterations`, stopping after 3
solved in a row), then the same D's plan executed twice in the physics: open loop, and closed
loop (`correspond.execute.execute_replanning`). The internal model is explored on the noiseless
scene: camera noise does not touch the physics, and the model cache keys by scene.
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
from correspond.run import Layout, explored_model, pusher_can_solve, run_policy
from observe.pipeline import observe_frames
from world.demonstrator import run_demonstration
from world.generate import generate_scene

CACHE = default_cache_dir()


def noisy_layouts(task: str, n_seeds: int, n_objects: int, noise: float,
                  config: InternalModelConfig) -> tuple[list[Layout], list[int]]:
    """The first `n_seeds` solvable layouts from seed 0, each perceived from noisy frames."""
    layouts, skipped, seed = [], [], 0
    while len(layouts) < n_seeds:
        spec = generate_scene(task, seed, n_objects, for_pusher=True)
        model = explored_model(spec, seed, config, CACHE)
        if pusher_can_solve(spec, model):
            episode = run_demonstration(spec.with_camera(noise_sigma=noise), seed)
            observed = observe_frames(episode.frames, episode.camera, episode.frame_period_s,
                                      "auto").model
            layouts.append(Layout(seed, spec, None, observed, model))
        else:
            skipped.append(seed)
        seed += 1
    return layouts, skipped


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--task", default="clean")
    p.add_argument("--objects", type=int, default=2)
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--noise", type=float, default=8.0)
    p.add_argument("--iterations", type=int, default=30)
    a = p.parse_args()
    layouts, skipped = noisy_layouts(a.task, a.seeds, a.objects, a.noise, InternalModelConfig())
    rng = np.random.default_rng(0)
    rows = []
    for layout, layout_rng in zip(layouts, rng.spawn(len(layouts)), strict=True):
        start = time.perf_counter()
        config = LearnConfig(iterations=a.iterations, stop_after_solved=3)
        learner, history = learn([layout.as_demonstration()], config, layout_rng,
                                 torch.Generator().manual_seed(layout.seed))
        open_loop = run_policy(learner, layout, keep_episode=False, closed_loop=False)
        closed = run_policy(learner, layout, keep_episode=False, closed_loop=True)
        rows.append({
            "seed": layout.seed, "observed_states": layout.observed.n_slices,
            "iterations": len(history),
            "open_reward": round(open_loop.reward, 4) + 0.0,
            "open_actions": len(open_loop.actions),
            "closed_reward": round(closed.reward, 4) + 0.0,
            "closed_actions": len(closed.actions), "replans": closed.replans,
            "seconds": round(time.perf_counter() - start, 1),
        })
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    out = {
        "task": a.task, "objects": a.objects, "noise_sigma": a.noise,
        "iterations": a.iterations, "skipped_unsolvable_seeds": skipped, "layouts": rows,
        "open_success": sum(r["open_reward"] == 0.0 for r in rows) / len(rows),
        "closed_success": sum(r["closed_reward"] == 0.0 for r in rows) / len(rows),
        "open_mean_reward": round(float(np.mean([r["open_reward"] for r in rows])), 4),
        "closed_mean_reward": round(float(np.mean([r["closed_reward"] for r in rows])), 4),
        "replanned_layouts": sum(r["replans"] > 0 for r in rows),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
