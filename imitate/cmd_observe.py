"""`imitate observe`: perception on the frames of a recording, written to a recording that
stands alone (frames, the input's truth, everything perception produced) plus a JSON report."""

from __future__ import annotations

import argparse
import hashlib
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rich.markup import escape
from rich.progress import SpinnerColumn, TextColumn, TimeElapsedColumn

from imitate.args import add_perception_arguments, check_perception_arguments, output_path
from imitate.summary import print_rows, progress_bar, versioned
from world.errors import ImitateError
from world.files import AtomicFiles, check_writable, same_path
from world.record import write_recording

if TYPE_CHECKING:
    from observe.io import RecordedEpisode, RecordedTruth
    from observe.pipeline import Observation, Scores

_NAMESPACE = uuid.UUID("0b9a3c55-7d2e-4f61-8a0e-3c1d2b4e6f70")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "observe",
        help="run perception on the frames of an .rrd recording; write the result as an .rrd",
        description="Read the camera frames back from a recording (with rerun's reader), run "
        "detection, tracking, fluents, behaviour segmentation and time slicing on them, score "
        "them against the recording's ground truth when it has one, and write a recording "
        "holding the frames, that truth and everything perception produced.",
    )
    p.add_argument("input", type=Path, metavar="IN.rrd", help="recording to observe")
    p.add_argument("--out", type=output_path(".rrd"), required=True, metavar="OUT.rrd",
                   help="Rerun recording to write")
    p.add_argument("--report", type=output_path(".json"), metavar="REPORT.json",
                   help="JSON report to write (frames, speed, scores, demonstration states)")
    add_perception_arguments(p)
    p.set_defaults(run=run)


def recording_id_for_file(path: Path) -> str:
    """A recording id fixed by the input file's bytes: same input, same id."""
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return str(uuid.uuid5(_NAMESPACE, digest.hexdigest()))


def score_truth(obs: Observation, truth: RecordedTruth | None) -> Scores | None:
    from observe.pipeline import score
    if truth is None:
        return None
    return score(obs, truth.xy_px, truth.labels if truth.has_labels else None)


def observe_recorded(recorded: RecordedEpisode, out: Path, perception: str = "auto",
                     weights: Path | None = None, files: AtomicFiles | None = None
                     ) -> tuple[Observation, Scores | None]:
    """Perceive a recording read back, score it against its truth, write the observed one
    (with the other `files`, when given)."""
    from observe.log import log_observation, log_recorded, observe_blueprint
    from observe.pipeline import observe_frames, truth_alignment
    obs = observe_frames(recorded.frames, recorded.camera, recorded.frame_period_s, perception,
                         weights)
    truth = recorded.truth
    scores = score_truth(obs, truth)
    alignment = truth_alignment(obs, truth.xy_px) if truth is not None else None

    def log(rec) -> None:
        log_recorded(rec, recorded)
        log_observation(rec, obs, scores, alignment)

    write_recording(out, recording_id_for_file(recorded.path), f"observe {recorded.path.name}",
                    observe_blueprint(obs.tracks.track_ids, truth is not None), log, files)
    return obs, scores


def run(args: argparse.Namespace) -> int:
    from observe.io import read_recording
    from observe.log import observe_report
    if args.report is not None and same_path(args.report, args.out):
        raise ImitateError("--report and --out name the same file; give two paths")
    if same_path(args.input, args.out):
        raise ImitateError("--out names the input recording; give another path for the output")
    check_perception_arguments(args)
    check_writable(args.out, args.report)
    with AtomicFiles() as files, progress_bar(
            SpinnerColumn(), TextColumn(f"[bold]observe[/] {escape(str(args.input))}: "
                                        "{task.description}"), TimeElapsedColumn()) as bar:
        job = bar.add_task("read recording", total=None)
        recorded = read_recording(args.input)
        bar.update(job, description="perceive and write recording")
        obs, scores = observe_recorded(recorded, args.out, args.perception, args.weights,
                                       files)
        report = {"input": str(args.input), "observe": observe_report(obs, scores),
                  "out": str(args.out)}
        if args.report is not None:
            files.write_json(args.report, versioned("observe", report))
    print_summary(report, args.report)
    return 0


def print_summary(report: dict[str, Any], report_path: Path | None) -> None:
    """A few `key: value` lines; paths are never wrapped or cut, so they can be copied."""
    seen = report["observe"]
    rows = [
        ("frames", str(seen["frames"])),
        ("speed", f"{seen['frames_per_second']:.0f} frames/s ({seen['perception']} "
                  "perception, file I/O aside)"),
        ("tracks", ", ".join(f"{o['track_id']} {o['colour']} {o['shape']}"
                             for o in seen["objects"]) or "none"),
        ("demonstration", f"{seen['demonstration_states']} time slices"),
    ]
    if "tracking" in seen:
        t = seen["tracking"]
        rows.append(("tracking", f"MOTA {t['mota']:.3f}, IDF1 {t['idf1']:.3f}, "
                                 f"{t['id_switches']} ID switches, "
                                 f"{t['position_error_px']:.2f} px error"))
    if "segmentation" in seen:
        s = seen["segmentation"]
        rows.append(("segmentation", f"frame accuracy {s['frame_accuracy']:.3f}, "
                                     f"change-point F1 {s['changepoint_f1']:.3f}"))
    rows += [("recording", escape(report["out"])),
             ("view it with", escape(f"rerun {report['out']}"))]
    if report_path is not None:
        rows.append(("report", escape(str(report_path))))
    print_rows("imitate observe", rows, 18)
