"""The JSON report of the correspondence stage (`imitate learn --report`): the layouts, every
learning iteration, the final and the transfer executions."""

from __future__ import annotations

from typing import Any

from correspond.run import LearnOutcome


def learn_report(outcome: LearnOutcome, task: str, seed: int, wall_s: float) -> dict[str, Any]:
    """The report of `imitate learn --report` (README); `seed` is the first layout's seed."""
    models = [layout.model for layout in outcome.layouts]
    report: dict[str, Any] = {
        "task": task,
        "seed": seed,
        "objects": len(outcome.layouts[0].spec.objects),
        "update": outcome.learner.config.update,
        "demos": [layout.seed for layout in outcome.layouts],
        "skipped_unsolvable_seeds": list(outcome.skipped_seeds),
        "skipped_unsolvable": [{"seed": u.seed, "why": u.why} for u in outcome.skipped],
        "internal_states": [m.n_states for m in models],
        "actions": len(models[0].action_names),
        "observed_states": [layout.observed.n_slices for layout in outcome.layouts],
        "repeats": len(outcome.layouts[0].dtw_costs),
        "dtw_costs": [[None if c is None else round(c, 6) for c in layout.dtw_costs]
                      for layout in outcome.layouts],
        "iterations": [
            {
                "iteration": r.iteration,
                "current_reward": round(r.current_reward, 6),
                "new_reward": round(r.new_reward, 6),
                "nodes_expanded": r.nodes_expanded,
            }
            for r in outcome.history
        ],
        "final_reward": round(sum(e.reward for e in outcome.final) / len(outcome.final), 6),
        "final_rewards": [round(e.reward, 6) for e in outcome.final],
        "closed_loop": outcome.learner.config.closed_loop,
        "final_replans": [e.replans for e in outcome.final],
        "success": all(e.success for e in outcome.final),
        "solved_fraction": sum(e.success for e in outcome.final) / len(outcome.final),
        "first_zero_iteration": next(
            (r.iteration for r in outcome.history if r.current_reward == 0.0), None
        ),
        "wall_s": round(wall_s, 2),
    }
    if outcome.transfer:
        report["transfer"] = {
            "seeds": [e.seed for e in outcome.transfer],
            "rewards": [round(e.reward, 6) for e in outcome.transfer],
            "solved_fraction": sum(e.success for e in outcome.transfer) / len(outcome.transfer),
        }
    return report
