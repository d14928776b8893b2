"""Camera frames as H.264 in recordings (`imitate demo --video`, `world.video`): every frame
decodes back, close to the frame rendered, same seed same recording, and perception reads it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from imitate.cli import main
from observe.io import read_agent_data, read_recording
from world.demonstrator import run_demonstration
from world.errors import ImitateError
from world.generate import generate_scene
from world.video import VideoEncoder, decode_h264

TASK, SEED, OBJECTS = "clean", 3, 2
MEAN_ERROR_LIMIT = 2.0  # grey levels, mean absolute difference per pixel and channel
P99_ERROR_LIMIT = 24  # H.264 is lossy at edges (chroma at half resolution)
VIDEO_MOTA_FLOOR = 0.9
RERUN = str(Path(sys.executable).with_name("rerun"))


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory):
    """A `--video` recording written by `imitate demo` and the same episode simulated here."""
    path = tmp_path_factory.mktemp("video") / "demo.rrd"
    assert main(["demo", "--task", TASK, "--seed", str(SEED), "--objects", str(OBJECTS),
                 "--video", "--out", str(path)]) == 0
    return path, run_demonstration(generate_scene(TASK, SEED, OBJECTS), SEED)


def test_every_frame_decodes_close_to_the_rendered_frame(demo):
    path, episode = demo
    recorded = read_recording(path)
    assert recorded.frames.shape == episode.frames.shape
    error = np.abs(recorded.frames.astype(np.int16) - episode.frames.astype(np.int16))
    assert error.mean() < MEAN_ERROR_LIMIT
    assert np.percentile(error, 99) <= P99_ERROR_LIMIT
    # Lossy, not wrong: where the scene moved, each frame is nearer its own rendering than
    # the one 10 frames on.
    rendered, decoded = episode.frames.astype(np.int16), recorded.frames.astype(np.int16)
    checked = 0
    for t in range(len(rendered) - 10):
        moved = (rendered[t] != rendered[t + 10]).any(axis=2)
        if moved.sum() < 200:
            continue
        own = np.abs(decoded[t] - rendered[t])[moved].mean()
        other = np.abs(decoded[t] - rendered[t + 10])[moved].mean()
        assert own < other, t
        checked += 1
    assert checked > len(rendered) // 4
    assert recorded.truth.names == episode.truth.names
    np.testing.assert_array_equal(read_agent_data(path).states, episode.states)


def test_the_recording_holds_h264_samples_one_per_frame(demo):
    from rerun.chunk import RrdReader

    path, episode = demo
    frames, codecs = [], []
    for chunk in RrdReader(path).store().stream():
        if chunk.entity_path != "/camera/image":
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        assert "EncodedImage:blob" not in names
        if "frame" in names:
            frames += batch.column("frame").to_pylist()
        if "VideoStream:codec" in names:
            codecs += batch.column("VideoStream:codec").to_pylist()
    assert sorted(frames) == list(range(episode.n_frames))
    assert codecs  # the static codec row


def test_same_seed_gives_equal_video_recordings(demo, tmp_path: Path):
    again = tmp_path / "again.rrd"
    assert main(["demo", "--task", TASK, "--seed", str(SEED), "--objects", str(OBJECTS),
                 "--video", "--out", str(again)]) == 0
    done = subprocess.run([RERUN, "rrd", "compare", str(demo[0]), str(again)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]


def test_perception_reads_a_video_recording(demo, tmp_path: Path):
    report = tmp_path / "observed.json"
    assert main(["observe", str(demo[0]), "--out", str(tmp_path / "observed.rrd"),
                 "--report", str(report)]) == 0
    scores = json.loads(report.read_text())["observe"]
    assert scores["frames"] == demo[1].n_frames
    # Lossy frames cost some tracking (0.93 here, 1.0 on the PNG frames; README, "Video").
    assert scores["tracking"]["mota"] > VIDEO_MOTA_FLOOR


def test_noisy_frames_cost_far_less_as_video_than_as_png(demo):
    frames = demo[1].frames[:60]
    rng = np.random.default_rng(0)
    noisy = np.clip(frames + rng.normal(0, 8, frames.shape), 0, 255).astype(np.uint8)
    encoder = VideoEncoder(noisy.shape[2], noisy.shape[1], 30.0)
    packets = [p for f in noisy for p in encoder.encode(f)] + encoder.close()
    assert [t for t, _ in packets] == list(range(len(noisy)))  # one per frame, in order
    samples = [sample for _, sample in packets]
    png = sum(len(cv2.imencode(".png", f)[1]) for f in noisy)
    assert sum(map(len, samples)) * 10 < png
    assert len(decode_h264(samples)) == len(noisy)


def test_bad_video_is_one_clear_error(tmp_path: Path):
    import rerun as rr

    from world.record import IMAGE_PATH, default_blueprint, write_recording

    with pytest.raises(ImitateError, match="even image size"):
        VideoEncoder(401, 250, 30.0)

    def junk(rec) -> None:
        rec.log(IMAGE_PATH, VideoEncoder.header(), static=True)
        for t in range(3):
            rec.set_time("frame", sequence=t)
            rec.log(IMAGE_PATH, rr.VideoStream.from_fields(sample=bytes(range(256)) * 4))

    path = write_recording(tmp_path / "junk.rrd", "junk", "junk", default_blueprint(()), junk)
    with pytest.raises(ImitateError, match="junk.rrd.*video"):
        read_recording(path)
