"""Reading a recording back: frames, scene, camera model and ground truth from an `.rrd` file.

Only rerun's own reader (`rerun.chunk.RrdReader`) touches the file. Frames come from the
`camera/image` PNG blobs (or H.264 VideoStream samples, decoded with PyAV) on the `frame`
timeline; the scene from the `world/scene` text document; truth (when the recording has it) from
the paths `world/truth/objects/<name>`
(pixel points, logged only where at least a third of the object is visible) and
`world/truth/behaviours/<name>` (a TextLog at each label change, text starting with the label).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

from world.camera import CameraModel
from world.episode import Episode
from world.errors import ImitateError
from world.quiet import captured_stderr
from world.record import (
    ACTION_PATH,
    BEHAVIOURS_PATH,
    IMAGE_PATH,
    OBJECTS_PATH,
    REWARD_PATH,
    SCENE_PATH,
    STATE_PATH,
    SUCCESS_PATH,
)
from world.render import camera_for
from world.spec import SceneSpec, scene_from_text
from world.truth import MIN_VISIBLE_FRAC
from world.vocabulary import Behaviour

DEFAULT_PX_PER_M = 100.0
AGENT_NAMES = ("hand", "pusher")
_CONTENT = (
    f"/{IMAGE_PATH}",
    f"/{SCENE_PATH}",
    f"/{OBJECTS_PATH}/**",
    f"/{BEHAVIOURS_PATH}/**",
)


@dataclass(frozen=True)
class RecordedTruth:
    """Ground truth as a recording holds it, per frame, in pixels.

    `xy_px` (T, N, 2) is NaN where the object was not logged (less than a third visible);
    `labels` (T, N) are `Behaviour` codes carried forward from each logged change (-1 before
    the first, or for an object without a behaviour log). `agent_xy_px` (T, 2) is NaN where
    the agent was not logged (or there is none).
    """

    names: tuple[str, ...]
    xy_px: np.ndarray
    labels: np.ndarray
    agent: str
    agent_xy_px: np.ndarray
    behaviour_texts: tuple[tuple[tuple[int, str], ...], ...]  # per object: (frame, text)

    @property
    def has_labels(self) -> bool:
        return bool(self.labels.size) and bool((self.labels >= 0).all())


@dataclass(frozen=True)
class RecordedEpisode:
    """What perception may use from a recording (frames, camera, frame period) and, apart,
    what only scoring may use (truth). `spec` is None when the recording has no scene doc."""

    path: Path
    frames: np.ndarray  # (T, H, W, 3) uint8 RGB
    spec: SceneSpec | None
    camera: CameraModel
    frame_period_s: float
    truth: RecordedTruth | None

    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])


def _fail(path: Path, why: str, fix: str) -> ImitateError:
    return ImitateError(f"cannot read recording {str(path)!r}: {why}; {fix}")


def _unreadable(path: Path, exc: Exception) -> ImitateError:
    detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return _fail(path, f"it is not a readable Rerun .rrd file ({detail})",
                 "give an .rrd file written by Rerun (e.g. by `imitate demo`); if it was "
                 "cut short, record it again")


def open_stream(path: Path):
    """The recording's chunk stream, read through the footer's manifest (20-40x faster than a
    scan). A file without the footer was cut short: one cut at a message boundary, or inside
    a message's header, would otherwise scan as a complete recording with fewer frames. Every
    unreadable case becomes one `ImitateError` line."""
    if path.is_symlink() and not path.exists():
        raise _fail(path, "it is a symbolic link that leads nowhere (a loop, or its target is "
                    "gone)", "give the path of the recording itself")
    if not path.exists():
        raise _fail(path, "the file does not exist", "give the path of an .rrd file, e.g. one "
                    "written by `imitate demo`")
    if not path.is_file():
        raise _fail(path, "it is not a file", "give the path of an .rrd file")
    try:
        with warnings.catch_warnings(), captured_stderr():
            warnings.simplefilter("ignore")  # Rerun warns of the missing footer; we raise
            reader = RrdReader(path)
            if not reader.recordings():
                raise _fail(path, "it holds no recording", "record one with `imitate demo`")
            try:
                return reader.store().stream()
            except (ValueError, RuntimeError):
                raise _fail(path, "it ends without Rerun's stream footer: it was cut short",
                            "record it again (a whole file from an older Rerun reads after "
                            "`rerun rrd migrate FILE`)") from None
    except (RuntimeError, OSError) as exc:
        raise _unreadable(path, exc) from None


def _chunks(path: Path) -> list:
    stream = open_stream(path)
    try:
        with captured_stderr():
            return stream.filter(content=list(_CONTENT)).to_chunks()
    except (RuntimeError, OSError) as exc:
        raise _unreadable(path, exc) from None


def check_readable(path: Path) -> int:
    """Read every chunk of a recording that ends with its stream footer (a damaged one fails
    in the middle, a truncated one at its end); returns the number of chunks, or raises one
    `ImitateError` line."""
    stream = open_stream(path)
    try:
        with captured_stderr():
            n = sum(1 for _ in stream)
    except (RuntimeError, OSError) as exc:
        raise _unreadable(path, exc) from None
    if n == 0:
        raise _fail(path, "it holds no data", "record one with `imitate demo`")
    return n


def column(batch: pa.RecordBatch, name: str) -> pa.Array | None:
    """A component or timeline column of a chunk's record batch, or None."""
    i = batch.schema.get_field_index(name)
    return None if i < 0 else batch.column(i)


def frame_numbers(batch: pa.RecordBatch) -> np.ndarray | None:
    """The `frame` timeline of a chunk's record batch, or None."""
    col = column(batch, "frame")
    return None if col is None else col.to_numpy(zero_copy_only=False).astype(np.int64)


def first_values(col: pa.Array) -> list:
    """The first instance of each row of a list column (None for empty or null rows)."""
    return [row[0] if row else None for row in col.to_pylist()]


def _decode(blob: bytes) -> np.ndarray | None:
    """RGB of one encoded image, or None if it does not decode."""
    img = cv2.imdecode(np.frombuffer(blob, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        return None
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _blobs(batch: pa.RecordBatch, component: str = "EncodedImage:blob") -> list[bytes | None]:
    """Each row's first blob as bytes, straight from the Arrow buffers."""
    col = column(batch, component)
    if col is None:
        return [None] * batch.num_rows
    out: list[bytes | None] = []
    for row in col:
        inner = row.values if row.is_valid else None
        if inner is None or len(inner) == 0:
            out.append(None)
            continue
        out.append(inner[0].values.to_numpy(zero_copy_only=False).tobytes())
    return out


def _decode_video(path: Path, samples: list[bytes]) -> list[np.ndarray]:
    """The frames of a `camera/image` VideoStream, one per sample, in order."""
    from world.video import decode_h264

    try:
        decoded = decode_h264(samples)
    except ImitateError as exc:
        raise _fail(path, f"its {IMAGE_PATH} video does not decode ({exc})",
                    "record it again") from None
    if len(decoded) != len(samples):
        raise _fail(path, f"its {IMAGE_PATH} video decodes to {len(decoded)} frames for "
                    f"{len(samples)} samples", "record it again (one sample per frame)")
    return decoded


def _read_frames(path: Path, images: list[pa.RecordBatch]) -> tuple[np.ndarray, np.ndarray]:
    """(T, H, W, 3) RGB frames in frame order and the `time` of each (seconds, NaN if absent):
    PNG images, or H.264 samples of a VideoStream (`imitate demo --video`)."""
    by_frame: dict[int, tuple[bytes, float]] = {}
    video = False
    for batch in images:
        frames = frame_numbers(batch)
        if frames is None:
            continue
        time_col = column(batch, "time")
        times = (time_col.to_numpy(zero_copy_only=False).astype("timedelta64[ns]")
                 .astype(np.int64) * 1e-9
                 if time_col is not None else np.full(len(frames), np.nan))
        is_video = column(batch, "VideoStream:sample") is not None
        video |= is_video
        blobs = _blobs(batch, "VideoStream:sample" if is_video else "EncodedImage:blob")
        for f, t, blob in zip(frames, times, blobs, strict=True):
            if blob is not None:
                by_frame[int(f)] = (blob, float(t))
    if not by_frame:
        raise _fail(path, f"it has no {IMAGE_PATH} frames on the `frame` timeline",
                    "observe a recording that holds camera frames, e.g. one written by "
                    "`imitate demo`")
    order = sorted(by_frame)
    if order != list(range(len(order))):
        raise _fail(path, f"its {IMAGE_PATH} frames are numbered {order[0]}..{order[-1]} with "
                    f"gaps or an offset ({len(order)} frames)",
                    "log one image per frame from frame 0 on")
    if video:
        decoded = _decode_video(path, [by_frame[f][0] for f in order])
        return np.stack(decoded), np.array([by_frame[f][1] for f in order])
    with captured_stderr() as said:  # libpng writes its complaint to fd 2 itself
        decoded = [_decode(by_frame[f][0]) for f in order]
    bad = next((f for f, img in zip(order, decoded, strict=True) if img is None), None)
    if bad is not None:
        said_line = said.first("libpng")
        detail = f" ({said_line.split(':', 1)[-1].strip()})" if said_line else ""
        raise _fail(path, f"the camera/image at frame {bad} is not a decodable image{detail}",
                    "record it again")
    shape = decoded[0].shape
    if any(d.shape != shape for d in decoded):
        raise _fail(path, "its camera images differ in size", "log frames of one size")
    return np.stack(decoded), np.array([by_frame[f][1] for f in order])


def _read_spec(path: Path, docs: list[pa.RecordBatch]) -> SceneSpec | None:
    for batch in docs:
        col = column(batch, "TextDocument:text")
        if col is None:
            continue
        for text in first_values(col):
            if text is None:
                continue
            try:
                return scene_from_text(text, "json", "the document")
            except ImitateError as exc:
                raise _fail(path, f"its {SCENE_PATH} document is not a valid scene ({exc})",
                            "record it again with `imitate demo`") from None
    return None


def _label_code(text: str) -> int:
    """The `Behaviour` code a truth TextLog starts with ('carried: ...' -> carried)."""
    word = text.split(":", 1)[0].strip().split(" ", 1)[0]
    try:
        return int(Behaviour[word])
    except KeyError:
        return -1


def _read_truth(points: dict[str, list[pa.RecordBatch]], logs: dict[str, list[pa.RecordBatch]],
                spec: SceneSpec | None, n_frames: int) -> RecordedTruth | None:
    if not points:
        return None
    if spec is not None:
        spec_names = [o.name for o in spec.objects]
        names = [n for n in spec_names if n in points]
        names += sorted(n for n in points if n not in spec_names and n not in AGENT_NAMES)
    else:
        names = sorted(n for n in points if n not in AGENT_NAMES)
    agents = [n for n in AGENT_NAMES if n in points]
    agent = agents[0] if agents else "none"

    def xy_of(name: str) -> np.ndarray:
        xy = np.full((n_frames, 2), np.nan)
        for batch in points.get(name, ()):
            frames, col = frame_numbers(batch), column(batch, "Points2D:positions")
            if frames is None or col is None:
                continue
            for f, p in zip(frames, first_values(col), strict=True):
                if p is not None and 0 <= f < n_frames:
                    xy[f] = p
        return xy

    labels = np.full((n_frames, len(names)), -1, np.int8)
    texts: list[tuple[tuple[int, str], ...]] = []
    for i, name in enumerate(names):
        changes: list[tuple[int, str]] = []
        for batch in logs.get(name, ()):
            frames, col = frame_numbers(batch), column(batch, "TextLog:text")
            if frames is None or col is None:
                continue
            changes += [(int(f), t) for f, t in zip(frames, first_values(col), strict=True)
                        if t is not None and 0 <= f < n_frames]
        changes.sort(key=lambda c: c[0])
        for f, text in changes:
            labels[f:, i] = _label_code(text)
        texts.append(tuple(changes))
    xy = (np.stack([xy_of(n) for n in names], axis=1) if names
          else np.full((n_frames, 0, 2), np.nan))
    return RecordedTruth(
        names=tuple(names),
        xy_px=xy,
        labels=labels,
        agent=agent,
        agent_xy_px=xy_of(agent) if agents else np.full((n_frames, 2), np.nan),
        behaviour_texts=tuple(texts),
    )


def _frame_period_s(path: Path, spec: SceneSpec | None, times_s: np.ndarray) -> float:
    if spec is not None:
        return spec.physics.frame_period_s
    ok = np.isfinite(times_s)
    if ok.sum() >= 2:
        idx = np.flatnonzero(ok)
        period = (times_s[idx[-1]] - times_s[idx[0]]) / (idx[-1] - idx[0])
        if period > 0:
            return float(period)
    raise _fail(path, "its frame period is unknown (no scene document and fewer than two "
                "frames on the `time` timeline)", "log frames on the `time` timeline too")


def read_recording(path: str | Path) -> RecordedEpisode:
    """Frames (decoded from PNG, frame order), scene, camera and truth of a recording."""
    path = Path(path)
    images: list[pa.RecordBatch] = []
    docs: list[pa.RecordBatch] = []
    points: dict[str, list[pa.RecordBatch]] = {}
    logs: dict[str, list[pa.RecordBatch]] = {}
    for chunk in _chunks(path):
        entity = chunk.entity_path.lstrip("/")
        batch = chunk.to_record_batch()
        if entity == IMAGE_PATH:
            images.append(batch)
        elif entity == SCENE_PATH:
            docs.append(batch)
        elif entity.startswith(OBJECTS_PATH + "/"):
            points.setdefault(entity[len(OBJECTS_PATH) + 1 :], []).append(batch)
        elif entity.startswith(BEHAVIOURS_PATH + "/"):
            logs.setdefault(entity[len(BEHAVIOURS_PATH) + 1 :], []).append(batch)
    frames, times_s = _read_frames(path, images)
    spec = _read_spec(path, docs)
    t_n, h, w = frames.shape[:3]
    if spec is not None:
        camera = camera_for(spec)
        if (camera.width_px, camera.height_px) != (w, h):
            raise _fail(path, f"its frames are {w}x{h} px but its scene's camera is "
                        f"{camera.width_px}x{camera.height_px} px", "record it again")
    else:
        camera = CameraModel(w, h, DEFAULT_PX_PER_M, 0.0, h / DEFAULT_PX_PER_M)
    return RecordedEpisode(
        path=path,
        frames=frames,
        spec=spec,
        camera=camera,
        frame_period_s=_frame_period_s(path, spec, times_s),
        truth=_read_truth(points, logs, spec, t_n),
    )


def _as_logged(xy_px: np.ndarray) -> np.ndarray:
    """Pixel points as a recording stores them (Points2D positions are float32)."""
    return xy_px.astype(np.float32).astype(np.float64)


def recorded_truth(episode: Episode) -> RecordedTruth:
    """An episode's truth as its recording holds it (points only where at least a third of an
    object shows, labels per frame), so a fresh episode is scored like one read back."""
    truth, camera = episode.truth, episode.camera
    xy = _as_logged(camera.to_px(truth.xy_m))
    xy[truth.visible_frac < MIN_VISIBLE_FRAC] = np.nan
    agent_xy = np.full((episode.n_frames, 2), np.nan)
    if truth.agent != "none":
        uv = camera.to_px(truth.agent_xy_m)
        inside = ((uv[:, 0] >= -0.5) & (uv[:, 0] < camera.width_px - 0.5)
                  & (uv[:, 1] >= -0.5) & (uv[:, 1] < camera.height_px - 0.5))
        agent_xy[inside] = _as_logged(uv[inside])
    return RecordedTruth(
        names=tuple(truth.names),
        xy_px=xy,
        labels=np.asarray(truth.label, dtype=np.int8).copy(),
        agent=truth.agent,
        agent_xy_px=agent_xy,
        behaviour_texts=tuple(() for _ in truth.names),
    )


@dataclass(frozen=True)
class RecordedAgentData:
    """The per-frame agent data of a recording (`world.state`'s names and order): T rows of
    observation.state and action, the task reward and success (0/1) per frame."""

    state_names: tuple[str, ...]
    states: np.ndarray  # (T, S) float64
    action_names: tuple[str, ...]
    actions: np.ndarray  # (T, A) float64
    rewards: np.ndarray  # (T,)
    successes: np.ndarray  # (T,) bool


def _scalar_rows(batches: list[pa.RecordBatch], n_frames: int, width: int) -> np.ndarray:
    """(n_frames, width) of a Scalars entity's rows by `frame` (NaN where none was logged)."""
    out = np.full((n_frames, width), np.nan)
    for batch in batches:
        frames, col = frame_numbers(batch), column(batch, "Scalars:scalars")
        if frames is None or col is None:
            continue
        for f, row in zip(frames, col.to_pylist(), strict=True):
            if row is not None and len(row) == width and 0 <= f < n_frames:
                out[f] = row
    return out


def read_agent_data(path: str | Path) -> RecordedAgentData:
    """The `world/state`, `world/action`, `world/reward` and `world/success` scalars of a
    recording, with the names the `world/episode` summary lists."""
    import json

    from world.record import EPISODE_PATH

    path = Path(path)
    stream = open_stream(path)
    content = [f"/{p}" for p in (STATE_PATH, ACTION_PATH, REWARD_PATH, SUCCESS_PATH,
                                 EPISODE_PATH)]
    series: dict[str, list[pa.RecordBatch]] = {}
    summary = None
    try:
        with captured_stderr():
            chunks = stream.filter(content=content).to_chunks()
    except (RuntimeError, OSError) as exc:
        raise _unreadable(path, exc) from None
    for chunk in chunks:
        entity = chunk.entity_path.lstrip("/")
        batch = chunk.to_record_batch()
        if entity == EPISODE_PATH:
            text = next((t for t in first_values(column(batch, "TextDocument:text"))
                         if t is not None), None)
            summary = json.loads(text) if text is not None else summary
        else:
            series.setdefault(entity, []).append(batch)
    if summary is None or "state_names" not in summary or REWARD_PATH not in series:
        raise _fail(path, "it holds no per-frame agent data (world/state, world/action, "
                    "world/reward)", "record it again with this version of `imitate demo`")
    n = int(summary["frames"])
    state_names, action_names = tuple(summary["state_names"]), tuple(summary["action_names"])
    return RecordedAgentData(
        state_names=state_names,
        states=_scalar_rows(series.get(STATE_PATH, []), n, len(state_names)),
        action_names=action_names,
        actions=_scalar_rows(series.get(ACTION_PATH, []), n, len(action_names)),
        rewards=_scalar_rows(series[REWARD_PATH], n, 1)[:, 0],
        successes=_scalar_rows(series.get(SUCCESS_PATH, []), n, 1)[:, 0] > 0.5,
    )
