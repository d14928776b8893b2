"""`imitate demo`: one scripted demonstration, saved as a Rerun recording plus a JSON report."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

from imitate.args import (
    add_model_arguments,
    add_perception_arguments,
    add_picture_arguments,
    check_perception_arguments,
    config_option,
    input_file,
    int_in,
    output_path,
)
from imitate.summary import print_rows, progress_bar, versioned
from world.demonstrator import demonstration_script, run_demonstration
from world.episode import Episode, EpisodeStream
from world.errors import ImitateError, TaskFailed
from world.files import AtomicFiles, check_writable
from world.generate import MAX_OBJECTS, generate_scene
from world.hand import time_limit_s
from world.record import log_episode, recording_id_for, save_stream, write_recording
from world.spec import SceneSpec, load_scene
from world.tasks import TASKS
from world.visuals import with_picture

if TYPE_CHECKING:
    from correspond.match_log import Match
    from observe.pipeline import Observation
    from world.video import VideoEncoder

DEFAULT_OBJECTS = 3
DEFAULT_MATCH_ITERATIONS = 30


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo",
        help="record one scripted demonstration (frames + ground truth) to an .rrd file",
        description="Generate (or load) a scene, let the scripted hand perform the task, and "
        "save frames and ground truth as a Rerun recording.",
    )
    p.add_argument("--task", choices=TASKS, help="task to demonstrate (required without --scene)")
    p.add_argument("--seed", type=int_in(0), required=True, metavar="N",
                   help="seed for the scene layout, the demonstrator and camera noise")
    p.add_argument("--objects", type=int_in(1, MAX_OBJECTS), default=None, metavar="K",
                   help=f"number of objects in a generated scene (default {DEFAULT_OBJECTS}; 2 in "
                   "learn, behaviours, run and model)")
    add_picture_arguments(p)
    p.add_argument("--for-pusher", action="store_true",
                   help="generate a layout the pusher's body can solve (it cannot pass items)")
    p.add_argument("--scene", type=input_file((".toml", ".json")), metavar="FILE",
                   help="scene file (.toml or .json) instead of a generated scene")
    p.add_argument("--out", type=output_path(".rrd"), required=True, metavar="PATH.rrd",
                   help="Rerun recording to write")
    p.add_argument("--report", type=output_path(".json"), metavar="PATH.json",
                   help="JSON report to write (task, seed, frames, duration_s, success, ...)")
    p.add_argument("--observe", action="store_true",
                   help="also run perception on the frames and write its output into the same "
                   "recording (the report gains the `imitate observe` keys under `observe`)")
    p.add_argument("--match", action="store_true",
                   help="also match the observed demonstration with the pusher (implies "
                   "--observe): its internal model (cached), D learned briefly from --seed, the "
                   "A* state mapping and the policy's reward in the physics, into the same "
                   "recording (the report gains `match`)")
    p.add_argument("--iterations", type=config_option("correspond.config.LearnConfig",
                                                      "iterations"), default=None, metavar="M",
                   help="with --match: at most M learning iterations, stopping at the first with "
                   f"reward 0 (default {DEFAULT_MATCH_ITERATIONS}, as in run; 100 in learn)")
    p.add_argument("--video", action="store_true",
                   help="store the camera frames as H.264 video (PyAV, libx264) instead of one "
                   "PNG per frame: a --noise 8 recording shrinks ~20x; perception (--observe, "
                   "`imitate observe`) reads the decoded frames")
    add_model_arguments(p)
    add_perception_arguments(p)
    p.set_defaults(run=run)


def video_encoder(args: argparse.Namespace, spec: SceneSpec) -> VideoEncoder | None:
    """The H.264 encoder `--video` asks for, at the scene's image size and frame rate."""
    if not args.video:
        return None
    from world.video import VideoEncoder

    return VideoEncoder(spec.camera.width_px, spec.camera.height_px,
                        spec.physics.frame_rate_hz)


def scene_for(args: argparse.Namespace) -> SceneSpec:
    """The scene the arguments ask for, at the requested visuals and camera noise."""
    if args.scene is not None:
        if args.objects is not None:
            raise ImitateError("--objects applies to generated scenes; drop it or drop --scene")
        spec = load_scene(args.scene)
        if args.task is not None and args.task != spec.task:
            raise ImitateError(
                f"--task {args.task} differs from task {spec.task!r} in {str(args.scene)!r}; "
                "drop --task or make them agree"
            )
    else:
        if args.task is None:
            raise ImitateError(
                f"--task is required without --scene; choose one of {', '.join(TASKS)}"
            )
        spec = generate_scene(args.task, args.seed, args.objects or DEFAULT_OBJECTS,
                              for_pusher=args.for_pusher)
    return with_picture(spec, args.visuals, args.noise, args.impulse)


def check_arguments(args: argparse.Namespace) -> None:
    """Combinations argparse cannot check alone."""
    if args.report is not None and args.report.resolve() == args.out.resolve():
        raise ImitateError("--report and --out name the same file; give two paths")
    if args.for_pusher and args.scene is not None:
        raise ImitateError("--for-pusher applies to generated scenes; drop it or drop --scene")
    if args.iterations is not None and not args.match:
        raise ImitateError("--iterations applies to --match; add --match or drop --iterations")
    check_perception_arguments(args)


def report_of(episode: Episode, out: str, wall_s: float) -> dict[str, Any]:
    return {
        "task": episode.spec.task,
        "seed": episode.seed,
        "frames": episode.n_frames,
        "duration_s": round(episode.duration_s, 6),
        "success": episode.success,
        "objects": len(episode.spec.objects),
        "items": [
            {"name": o.name, "shape": o.shape, "colour": o.colour,
             "final_bin": (episode.spec.bins[b].colour if (b := int(bi)) >= 0 else None)}
            for o, bi in zip(episode.spec.objects, episode.truth.bin_index[-1], strict=True)
        ],
        "collisions": len(episode.truth.events),
        "frames_per_second": round(episode.n_frames / wall_s, 1),
        "out": out,
    }


def observe_episode(episode: Episode, out: Path,
                    match_with: Callable[[Observation], Match] | None = None,
                    perception: str = "auto", weights: Path | None = None,
                    files: AtomicFiles | None = None, video: VideoEncoder | None = None
                    ) -> tuple[dict[str, Any], Match | None]:
    """Perceive the episode's frames, score them against its truth as a recording holds it,
    optionally match the observed demonstration (`match_with`), and write it all into one
    recording (with the other `files`, when given); returns the observe report keys and the
    match. With `video` the frames are stored as H.264 and perception sees them as a reader
    of the recording will: decoded."""
    from correspond.match_log import log_match, match_layout
    from observe.io import recorded_truth
    from observe.log import log_observation, observe_blueprint, observe_report
    from observe.pipeline import observe_frames, score, truth_alignment

    outputs: list[list[tuple[int, bytes]]] = []
    if video is not None:
        import numpy as np

        from world.video import EncodedVideo, decode_h264

        outputs = [video.encode(frame) for frame in episode.frames] + [video.close()]
        seen = np.stack(decode_h264(sample for out in outputs for _, sample in out))
    else:
        seen = episode.frames
    obs = observe_frames(seen, episode.camera, episode.frame_period_s, perception, weights)
    del seen
    truth = recorded_truth(episode)
    scores = score(obs, truth.xy_px, truth.labels)
    alignment = truth_alignment(obs, truth.xy_px)
    match = match_with(obs) if match_with is not None else None

    def log(rec) -> None:
        log_episode(episode, rec, EncodedVideo(outputs) if video is not None else None)
        log_observation(rec, obs, scores, alignment)
        if match is not None:
            rec.reset_time()
            log_match(rec, match)

    more = () if match is None else (match_layout(),)
    blueprint = observe_blueprint(obs.tracks.track_ids, True, *more)
    write_recording(out, recording_id_for(episode), f"{episode.spec.task} seed {episode.seed}",
                    blueprint, log, files)
    return observe_report(obs, scores), match


def matcher(args: argparse.Namespace, episode: Episode) -> Callable[[Observation], Match]:
    """Matching of an observation of `episode` with the arguments' model and learn configs."""
    import numpy as np
    import torch

    from correspond.config import InternalModelConfig, LearnConfig, default_cache_dir
    from correspond.match_log import match_demonstration

    model_config = InternalModelConfig(n_locations=args.locations).validate()
    learn_config = LearnConfig(iterations=args.iterations or DEFAULT_MATCH_ITERATIONS,
                               stop_after_solved=1).validate()
    cache = args.cache or default_cache_dir()
    return lambda obs: match_demonstration(
        episode.spec, episode.seed, obs.model, model_config, learn_config, cache,
        np.random.default_rng(episode.seed), torch.Generator().manual_seed(episode.seed))


def run(args: argparse.Namespace) -> int:
    check_arguments(args)
    spec = scene_for(args)
    check_writable(args.out, args.report)
    with AtomicFiles() as files, progress_bar(
        TextColumn(f"[bold]{spec.task}[/] seed {args.seed}: {{task.description}}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
    ) as bar:
        observed = match = None
        start = time.perf_counter()
        if args.observe or args.match:
            job = bar.add_task("simulate frames", total=None)
            episode = run_demonstration(spec, args.seed,
                                        progress=lambda n: bar.update(job, completed=n))
            wall_s = time.perf_counter() - start
            bar.update(job, total=episode.n_frames, completed=episode.n_frames)
            bar.add_task("perceive and match frames" if args.match else "perceive frames",
                         total=None)
            observed, match = observe_episode(
                episode, args.out, matcher(args, episode) if args.match else None,
                args.perception, args.weights, files, video_encoder(args, spec))
        else:
            # Each frame is encoded into the recording as it is made: memory stays flat.
            job = bar.add_task("simulate and record frames", total=None)
            stream = EpisodeStream(spec, "hand", demonstration_script, args.seed,
                                   max_duration_s=time_limit_s(spec))
            episode = save_stream(stream, args.out, files,
                                  progress=lambda n: bar.update(job, completed=n),
                                  video=video_encoder(args, spec))
            wall_s = time.perf_counter() - start
            bar.update(job, total=episode.n_frames, completed=episode.n_frames)
        report = report_of(episode, str(args.out), wall_s)
        report["video"] = args.video
        if observed is not None:
            report["observe"] = observed
        if match is not None:
            from correspond.match_log import match_report

            report["match"] = match_report(match)
        if args.report is not None:
            files.write_json(args.report, versioned("demo", report))
    print_summary(report, args.report)
    if not episode.success:
        raise TaskFailed(f"the hand did not finish the {spec.task} task: {episode.failure()} "
                         "(the recording shows it)")
    if match is not None and not report["match"]["success"]:
        raise TaskFailed(f"the pusher's matched policy ended with reward {match.reward:g} (0 "
                         "puts every item at its goal); try more --iterations or another --seed")
    return 0


def print_summary(report: dict[str, Any], report_path: Path | None) -> None:
    """A few `key: value` lines; paths are never wrapped or cut, so they can be copied."""
    in_bin = sum(o["final_bin"] is not None for o in report["items"])
    rows = [
        ("task / seed", f"{report['task']} / {report['seed']}"),
        ("frames", f"{report['frames']} ({report['duration_s']:.2f} s of simulated time)"),
        ("objects in a bin", f"{in_bin} of {report['objects']}"),
        ("success", "[green]yes[/]" if report["success"] else "[red]no[/]"),
        ("speed", f"{report['frames_per_second']:.0f} frames/s (simulate, render, truth"
                  f"{')' if 'observe' in report else ', record)'}"),
        ("recording", escape(report["out"])),
        ("view it with", escape(f"rerun {report['out']}")),
    ]
    if "observe" in report:
        o = report["observe"]
        rows.insert(-2, ("perception", f"{o['frames_per_second']:.0f} frames/s, tracking MOTA "
                                       f"{o['tracking']['mota']:.3f}, "
                                       f"{o['demonstration_states']} time slices"))
    if "match" in report:
        m = report["match"]
        rows.insert(-2, ("pusher policy", f"{len(m['actions'])} actions, reward "
                                          f"{m['reward']:g} after {m['iterations_run']} "
                                          f"learning iteration(s), {m['internal_states']} "
                                          "internal states"))
    if report_path is not None:
        rows.append(("report", escape(str(report_path))))
    print_rows("imitate demo", rows, 18)
