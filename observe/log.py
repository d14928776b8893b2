"""Rerun logging of an observation at the docs/design.md paths, the re-logging of a recording read
back (frames, scene, truth), and the blueprint of an observed recording.

Every function is an observer: it takes an explicit `rr.RecordingStream` and only reads.
Per-frame data goes out as columns (`send_columns`), one chunk per entity.
"""

from __future__ import annotations

import json
from typing import Any

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from observe.dtw import DtwResult
from observe.io import RecordedEpisode
from observe.pipeline import Observation, Scores
from observe.records import AGENT
from observe.stage_log import (
    BEHAVIOURS_PATH as OBSERVED_BEHAVIOURS_PATH,
)
from observe.stage_log import (
    DTW_PATH,
    FLUENTS_PATH,
    MODEL_PATH,
    log_dtw,
    log_fluents,
    log_model,
    log_segments,
)
from world.errors import ImitateError
from world.record import BEHAVIOURS_PATH, IMAGE_PATH, OBJECTS_PATH, SCENE_PATH
from world.render import HAND_RGB, PUSHER_RGB
from world.spec import PALETTE_RGB

DETECTIONS_PATH = "observe/detections"
TRACKS_PATH = "observe/tracks"
SCORES_PATH = "observe/scores"
TRAIL_FRAMES = 30
DTW_NAME = "perception_vs_truth"
AGENT_RGB = {"hand": HAND_RGB, "pusher": PUSHER_RGB}


def _indexes(frames: np.ndarray, period_s: float) -> list[rr.TimeColumn]:
    return [
        rr.TimeColumn("frame", sequence=frames),
        rr.TimeColumn("time", duration=frames * period_s),
    ]


def _rgb_of(colour: str) -> tuple[int, int, int]:
    return PALETTE_RGB.get(colour) or AGENT_RGB.get(colour) or (255, 255, 255)


def log_frames(rec: rr.RecordingStream, frames: np.ndarray, period_s: float) -> None:
    """`camera/image`: each RGB frame losslessly as PNG on `frame` and `time`."""
    for t, rgb in enumerate(frames):
        ok, png = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        if not ok:
            raise ImitateError(f"PNG encoding of frame {t} failed")
        rec.set_time("frame", sequence=t)
        rec.set_time("time", duration=t * period_s)
        rec.log(IMAGE_PATH, rr.EncodedImage(contents=png.tobytes(), media_type="image/png"))


def log_recorded(rec: rr.RecordingStream, recorded: RecordedEpisode) -> None:
    """What a recording read back holds, logged again: frames, the scene document and the
    truth (points where logged, behaviour changes with their original text)."""
    period_s = recorded.frame_period_s
    log_frames(rec, recorded.frames, period_s)
    if recorded.spec is not None:
        rec.log(SCENE_PATH, rr.TextDocument(recorded.spec.to_json(), media_type="text/plain"),
                static=True)
    truth = recorded.truth
    if truth is None:
        return
    colours = {o.name: o.colour for o in recorded.spec.objects} if recorded.spec else {}
    series = [(name, truth.xy_px[:, i], _rgb_of(colours.get(name, "")))
              for i, name in enumerate(truth.names)]
    if truth.agent != "none":
        series.append((truth.agent, truth.agent_xy_px, None))
    for name, xy, rgb in series:
        ok = np.flatnonzero(np.isfinite(xy[:, 0]))
        if not ok.size:
            continue
        cols = {"positions": xy[ok], "labels": [name] * ok.size}
        if rgb is not None:
            cols["colors"] = [rgb] * ok.size
        rec.send_columns(f"{OBJECTS_PATH}/{name}", indexes=_indexes(ok, period_s),
                         columns=rr.Points2D.columns(**cols))
    for name, changes in zip(truth.names, truth.behaviour_texts, strict=True):
        for frame, text in changes:
            rec.set_time("frame", sequence=frame)
            rec.set_time("time", duration=frame * period_s)
            rec.log(f"{BEHAVIOURS_PATH}/{name}", rr.TextLog(text, level=rr.TextLogLevel.INFO))


def _log_detections(rec: rr.RecordingStream, obs: Observation) -> None:
    """`observe/detections`: every frame's object and agent boxes, label 'colour shape'."""
    half, centre, colour, label, counts = [], [], [], [], []
    for dets in obs.detections:
        found = list(dets.objects) + ([dets.agent] if dets.agent is not None else [])
        counts.append(len(found))
        for d in found:
            x, y, w, h = d.bbox_xywh_px
            half.append((0.5 * w, 0.5 * h))
            centre.append((x + 0.5 * w - 0.5, y + 0.5 * h - 0.5))  # pixel centres at integers
            colour.append(_rgb_of(d.colour))
            label.append(d.colour if d.shape == AGENT else f"{d.colour} {d.shape}")
    if not half:
        return
    frames = np.arange(len(obs.detections))
    rec.send_columns(
        DETECTIONS_PATH,
        indexes=_indexes(frames, obs.tracks.frame_period_s),
        columns=rr.Boxes2D.columns(half_sizes=half, centers=centre, colors=colour,
                                   labels=label).partition(counts),
    )


def _log_tracks(rec: rr.RecordingStream, obs: Observation) -> None:
    """`observe/tracks/<id>`: the pixel centre where seen, label 'colour shape' (shown even
    where a view hides other labels, `camera_overlay`); `.../trail`: the last `TRAIL_FRAMES`
    seen positions as one line strip per frame."""
    tracks = obs.tracks
    period_s = tracks.frame_period_s
    for k, tid in enumerate(tracks.track_ids):
        seen = np.flatnonzero(tracks.visible[:, k])
        if not seen.size:
            continue
        xy = tracks.xy_px[seen, k]
        rgb = _rgb_of(tracks.colour[k])
        name = f"{tracks.colour[k]} {tracks.shape[k]}"
        rec.send_columns(
            f"{TRACKS_PATH}/{tid}",
            indexes=_indexes(seen, period_s),
            columns=rr.Points2D.columns(positions=xy, labels=[name] * seen.size,
                                        colors=[rgb] * seen.size,
                                        show_labels=[True] * seen.size),
        )
        first = np.searchsorted(seen, seen - TRAIL_FRAMES + 1)
        strips = [xy[a : b + 1] for b, a in enumerate(first)]
        rec.send_columns(
            f"{TRACKS_PATH}/{tid}/trail",
            indexes=_indexes(seen, period_s),
            columns=rr.LineStrips2D.columns(strips=strips, colors=[rgb] * seen.size),
        )


def observe_report(obs: Observation, scores: Scores | None) -> dict[str, Any]:
    """The `observe` block of every report that perceives (`observe`, `demo --observe`,
    `run`): speed (perception only), scores, the model's size, one entry per track (its
    `final_bin` the colour of the bin it ended in, as perception tells bins apart)."""
    tracks = obs.tracks
    report: dict[str, Any] = {
        "frames": obs.n_frames,
        "perception": obs.perception,
        "frames_per_second": round(obs.n_frames / max(obs.seconds, 1e-9), 1),
        "stage_seconds": {k: round(v, 4) for k, v in obs.stage_seconds.items()},
        "observe_seconds": round(obs.seconds, 4),
        "tracks": len(tracks.track_ids),
        "demonstration_states": obs.model.n_slices,
        "objects": [
            {"track_id": int(tid), "colour": tracks.colour[k], "shape": tracks.shape[k],
             "frames_seen": int(tracks.visible[:, k].sum()),
             "final_bin": (tracks.bins[b].colour if (b := int(tracks.in_bin[-1, k])) >= 0
                           else None)}
            for k, tid in enumerate(tracks.track_ids)
        ],
    }
    if scores is not None:
        report.update(scores_dict(scores))
    return report


def _rounded(value: float) -> float | None:
    """Six decimals for reading; None for NaN (nothing to score), which JSON cannot hold."""
    return round(float(value), 6) if np.isfinite(value) else None


def scores_dict(scores: Scores) -> dict:
    """The scores as the report holds them (rounded for reading, counts kept exact)."""
    t = scores.tracking
    out = {"tracking": {"mota": _rounded(t.mota), "idf1": _rounded(t.idf1),
                        "id_switches": t.id_switches,
                        "position_error_px": _rounded(t.position_error_px),
                        "matches": t.matches, "misses": t.misses,
                        "false_positives": t.false_positives, "targets": t.targets}}
    if scores.segmentation is not None:
        s = scores.segmentation
        out["segmentation"] = {"frame_accuracy": _rounded(s.frame_accuracy),
                               "changepoint_f1": _rounded(s.changepoint_f1),
                               "tol_frames": s.tol_frames,
                               "changepoints_true": s.changepoints_true,
                               "changepoints_pred": s.changepoints_pred,
                               "changepoints_matched": s.changepoints_matched}
    return out


def log_observation(rec: rr.RecordingStream, obs: Observation, scores: Scores | None = None,
                    alignment: DtwResult | None = None) -> None:
    """Detections, tracks with trails, fluents, behaviour segments, the demonstration model
    (Table 4.1 style), the DTW alignment to truth and the scores, at the docs/design.md paths."""
    _log_detections(rec, obs)
    _log_tracks(rec, obs)
    log_fluents(rec, obs.fluents)
    log_segments(rec, obs.segments)
    log_model(rec, obs.model)
    if alignment is not None:
        log_dtw(rec, alignment, DTW_NAME)
    if scores is not None:
        rec.log(SCORES_PATH, rr.TextDocument(json.dumps(scores_dict(scores), indent=2,
                                                        sort_keys=True),
                                             media_type="text/plain"), static=True)


def observe_blueprint(track_ids: tuple[int, ...], with_truth: bool,
                      *more: rrb.Container) -> rrb.Blueprint:
    """`observe_layout` alone, or as the first of tabs with `more` layouts beside it."""
    layout = observe_layout(track_ids, with_truth)
    if more:
        layout = rrb.Tabs(layout, *more)
    return rrb.Blueprint(layout, collapse_panels=True)


def camera_overlay(name: str, with_truth: bool) -> rrb.Spatial2DView:
    """The camera frame with detections, tracks (and truth points) over it. Only the tracks are
    labelled (their own rows say so, which beats the view's defaults): a detection's box, its
    track and the truth point sit on one spot, and three labels there would draw over one
    another. (Defaults rather than per-entity overrides: each override costs about 9 kB of
    blueprint in every recording.)"""
    contents = [f"/{IMAGE_PATH}", f"/{DETECTIONS_PATH}", f"/{TRACKS_PATH}/**"]
    if with_truth:
        contents.append(f"/{OBJECTS_PATH}/**")
    return rrb.Spatial2DView(
        name=name, origin="/", contents=contents,
        defaults=[rr.Points2D.from_fields(show_labels=False),
                  rr.Boxes2D.from_fields(show_labels=False)],
    )


def observe_layout(track_ids: tuple[int, ...], with_truth: bool) -> rrb.Container:
    """The frame with truth points, detections and tracks overlaid; x and y fluents of every
    track; perceived (and truth) behaviour logs; the demonstration table, scores, scene."""

    def fluents(axis: str) -> list[str]:
        return [f"/{FLUENTS_PATH}/{tid}/{axis}" for tid in track_ids]

    logs = [rrb.TextLogView(name="perceived behaviours", origin=f"/{OBSERVED_BEHAVIOURS_PATH}")]
    docs = [rrb.TextDocumentView(name="demonstration model", origin=f"/{MODEL_PATH}")]
    if with_truth:
        logs.append(rrb.TextLogView(name="truth behaviours", origin=f"/{BEHAVIOURS_PATH}"))
        docs += [rrb.TextDocumentView(name="scores", origin=f"/{SCORES_PATH}"),
                 rrb.TensorView(name="DTW cost: perception vs truth",
                                origin=f"/{DTW_PATH}/{DTW_NAME}/cost",
                                scalar_mapping=rrb.TensorScalarMapping(colormap="viridis"))]
    return rrb.Horizontal(
        rrb.Vertical(
            camera_overlay("camera + truth + tracks" if with_truth else "camera + tracks",
                           with_truth),
            rrb.Horizontal(
                rrb.TimeSeriesView(name="x (m)", origin="/", contents=fluents("x")),
                rrb.TimeSeriesView(name="y (m)", origin="/", contents=fluents("y")),
            ),
            row_shares=[3, 2],
        ),
        rrb.Vertical(*logs, *docs),
        column_shares=[3, 2],
        name="perception",
    )
