"""`imitate generate`: one scripted demonstration per seed, fanned out on an engine (local
worker processes or Ray tasks), into a LeRobotDataset v3.0 or one Rerun recording per seed.

Every episode depends on its seed and the settings alone, and lands whole or not at all (its
files are written in one `AtomicFiles` block), so the output is the same whatever the engine
or the number of workers, and an interrupted run is completed by running it again: seeds whose
episode is on disk, or that the manifest already lists, are not run twice.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

from imitate.args import add_engine_arguments, add_picture_arguments, int_in
from imitate.summary import print_rows, progress_bar
from world.engine import Engine, EngineConfig
from world.errors import CorruptFile, ImitateError, SceneError
from world.files import AtomicFiles, check_writable, environment_failure, write_text_atomic
from world.generate import MAX_OBJECTS, generate_scene
from world.spec import SceneSpec
from world.tasks import TASKS, task_named
from world.visuals import with_picture

if TYPE_CHECKING:
    from world.episode import Episode

FORMATS = ("lerobot", "rrd")
DEFAULT_OBJECTS = 3
MANIFEST = "manifest.jsonl"
SETTINGS = "generate.json"
MAX_SEED = 999_999  # LeRobot's three-digit chunk and file numbers (imitate.lerobot.MAX_SEED)
RRD_PATH = "episodes/seed-{seed:06d}.rrd"
RRD_REPORT_PATH = "episodes/seed-{seed:06d}.json"
BATCH_PER_WORKER = 2


def seed_range(text: str) -> range:
    """`A:B` -> seeds A, A+1, ..., B-1."""
    a, sep, b = text.partition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r} is not a seed range A:B (e.g. 0:100)")
    try:
        lo, hi = int(a), int(b)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: A and B of A:B must be integers (e.g. 0:100)") from None
    if lo < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: seeds are non-negative; A={lo} < 0")
    if lo >= hi:
        raise argparse.ArgumentTypeError(
            f"{text!r} is empty: A={lo} must be less than B={hi} (seeds A to B-1)")
    if hi - 1 > MAX_SEED:
        raise argparse.ArgumentTypeError(f"{text!r}: seeds go up to {MAX_SEED}; B={hi} is "
                                         f"beyond it")
    return range(lo, hi)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "generate",
        help="many scripted demonstrations in parallel, as a LeRobot dataset or recordings",
        description="One scripted demonstration per seed in [A, B), on local worker processes "
        "or Ray, into DIR: a LeRobotDataset v3.0 (--format lerobot) or one Rerun recording per "
        "seed (--format rrd), with DIR/manifest.jsonl saying what became of each seed. Run it "
        "again to complete an interrupted run.",
    )
    p.add_argument("--task", choices=TASKS, required=True, help="the task the hand demonstrates")
    p.add_argument("--seeds", type=seed_range, required=True, metavar="A:B",
                   help="seeds A to B-1, one episode each")
    p.add_argument("--objects", type=int_in(1, MAX_OBJECTS), default=DEFAULT_OBJECTS,
                   metavar="K", help=f"items per scene (default {DEFAULT_OBJECTS})")
    add_picture_arguments(p)
    p.add_argument("--observe", action="store_true",
                   help="also run perception on each episode's frames: the dataset gains the "
                   "perceived positions and behaviours of its objects (observed.xy_px, "
                   "observed.label); an episode's frames are then held in memory")
    add_engine_arguments(p)
    p.add_argument("--format", choices=FORMATS, required=True, dest="fmt",
                   help="lerobot: a LeRobotDataset v3.0; rrd: one Rerun recording per seed")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="dataset directory (created; an existing one is completed)")
    p.set_defaults(run=run)


@dataclass(frozen=True)
class Settings:
    """What every episode of one output directory shares."""

    format: str
    task: str
    objects: int
    noise: float | None = None
    impulse: float | None = None
    visuals: str | None = None
    observe: bool = False

    def scene(self, seed: int) -> SceneSpec:
        spec = generate_scene(self.task, seed, self.objects)
        return with_picture(spec, self.visuals, self.noise, self.impulse)


@dataclass(frozen=True)
class Job:
    root: str
    settings: Settings
    seed: int


def schema_of(settings: Settings, spec: SceneSpec):
    """The dataset's columns for these settings (objects named by position: scenes name their
    items by shape, which differs between seeds)."""
    from imitate.lerobot import Schema
    from world.state import ACTION_NAMES, AGENT_QUANTITIES, OBJECT_QUANTITIES

    fps = spec.physics.frame_rate_hz
    if fps != int(fps):
        raise ImitateError(f"frame_rate_hz={fps:g} is not a whole number; LeRobot needs an "
                           "integer fps")
    objects = tuple(f"object_{i}" for i in range(settings.objects))
    return Schema(
        task=task_named(settings.task).goal, fps=int(fps),
        height_px=spec.camera.height_px, width_px=spec.camera.width_px,
        state_names=tuple(f"hand.{q}" for q in AGENT_QUANTITIES)
        + tuple(f"{o}.{q}" for o in objects for q in OBJECT_QUANTITIES),
        action_names=ACTION_NAMES["hand"], object_names=objects, observed=settings.observe,
    ).validate()


def _row(job: Job, status: str, reason: str | None = None, frames: int = 0,
         success: bool = False, path: str | None = None) -> dict[str, Any]:
    return {"seed": job.seed, "task": job.settings.task, "status": status, "reason": reason,
            "frames": frames, "success": success, "path": path}


def _failure(stream, spec: SceneSpec, seed: int) -> str:
    import numpy as np

    from world.episode import Episode

    h, w = spec.camera.height_px, spec.camera.width_px
    return Episode(spec=stream.spec, seed=seed, agent="hand", camera=stream.camera,
                   frames=np.zeros((0, h, w, 3), np.uint8), masks=np.zeros((0, h, w), np.uint8),
                   truth=stream.truth, success=bool(stream.success),
                   timed_out=bool(stream.timed_out)).failure() or "the task was not reached"


def run_seed(job: Job) -> dict[str, Any]:
    """Make the episode of one seed (or find it made) and say what became of it: a manifest
    row. A layout that cannot be placed is skipped; a demonstration that does not reach the
    goal is failed and leaves nothing on disk."""
    import cv2

    cv2.setNumThreads(1)
    if job.settings.format == "lerobot":
        return _run_lerobot(job)
    return _run_rrd(job)


def _run_lerobot(job: Job) -> dict[str, Any]:
    from imitate.lerobot import episode_paths, read_episode_row, write_episode
    from world.demonstrator import demonstration_script
    from world.episode import EpisodeStream
    from world.hand import time_limit_s

    root = Path(job.root)
    data_path = str(episode_paths(root, job.seed)["data"].relative_to(root))
    done = read_episode_row(root, job.seed)
    if done is not None:
        return _row(job, "ok", None, done["length"], done["success"], data_path)
    try:
        spec = job.settings.scene(job.seed)
    except SceneError as exc:
        return _row(job, "skipped", str(exc))
    stream = EpisodeStream(spec, "hand", demonstration_script, job.seed,
                           max_duration_s=time_limit_s(spec))
    extra = {"objects": [o.name for o in spec.objects], "scene": spec.to_json()}
    frames, more = stream, None
    if job.settings.observe:
        images: list = []
        frames = _keeping_images(stream, images)
        more = partial(perceived_columns, stream, images)
    files = AtomicFiles()
    try:
        written = write_episode(root, job.seed, schema_of(job.settings, spec), frames, files,
                                extra, more)
    except BaseException:
        files.discard()
        raise
    if not written.success:
        files.discard()
        return _row(job, "failed", _failure(stream, spec, job.seed), written.length)
    files.commit()
    return _row(job, "ok", None, written.length, True, data_path)


def _keeping_images(stream, images: list):
    for frame in stream:
        images.append(frame.image)
        yield frame


def perceived_columns(stream, images: list) -> dict[str, Any]:
    """What perception makes of the episode's frames, per object slot: its track's pixel
    position (NaN where unseen) and behaviour label (-1 without a track); tracks take the slot
    of the truth object they match (Hungarian, on mean distance)."""
    import numpy as np

    from observe.pipeline import observe_frames
    from observe.segment import match_tracks

    obs = observe_frames(np.stack(images), stream.camera, stream.spec.physics.frame_period_s,
                         "auto")
    images.clear()
    n_frames, n_objects = len(stream.truth.label), len(stream.spec.objects)
    xy = np.full((n_frames, n_objects, 2), np.nan, dtype=np.float32)
    label = np.full((n_frames, n_objects), -1, dtype=np.int8)
    tracks = obs.tracks
    for k, n in match_tracks(stream.camera.to_m(tracks.xy_px), stream.truth.xy_m):
        xy[:, n] = tracks.xy_px[:, k]
        label[:, n] = obs.segments.labels[:, k]
    return {"observed.xy_px": xy.reshape(n_frames, -1), "observed.label": label}


def _run_rrd(job: Job) -> dict[str, Any]:
    root = Path(job.root)
    rrd, report = (root / p.format(seed=job.seed) for p in (RRD_PATH, RRD_REPORT_PATH))
    rel = str(rrd.relative_to(root))
    if rrd.is_file() and report.is_file():
        try:
            done = json.loads(report.read_text())
            return _row(job, "ok", None, int(done["frames"]), bool(done["success"]), rel)
        except (OSError, ValueError, KeyError):
            pass  # a report that does not read: make the episode again
    try:
        spec = job.settings.scene(job.seed)
    except SceneError as exc:
        return _row(job, "skipped", str(exc))
    rrd.parent.mkdir(parents=True, exist_ok=True)
    files = AtomicFiles()
    try:
        episode = _record(job.settings, spec, job.seed, rrd, files)
        if episode.success:
            files.write_json(report, {"seed": job.seed, "task": spec.task,
                                      "frames": episode.n_frames, "success": True})
    except BaseException:
        files.discard()
        raise
    if not episode.success:
        files.discard()
        return _row(job, "failed", episode.failure(), episode.n_frames)
    files.commit()
    return _row(job, "ok", None, episode.n_frames, True, rel)


def _record(settings: Settings, spec: SceneSpec, seed: int, rrd: Path, files: AtomicFiles
            ) -> Episode:
    """Run the demonstration of `seed` into the recording `rrd` (staged in `files`), each
    frame encoded as it is made, and return its `Episode` (truth and outcome). With `observe`
    the episode is held in memory instead, as perception needs all its frames at once, and
    recorded only if it succeeds."""
    from world.demonstrator import demonstration_script, run_demonstration
    from world.episode import EpisodeStream
    from world.hand import time_limit_s
    from world.record import save_stream

    if not settings.observe:
        stream = EpisodeStream(spec, "hand", demonstration_script, seed,
                               max_duration_s=time_limit_s(spec))
        return save_stream(stream, rrd, files)
    from imitate.cmd_demo import observe_episode

    episode = run_demonstration(spec, seed)
    if episode.success:
        observe_episode(episode, rrd, files=files)
    return episode


def read_manifest(root: Path) -> dict[int, dict[str, Any]]:
    """The manifest's rows by seed; an `ok` row whose file has gone is left out (made again)."""
    path = root / MANIFEST
    if not path.is_file():
        return {}
    rows = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            seed = int(row["seed"])
        except (ValueError, KeyError, TypeError):
            raise CorruptFile(f"{str(path)!r} line {n} is not a manifest row; delete the line "
                              "(its seed is made again) or give a new --out") from None
        if row.get("status") != "ok" or (root / str(row.get("path"))).is_file():
            rows[seed] = row
    return rows


def write_manifest(root: Path, rows: dict[int, dict[str, Any]]) -> None:
    write_text_atomic(root / MANIFEST, "".join(json.dumps(rows[s], sort_keys=True) + "\n"
                                               for s in sorted(rows)))


def prepare_out(root: Path, settings: Settings) -> None:
    """Create `root`, or check that it holds a dataset made with the same settings."""
    wanted = asdict(settings)
    if root.exists() and not root.is_dir():
        raise ImitateError(f"--out {str(root)!r} is a file; give a directory")
    if root.is_dir() and any(root.iterdir()):
        marker = root / SETTINGS
        if not marker.is_file():
            raise ImitateError(
                f"--out {str(root)!r} holds files that are not an `imitate generate` output "
                f"(no {SETTINGS}); give a new or empty directory")
        try:
            found = json.loads(marker.read_text())
        except (OSError, ValueError):
            raise ImitateError(f"{str(marker)!r} does not read as JSON; give a new or empty "
                               "directory") from None
        if found != wanted:
            diff = ", ".join(f"{k}={found.get(k)!r} (asked {v!r})" for k, v in wanted.items()
                             if found.get(k) != v)
            raise ImitateError(
                f"--out {str(root)!r} holds a dataset made with other settings: {diff}; "
                "run with the same settings to complete it, or give a new directory")
        check_writable(root / MANIFEST)
        return
    if not root.parent.is_dir():
        raise ImitateError(f"directory {str(root.parent)!r} does not exist; create it first")
    try:
        root.mkdir(exist_ok=True)
    except OSError as exc:
        raise environment_failure(root, exc) from None
    check_writable(root / MANIFEST)
    with AtomicFiles() as files:
        files.write_json(root / SETTINGS, wanted)


def check_engine(engine_config: EngineConfig, settings: Settings) -> None:
    """Optional packages the run needs, checked before anything is written."""
    if engine_config.engine == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ImitateError("--engine ray needs Ray, which is not installed: pip install -e "
                               "\".[ray]\" (or use --engine local)") from None
    if settings.format == "lerobot":
        try:
            import av  # noqa: F401
            import pyarrow  # noqa: F401
        except ImportError:
            raise ImitateError("--format lerobot needs pyarrow and PyAV, which are not "
                               "installed: pip install -e . installs them") from None


def generate(root: Path, settings: Settings, seeds: range, engine_config: EngineConfig,
             progress: Callable[[int, int, int], None] | None = None) -> dict[int, dict]:
    """Make the episodes of `seeds` not yet in `root`'s manifest, in batches of a few per
    worker (the manifest is rewritten after each), then finalize the dataset; returns every
    manifest row. `progress(done, frames, failures)` after each result and batch."""
    check_engine(engine_config, settings)
    prepare_out(root, settings)
    rows = read_manifest(root)
    todo = [s for s in seeds if s not in rows]
    batch = max(1, engine_config.workers * BATCH_PER_WORKER)
    frames = 0

    def failures() -> int:
        return sum(rows[s]["status"] != "ok" for s in seeds if s in rows)

    with Engine(engine_config) as engine:
        for i in range(0, len(todo), batch):
            jobs = [Job(str(root), settings, s) for s in todo[i : i + batch]]
            done = len(seeds) - len(todo) + i
            report = None if progress is None else (
                lambda n, d=done, f=frames: progress(d + n, f, failures()))
            for r in engine.map(run_seed, jobs, on_result=report):
                rows[r["seed"]] = r
                frames += r["frames"]
            write_manifest(root, rows)
            if progress is not None:
                progress(done + len(jobs), frames, failures())
    ok = sorted(s for s, r in rows.items() if r["status"] == "ok")
    if settings.format == "lerobot" and ok:
        from imitate.lerobot import finalize

        finalize(root, schema_of(settings, settings.scene(ok[0])), ok, asdict(settings))
    return rows


def run(args: argparse.Namespace) -> int:
    engine_config = EngineConfig(args.engine, args.workers, args.ray_address).validate()
    settings = Settings(args.fmt, args.task, args.objects, args.noise, args.impulse,
                        args.visuals, args.observe)
    start = time.perf_counter()
    ran = 0
    with progress_bar(
        TextColumn(f"[bold]{args.task}[/] episodes"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[fps]:.0f} frames/s, {task.fields[failures]} failed/skipped"),
        TimeElapsedColumn(),
    ) as bar:
        job = bar.add_task("generate", total=len(args.seeds), fps=0.0, failures=0)

        def progress(done: int, frames: int, failures: int) -> None:
            nonlocal ran
            ran = frames
            bar.update(job, completed=done, failures=failures,
                       fps=frames / (time.perf_counter() - start))

        rows = generate(args.out, settings, args.seeds, engine_config, progress)
    print_summary(args.out, args, rows, ran, time.perf_counter() - start)
    return 0


def print_summary(root: Path, args: argparse.Namespace, rows: dict[int, dict], frames: int,
                  wall_s: float) -> None:
    mine = [rows[s] for s in args.seeds]
    count = {k: sum(r["status"] == k for r in mine) for k in ("ok", "failed", "skipped")}
    out = [
        ("seeds", f"{args.seeds.start}:{args.seeds.stop} ({len(mine)})"),
        ("episodes", f"{count['ok']} ok, {count['failed']} failed, {count['skipped']} skipped"),
        ("frames", f"{sum(r['frames'] for r in mine if r['status'] == 'ok'):,}"),
        ("speed", f"{frames / wall_s:.0f} frames/s this run ({args.engine}, {args.workers} "
                  "worker(s))" if frames else "nothing left to run"),
        ("format", args.fmt),
        ("manifest", escape(str(root / MANIFEST))),
    ]
    print_rows("imitate generate", out, 11)
