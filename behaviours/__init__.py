"""Action-behaviour mapping (thesis ch. 6): SARSA maps each observed behaviour to the
pusher's actions; generic policies over many layouts form a library that guides later
searches.

    outcome = run_behaviours("clean", 0, 2, BehaviourConfig(), cache_dir, library_dir,
                             rng, torch_generator)
"""

from world.lazy import lazy_exports

_EXPORTS = {
    "BehaviourConfig": "run", "BehaviourOutcome": "run", "run_behaviours": "run",
    "BehaviourInstance": "instances", "Role": "roles", "PERFORMER": "roles", "GUIDE": "roles",
    "SarsaConfig": "sarsa", "SarsaResult": "sarsa", "Library": "library",
    "load_library": "library", "save_library": "library",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
