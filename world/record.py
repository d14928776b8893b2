"""Rerun logging of an episode at the entity paths of docs/design.md, and verified atomic `.rrd`
saving.

Logging is an observer: `EpisodeLogger` takes an explicit `rr.RecordingStream` and only reads
the `Frame`s it is given, one at a time, so an `EpisodeStream` can be saved as it runs
(`save_stream`); `log_episode` logs an `Episode` held in memory the same way. Points are in
the camera model's pixel coordinates (pixel centres at integers, as `CameraModel.to_px` gives
them), so tools can map them back with `CameraModel.to_m`.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import hashlib
import json
import os
import shutil
import tempfile
import uuid
import warnings
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, TYPE_CHECKING

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from world.camera import CameraModel
from world.episode import Episode, EpisodeStream, Frame
from world.errors import EnvironmentFailure, ImitateError
from world.files import AtomicFiles
from world.physics import CollisionEvent
from world.quiet import captured_stderr
from world.render import HAND_RGB, PUSHER_RGB, SKY_RGB
from world.spec import PALETTE_RGB, SceneSpec
from world.state import AGENT_QUANTITIES, OBJECT_QUANTITIES, action_names, state_names
from world.tasks import task_named
from world.truth import MIN_VISIBLE_FRAC
from world.vocabulary import Behaviour

if TYPE_CHECKING:
    from world.video import FrameVideo

APPLICATION_ID = "imitate"
IMAGE_PATH = "camera/image"
MASKS_PATH = "world/truth/masks"
OBJECTS_PATH = "world/truth/objects"
BEHAVIOURS_PATH = "world/truth/behaviours"
EVENTS_PATH = "world/truth/events"
PLOTS_PATH = "world/truth/plots"
SCENE_PATH = "world/scene"
EPISODE_PATH = "world/episode"
ACTION_PATH = "world/action"  # one series per world.state.action_names entry
STATE_PATH = "world/state"  # one series per world.state.state_names entry
REWARD_PATH = "world/reward"
SUCCESS_PATH = "world/success"
COPY_BYTES = 1 << 20  # block size of the copy from Rerun's scratch file
FLUSH_FRAMES = 48  # frames between flushes of a recording stream (see OrderedStream)
_LIBC = ctypes.CDLL(ctypes.util.find_library("c")) if ctypes.util.find_library("c") else None
_RECORDING_NAMESPACE = uuid.UUID("6f1d6c1e-2f7a-4b8e-9a53-0c4f1f7e5a10")


def recording_id(*parts: object) -> str:
    """A recording id fixed by what made the recording: same parts, same id (so same runs give
    recordings that `rerun rrd compare` finds equal)."""
    return str(uuid.uuid5(_RECORDING_NAMESPACE, "/".join(str(p) for p in parts)))


def recording_id_of(spec: SceneSpec, seed: int, agent: str) -> str:
    """A recording id fixed by task, seed, agent and scene: same run, same id."""
    scene_sha = hashlib.sha256(spec.to_json().encode()).hexdigest()[:16]
    return recording_id(spec.task, seed, agent, scene_sha)


def recording_id_for(episode: Episode) -> str:
    """`recording_id_of` an episode."""
    return recording_id_of(episode.spec, episode.seed, episode.agent)


def _set_frame(rec: rr.RecordingStream, frame: int, period_s: float) -> None:
    rec.set_time("frame", sequence=frame)
    rec.set_time("time", duration=frame * period_s)


def _inside(camera: CameraModel, uv: np.ndarray) -> bool:
    """The point (u, v) lies inside the image."""
    return bool(np.isfinite(uv).all() and -0.5 <= uv[0] < camera.width_px - 0.5
                and -0.5 <= uv[1] < camera.height_px - 0.5)


def _behaviour_text(name: str, label: int, xy_m: np.ndarray, v_mps: np.ndarray) -> str:
    x, y = xy_m
    vx, vy = v_mps
    return f"{Behaviour(label).name}: {name} at ({x:.3f}, {y:.3f}) m, v ({vx:.2f}, {vy:.2f}) m/s"


class EpisodeLogger:
    """Logs an episode frame by frame as its `Frame`s come (frames, masks, truth points,
    behaviour changes, collisions), then at `finish` the columns (truth plots, the agent's
    per-frame action and observation.state, reward, success) and the episode summary.

    Only small per-frame rows (state, action, reward) are kept until `finish`: memory does not
    grow with the images. `rec` is an explicit stream; the logger only reads what it is given.
    """

    def __init__(self, rec: rr.RecordingStream, spec: SceneSpec, seed: int, agent: str,
                 camera: CameraModel, video: FrameVideo | None = None):
        self.rec, self.spec, self.seed, self.agent, self.camera = rec, spec, seed, agent, camera
        self.video = video
        self.names = tuple(o.name for o in spec.objects)
        self.colours = [PALETTE_RGB[o.colour] for o in spec.objects]
        self.state_names = state_names(spec, None if agent == "none" else agent)
        self.action_names = action_names(None if agent == "none" else agent)
        self._offset = 0 if agent == "none" else len(AGENT_QUANTITIES)
        self._states: list[np.ndarray] = []
        self._actions: list[np.ndarray] = []
        self._rewards: list[float] = []
        self._successes: list[bool] = []
        self._last_label: np.ndarray | None = None
        self._log_static()

    def _log_static(self) -> None:
        rec, n = self.rec, len(self.names)
        classes = [rr.AnnotationInfo(id=0, label="background", color=SKY_RGB)]
        classes += [rr.AnnotationInfo(id=i + 1, label=name, color=colour)
                    for i, (name, colour) in enumerate(zip(self.names, self.colours, strict=True))]
        if self.agent != "none":
            agent_rgb = HAND_RGB if self.agent == "hand" else PUSHER_RGB
            classes.append(rr.AnnotationInfo(id=n + 1, label=self.agent, color=agent_rgb))
        rec.log(MASKS_PATH, rr.AnnotationContext(classes), static=True)
        rec.log(SCENE_PATH, rr.TextDocument(self.spec.to_json(), media_type="text/plain"),
                static=True)
        for name, colour in zip(self.names, self.colours, strict=True):
            for axis in ("x_m", "y_m"):
                rec.log(f"{PLOTS_PATH}/{name}/{axis}",
                        rr.SeriesLines(names=f"{name} {axis}", colors=colour), static=True)
        if self.video is not None:
            rec.log(IMAGE_PATH, self.video.header(), static=True)

    def _object(self, state: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Object i's centre and velocity from an observation.state vector."""
        k = self._offset + i * len(OBJECT_QUANTITIES)
        return state[k : k + 2], state[k + 3 : k + 5]

    def log_frame(self, frame: Frame) -> None:
        rec, t = self.rec, frame.index
        period_s = self.spec.physics.frame_period_s
        if self.video is not None:
            self._log_packets(self.video.encode(frame.image))
            _set_frame(rec, t, period_s)
        else:
            _set_frame(rec, t, period_s)
            ok, png = cv2.imencode(".png", cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR))
            if not ok:
                raise ImitateError(f"PNG encoding of frame {t} failed")
            rec.log(IMAGE_PATH, rr.EncodedImage(contents=png.tobytes(), media_type="image/png"))
        rec.log(MASKS_PATH, rr.SegmentationImage(frame.mask, opacity=0.35))
        visible = frame.visible_frac >= MIN_VISIBLE_FRAC
        for i, name in enumerate(self.names):
            xy, v = self._object(frame.state, i)
            if visible[i]:
                rec.log(f"{OBJECTS_PATH}/{name}", rr.Points2D(
                    [self.camera.to_px(xy)], labels=[name], colors=[self.colours[i]]))
            label = int(frame.label[i])
            if self._last_label is None or label != self._last_label[i]:
                rec.log(f"{BEHAVIOURS_PATH}/{name}", rr.TextLog(
                    _behaviour_text(name, label, xy, v), level=rr.TextLogLevel.INFO))
        if self.agent != "none":
            agent_uv = self.camera.to_px(frame.state[:2])
            if _inside(self.camera, agent_uv):
                rec.log(f"{OBJECTS_PATH}/{self.agent}",
                        rr.Points2D([agent_uv], labels=[self.agent]))
        for event in frame.events:
            rec.log(EVENTS_PATH, rr.TextLog(
                f"collision: {event.a} with {event.b} at {event.normal_speed_mps:.2f} m/s",
                level=rr.TextLogLevel.INFO,
            ))
        self._last_label = frame.label
        self._states.append(frame.state)
        self._actions.append(frame.action)
        self._rewards.append(frame.reward)
        self._successes.append(frame.success)

    def _log_packets(self, packets: list[tuple[int, bytes]]) -> None:
        """Video packets, each at the frame it encodes."""
        for t, sample in packets:
            _set_frame(self.rec, t, self.spec.physics.frame_period_s)
            self.rec.log(IMAGE_PATH, rr.VideoStream.from_fields(sample=sample))

    def finish(self, success: bool) -> None:
        """The columns and the summary, once the last frame is logged (`success`: the
        episode's outcome)."""
        rec = self.rec
        if self.video is not None:
            self._log_packets(self.video.close())
        n_frames = len(self._states)
        period_s = self.spec.physics.frame_period_s
        frames = np.arange(n_frames)
        indexes = [
            rr.TimeColumn("frame", sequence=frames),
            rr.TimeColumn("time", duration=frames * period_s),
        ]
        states = np.stack(self._states)
        for i, name in enumerate(self.names):
            k = self._offset + i * len(OBJECT_QUANTITIES)
            for j, axis in enumerate(("x_m", "y_m")):
                rec.send_columns(f"{PLOTS_PATH}/{name}/{axis}", indexes=indexes,
                                 columns=rr.Scalars.columns(scalars=states[:, k + j]))
        log_agent_columns(rec, "world", indexes, self.state_names, states, self.action_names,
                          np.stack(self._actions), np.array(self._rewards),
                          np.array(self._successes))
        summary = {
            "task": self.spec.task,
            "seed": self.seed,
            "agent": self.agent,
            "frames": n_frames,
            "frame_period_s": period_s,
            "duration_s": (n_frames - 1) * period_s,
            "success": success,
            "state_names": list(self.state_names),
            "action_names": list(self.action_names),
        }
        rec.log(EPISODE_PATH, rr.TextDocument(json.dumps(summary, indent=2, sort_keys=True),
                                              media_type="text/plain"), static=True)


def log_agent_columns(rec: rr.RecordingStream, base: str, indexes: list, state_names: tuple,
                      states: np.ndarray, action_names: tuple, actions: np.ndarray,
                      rewards: np.ndarray, successes: np.ndarray) -> None:
    """Per-frame agent data under `base`, one column send each on `indexes`: `<base>/state`
    (S scalars a frame, one series per `state_names` entry, named so in the viewer),
    `<base>/action` (A scalars a frame), `<base>/reward` and `<base>/success` (0/1). One entity
    per vector keeps the file small: per-name entities would repeat both time columns per
    name, tripling what the data costs on disk."""
    for path, names, values in (("state", state_names, states), ("action", action_names, actions)):
        if not names:
            continue
        rec.log(f"{base}/{path}", rr.SeriesLines(names=list(names)), static=True)
        rec.send_columns(f"{base}/{path}", indexes=indexes,
                         columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64)))
    rec.send_columns(f"{base}/reward", indexes=indexes,
                     columns=rr.Scalars.columns(scalars=np.asarray(rewards, np.float64)))
    rec.send_columns(f"{base}/success", indexes=indexes,
                     columns=rr.Scalars.columns(scalars=np.asarray(successes, np.float64)))


def episode_frames(episode: Episode) -> Iterator[Frame]:
    """An `Episode` held in memory, frame by frame as its `EpisodeStream` yielded it (state
    read from the truth where the episode did not keep it)."""
    truth = episode.truth
    n = episode.n_frames
    states = episode.states
    if states is None:
        rows = np.concatenate([truth.xy_m, truth.angle_rad[..., None], truth.v_mps,
                               truth.omega_radps[..., None]], axis=2).reshape(n, -1)
        agent = ([truth.agent_xy_m, truth.agent_v_mps] if truth.agent != "none" else [])
        states = np.concatenate([*agent, rows], axis=1)
    actions = episode.actions if episode.actions is not None else np.zeros((n, 0))
    task = task_named(episode.spec.task)
    events: dict[int, list[CollisionEvent]] = {}
    for event in truth.events:
        events.setdefault(event.frame, []).append(event)
    for t in range(n):
        x_m, bins = truth.xy_m[t, :, 0], truth.bin_index[t]
        reward = (float(episode.rewards[t]) if episode.rewards is not None
                  else task.reward(episode.spec, x_m, bins))
        yield Frame(index=t, time_s=t * episode.frame_period_s, image=episode.frames[t],
                    mask=episode.masks[t], state=states[t], action=actions[t],
                    label=truth.label[t], bin_index=bins, reward=reward,
                    success=bool(task.success(episode.spec, x_m, bins)), done=t == n - 1,
                    visible_frac=truth.visible_frac[t], events=tuple(events.get(t, ())))


def log_stream(frames: Iterable[Frame], rec: rr.RecordingStream, spec: SceneSpec, seed: int,
               agent: str, camera: CameraModel, success: Callable[[], bool],
               video: FrameVideo | None = None) -> None:
    """Log a stream of frames as they come (`EpisodeLogger`); `success` is asked once the
    last frame has been logged."""
    logger = EpisodeLogger(rec, spec, seed, agent, camera, video)
    for frame in frames:
        logger.log_frame(frame)
    logger.finish(success())


def log_episode(episode: Episode, rec: rr.RecordingStream, video: FrameVideo | None = None
                ) -> None:
    """Log frames (PNG, or H.264 through `video`), masks, truth points, behaviour changes,
    collisions, plots, the agent's per-frame data and the scene of an episode held in
    memory."""
    log_stream(episode_frames(episode), rec, episode.spec, episode.seed, episode.agent,
               episode.camera, lambda: episode.success, video)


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


def _return_freed_heap() -> None:
    """Hand the C heap's freed pages back to the system (glibc's malloc_trim): the frames'
    encoders free their buffers, but the heap they fragment would otherwise keep growing with
    the episode's length. A no-op where the C library has no malloc_trim."""
    trim = getattr(_LIBC, "malloc_trim", None)
    if trim is not None:
        trim(0)


class OrderedStream:
    """A `rr.RecordingStream` whose chunks come out in the order they were logged.

    With the NEVER batcher Rerun holds an entity's rows apart by kind (static or temporal, the
    timelines set, the components written) until a flush, and then emits those buckets in hash
    order: an entity logged with two kinds (a static annotation and temporal masks, graph nodes
    and graph edges) came out either way round, and plain `rerun rrd compare` told two
    same-seed recordings apart. This flushes after every static row (they are few, and come
    first) and before an entity gets a second kind of temporal row, so each entity has one
    bucket at every flush and the order is fixed. It also flushes at every `FLUSH_FRAMES`th
    frame (a fixed point, so the chunks are the same run after run), which sends the rows
    logged so far to the sink: a recording is held `FLUSH_FRAMES` frames at a time, not
    whole. A frame's rows are mostly its raw mask (100 kB at 400x250), and encoding them at a
    flush briefly takes about as much again: at 256 frames that swing alone was 60-70 MB and
    a 6-object demo peaked 12-14 % over a 2-object one; at 48 the two peak alike (about
    190 MB), for 4-13 % more file (a chunk per entity per flush)."""

    def __init__(self, rec: rr.RecordingStream):
        self._rec = rec
        self._timelines: frozenset[str] = frozenset()
        self._pending: dict[str, tuple] = {}

    def _flush(self) -> None:
        self._rec.flush()
        self._pending.clear()
        _return_freed_heap()

    def __getattr__(self, name: str):
        return getattr(self._rec, name)

    def _before(self, entity_path: str, kind: tuple) -> None:
        if self._pending.get(entity_path, kind) != kind:
            self._flush()
        self._pending[entity_path] = kind

    def set_time(self, timeline: str, **kwargs) -> None:
        if timeline == "frame" and kwargs.get("sequence", 1) % FLUSH_FRAMES == 0:
            self._flush()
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
            self._flush()
            return
        self._before(entity_path, ("temporal", self._timelines, _components(args)))
        self._rec.log(entity_path, *args, **kwargs)

    def send_columns(self, entity_path: str, indexes, columns, **kwargs) -> None:
        timelines = frozenset(i.timeline_name() for i in indexes)
        self._before(entity_path, ("columns", timelines, _components([columns])))
        self._rec.send_columns(entity_path, indexes, columns, **kwargs)


def stream_recording(
    path: Path,
    recording_id: str,
    name: str,
    blueprint: rrb.Blueprint,
    log: Callable[[rr.RecordingStream], None],
) -> None:
    """Encode one recording (.rrd, footer included) into the file at `path` as it is logged:
    `log` fills an explicit stream whose batcher is NEVER, saved to `path` and flushed there
    every `FLUSH_FRAMES` frames, so memory does not grow with the recording. (Rerun's binary
    stream would be the project's writer's own, but each read of it is a whole .rrd of its
    own, and those do not concatenate into one readable file.) Rerun reports a failed write
    only as a log line, so the caller reads the file back (`verify_recording`). Raises
    `ImitateError` if Rerun is disabled (RERUN=off)."""
    with captured_stderr():  # Rerun's own warnings (e.g. when disabled) are not the user's
        rec = rr.RecordingStream(
            application_id=APPLICATION_ID,
            recording_id=recording_id,
            batcher_config=rr.ChunkBatcherConfig.NEVER(),
        )
        enabled = rec.is_enabled()
        if enabled:
            rec.save(path)
            try:
                try:
                    rec.send_blueprint(blueprint, make_active=False, make_default=True)
                    rec.send_recording_name(name)
                    log(OrderedStream(rec))
                    rec.flush()
                finally:
                    rec.disconnect()
            except RuntimeError as exc:
                if "writer" not in str(exc).lower():
                    raise
                _raise_write_error(path, exc)  # Rerun's file writer died: find out why
        del rec  # dropped here, where its last words are captured
    if not enabled:
        raise ImitateError(
            "the recording was not written: Rerun is disabled. The environment variable "
            "RERUN=off disables saving; unset it and run again"
        )


def _raise_write_error(path: Path, exc: RuntimeError) -> None:
    """Rerun's file writer stopped (it names no cause): write to the same file to get the
    operating system's own error (a full disk, a quota), else report Rerun's message."""
    with open(path, "ab") as probe:  # an OSError here is the cause, raised as it is
        probe.write(bytes(COPY_BYTES))
        probe.flush()
        os.fsync(probe.fileno())
    detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    raise EnvironmentFailure(f"Rerun could not write the recording {str(path)!r} ({detail}); "
                             "check the disk and run again") from None


def verify_recording(path: Path) -> None:
    """Read a written recording back with Rerun's own reader: it must hold a recording and end
    with the stream footer (its manifest readable), else `EnvironmentFailure`. A warning while
    it reads counts against the file, but not a `ResourceWarning`: that is the collector
    finding some other object's unclosed file, at any moment, on any thread."""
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
    if not recordings or any(not issubclass(w.category, ResourceWarning) for w in caught):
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
    """Write one recording to `path` through the project's atomic writer: encoded into a
    scratch file as it is logged (`stream_recording`), copied into a temp file beside `path`,
    fsynced, read back
    (`verify_recording`) and renamed into place -- with the other files of `files` when given
    (both or neither), else at once. Equal data gives equal files."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise ImitateError(f"recording path {str(path)!r} must end in .rrd")
    if not path.parent.is_dir():
        raise ImitateError(
            f"directory {str(path.parent)!r} for the recording does not exist; create it first"
        )
    def fill(out: IO[bytes]) -> None:
        # Rerun saves to a scratch file in the system's temporary directory, copied into `out`
        # by the project's writer: a full disk at `path` fails in that copy, as an OSError.
        # Not beside `path`: once a full disk has stopped Rerun's file writer, every later call
        # on its stream (flush, disconnect, even dropping it) waits for that writer forever.
        with tempfile.TemporaryDirectory(prefix="imitate-") as scratch_dir:
            scratch = Path(scratch_dir) / path.name
            stream_recording(scratch, recording_id, name, blueprint, log)
            with open(scratch, "rb") as src:
                shutil.copyfileobj(src, out, COPY_BYTES)

    def verify(tmp: Path) -> None:
        if tmp.stat().st_size == 0:
            raise ImitateError("the recording was not written: Rerun produced nothing; check "
                               "that the environment does not disable Rerun (RERUN=off) and "
                               "run again")
        verify_recording(tmp)

    if files is not None:
        return files.write(path, fill, verify)
    with AtomicFiles() as one:
        return one.write(path, fill, verify)


def save_episode(episode: Episode, path: str | Path, files: AtomicFiles | None = None,
                 video: FrameVideo | None = None) -> Path:
    """Write the episode's recording to `path` (see `write_recording`; with `video`, the
    camera frames as H.264)."""
    return write_recording(
        path,
        recording_id_for(episode),
        f"{episode.spec.task} seed {episode.seed}",
        default_blueprint(episode.truth.names),
        lambda rec: log_episode(episode, rec, video),
        files,
    )


def save_stream(stream: EpisodeStream, path: str | Path, files: AtomicFiles | None = None,
                progress: Callable[[int], None] | None = None,
                video: FrameVideo | None = None) -> Episode:
    """Run `stream` into a recording at `path` frame by frame, each frame encoded as it comes
    and never all held (see `write_recording`), the same recording `save_episode` writes of
    the same run. Returns the run's `Episode` without its frames (truth and outcome only)."""
    agent = stream.agent or "none"

    def frames() -> Iterator[Frame]:
        for frame in stream:
            yield frame
            if progress is not None:
                progress(frame.index + 1)

    write_recording(
        path,
        recording_id_of(stream.spec, stream.seed, agent),
        f"{stream.spec.task} seed {stream.seed}",
        default_blueprint(tuple(o.name for o in stream.spec.objects)),
        lambda rec: log_stream(frames(), rec, stream.spec, stream.seed, agent, stream.camera,
                               lambda: stream.success, video),
        files,
    )
    return stream.outcome()
