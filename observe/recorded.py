"""Reading perception's outputs back from a recording: what `imitate demo --observe` or
`imitate observe` logged at the docs/design.md paths, so a regression test can compare a fresh run
of perception on the recorded frames with what was recorded.

Only rerun's own reader (`rerun.chunk.RrdReader`) touches the file. Read back are
`observe/tracks/<track_id>` (Points2D pixel centres, label 'colour shape', logged only where
the track was seen), `observe/behaviours/<track_id>` (a TextLog at each segment start, text
starting with the label), the `observe/model` demonstration table and the `observe/scores`
document. The number of frames comes from the `camera/image` frame index (PNG blobs not loaded).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from observe.io import column, first_values, frame_numbers, open_stream
from observe.log import SCORES_PATH, TRACKS_PATH
from observe.stage_log import BEHAVIOURS_PATH, MODEL_PATH
from world.errors import ImitateError
from world.record import IMAGE_PATH

_CONTENT = (
    f"/{TRACKS_PATH}/**",
    f"/{BEHAVIOURS_PATH}/**",
    f"/{MODEL_PATH}",
    f"/{SCORES_PATH}",
)


@dataclass(frozen=True)
class RecordedPerception:
    """Perception's outputs as a recording holds them, tracks in ascending id order.

    `xy_px` (T, K, 2) is NaN where track k was not logged (not seen); Points2D positions are
    float32 in the file. `segment_starts[k]` is track k's (frame, label) per segment start and
    `segment_texts[k]` the full TextLog texts. `model_text` and `scores` are None when the
    recording lacks them.
    """

    path: Path
    track_ids: tuple[int, ...]
    track_labels: tuple[str, ...]  # 'colour shape' per track
    xy_px: np.ndarray
    segment_starts: tuple[tuple[tuple[int, str], ...], ...]
    segment_texts: tuple[tuple[str, ...], ...]
    model_text: str | None
    scores: dict | None

    @property
    def n_frames(self) -> int:
        return int(self.xy_px.shape[0])

    @property
    def visible(self) -> np.ndarray:
        """(T, K) bool: the track was logged at that frame."""
        return np.isfinite(self.xy_px[..., 0])


def _fail(path: Path, why: str, fix: str) -> ImitateError:
    return ImitateError(f"cannot read perception from {str(path)!r}: {why}; {fix}")


def _stream(path: Path):
    if not path.is_file():
        raise _fail(path, "there is no such file", "give the path of an .rrd recording")
    return open_stream(path)


def _n_frames(path: Path) -> int:
    """One more than the last `camera/image` frame (only the frame index is read)."""
    last = -1
    chunks = _stream(path).filter(content=f"/{IMAGE_PATH}",
                                  components="EncodedImage:media_type").to_chunks()
    if not chunks:  # a video recording: the frame index of its samples
        chunks = _stream(path).filter(content=f"/{IMAGE_PATH}",
                                      components="VideoStream:sample").to_chunks()
    for chunk in chunks:
        frames = frame_numbers(chunk.to_record_batch())
        if frames is not None and frames.size:
            last = max(last, int(frames.max()))
    if last < 0:
        raise _fail(path, f"it has no {IMAGE_PATH} frames on the `frame` timeline",
                    "read a recording written by `imitate demo --observe`")
    return last + 1


def _text_of(batches: list[pa.RecordBatch], component: str) -> str | None:
    for batch in batches:
        col = column(batch, component)
        if col is not None:
            for text in first_values(col):
                if text is not None:
                    return text
    return None


def read_perception(path: str | Path) -> RecordedPerception:
    """Tracks, behaviour segment starts, demonstration table and scores of a recording."""
    path = Path(path)
    n_frames = _n_frames(path)
    points: dict[int, list[pa.RecordBatch]] = {}
    logs: dict[int, list[pa.RecordBatch]] = {}
    docs: dict[str, list[pa.RecordBatch]] = {}
    for chunk in _stream(path).filter(content=list(_CONTENT)).to_chunks():
        entity = chunk.entity_path.lstrip("/")
        batch = chunk.to_record_batch()
        for base, into in ((TRACKS_PATH, points), (BEHAVIOURS_PATH, logs)):
            if entity.startswith(base + "/"):
                leaf = entity[len(base) + 1:]
                if "/" in leaf:  # a child such as the trail
                    continue
                if not leaf.isdigit():
                    raise _fail(path, f"entity {entity!r} does not end in a track id",
                                f"log tracks as {base}/<integer id>")
                into.setdefault(int(leaf), []).append(batch)
        if entity in (MODEL_PATH, SCORES_PATH):
            docs.setdefault(entity, []).append(batch)
    if not points:
        raise _fail(path, f"it has no {TRACKS_PATH}/<id> entities",
                    "record perception too: `imitate demo --observe` or `imitate observe`")

    ids = tuple(sorted(points))
    xy = np.full((n_frames, len(ids), 2), np.nan)
    labels: list[str] = []
    for k, tid in enumerate(ids):
        label = ""
        for batch in points[tid]:
            frames, pos = frame_numbers(batch), column(batch, "Points2D:positions")
            lab = column(batch, "Points2D:labels")
            if frames is None or pos is None:
                continue
            for f, p in zip(frames, first_values(pos), strict=True):
                if p is not None and 0 <= f < n_frames:
                    xy[f, k] = p
            if lab is not None and not label:
                label = next((t for t in first_values(lab) if t), "")
        labels.append(label)

    starts: list[tuple[tuple[int, str], ...]] = []
    texts: list[tuple[str, ...]] = []
    for tid in ids:
        changes: list[tuple[int, str]] = []
        for batch in logs.get(tid, ()):
            frames, col = frame_numbers(batch), column(batch, "TextLog:text")
            if frames is not None and col is not None:
                changes += [(int(f), t) for f, t in zip(frames, first_values(col), strict=True)
                            if t is not None]
        changes.sort(key=lambda c: c[0])
        starts.append(tuple((f, t.split(" ", 1)[0]) for f, t in changes))
        texts.append(tuple(t for _, t in changes))

    scores_text = _text_of(docs.get(SCORES_PATH, []), "TextDocument:text")
    return RecordedPerception(
        path=path,
        track_ids=ids,
        track_labels=tuple(labels),
        xy_px=xy,
        segment_starts=tuple(starts),
        segment_texts=tuple(texts),
        model_text=_text_of(docs.get(MODEL_PATH, []), "TextDocument:text"),
        scores=json.loads(scores_text) if scores_text is not None else None,
    )
