"""A LeRobotDataset v3.0 writer: episodes stream in frame by frame (`Frame`s of
`world.episode.EpisodeStream`), out come LeRobot's files, written with pyarrow and PyAV.

Layout (LeRobot's v3.0 templates, `meta/info.json` names them):
- `data/chunk-CCC/file-FFF.parquet`: one row per frame (`action`, `observation.state`,
  `timestamp`, `frame_index`, `episode_index`, `index`, `task_index`, `next.reward`,
  `next.done`, `next.success`, and this project's `truth.label`, `truth.bin_index`);
- `videos/observation.image/chunk-CCC/file-FFF.mp4`: the camera frames, H.264 yuv420p;
- `meta/episodes/chunk-CCC/file-FFF.parquet`: the episode's row (length, tasks, where its
  data and video lie, its `stats/<feature>/<stat>`);
- `meta/info.json`, `meta/stats.json`, `meta/tasks.parquet`, written by `finalize`.

One file of each kind per episode (the format allows it: `chunks_size` files per chunk, and
`data_files_size_in_mb`/`video_files_size_in_mb` are upper bounds), numbered by seed
(CCC, FFF = divmod(seed, 1000)), so that episodes are written in any order by any worker and
each episode's files depend on its seed alone. LeRobot reads the data files in path order and
indexes rows by position, so `finalize` numbers the episodes in seed order (`episode_index`,
`index`, `dataset_from_index`) and rewrites the few parquet files whose numbers changed.

`next.reward` and `next.success` of row t are those of frame t + 1 (the outcome of row t's
action; the last row repeats its own); `next.done` is true on the last row only. Image stats
are per channel in [0, 1] (LeRobot's convention), from every `IMAGE_STATS_EVERY`-th frame,
exact from per-channel histograms.
"""

from __future__ import annotations

import contextlib
import json
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from world.episode import Frame
from world.errors import EnvironmentFailure, ImitateError
from world.files import AtomicFiles
from world.vocabulary import BEHAVIOURS

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
DATA_FILES_SIZE_IN_MB = 100
VIDEO_FILES_SIZE_IN_MB = 200
MAX_SEED = CHUNKS_SIZE**2 - 1  # three-digit chunk and file numbers keep path order = seed order
VIDEO_KEY = "observation.image"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
VIDEO_CODEC = "libx264"
VIDEO_CRF = 23
VIDEO_PRESET = "ultrafast"  # a third of veryfast's CPU, files about twice the size
IMAGE_STATS_EVERY = 5
STATS = ("min", "max", "mean", "std", "count")


@dataclass(frozen=True)
class Schema:
    """What every episode of one dataset shares: the columns' shapes and names."""

    task: str  # the task's one-line goal (LeRobot's natural-language task)
    fps: int
    height_px: int
    width_px: int
    state_names: tuple[str, ...]
    action_names: tuple[str, ...]
    object_names: tuple[str, ...]  # position-based (object_0, ...): scenes name items by shape
    observed: bool = False  # with the perceived `observed.xy_px` and `observed.label` columns

    def validate(self) -> Schema:
        if self.height_px % 2 or self.width_px % 2:
            raise ImitateError(
                f"H.264 yuv420p needs an even image size, got {self.width_px}x{self.height_px} "
                "px; set an even camera width and height"
            )
        return self


def episode_location(seed: int) -> dict[str, int]:
    """The chunk and file numbers of the files of the episode of `seed`."""
    if not 0 <= seed <= MAX_SEED:
        raise ImitateError(f"seed={seed} is outside [0, {MAX_SEED}] (LeRobot's 3-digit chunk "
                           "and file numbers); use a smaller seed")
    chunk, file = divmod(seed, CHUNKS_SIZE)
    return {"chunk_index": chunk, "file_index": file}


def episode_paths(root: Path, seed: int) -> dict[str, Path]:
    loc = episode_location(seed)
    return {"data": root / DATA_PATH.format(**loc),
            "video": root / VIDEO_PATH.format(video_key=VIDEO_KEY, **loc),
            "episode": root / EPISODES_PATH.format(**loc)}


def _fixed_list(values: np.ndarray, pa_type: Any) -> Any:
    import pyarrow as pa

    n, width = values.shape
    flat = pa.array(np.ascontiguousarray(values).ravel(), type=pa_type)
    return pa.FixedSizeListArray.from_arrays(flat, width)


def _numeric_stats(values: np.ndarray) -> dict[str, list]:
    """LeRobot's per-feature stats over axis 0 of (T, D) values (float64 lists)."""
    v = values.astype(np.float64)
    with warnings.catch_warnings():  # a perceived column no track ever filled is all NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return {"min": np.nanmin(v, axis=0).tolist(), "max": np.nanmax(v, axis=0).tolist(),
                "mean": np.nanmean(v, axis=0).tolist(), "std": np.nanstd(v, axis=0).tolist(),
                "count": [int(v.shape[0])]}


def _histogram_stats(hist: np.ndarray, count: int) -> dict[str, list]:
    """Per-channel stats in [0, 1], shape (3, 1, 1), from (3, 256) pixel-value counts."""
    levels = np.arange(256) / 255.0
    n = hist.sum(axis=1)
    mean = hist @ levels / n
    std = np.sqrt(np.maximum(hist @ levels**2 / n - mean**2, 0.0))
    lo = np.array([levels[np.flatnonzero(h)[0]] for h in hist])
    hi = np.array([levels[np.flatnonzero(h)[-1]] for h in hist])

    def shaped(x: np.ndarray) -> list:
        return x.reshape(3, 1, 1).tolist()

    return {"min": shaped(lo), "max": shaped(hi), "mean": shaped(mean), "std": shaped(std),
            "count": [count]}


class VideoEncoder:
    """H.264 (libx264, one thread, so the bytes depend on the frames alone), frame by frame,
    into the file `f` is open on."""

    def __init__(self, f: Any, schema: Schema):
        import av

        # By path: FFmpeg's own I/O reports a full disk as an OSError; through a Python file
        # object PyAV would print the failure as a dropped exception besides.
        self._container = av.open(f.name, mode="w", format="mp4")
        stream = self._container.add_stream(
            VIDEO_CODEC, rate=Fraction(schema.fps),
            options={"crf": str(VIDEO_CRF), "preset": VIDEO_PRESET})
        stream.width, stream.height, stream.pix_fmt = schema.width_px, schema.height_px, "yuv420p"
        stream.codec_context.thread_count = 1
        self._stream = stream
        self._frame = av.VideoFrame(schema.width_px, schema.height_px, "yuv420p")
        self.frames = 0

    def add(self, image: np.ndarray) -> None:
        # OpenCV's I420 is BT.601 limited range, what swscale gives, at half its cost here.
        # One frame buffer, reused: a new one per frame fragments the C heap, and the
        # process then grows by a frame's size each frame (x264 copies what it is sent).
        yuv = cv2.cvtColor(image, cv2.COLOR_RGB2YUV_I420).reshape(-1)
        h, w = image.shape[:2]
        ends = np.cumsum([h * w, h * w // 4, h * w // 4])
        parts = [yuv[:ends[0]].reshape(h, w), yuv[ends[0]:ends[1]].reshape(h // 2, w // 2),
                 yuv[ends[1]:].reshape(h // 2, w // 2)]
        frame = self._frame
        frame.make_writable()
        for plane, part in zip(frame.planes, parts, strict=True):
            view = np.frombuffer(plane, np.uint8).reshape(plane.height, plane.line_size)
            view[:, : part.shape[1]] = part
        frame.pts = self.frames
        self._container.mux(self._stream.encode(frame))
        self.frames += 1

    def close(self) -> None:
        self._container.mux(self._stream.encode(None))
        self._container.close()
        self._container = None

    def abandon(self) -> None:
        """Close the file after a failure (a full disk, an interrupt), writing nothing more."""
        if self._container is not None:
            container, self._container = self._container, None
            with contextlib.suppress(OSError):
                container.close()


def verify_video(path: Path, frames: int) -> None:
    """Raise unless the mp4 at `path` indexes `frames` frames."""
    import av

    with av.open(str(path)) as container:
        got = container.streams.video[0].frames
    if got != frames:
        raise EnvironmentFailure(f"{str(path)!r} holds {got} video frames, {frames} were "
                                 "written; check the disk and run again")


def _write_parquet(files: AtomicFiles, path: Path, table: Any) -> None:
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)

    def verify(tmp: Path) -> None:
        if pq.read_metadata(tmp).num_rows != table.num_rows:
            raise EnvironmentFailure(f"{str(tmp)!r} did not read back as written; check the "
                                     "disk and run again")

    files.write(path, lambda f: pq.write_table(table, f), verify)


@dataclass(frozen=True)
class WrittenEpisode:
    """What `write_episode` staged: the episode's length and outcome."""

    seed: int
    length: int
    success: bool


def write_episode(root: Path, seed: int, schema: Schema, frames: Iterable[Frame],
                  files: AtomicFiles, extra: dict[str, Any] | None = None,
                  more_columns: Callable[[], dict[str, np.ndarray]] | None = None
                  ) -> WrittenEpisode:
    """Stage the episode's data, video and episode-metadata files in `files` (they land when
    `files` commits), consuming `frames` one at a time: only the per-frame numbers (a few
    hundred bytes a frame) are kept until the end, never the images. `extra` adds columns to
    the episode's row (its scene, say); `more_columns()`, called once the frames are
    consumed, adds per-frame columns (T, D) (what perception made of them, say)."""
    import pyarrow as pa

    paths = episode_paths(root, seed)
    for p in paths.values():
        p.parent.mkdir(parents=True, exist_ok=True)
    rows: dict[str, list] = {k: [] for k in ("state", "action", "label", "bin", "reward",
                                             "success")}
    hist = np.zeros((3, 256), dtype=np.int64)
    sampled = 0

    def fill(f: Any) -> None:
        encoder = VideoEncoder(f, schema)
        try:
            encode(encoder)
        finally:
            encoder.abandon()

    def encode(encoder: VideoEncoder) -> None:
        nonlocal sampled
        for frame in frames:
            if frame.image is None:
                raise ImitateError("a LeRobot dataset needs rendered frames (render=True)")
            encoder.add(frame.image)
            if frame.index % IMAGE_STATS_EVERY == 0:
                for c in range(3):
                    counts = cv2.calcHist([frame.image], [c], None, [256], (0, 256))
                    hist[c] += counts.ravel().astype(np.int64)
                sampled += 1
            rows["state"].append(frame.state)
            rows["action"].append(frame.action)
            rows["label"].append(frame.label)
            rows["bin"].append(frame.bin_index)
            rows["reward"].append(frame.reward)
            rows["success"].append(frame.success)
        encoder.close()

    files.write(paths["video"], fill, lambda tmp: verify_video(tmp, len(rows["state"])))
    n = len(rows["state"])
    state = np.array(rows["state"], dtype=np.float32).reshape(n, len(schema.state_names))
    action = np.array(rows["action"], dtype=np.float32).reshape(n, len(schema.action_names))
    label = np.array(rows["label"], dtype=np.int8).reshape(n, len(schema.object_names))
    bins = np.array(rows["bin"], dtype=np.int8).reshape(n, len(schema.object_names))
    reward = np.array(rows["reward"], dtype=np.float32)
    success = np.array(rows["success"], dtype=bool)
    next_reward = np.append(reward[1:], reward[-1:])
    next_success = np.append(success[1:], success[-1:])
    done = np.arange(n) == n - 1
    frame_index = np.arange(n, dtype=np.int64)
    timestamp = (frame_index / schema.fps).astype(np.float32)
    columns = {
        "action": action, "observation.state": state, "timestamp": timestamp,
        "frame_index": frame_index, "episode_index": np.zeros(n, np.int64),
        "index": frame_index.copy(), "task_index": np.zeros(n, np.int64),
        "next.reward": next_reward, "next.done": done, "next.success": next_success,
        "truth.label": label, "truth.bin_index": bins,
        **(more_columns() if more_columns is not None else {}),
    }
    table = pa.table({k: (_fixed_list(v, pa.from_numpy_dtype(v.dtype)) if v.ndim == 2
                          else pa.array(v)) for k, v in columns.items()})
    _write_parquet(files, paths["data"], table)
    stats = {k: _numeric_stats(v.reshape(n, -1)) for k, v in columns.items()}
    stats[VIDEO_KEY] = _histogram_stats(hist, sampled)
    loc = episode_location(seed)
    row: dict[str, Any] = {
        "episode_index": 0, "tasks": [schema.task], "length": n,
        "data/chunk_index": loc["chunk_index"], "data/file_index": loc["file_index"],
        "dataset_from_index": 0, "dataset_to_index": n,
        f"videos/{VIDEO_KEY}/chunk_index": loc["chunk_index"],
        f"videos/{VIDEO_KEY}/file_index": loc["file_index"],
        f"videos/{VIDEO_KEY}/from_timestamp": 0.0,
        f"videos/{VIDEO_KEY}/to_timestamp": n / schema.fps,
        "meta/episodes/chunk_index": loc["chunk_index"],
        "meta/episodes/file_index": loc["file_index"],
        "seed": seed, "success": bool(success[-1]), **(extra or {}),
    }
    for key, feature_stats in stats.items():
        for stat, value in feature_stats.items():
            row[f"stats/{key}/{stat}"] = value
    _write_parquet(files, paths["episode"], pa.Table.from_pylist([row]))
    return WrittenEpisode(seed=seed, length=n, success=bool(success[-1]))


def read_episode_row(root: Path, seed: int) -> dict[str, Any] | None:
    """The episode row of `seed`'s episode, or None when its files are not all there."""
    import pyarrow.parquet as pq

    paths = episode_paths(root, seed)
    if not all(p.is_file() for p in paths.values()):
        return None
    try:
        return pq.read_table(paths["episode"]).to_pylist()[0]
    except Exception:  # a file that does not parse is an episode to write again
        return None


def aggregate_stats(per_episode: Sequence[dict[str, dict[str, list]]]) -> dict[str, dict]:
    """Stats of the concatenated episodes from theirs (counts weight the means; variances
    combine with the spread of the means), as LeRobot aggregates them."""
    out = {}
    for key in per_episode[0]:
        s = [{k: np.array(v, dtype=np.float64) for k, v in ep[key].items()}
             for ep in per_episode]
        counts = np.array([x["count"][0] for x in s], dtype=np.float64)
        shape = (-1,) + (1,) * s[0]["mean"].ndim
        w = (counts / counts.sum()).reshape(shape)
        means = np.stack([x["mean"] for x in s])
        mean = (w * means).sum(axis=0)
        var = (w * (np.stack([x["std"] for x in s]) ** 2 + (means - mean) ** 2)).sum(axis=0)
        out[key] = {"min": np.min([x["min"] for x in s], axis=0).tolist(),
                    "max": np.max([x["max"] for x in s], axis=0).tolist(),
                    "mean": mean.tolist(), "std": np.sqrt(var).tolist(),
                    "count": [int(counts.sum())]}
    return out


def features(schema: Schema) -> dict[str, dict]:
    """`meta/info.json`'s features."""
    def vector(dtype: str, names: Sequence[str]) -> dict:
        return {"dtype": dtype, "shape": [len(names)], "names": list(names)}

    def scalar(dtype: str) -> dict:
        return {"dtype": dtype, "shape": [1], "names": None}

    return {
        VIDEO_KEY: {
            "dtype": "video", "shape": [schema.height_px, schema.width_px, 3],
            "names": ["height", "width", "channels"],
            "info": {"video.height": schema.height_px, "video.width": schema.width_px,
                     "video.codec": "h264", "video.pix_fmt": "yuv420p",
                     "video.is_depth_map": False, "video.fps": schema.fps,
                     "video.channels": 3, "has_audio": False},
        },
        "observation.state": vector("float32", schema.state_names),
        "action": vector("float32", schema.action_names),
        "timestamp": scalar("float32"),
        "frame_index": scalar("int64"),
        "episode_index": scalar("int64"),
        "index": scalar("int64"),
        "task_index": scalar("int64"),
        "next.reward": scalar("float32"),
        "next.done": scalar("bool"),
        "next.success": scalar("bool"),
        "truth.label": vector("int8", schema.object_names),
        "truth.bin_index": vector("int8", schema.object_names),
        **({"observed.xy_px": vector("float32", [f"{o}.{q}" for o in schema.object_names
                                                  for q in ("x_px", "y_px")]),
            "observed.label": vector("int8", schema.object_names)} if schema.observed else {}),
    }


EXTRA_COLUMNS = {
    "truth.label": "ground-truth behaviour of each object this frame (physics, not pixels), "
                   "an index into `behaviours`",
    "truth.bin_index": "the bin each object is in this frame, -1 outside every bin",
    "observed.xy_px": "with --observe: where perception (pixels only) saw each object, in image "
                      "pixels (NaN where no track), tracks given object slots by matching "
                      "them to the truth",
    "observed.label": "with --observe: the behaviour perception gave each object's track, an "
                      "index into `behaviours`, -1 where no track",
    "next.success": "every item at its goal after this row's action",
    "observation.state": "agent x_m, y_m, vx_mps, vy_mps, then per object x_m, y_m, "
                         "angle_rad, vx_mps, vy_mps, omega_radps (SI units, world.state)",
    "action": "hand: commanded vx_mps, vy_mps, grasp (1 holding); the command applied from "
              "this frame to the next",
}


def _renumber(files: AtomicFiles, root: Path, seed: int, row: dict, episode_index: int,
              from_index: int) -> dict:
    """Give the episode its place in the dataset, rewriting its data and episode files when
    its numbers changed."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if row["episode_index"] == episode_index and row["dataset_from_index"] == from_index:
        return row
    paths = episode_paths(root, seed)
    table = pq.read_table(paths["data"])
    n = table.num_rows
    table = table.set_column(table.schema.get_field_index("episode_index"), "episode_index",
                             pa.array(np.full(n, episode_index, np.int64)))
    table = table.set_column(table.schema.get_field_index("index"), "index",
                             pa.array(np.arange(from_index, from_index + n, dtype=np.int64)))
    _write_parquet(files, paths["data"], table)
    row = {**row, "episode_index": episode_index, "dataset_from_index": from_index,
           "dataset_to_index": from_index + n}
    for key in ("episode_index", "index"):
        values = column_values(table, key).reshape(n, 1)
        row.update({f"stats/{key}/{stat}": v for stat, v in _numeric_stats(values).items()})
    _write_parquet(files, paths["episode"], pa.Table.from_pylist([row]))
    return row


def column_values(table: Any, name: str) -> np.ndarray:
    """A parquet column as numpy: (T,) for scalars, (T, D) for fixed-size lists."""
    import pyarrow as pa

    col = table.column(name).combine_chunks()
    if pa.types.is_fixed_size_list(col.type):
        flat = col.flatten().to_numpy(zero_copy_only=False)
        return flat.reshape(len(col), col.type.list_size)
    return col.to_numpy(zero_copy_only=False)


def _tasks_table(task: str) -> Any:
    """`meta/tasks.parquet` as pandas writes it (the task string is the frame's index, which
    LeRobot reads with pandas), written with pyarrow alone."""
    import pyarrow as pa

    meta = {"index_columns": ["task"],
            "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode",
                                "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
            "columns": [{"name": "task_index", "field_name": "task_index",
                         "pandas_type": "int64", "numpy_type": "int64", "metadata": None},
                        {"name": "task", "field_name": "task", "pandas_type": "unicode",
                         "numpy_type": "object", "metadata": None}],
            "creator": {"library": "pyarrow", "version": pa.__version__},
            "pandas_version": "2.2.3"}
    table = pa.table({"task_index": pa.array([0], pa.int64()), "task": pa.array([task])})
    return table.replace_schema_metadata({b"pandas": json.dumps(meta).encode()})


def finalize(root: Path, schema: Schema, seeds: Sequence[int], settings: dict) -> dict:
    """Number the episodes of `seeds` (in seed order) and write `meta/info.json`,
    `meta/stats.json` and `meta/tasks.parquet`; returns info.json's contents."""
    rows, from_index = [], 0
    for k, seed in enumerate(sorted(seeds)):
        row = read_episode_row(root, seed)
        if row is None:
            raise EnvironmentFailure(f"the files of the episode of seed {seed} are missing "
                                     f"from {str(root)!r}; run the command again")
        with AtomicFiles() as files:
            row = _renumber(files, root, seed, row, k, from_index)
        rows.append(row)
        from_index += row["length"]
    per_episode = [{key.split("/")[1]: {} for key in row if key.startswith("stats/")}
                   for row in rows]
    for stats, row in zip(per_episode, rows, strict=True):
        for key, value in row.items():
            if key.startswith("stats/"):
                _, feature, stat = key.split("/")
                stats[feature][stat] = value
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": "imitate-hand",
        "total_episodes": len(rows),
        "total_frames": from_index,
        "total_tasks": 1,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILES_SIZE_IN_MB,
        "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
        "fps": schema.fps,
        "splits": {"train": f"0:{len(rows)}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": features(schema),
        "imitate": {"settings": settings, "columns": EXTRA_COLUMNS,
                    "behaviours": list(BEHAVIOURS),
                    "layout": "one data, video and episode file per episode, numbered by seed: "
                              "chunk, file = divmod(seed, 1000)"},
    }
    stats = aggregate_stats(per_episode) if per_episode else {}
    import pyarrow.parquet as pq

    (root / "meta").mkdir(parents=True, exist_ok=True)
    with AtomicFiles() as files:
        files.write(root / TASKS_PATH, lambda f: pq.write_table(_tasks_table(schema.task), f))
        files.write_json(root / STATS_PATH, stats)
        files.write_json(root / INFO_PATH, info)
    return info

