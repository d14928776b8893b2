"""Rerun logging of the fluent, segmentation, model and DTW stages at the docs/design.md paths.

Every function is an observer: it takes an explicit `rr.RecordingStream` and only reads.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from observe.dtw import DtwResult
from observe.fluents import Fluents
from observe.model import DemonstrationModel, behaviour_names
from observe.segment import Segments
from world.spec import PALETTE_RGB

FLUENTS_PATH = "observe/fluents"
BEHAVIOURS_PATH = "observe/behaviours"
MODEL_PATH = "observe/model"
DTW_PATH = "observe/dtw"
FLUENT_NAMES = ("x", "y", "angle", "vx", "vy", "omega")
NAMED_FLUENTS = ("x", "y")


def _set_frame(rec: rr.RecordingStream, frame: int, period_s: float) -> None:
    rec.set_time("frame", sequence=int(frame))
    rec.set_time("time", duration=float(frame) * period_s)


def log_fluents(rec: rr.RecordingStream, fl: Fluents) -> None:
    """`observe/fluents/<track_id>/<x,y,angle,vx,vy,omega>` as Scalars columns on `frame`;
    the x and y series, which the layouts plot, are named after their track (`magenta ball 0`)
    and drawn in its colour, so a plot's legend says whose it is (each name costs a static
    chunk, about 2 kB of a reference recording's budget)."""
    frames = np.arange(fl.n_frames)
    columns = (fl.x_m, fl.y_m, fl.angle_rad, fl.vx_mps, fl.vy_mps, fl.omega_radps)
    for k, tid in enumerate(fl.track_ids):
        for name, values in zip(FLUENT_NAMES, columns, strict=True):
            ok = np.isfinite(values[:, k])
            if not ok.any():
                continue
            if name in NAMED_FLUENTS:
                rec.log(f"{FLUENTS_PATH}/{tid}/{name}",
                        rr.SeriesLines(names=f"{fl.colour[k]} {fl.shape[k]} {tid}",
                                       colors=PALETTE_RGB[fl.colour[k]]),
                        static=True)
            rec.send_columns(
                f"{FLUENTS_PATH}/{tid}/{name}",
                indexes=[
                    rr.TimeColumn("frame", sequence=frames[ok]),
                    rr.TimeColumn("time", duration=frames[ok] * fl.frame_period_s),
                ],
                columns=rr.Scalars.columns(scalars=values[ok, k]),
            )


def log_segments(rec: rr.RecordingStream, seg: Segments) -> None:
    """`observe/behaviours/<track_id>`: a TextLog at each segment start, label first."""
    for k, track_segs in enumerate(seg.segments):
        for s in track_segs:
            _set_frame(rec, s.start_frame, seg.frame_period_s)
            rec.log(
                f"{BEHAVIOURS_PATH}/{seg.track_ids[k]}",
                rr.TextLog(
                    f"{s.label.name} (frames {s.start_frame}-{s.end_frame}, "
                    f"{seg.colour[k]} {seg.shape[k]})",
                    level="INFO",
                ),
            )


def model_markdown(model: DemonstrationModel) -> str:
    """Table 4.1 style markdown: states per object and slice, then the behaviours left with."""
    names = behaviour_names(model)
    rows = model.as_table(decimals=2)
    lines = ["## Demonstration model (time slicing, thesis Table 4.1)", "",
             "| " + " | ".join(rows[0]) + " |", "|" + " --- |" * len(rows[0])]
    for k, row in enumerate(rows[1:]):
        cells = [row[0]] + [f"{c} ({names[s][k]})" if names[s][k] else c
                            for s, c in enumerate(row[1:])]
        lines.append("| " + " | ".join(cells) + " |")
    agent = ", ".join(
        "-" if not np.isfinite(a).all() else f"({a[0]:.2f}, {a[1]:.2f})" for a in model.agent_xy_m
    )
    lines += ["", f"Agent position per slice (m): {agent}"]
    return "\n".join(lines)


def log_model(rec: rr.RecordingStream, model: DemonstrationModel) -> None:
    """The demonstration model as a static markdown table at `observe/model`."""
    rec.log(
        MODEL_PATH,
        rr.TextDocument(model_markdown(model), media_type=rr.MediaType.MARKDOWN),
        static=True,
    )


def log_dtw(rec: rr.RecordingStream, result: DtwResult, name: str) -> None:
    """`observe/dtw/<name>/cost` (local cost matrix as a Tensor, its value range the matrix's
    own so a colormap spans it) and `.../path` (LineStrips2D in matrix coordinates: x = column
    j, y = row i), both static."""
    base = f"{DTW_PATH}/{name}"
    cost = result.local_cost.astype(np.float32)
    rec.log(f"{base}/cost", rr.Tensor(cost, dim_names=("i", "j"),
                                      value_range=(float(cost.min()), float(cost.max()))),
            static=True)
    rec.log(
        f"{base}/path",
        rr.LineStrips2D([result.path[:, ::-1].astype(np.float32)],
                        labels=[f"cost {result.cost:.3f}"]),
        static=True,
    )
