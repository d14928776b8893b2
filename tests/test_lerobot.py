"""The LeRobotDataset v3.0 written by `imitate generate --format lerobot`, read back with pyarrow
and PyAV only: layout, row counts, episode boundaries, every video frame, stats, truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from imitate.cli import main
from world.demonstrator import run_demonstration
from world.generate import generate_scene
from world.tasks import task_named

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")
av = pytest.importorskip("av")

SEEDS = (3, 4)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("lerobot") / "ds"
    code = main(["generate", "--task", "clean", "--seeds", f"{SEEDS[0]}:{SEEDS[-1] + 1}",
                 "--objects", "1", "--format", "lerobot", "--out", str(root)])
    assert code == 0
    return root


def info_of(root: Path) -> dict:
    return json.loads((root / "meta/info.json").read_text())


def episodes_of(root: Path) -> list[dict]:
    paths = sorted((root / "meta/episodes").glob("*/*.parquet"))
    return [row for p in paths for row in pq.read_table(p).to_pylist()]


def data_of(root: Path):
    return pa.concat_tables(pq.read_table(p) for p in sorted((root / "data").glob("*/*.parquet")))


def column(table, name: str) -> np.ndarray:
    col = table.column(name).combine_chunks()
    if pa.types.is_fixed_size_list(col.type):
        return col.flatten().to_numpy(zero_copy_only=False).reshape(len(col), col.type.list_size)
    return col.to_numpy(zero_copy_only=False)


def test_per_episode_stats_agree_with_the_episode(dataset: Path):
    data = data_of(dataset)
    for e in episodes_of(dataset):
        rows = data.slice(e["dataset_from_index"], e["length"])
        for key in ("index", "episode_index", "observation.state"):
            values = column(rows, key).astype(np.float64).reshape(e["length"], -1)
            np.testing.assert_allclose(e[f"stats/{key}/max"], values.max(axis=0), err_msg=key)
            np.testing.assert_allclose(e[f"stats/{key}/mean"], values.mean(axis=0), err_msg=key)


def test_info_describes_every_column(dataset: Path):
    info = info_of(dataset)
    assert info["codebase_version"] == "v3.0"
    assert info["fps"] == 30 and info["total_episodes"] == len(SEEDS) and info["total_tasks"] == 1
    data = data_of(dataset)
    assert info["total_frames"] == data.num_rows
    assert info["splits"] == {"train": f"0:{len(SEEDS)}"}
    stored = {k for k, f in info["features"].items() if f["dtype"] != "video"}
    assert stored == set(data.column_names)
    for key in stored:
        f = info["features"][key]
        values = column(data, key)
        width = values.shape[1] if values.ndim == 2 else 1
        assert f["shape"] == [width], key
        if f["names"] is not None:
            assert len(f["names"]) == width
    assert info["features"]["observation.image"]["shape"] == [250, 400, 3]
    assert set(info["imitate"]["columns"]) >= {"truth.label", "truth.bin_index"}
    tasks = pq.read_table(dataset / "meta/tasks.parquet").to_pylist()
    assert tasks == [{"task_index": 0, "task": task_named("clean").goal}]


def test_episode_boundaries_and_indices(dataset: Path):
    info, episodes, data = info_of(dataset), episodes_of(dataset), data_of(dataset)
    assert [e["episode_index"] for e in episodes] == list(range(len(SEEDS)))
    assert [e["seed"] for e in episodes] == list(SEEDS)
    np.testing.assert_array_equal(column(data, "index"), np.arange(data.num_rows))
    start = 0
    for e in episodes:
        assert e["dataset_from_index"] == start
        assert e["dataset_to_index"] == start + e["length"]
        rows = data.slice(start, e["length"])
        np.testing.assert_array_equal(column(rows, "episode_index"), e["episode_index"])
        np.testing.assert_array_equal(column(rows, "frame_index"), np.arange(e["length"]))
        np.testing.assert_allclose(column(rows, "timestamp"), np.arange(e["length"]) / 30,
                                   atol=1e-6)
        done = column(rows, "next.done")
        assert done[-1] and not done[:-1].any()
        path = dataset / info["data_path"].format(chunk_index=e["data/chunk_index"],
                                                  file_index=e["data/file_index"])
        assert pq.read_metadata(path).num_rows == e["length"]
        assert e["tasks"] == [task_named("clean").goal]
        start += e["length"]
    assert start == info["total_frames"]


def test_every_video_frame_decodes_and_matches_the_episode(dataset: Path):
    info, episodes = info_of(dataset), episodes_of(dataset)
    for e in episodes:
        path = dataset / info["video_path"].format(
            video_key="observation.image", chunk_index=e["videos/observation.image/chunk_index"],
            file_index=e["videos/observation.image/file_index"])
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            assert stream.codec_context.name == "h264"
            frames = list(container.decode(stream))
            decoded = [f.to_ndarray(format="rgb24") for f in frames]
        assert len(decoded) == e["length"]
        # LeRobot finds frames by timestamp (tolerance 1e-4 s): frame t plays at t / fps
        np.testing.assert_allclose([f.time for f in frames], np.arange(e["length"]) / 30,
                                   atol=1e-4)
        assert e["videos/observation.image/to_timestamp"] == pytest.approx(e["length"] / 30)
        episode = run_demonstration(generate_scene("clean", e["seed"], 1), e["seed"])
        assert episode.n_frames == e["length"]
        for t in (0, e["length"] // 2, e["length"] - 1):
            err = np.abs(decoded[t].astype(float) - episode.frames[t]).mean()
            assert err < 4.0, (e["seed"], t, err)


def test_state_action_and_truth_agree_with_the_physics(dataset: Path):
    data, episodes = data_of(dataset), episodes_of(dataset)
    e = episodes[0]
    rows = data.slice(e["dataset_from_index"], e["length"])
    episode = run_demonstration(generate_scene("clean", e["seed"], 1), e["seed"])
    truth = episode.truth
    state = column(rows, "observation.state")
    np.testing.assert_allclose(state[:, :2], truth.agent_xy_m, atol=1e-5)
    np.testing.assert_allclose(state[:, 4:6], truth.xy_m[:, 0], atol=1e-5)
    np.testing.assert_array_equal(column(rows, "truth.label"), truth.label)
    np.testing.assert_array_equal(column(rows, "truth.bin_index"), truth.bin_index)
    assert column(rows, "next.success")[-1]
    grasp = column(rows, "action")[:, 2]
    assert set(np.unique(grasp)) == {0.0, 1.0}


def test_stats_agree_with_the_data(dataset: Path):
    stats = json.loads((dataset / "meta/stats.json").read_text())
    data = data_of(dataset)
    for key in data.column_names:
        values = column(data, key).astype(np.float64).reshape(data.num_rows, -1)
        s = stats[key]
        np.testing.assert_allclose(s["min"], values.min(axis=0), err_msg=key)
        np.testing.assert_allclose(s["max"], values.max(axis=0), err_msg=key)
        np.testing.assert_allclose(s["mean"], values.mean(axis=0), rtol=1e-9, atol=1e-9,
                                   err_msg=key)
        np.testing.assert_allclose(s["std"], values.std(axis=0), rtol=1e-6, atol=1e-9,
                                   err_msg=key)
        assert s["count"] == [data.num_rows]
    image = {k: np.array(v) for k, v in stats["observation.image"].items() if k != "count"}
    for v in image.values():
        assert v.shape == (3, 1, 1) and (0 <= v).all() and (v <= 1).all()
    assert (image["min"] <= image["mean"]).all() and (image["mean"] <= image["max"]).all()


def test_observe_adds_what_perception_saw(tmp_path: Path):
    root = tmp_path / "observed"
    assert main(["generate", "--task", "clean", "--seeds", "3:4", "--objects", "1", "--observe",
                 "--format", "lerobot", "--out", str(root)]) == 0
    info, data = info_of(root), data_of(root)
    assert info["features"]["observed.xy_px"]["names"] == ["object_0.x_px", "object_0.y_px"]
    assert info["features"]["observed.label"]["shape"] == [1]
    assert "observed.label" in info["imitate"]["columns"]
    episode = run_demonstration(generate_scene("clean", 3, 1), 3)
    seen = column(data, "observed.xy_px")
    truth_px = episode.camera.to_px(episode.truth.xy_m[:, 0])
    tracked = np.isfinite(seen[:, 0])
    assert tracked.mean() > 0.5
    assert np.median(np.linalg.norm(seen[tracked] - truth_px[tracked], axis=1)) < 3.0
    agree = column(data, "observed.label")[:, 0] == column(data, "truth.label")[:, 0]
    assert agree.mean() > 0.8


GROWTH_SCRIPT = """
import resource, sys
from pathlib import Path
from imitate.cmd_generate import Job, Settings, run_seed
import av, pyarrow.parquet  # noqa: F401  (their import is not the episode's growth)
k = int(sys.argv[2])
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
row = run_seed(Job(sys.argv[1], Settings("lerobot", "clean", k), 0))
print(row["frames"], resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before)
"""


def test_memory_does_not_grow_with_episode_length(tmp_path: Path):
    """The peak grows by what an episode needs at once, not by its length: a 6-item episode
    (about 1,200 frames, 180 MB of images) raises it within 30 MB of a 1-item one's."""
    import subprocess
    import sys

    growth = {}
    for k in (1, 6):
        done = subprocess.run([sys.executable, "-c", GROWTH_SCRIPT, str(tmp_path / f"k{k}"),
                               str(k)], capture_output=True, text=True, check=True)
        frames, kib = map(int, done.stdout.split())
        growth[k] = (frames, kib / 1024)
    assert growth[6][0] > 3 * growth[1][0]
    assert growth[6][1] - growth[1][1] < 30, growth
