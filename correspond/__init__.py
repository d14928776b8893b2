"""Correspondence (thesis ch. 5): the pusher's internal model explored in the physics, the
distance D between its states and the observed ones, A* over state pairs and learning D from
rewards.

    outcome = learn_task("clean", 0, 1, 2, LearnConfig(), InternalModelConfig(),
                         default_cache_dir(), rng, torch_generator)
    outcome.final[0].reward   # 0 when the pusher put every item at its goal

The learning loop itself is `correspond.learn.learn` (not a package name here: the module
`correspond.learn` holds that name).
"""

from world.lazy import lazy_exports

_EXPORTS = {
    "InternalModelConfig": "config", "LearnConfig": "config", "default_cache_dir": "config",
    "InternalModel": "internal_model", "build_internal_model": "internal_model",
    "cached_internal_model": "internal_model", "Demonstration": "learn",
    "IterationRecord": "learn", "Learner": "learn", "Layout": "run",
    "Execution": "run", "LearnOutcome": "run", "explored_model": "run", "learn_task": "run",
    "run_policy": "run", "solvable_layouts": "run",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
