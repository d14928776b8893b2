"""The world: scene specs and their generator, the task registry, pymunk physics, the
demonstrator hand, rendering, ground truth and Rerun recordings.

    spec = generate_scene("clean", seed=0, n_objects=2)
    episode = run_demonstration(spec, seed=0)   # frames, camera model, ground truth
    save_episode(episode, "demo.rrd")
"""

from world.lazy import lazy_exports

_EXPORTS = {
    # scenes
    "SceneSpec": "spec", "ObjectSpec": "spec", "BinSpec": "spec", "ArenaSpec": "spec",
    "CameraConfig": "spec", "PhysicsConfig": "spec", "load_scene": "spec",
    "scene_from_dict": "spec", "generate_scene": "generate",
    # tasks
    "Task": "tasks", "TASKS": "tasks", "task_named": "tasks",
    # running an episode and its records
    "run_demonstration": "demonstrator", "run_episode": "episode", "Episode": "episode",
    "Truth": "truth", "CameraModel": "camera", "Behaviour": "vocabulary",
    "BEHAVIOURS": "vocabulary",
    # recordings and files
    "save_episode": "record", "log_episode": "record", "write_recording": "record",
    "AtomicFiles": "files", "write_atomic": "files", "write_json_atomic": "files",
    # errors
    "ImitateError": "errors", "SceneError": "errors", "CorruptFile": "errors",
    "EnvironmentFailure": "errors", "TaskFailed": "errors",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
