"""The JSON report of the behaviours stage (`imitate behaviours --report`): its headline
figures, per behaviour, per unseen layout and per new layout."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from behaviours.evaluation import speedup_ratios
from behaviours.instances import BehaviourInstance
from behaviours.run import BehaviourOutcome
from behaviours.training import LearnedBehaviour

BEHAVIOUR_KINDS = ("moves_item", "moves_cart", "starts_at_end")
GENERIC_JUDGEMENT = (
    "observed end state, as D maps it: an unseen instance is reached when, run closed loop in "
    "the physics, the settled items (snapped to the internal model's places) read as the items "
    "of the instance's end state, the internal state D maps the observed slice after the "
    "behaviour to (its best STOP state within max_steps, reached without another item leaving "
    "its place); the cart is left out, being only the means. The policy's own STOP state in "
    "the internal model is not judged (generic_unseen_optimal says how often it is that end "
    "state)")


def fraction(flags: list[bool]) -> float | None:
    return sum(flags) / len(flags) if flags else None


def behaviour_kind(instance: BehaviourInstance) -> str:
    """What performing an instance takes: moving an item (its end has an item elsewhere than its
    start), moving only the cart, or nothing (it starts at its end: an immediate STOP reaches
    it)."""
    if instance.moves_items:
        return "moves_item"
    return "moves_cart" if instance.changes_state else "starts_at_end"


def kind_counts(learned: Sequence[LearnedBehaviour]) -> dict[str, dict[str, int]]:
    """Per kind (`BEHAVIOUR_KINDS`), how many instances there are and how many of them the
    policy reached in the physics: a headline count alone hides that most instances of a
    demonstration start where they end."""
    counts = {kind: {"count": 0, "reached": 0} for kind in BEHAVIOUR_KINDS}
    for lb in learned:
        row = counts[behaviour_kind(lb.instance)]
        row["count"] += 1
        row["reached"] += int(lb.attempt.reached)
    return counts


def kind_text(counts: dict[str, Any]) -> str:
    """The counts (`kind_counts`, or a report section holding them) as one line, e.g. `2 move
    an item (0 reached), 1 moves only the cart (1 reached), 7 start at their end (7
    reached)`."""
    words = {"moves_item": ("moves an item", "move an item"),
             "moves_cart": ("moves only the cart", "move only the cart"),
             "starts_at_end": ("starts at its end", "start at their end")}
    return ", ".join(f"{counts[k]['count']} {words[k][counts[k]['count'] != 1]} "
                     f"({counts[k]['reached']} reached)" for k in BEHAVIOUR_KINDS)


def behaviours_report(outcome: BehaviourOutcome, wall_s: float) -> dict[str, Any]:
    """The report of `imitate behaviours --report` (README)."""
    per_label: dict[str, dict[str, int]] = {}
    rows = []
    for k, lb in enumerate(outcome.learned):
        inst, att = lb.instance, lb.attempt
        model = outcome.layouts[inst.layout].model
        row = per_label.setdefault(f"{inst.label}/{inst.shape}",
                                   {"instances": 0, "reached": 0, "optimal": 0})
        row["instances"] += 1
        row["reached"] += int(att.reached)
        row["optimal"] += int(att.optimal)
        rows.append({
            "k": k, "seed": outcome.layouts[inst.layout].seed, "item": inst.item,
            "label": inst.label, "shape": inst.shape, "start_slice": inst.start_slice,
            "start_state": model.states[inst.start].tolist(),
            "end_state": model.states[inst.end].tolist(),
            "actions": [model.action_names[a] for a in att.rollout.actions],
            "stop_state": model.states[att.rollout.states[-1]].tolist(),
            "executed_actions": [model.action_names[a] for a in att.run.actions],
            "executed_states": [model.states[s].tolist() for s in att.run.states],
            "optimal": att.optimal, "reached": att.reached,
        })
    nodes_ratio, iterations_ratio = speedup_ratios(outcome.speedups)
    generic_instances = [a.reached for g in outcome.generic for a in g.attempts]
    tested = [g.success for g in outcome.generic if g.attempts]
    changing = [lb.attempt.reached for lb in outcome.learned if lb.instance.changes_state]
    moving = [lb.attempt.reached for lb in outcome.learned if lb.instance.moves_items]
    generic_moving = [a.reached for g in outcome.generic
                      for i, a in zip(g.instances, g.attempts, strict=True) if i.moves_items]
    return {
        "task": outcome.task,
        "seed": outcome.seed,
        "objects": outcome.config.n_objects,
        "demos": [layout.seed for layout in outcome.layouts],
        "behaviour_instances": len(outcome.learned),
        "behaviour_success": fraction([lb.attempt.reached for lb in outcome.learned]),
        "behaviour_optimal": fraction([lb.attempt.optimal for lb in outcome.learned]),
        "changing_instances": len(changing),
        "changing_success": fraction(changing),
        "moving_instances": len(moving),
        "moving_success": fraction(moving),
        "kinds": kind_counts(outcome.learned),
        "generic_unseen_success": fraction(tested),
        "generic_unseen_judged_by": GENERIC_JUDGEMENT,
        "generic_unseen_layouts": len(tested),
        "generic_unseen_instance_success": fraction(generic_instances),
        "generic_unseen_optimal": fraction([a.optimal for g in outcome.generic
                                            for a in g.attempts]),
        "generic_unseen_moving_instances": len(generic_moving),
        "generic_unseen_moving_success": fraction(generic_moving),
        "generic_unseen": [{"seed": g.seed, "instances": len(g.attempts),
                            "reached": sum(a.reached for a in g.attempts), "success": g.success,
                            "attempts": [{"item": i.item, "label": i.label, "shape": i.shape,
                                          "moves_items": i.moves_items, "reached": a.reached}
                                         for i, a in zip(g.instances, g.attempts, strict=True)]}
                           for g in outcome.generic],
        "library_speedup": nodes_ratio,
        "library_iteration_speedup": iterations_ratio,
        "library": {
            "entries": [f"{e.label}/{e.shape}" for e in outcome.library.entries],
            "trained_on": {f"{e.label}/{e.shape}": {
                "instances": e.n_instances,
                "moving": sum(lb.instance.moves_items for lb in outcome.learned
                              if lb.instance.key == e.key)}
                for e in outcome.library.entries},
            "new_layouts": [
                {"seed": sp.seed, "nodes_without": sp.without.nodes,
                 "nodes_with": sp.with_library.nodes,
                 "iterations_without": sp.without.iterations,
                 "iterations_with": sp.with_library.iterations,
                 "solved_without": sp.without.solved, "solved_with": sp.with_library.solved,
                 "guided_first_reward": round(sp.guided_reward, 6)}
                for sp in outcome.speedups
            ],
        },
        "per_behaviour": per_label,
        "behaviours": rows,
        "wall_s": round(wall_s, 2),
    }
