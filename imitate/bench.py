"""Speed benchmarks for `imitate bench`. Each entry of `BENCHMARKS` maps a key to a function
`(quick: bool) -> float`; a later stage adds its figure with one line there.

Each library runs single-threaded (`single_thread()` pins OpenCV to one thread; a benchmark
that uses torch also calls `torch.set_num_threads(1)`), so the figures are per core, but for
the keys whose docstring says otherwise: `generate_fps` (2 workers) and
`perception_learned_fps` (the network in a helper process too).
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable

import cv2
import numpy as np

from world.demonstrator import demonstration_script, run_demonstration
from world.generate import generate_scene
from world.physics import Physics
from world.render import Renderer

BENCH_TASK = "clean"
BENCH_OBJECTS = 10
BENCH_SEED = 0
QUICK_FRAMES = 90


def single_thread() -> None:
    cv2.setNumThreads(1)


def sim_render_fps(quick: bool) -> float:
    """Frames/s of the scripted demonstrator's physics steps plus RGB rendering at the default
    resolution, 10 objects; no masks, no truth bookkeeping. Best of 3 runs (1 when quick)."""
    single_thread()
    spec = generate_scene(BENCH_TASK, BENCH_SEED, BENCH_OBJECTS)
    max_frames = QUICK_FRAMES if quick else 10**6
    best = 0.0
    for _ in range(1 if quick else 3):
        physics = Physics(spec, "hand")
        renderer = Renderer(spec)
        script_rng = np.random.default_rng(BENCH_SEED).spawn(2)[0]
        steps = demonstration_script(physics, script_rng)
        frames = 0
        start = time.perf_counter()
        for _ in steps:
            physics.step_frame()
            renderer.render(physics, with_mask=False)
            frames += 1
            if frames >= max_frames:
                break
        best = max(best, frames / (time.perf_counter() - start))
    return best


def sim_render_truth_fps(quick: bool) -> float:
    """Frames/s of a full demonstration episode: physics, frames, masks and ground truth."""
    single_thread()
    spec = generate_scene(BENCH_TASK, BENCH_SEED, 1 if quick else BENCH_OBJECTS)
    start = time.perf_counter()
    episode = run_demonstration(spec, BENCH_SEED)
    return episode.n_frames / (time.perf_counter() - start)


ENV_STEPS = 3000
PUSHT_STEPS = 300


def env_steps_per_second(quick: bool) -> float | None:
    """Steps/s of `imitate/Pusher-v0` as `gym.make` builds it (Gymnasium's wrappers included):
    continuous actions, pixel observations (400x250 px), `clean` with 2 items, a seeded random
    speed every step, resets included. Best of 3 runs (1 when quick); None without gymnasium."""
    try:
        import gymnasium as gym

        import imitate.envs  # noqa: F401  (registers the ids)
    except ImportError:
        return None
    single_thread()
    env = gym.make("imitate/Pusher-v0", obs_type="pixels", action_type="continuous",
                   objects=2)
    return _best_rate(env, ENV_STEPS // 10 if quick else ENV_STEPS, 1 if quick else 3)


def env_steps_per_second_gym_pusht(quick: bool) -> float | None:
    """The same figure for gym-pusht's pixel environment (`gym_pusht/PushT-v0`,
    obs_type='pixels', 96x96 px), the peer the environment is compared with; None when
    gym-pusht is not importable. gym-pusht 0.1.8 is written for pymunk 6: while it runs,
    pymunk 7's `Space` gets the one call it lacks (`add_collision_handler`, mapped onto
    `on_collision`), so its physics, reward and rendering run as written."""
    try:
        import gym_pusht  # noqa: F401  (registers its id)
        import gymnasium as gym
        import pymunk
    except ImportError:
        return None
    single_thread()
    had = hasattr(pymunk.Space, "add_collision_handler")
    if not had:
        pymunk.Space.add_collision_handler = _add_collision_handler
    try:
        env = gym.make("gym_pusht/PushT-v0", obs_type="pixels")
        return _best_rate(env, PUSHT_STEPS // 10 if quick else PUSHT_STEPS, 1 if quick else 3)
    finally:
        if not had:
            del pymunk.Space.add_collision_handler


class _PymunkSixHandler:
    """pymunk 6's collision handler object, as far as gym-pusht uses it: setting `post_solve`
    registers the callback with pymunk 7's `Space.on_collision`."""

    def __init__(self, space, a: int, b: int):
        self._space, self._a, self._b = space, a, b

    def __setattr__(self, name: str, value) -> None:
        if name == "post_solve":
            self._space.on_collision(self._a, self._b, post_solve=value)
        object.__setattr__(self, name, value)


def _add_collision_handler(space, a: int, b: int) -> _PymunkSixHandler:
    """pymunk 6's `Space.add_collision_handler(a, b)`."""
    return _PymunkSixHandler(space, a, b)


def _best_rate(env, steps: int, runs: int) -> float:
    """Best steps/s of `runs` runs of `steps` steps with actions drawn from the env's action
    space (seeded, before the clock starts: Box.sample costs 40 us), resetting whenever an
    episode ends."""
    env.action_space.seed(BENCH_SEED)
    actions = [env.action_space.sample() for _ in range(steps)]
    best = 0.0
    for _ in range(runs):
        env.reset(seed=BENCH_SEED)
        start = time.perf_counter()
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        best = max(best, steps / (time.perf_counter() - start))
    env.close()
    return best


# key -> "module:function"; imported only when run, so `imitate --help` stays quick.
GENERATE_SEEDS = 16
GENERATE_WORKERS = 2


def generate_fps(quick: bool) -> float | None:
    """Frames/s end to end from seeds to a LeRobot dataset on disk (`imitate generate`: worker
    start-up, physics, rendering, truth, H.264, parquet, finalize) with 2 local workers:
    `clean`, 3 items, 16 seeds (2 seeds of 1 item when quick); None without pyarrow or PyAV."""
    import tempfile
    from pathlib import Path

    from imitate.cmd_generate import Settings, generate
    from world.engine import EngineConfig

    try:
        import av  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError:
        return None
    seeds = range(2 if quick else GENERATE_SEEDS)
    settings = Settings("lerobot", BENCH_TASK, 1 if quick else 3)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        rows = generate(Path(tmp) / "ds", settings, seeds,
                        EngineConfig("local", GENERATE_WORKERS))
        wall_s = time.perf_counter() - start
    return sum(r["frames"] for r in rows.values() if r["status"] == "ok") / wall_s


BENCHMARKS: dict[str, str] = {
    "astar_seconds": "correspond.bench:astar_seconds",
    "learn_iteration_seconds": "correspond.bench:learn_iteration_seconds",
    "astar_thesis_seconds": "correspond.bench:astar_thesis_seconds",
    "learn_iteration_thesis_seconds": "correspond.bench:learn_iteration_thesis_seconds",
    "model_simulations_per_second": "correspond.bench:model_simulations_per_second",
    "sim_render_fps": "imitate.bench:sim_render_fps",
    "sim_render_truth_fps": "imitate.bench:sim_render_truth_fps",
    "perception_fps": "observe.bench:perception_fps",
    "perception_learned_fps": "observe.bench:perception_learned_fps",
    "env_steps_per_second": "imitate.bench:env_steps_per_second",
    "env_steps_per_second_gym_pusht": "imitate.bench:env_steps_per_second_gym_pusht",
    "generate_fps": "imitate.bench:generate_fps",
}


def benchmark(name: str) -> Callable[[bool], float | None]:
    module, function = BENCHMARKS[name].split(":")
    return getattr(importlib.import_module(module), function)


def run_benchmarks(
    names: list[str] | None = None, quick: bool = False
) -> dict[str, float | None]:
    """Run the named benchmarks (all by default) and return {key: figure}, 3 significant
    digits for seconds and one decimal for rates; None where a benchmark needs an optional
    package that is not installed."""
    chosen = names or list(BENCHMARKS)
    out: dict[str, float | None] = {}
    for name in chosen:
        value = benchmark(name)(quick)
        if value is None:
            out[name] = None
        else:
            out[name] = round(value, 3) if name.endswith("_seconds") else round(value, 1)
    return out
