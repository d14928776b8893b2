"""Rerun logging of an `Episode` at the entity paths of docs/design.md, and verified atomic `.rrd`
saving.

Logging is an observer: `log_episode` takes an explicit `rr.RecordingStream` and only reads the
episode. Points are in the camera model's pixel coordinates (pixel centres at integers, as
`CameraModel.to_px` gives them), so tools can map them back with `CameraModel.to_m`.
"""

from __future__ import annotations

import hashlib
import json
import uuid
import warnings
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from world.episode import Episode
from world.errors import EnvironmentFailure, ImitateError
from world.files import AtomicFiles
from world.quiet import captured_stderr
from world.render import HAND_RGB, PUSHER_RGB, SKY_RGB
from world.spec import PALETTE_RGB
from world.truth import MIN_VISIBLE_FRAC
from world.vocabulary import Behaviour

APPLICATION_ID = "imitate"
IMAGE_PATH = "camera/image"
MASKS_PATH = "world/truth/masks"
OBJECTS_PATH = "world/truth/objects"
BEHAVIOURS_PATH = "world/truth/behaviours"
EVENTS_PATH = "world/truth/events"
PLOTS_PATH = "world/truth/plots"
SCENE_PATH = "world/scene"
EPISODE_PATH = "world/episode"
_RECORDING_NAMESPACE = uuid.UUID("6f1d6c1e-2f7a-4b8e-9a53-0c4f1f7e5a10")


def recording_id(*parts: object) -> str:
    """A recording id fixed by what made the recording: same parts, same id (so same runs give
    recordings that `rerun rrd compare` finds equal)."""
    return str(uuid.uuid5(_RECORDING_NAMESPACE, "/".join(str(p) for p in parts)))


def recording_id_for(episode: Episode) -> str:
    """A recording id fixed by task, seed and scene: same run, same id."""
    scene_sha = hashlib.sha256(episode.spec.to_json().encode()).hexdigest()[:16]
    return recording_id(episode.spec.task, episode.seed, episode.agent, scene_sha)


def _set_frame(rec: rr.RecordingStream, frame: int, period_s: float) -> None:
    rec.set_time("frame", sequence=frame)
    rec.set_time("time", duration=frame * period_s)


def _agent_inside(episode: Episode) -> np.ndarray:
    """(T,) bool: the agent's centre lies inside the image."""
    cam = episode.camera
    uv = cam.to_px(episode.truth.agent_xy_m)
    return (
        np.isfinite(uv).all(axis=1)
        & (uv[:, 0] >= -0.5)
        & (uv[:, 0] < cam.width_px - 0.5)
        & (uv[:, 1] >= -0.5)
        & (uv[:, 1] < cam.height_px - 0.5)
    )


def _log_static(episode: Episode, rec: rr.RecordingStream) -> None:
    truth = episode.truth
    n = len(truth.names)
    classes = [rr.AnnotationInfo(id=0, label="background", color=SKY_RGB)]
    classes += [
        rr.AnnotationInfo(id=i + 1, label=name, color=PALETTE_RGB[colour])
        for i, (name, colour) in enumerate(zip(truth.names, truth.colours, strict=True))
    ]
    if truth.agent != "none":
        agent_rgb = HAND_RGB if truth.agent == "hand" else PUSHER_RGB
        classes.append(rr.AnnotationInfo(id=n + 1, label=truth.agent, color=agent_rgb))
    rec.log(MASKS_PATH, rr.AnnotationContext(classes), static=True)
    rec.log(SCENE_PATH, rr.TextDocument(episode.spec.to_json(), media_type="text/plain"),
            static=True)
    summary = {
        "task": episode.spec.task,
        "seed": episode.seed,
        "agent": episode.agent,
        "frames": episode.n_frames,
        "frame_period_s": episode.frame_period_s,
        "duration_s": episode.duration_s,
        "success": episode.success,
    }
    rec.log(EPISODE_PATH, rr.TextDocument(json.dumps(summary, indent=2, sort_keys=True),
                                          media_type="text/plain"), static=True)
    for name, colour in zip(truth.names, truth.colours, strict=True):
        for axis in ("x_m", "y_m"):
            rec.log(f"{PLOTS_PATH}/{name}/{axis}",
                    rr.SeriesLines(names=f"{name} {axis}", colors=PALETTE_RGB[colour]),
                    static=True)


def _log_plots(episode: Episode, rec: rr.RecordingStream) -> None:
    """Truth x and y of every object, one column send per series."""
    truth = episode.truth
    frames = np.arange(episode.n_frames)
    indexes = [
        rr.TimeColumn("frame", sequence=frames),
        rr.TimeColumn("time", duration=frames * episode.frame_period_s),
    ]
    for i, name in enumerate(truth.names):
        for k, axis in enumerate(("x_m", "y_m")):
            rec.send_columns(f"{PLOTS_PATH}/{name}/{axis}", indexes=indexes,
                             columns=rr.Scalars.columns(scalars=truth.xy_m[:, i, k]))


def _behaviour_text(episode: Episode, t: int, i: int) -> str:
    truth = episode.truth
    label = Behaviour(int(truth.label[t, i])).name
    x, y = truth.xy_m[t, i]
    vx, vy = truth.v_mps[t, i]
    return f"{label}: {truth.names[i]} at ({x:.3f}, {y:.3f}) m, v ({vx:.2f}, {vy:.2f}) m/s"


def log_episode(episode: Episode, rec: rr.RecordingStream) -> None:
    """Log frames, masks, truth points, behaviour changes, collisions, plots and the scene."""
    truth = episode.truth
    names = truth.names
    period_s = episode.frame_period_s
    colours = [PALETTE_RGB[c] for c in truth.colours]
    uv = episode.camera.to_px(truth.xy_m)
    visible = truth.visible_frac >= MIN_VISIBLE_FRAC
    agent = truth.agent
    agent_uv = episode.camera.to_px(truth.agent_xy_m)
    agent_inside = _agent_inside(episode) if agent != "none" else np.zeros(episode.n_frames, bool)
    events_by_frame: dict[int, list] = {}
    for event in truth.events:
        events_by_frame.setdefault(event.frame, []).append(event)

    _log_static(episode, rec)
    for t in range(episode.n_frames):
        _set_frame(rec, t, period_s)
        ok, png = cv2.imencode(".png", cv2.cvtColor(episode.frames[t], cv2.COLOR_RGB2BGR))
        if not ok:
            raise ImitateError(f"PNG encoding of frame {t} failed")
        rec.log(IMAGE_PATH, rr.EncodedImage(contents=png.tobytes(), media_type="image/png"))
        rec.log(MASKS_PATH, rr.SegmentationImage(episode.masks[t], opacity=0.35))
        for i, name in enumerate(names):
            if visible[t, i]:
                rec.log(f"{OBJECTS_PATH}/{name}",
                        rr.Points2D([uv[t, i]], labels=[name], colors=[colours[i]]))
            if t == 0 or truth.label[t, i] != truth.label[t - 1, i]:
                rec.log(f"{BEHAVIOURS_PATH}/{name}",
                        rr.TextLog(_behaviour_text(episode, t, i), level=rr.TextLogLevel.INFO))
        if agent_inside[t]:
            rec.log(f"{OBJECTS_PATH}/{agent}", rr.Points2D([agent_uv[t]], labels=[agent]))
        for event in events_by_frame.get(t, ()):
            rec.log(EVENTS_PATH, rr.TextLog(
                f"collision: {event.a} with {event.b} at {event.normal_speed_mps:.2f} m/s",
                level=rr.TextLogLevel.INFO,
            ))
    _log_plots(episode, rec)


def default_blueprint(names: tuple[str, ...]) -> rrb.Blueprint:
    """The frame with masks and truth points overlaid, plots of every object's truth x and y,
    the behaviour and collision logs and the scene spec."""

    def plots(axis: str) -> list[str]:
        return [f"/{PLOTS_PATH}/{name}/{axis}" for name in names]

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(
                    name="camera + truth",
                    origin="/",
                    contents=[f"/{IMAGE_PATH}", f"/{MASKS_PATH}", f"/{OBJECTS_PATH}/**"],
                ),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="truth x (m)", origin="/", contents=plots("x_m")),
                    rrb.TimeSeriesView(name="truth y (m)", origin="/", contents=plots("y_m")),
                ),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                rrb.TextLogView(name="behaviours", origin=f"/{BEHAVIOURS_PATH}"),
                rrb.TextLogView(name="collisions", origin=f"/{EVENTS_PATH}"),
                rrb.TextDocumentView(name="scene", origin=f"/{SCENE_PATH}"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def _components(items) -> tuple[str, ...]:
    """The component names a `log` or `send_columns` call writes."""
    names: list[str] = []
    for item in items:
        batches = item.as_component_batches() if hasattr(item, "as_component_batches") else item
        names += [batch.component_descriptor().component for batch in batches]
    return tuple(sorted(names))


class OrderedStream:
    """A `rr.RecordingStream` whose chunks come out in the order they were logged.

    With the NEVER batcher Rerun holds an entity's rows apart by kind (static or temporal, the
    timelines set, the components written) until a flush, and then emits those buckets in hash
    order: an entity logged with two kinds (a static annotation and temporal masks, graph nodes
    and graph edges) came out either way round, and plain `rerun rrd compare` told two
    same-seed recordings apart. This flushes after every static row (they are few, and come
    first) and before an entity gets a second kind of temporal row, so each entity has one
    bucket at every flush and the order is fixed."""

    def __init__(self, rec: rr.RecordingStream):
        self._rec = rec
        self._timelines: frozenset[str] = frozenset()
        self._pending: dict[str, tuple] = {}

    def __getattr__(self, name: str):
        return getattr(self._rec, name)

    def _before(self, entity_path: str, kind: tuple) -> None:
        if self._pending.get(entity_path, kind) != kind:
            self._rec.flush()
            self._pending.clear()
        self._pending[entity_path] = kind

    def set_time(self, timeline: str, **kwargs) -> None:
        self._timelines |= {timeline}
        self._rec.set_time(timeline, **kwargs)

    def disable_timeline(self, timeline: str) -> None:
        self._timelines -= {timeline}
        self._rec.disable_timeline(timeline)

    def reset_time(self) -> None:
        self._timelines = frozenset()
        self._rec.reset_time()

    def log(self, entity_path: str, *args, static: bool = False, **kwargs) -> None:
        if static:
            self._rec.log(entity_path, *args, static=True, **kwargs)
            self._rec.flush()
            self._pending.clear()
            return
        self._before(entity_path, ("temporal", self._timelines, _components(args)))
        self._rec.log(entity_path, *args, **kwargs)

    def send_columns(self, entity_path: str, indexes, columns, **kwargs) -> None:
        timelines = frozenset(i.timeline_name() for i in indexes)
        self._before(entity_path, ("columns", timelines, _components([columns])))
        self._rec.send_columns(entity_path, indexes, columns, **kwargs)


def encode_recording(
    recording_id: str,
    name: str,
    blueprint: rrb.Blueprint,
    log: Callable[[rr.RecordingStream], None],
) -> bytes:
    """The bytes of one recording (.rrd, footer included): `log` fills an explicit stream
    whose batcher is NEVER, encoded in memory so that the file is written by the project's
    own writer, where a full disk is an error and not a Rust log line. Raises `ImitateError`
    if Rerun is disabled (RERUN=off) or produced nothing."""
    with captured_stderr():  # Rerun's own warnings (e.g. when disabled) are not the user's
        rec = rr.RecordingStream(
            application_id=APPLICATION_ID,
            recording_id=recording_id,
            batcher_config=rr.ChunkBatcherConfig.NEVER(),
        )
        enabled = rec.is_enabled()
        data = _encode(rec, blueprint, name, log) if enabled else b""
        del rec  # dropped here, where its last words are captured
    if not enabled:
        raise ImitateError(
            "the recording was not written: Rerun is disabled. The environment variable "
            "RERUN=off disables saving; unset it and run again"
        )
    if not data:
        raise ImitateError("the recording was not written: Rerun produced nothing; check that "
                           "the environment does not disable Rerun (RERUN=off) and run again")
    return data


def _encode(rec: rr.RecordingStream, blueprint: rrb.Blueprint, name: str,
            log: Callable[[rr.RecordingStream], None]) -> bytes:
    stream = rec.binary_stream()
    try:
        rec.send_blueprint(blueprint, make_active=False, make_default=True)
        rec.send_recording_name(name)
        log(OrderedStream(rec))
        data = stream.read(flush=True) or b""
    finally:
        rec.disconnect()
    return data + (stream.read(flush=False) or b"")


def verify_recording(path: Path) -> None:
    """Read a written recording back with Rerun's own reader: it must hold a recording and end
    with the stream footer (its manifest readable), else `EnvironmentFailure`."""
    try:
        with warnings.catch_warnings(record=True) as caught, captured_stderr():
            warnings.simplefilter("always")
            reader = RrdReader(path)
            recordings = reader.recordings()
            reader.store()
    except (RuntimeError, ValueError, OSError) as exc:
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise EnvironmentFailure(f"the recording written to {str(path)!r} does not read back "
                                 f"({detail}); check the disk and run again") from None
    if not recordings or caught:
        raise EnvironmentFailure(f"the recording written to {str(path)!r} is incomplete (no "
                                 "recording or no stream footer); check the disk and run again")


def write_recording(
    path: str | Path,
    recording_id: str,
    name: str,
    blueprint: rrb.Blueprint,
    log: Callable[[rr.RecordingStream], None],
    files: AtomicFiles | None = None,
) -> Path:
    """Write one recording to `path` through the project's atomic writer: encoded in memory
    (`encode_recording`), written to a temp file beside `path`, fsynced, read back
    (`verify_recording`) and renamed into place -- with the other files of `files` when given
    (both or neither), else at once. Equal data gives equal files."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise ImitateError(f"recording path {str(path)!r} must end in .rrd")
    if not path.parent.is_dir():
        raise ImitateError(
            f"directory {str(path.parent)!r} for the recording does not exist; create it first"
        )
    data = encode_recording(recording_id, name, blueprint, log)

    def verify(tmp: Path) -> None:
        if tmp.stat().st_size != len(data):
            raise EnvironmentFailure(f"the recording written to {str(tmp)!r} has "
                                     f"{tmp.stat().st_size} of {len(data)} bytes; check the "
                                     "disk and run again")
        verify_recording(tmp)

    if files is not None:
        return files.write(path, lambda f: f.write(data), verify)
    with AtomicFiles() as one:
        return one.write(path, lambda f: f.write(data), verify)


def save_episode(episode: Episode, path: str | Path, files: AtomicFiles | None = None) -> Path:
    """Write the episode's recording to `path` (see `write_recording`)."""
    return write_recording(
        path,
        recording_id_for(episode),
        f"{episode.spec.task} seed {episode.seed}",
        default_blueprint(episode.truth.names),
        lambda rec: log_episode(episode, rec),
        files,
    )
