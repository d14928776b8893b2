"""The whole pipeline and the `imitate` command line.

    story = run_story(StoryConfig(), cache_dir, rng, torch_generator)   # `imitate run`
    write_story("imitate-run.rrd", story)
"""

from world.lazy import lazy_exports

_EXPORTS = {
    "StoryConfig": "story", "Story": "story", "run_story": "story", "write_story": "story",
    "main": "cli",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
