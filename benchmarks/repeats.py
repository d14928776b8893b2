"""Does learning from R synchronised demonstrations of a layout beat learning from one, when
the camera is noisy? Prints JSON (one line per run on stderr as it goes).

    python benchmarks/repeats.py [--task clean] [--seeds 10] [--repeats 1 3] \\
        [--noise 8] [--impulse 0.005] [--iterations 30] [--json OUT.json]

For each of the first N layouts (from seed 0, 2 items) the pusher can solve at all, and each R:
R demonstrations by the hand (`world.demonstrator.repeated_demonstrations`), each perceived
from its noisy frames, synchronised by DTW (`observe.model.synchronise`), then D learned from
that one model (at most --iterations, stopping after 3 solved in a row) and executed. D's
initial weights and exploration noise come from the layout's seed, the same for every R, so
only the demonstration differs. A layout whose perception loses an item in every repeat cannot
be matched to the scene and counts as a failure (`error`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import torch

from correspond.config import InternalModelConfig, LearnConfig, default_cache_dir
from correspond.learn import Demonstration, learn
from correspond.run import (
    DemoConfig,
    Layout,
    explored_model,
    observe_layout,
    pusher_can_solve,
    run_policy,
)
from world.errors import ImitateError
from world.files import write_json_atomic
from world.generate import generate_scene

N_OBJECTS = 2


def layouts(task: str, n: int, config: InternalModelConfig) -> list[tuple[int, object, object]]:
    """(seed, spec, internal model) of the first `n` layouts the pusher can solve."""
    out, seed = [], 0
    while len(out) < n:
        spec = generate_scene(task, seed, N_OBJECTS, for_pusher=True)
        model = explored_model(spec, seed, config, default_cache_dir())
        if pusher_can_solve(spec, model):
            out.append((seed, spec, model))
        seed += 1
    return out


def one_run(seed: int, spec, model, demo: DemoConfig, iterations: int) -> dict:
    start = time.perf_counter()
    row: dict = {"seed": seed, "repeats": demo.repeats}
    try:
        observed, costs = observe_layout(spec, seed, demo)
        layout = Layout(seed, spec, None, observed, model, costs)
        learner, history = learn(
            [Demonstration.build(spec, model, observed)],
            LearnConfig(iterations=iterations, stop_after_solved=3),
            np.random.default_rng(seed), torch.Generator().manual_seed(seed))
    except ImitateError as exc:
        row.update(success=False, first_zero_iteration=None, final_reward=None,
                   error=str(exc))
    else:
        final = run_policy(learner, layout, keep_episode=False)
        row.update(success=final.success,
                   first_zero_iteration=next((r.iteration for r in history
                                              if r.current_reward == 0.0), None),
                   final_reward=round(final.reward, 4), observed_states=observed.n_slices,
                   dtw_costs=[None if c is None else round(c, 3) for c in costs])
    row["seconds"] = round(time.perf_counter() - start, 1)
    return row


def summary(rows: list[dict]) -> dict:
    zero = [r["first_zero_iteration"] for r in rows if r["first_zero_iteration"] is not None]
    return {"runs": len(rows), "success_rate": sum(r["success"] for r in rows) / len(rows),
            "reached_zero": len(zero),
            "mean_iterations_to_zero": round(float(np.mean(zero)), 2) if zero else None,
            "errors": sum("error" in r for r in rows)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="clean")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--repeats", type=int, nargs="+", default=[1, 3])
    p.add_argument("--noise", type=float, default=8.0)
    p.add_argument("--impulse", type=float, default=0.005)
    p.add_argument("--iterations", type=int, default=30)
    p.add_argument("--json", default=None, help="also write the result to this file")
    a = p.parse_args()
    config = InternalModelConfig()
    rows: dict[int, list[dict]] = {r: [] for r in a.repeats}
    for seed, spec, model in layouts(a.task, a.seeds, config):
        for r in a.repeats:
            demo = DemoConfig(repeats=r, noise_sigma=a.noise, impulse_fraction=a.impulse)
            rows[r].append(one_run(seed, spec, model, demo, a.iterations))
            print(json.dumps(rows[r][-1]), file=sys.stderr, flush=True)
    result = {"task": a.task, "objects": N_OBJECTS, "noise_sigma": a.noise,
              "impulse_fraction": a.impulse, "iterations": a.iterations,
              "summary": {str(r): summary(rows[r]) for r in a.repeats},
              "runs": {str(r): rows[r] for r in a.repeats}}
    if a.json:
        write_json_atomic(a.json, result)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
