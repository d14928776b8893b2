"""Perception's scores as the picture gets harder: a sweep of camera noise sigma (and the
`hard` visuals preset) for the classic and the learned segmentation, scored with the
project's own scoring (`observe.pipeline.score` on the truth as a recording holds it).

    python benchmarks/robustness.py --seeds 500-519 --objects 4 \\
        --sigmas 0 8 16 24 32 --json docs/robustness.json --plot docs/robustness.png

Each sweep point runs every task on every seed (`imitate demo --task T --seed S --objects K
--noise SIGMA` or `--visuals hard`, then `imitate observe --perception P`). Scores are pooled
over the scenes: MOTA and IDF1 from the summed counts, frame accuracy over all object
frames, change-point F1 from the summed change-point counts. Needs matplotlib for `--plot`
(`pip install -e ".[bench]"`).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass

from observe.io import recorded_truth
from observe.pipeline import Observation, Scores, observe_frames, score
from world.demonstrator import run_demonstration
from world.episode import Episode
from world.generate import generate_scene
from world.tasks import TASKS
from world.visuals import with_visuals

METRICS = ("mota", "idf1", "frame_accuracy", "changepoint_f1")


@dataclass(frozen=True)
class Point:
    """One sweep point: `sigma` noise on otherwise clean visuals, or a visuals preset."""

    label: str
    sigma: float | None = None
    visuals: str | None = None


def episode_for(task: str, seed: int, objects: int, point: Point) -> Episode:
    spec = generate_scene(task, seed, objects)
    if point.visuals is not None:
        spec = with_visuals(spec, point.visuals)
    if point.sigma is not None:
        spec = spec.with_camera(noise_sigma=point.sigma)
    return run_demonstration(spec, seed)


def observe_and_score(episode: Episode, perception: str) -> tuple[Observation, Scores, int]:
    """The observation, its scores and the number of truth label frames (objects x frames)."""
    obs = observe_frames(episode.frames, episode.camera, episode.frame_period_s, perception)
    truth = recorded_truth(episode)
    return obs, score(obs, truth.xy_px, truth.labels), int(truth.labels.size)


def pooled(rows: list[dict]) -> dict[str, float]:
    """Scores pooled over scenes from their counts."""
    s = {k: sum(r[k] for r in rows) for k in rows[0] if isinstance(rows[0][k], int | float)}
    targets = s["targets"]
    return {
        "mota": 1.0 - (s["misses"] + s["false_positives"] + s["id_switches"]) / targets,
        "idf1": 2.0 * s["idtp"] / (targets + s["hyp_counted"]),
        "id_switches": int(s["id_switches"]),
        "frame_accuracy": s["frames_right"] / s["frames_total"],
        "changepoint_f1": 2.0 * s["cp_matched"] / max(s["cp_true"] + s["cp_pred"], 1),
        "frames_per_second": s["frames"] / s["seconds"],
        "scenes": len(rows),
        "worst_mota": min(r["mota"] for r in rows),
        "worst_idf1": min(r["idf1"] for r in rows),
    }


def scene_row(task: str, seed: int, obs: Observation, sc: Scores, label_frames: int) -> dict:
    t, g = sc.tracking, sc.segmentation
    # IDF1 = 2 IDTP / (targets + counted hypotheses): keep both parts to pool them.
    hyp = t.matches + t.false_positives
    idtp = t.idf1 * (t.targets + hyp) / 2.0
    return {
        "task": task, "seed": seed, "perception": obs.perception, "mota": t.mota,
        "idf1": t.idf1, "id_switches": t.id_switches, "misses": t.misses,
        "false_positives": t.false_positives, "targets": t.targets, "idtp": idtp,
        "hyp_counted": hyp, "frames_right": g.frame_accuracy * label_frames,
        "frames_total": label_frames, "cp_matched": g.changepoints_matched,
        "cp_true": g.changepoints_true, "cp_pred": g.changepoints_pred,
        "frame_accuracy": g.frame_accuracy, "changepoint_f1": g.changepoint_f1,
        "frames": obs.n_frames, "seconds": obs.seconds, "tracks": obs.tracks.n_tracks,
    }


def sweep(points: list[Point], perceptions: list[str], seeds: list[int], objects: int,
          log=print) -> dict:
    out: dict = {"seeds": seeds, "objects": objects, "tasks": list(TASKS), "points": []}
    for point in points:
        rows: dict[str, list[dict]] = {p: [] for p in perceptions}
        for seed in seeds:
            for task in TASKS:
                episode = episode_for(task, seed, objects, point)
                for p in perceptions:
                    rows[p].append(scene_row(task, seed, *observe_and_score(episode, p)))
        entry = {"label": point.label, "sigma": point.sigma, "visuals": point.visuals,
                 **{p: pooled(r) for p, r in rows.items()}}
        log(json.dumps({k: v if not isinstance(v, dict) else
                        {m: round(x, 3) for m, x in v.items() if m in METRICS}
                        for k, v in entry.items()}))
        entry["scenes"] = rows  # per scene, so runs over seed chunks can be pooled later
        out["points"].append(entry)
    return out


def plot(result: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(METRICS), figsize=(16, 3.8), sharey=True)
    sweep_points = [p for p in result["points"] if p["sigma"] is not None and not p["visuals"]]
    hard = [p for p in result["points"] if p["visuals"] == "hard"]
    perceptions = [k for k in ("classic", "learned") if k in result["points"][0]]
    colours = {"classic": "tab:blue", "learned": "tab:orange"}
    for ax, m in zip(axes, METRICS, strict=True):
        for p in perceptions:
            xs = [q["sigma"] for q in sweep_points]
            ax.plot(xs, [q[p][m] for q in sweep_points], "o-", color=colours[p], label=p)
            for q in hard:
                ax.plot([36], [q[p][m]], "*", ms=13, color=colours[p])
        ax.axhline({"mota": 0.95, "idf1": 0.90, "frame_accuracy": 0.90,
                    "changepoint_f1": 0.80}[m], color="grey", ls=":", lw=1)
        ax.set_title(m.replace("_", " "))
        ax.set_xlabel("noise sigma (grey levels); star: hard preset")
        ax.set_xticks([*sorted({q["sigma"] for q in sweep_points}), 36],
                      [*(f"{s:g}" for s in sorted({q["sigma"] for q in sweep_points})),
                       "hard"])
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower left")
    fig.suptitle(f"perception vs picture difficulty: {len(result['seeds'])} seeds x "
                 f"{len(result['tasks'])} tasks, {result['objects']} objects "
                 "(dotted: issue 21 targets)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def seed_list(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=seed_list, default=seed_list("500-519"),
                        help="seeds, e.g. 500-519 or 1,2,3")
    parser.add_argument("--objects", type=int, default=4)
    parser.add_argument("--sigmas", type=float, nargs="*", default=[0, 8, 16, 24, 32])
    parser.add_argument("--no-hard", action="store_true", help="leave out the hard preset")
    parser.add_argument("--perception", nargs="+", default=["classic", "learned"])
    parser.add_argument("--json", help="write the results here")
    parser.add_argument("--plot", help="write the PNG plot here")
    args = parser.parse_args()
    if args.plot:
        try:
            import matplotlib  # noqa: F401  (checked before the sweep, not after it)
        except ImportError:
            parser.error("--plot needs matplotlib: pip install -e '.[bench]'")
    points = [Point(f"sigma {s:g}", sigma=s) for s in args.sigmas]
    if not args.no_hard:
        points.append(Point("hard", visuals="hard"))
    start = time.perf_counter()
    result = sweep(points, args.perception, args.seeds, args.objects)
    result["wall_s"] = round(time.perf_counter() - start, 1)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)
    if args.plot:
        plot(result, args.plot)


if __name__ == "__main__":
    main()
