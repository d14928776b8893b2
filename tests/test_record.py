"""Rerun recordings of episodes: written atomically, valid, at the docs/design.md paths, and
deterministic under `rerun rrd compare`."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from world.episode import Episode, EpisodeStream, run_episode
from world.errors import ImitateError
from world.record import save_episode, save_stream
from world.spec import ArenaSpec, BinSpec, HandSpec, ObjectSpec, SceneSpec
from world.vocabulary import Behaviour

FLOOR_Y_M = ArenaSpec().floor_y_m


def rerun_cli() -> str:
    """The `rerun` executable that ships with the installed wheel (same venv as pytest)."""
    beside = Path(sys.executable).with_name("rerun")
    found = str(beside) if beside.is_file() else shutil.which("rerun")
    assert found, "the rerun CLI (from rerun-sdk) is not installed"
    return found


def scene() -> SceneSpec:
    """A small ball hidden under the hand at the start, and a ball dropped from height."""
    return SceneSpec(
        task="clean",
        bins=(BinSpec("bin_blue", "blue", 3.2),),
        objects=(
            ObjectSpec("hidden", "ball", "green", 2.0, FLOOR_Y_M + 0.025, size_m=0.05),
            ObjectSpec("dropped", "ball", "red", 1.0, FLOOR_Y_M + 0.8, size_m=0.16),
        ),
        hand=HandSpec(x_m=2.0, y_m=FLOOR_Y_M + 0.07),
    ).validate()


def lift_away(physics, rng: np.random.Generator):
    """Move the hand up and sideways at a seeded speed, uncovering the hidden ball."""
    vx = float(rng.uniform(0.5, 1.0))
    for _ in range(15):
        physics.set_hand_velocity(vx, 0.8)
        yield


def episode_for(seed: int) -> Episode:
    return run_episode(scene(), "hand", lift_away, seed, max_duration_s=1.5)


@pytest.fixture(scope="module")
def episode() -> Episode:
    return episode_for(0)


@pytest.fixture(scope="module")
def saved(episode: Episode, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return save_episode(episode, tmp_path_factory.mktemp("rec") / "episode.rrd")


def read_rows(path: Path) -> dict[str, list[dict]]:
    """Every row of the file's recording, by entity path: {'frame': int | None, component: value}.
    Static rows have frame None."""
    rows: dict[str, list[dict]] = {}
    for chunk in RrdReader(path).store().stream():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if ":" in n or n == "frame"]
        columns = {n: batch.column(n).to_pylist() for n in names}
        for r in range(batch.num_rows):
            row = {n: columns[n][r] for n in names}
            row.setdefault("frame", None)
            rows.setdefault(chunk.entity_path, []).append(row)
    return rows


def compare(a: Path, b: Path) -> subprocess.CompletedProcess:
    return subprocess.run([rerun_cli(), "rrd", "compare", str(a), str(b)],
                          capture_output=True, text=True, timeout=120)


def test_scene_exercises_the_rules(episode: Episode):
    """The fixture must contain what the other tests check: occlusion and label changes."""
    visible = episode.truth.visible()
    assert not visible[0, 0] and visible[-1, 0]
    assert len(set(episode.truth.label[:, 1].tolist())) >= 2
    assert episode.truth.events


def test_recording_passes_rerun_verify(saved: Path):
    result = subprocess.run([rerun_cli(), "rrd", "verify", str(saved)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr


def test_recording_holds_the_design_paths(saved: Path, episode: Episode):
    rows = read_rows(saved)
    names = episode.truth.names
    expected = {"/camera/image", "/world/truth/masks", "/world/truth/events", "/world/scene",
                "/world/truth/objects/hand"}
    expected |= {f"/world/truth/objects/{n}" for n in names}
    expected |= {f"/world/truth/behaviours/{n}" for n in names}
    expected |= {f"/world/truth/plots/{n}/{a}" for n in names for a in ("x_m", "y_m")}
    assert expected <= set(rows)

    images = [r for r in rows["/camera/image"] if r["frame"] is not None]
    assert [r["frame"] for r in images] == list(range(episode.n_frames))
    assert all(r["EncodedImage:media_type"] == ["image/png"] for r in images)
    masks = [r for r in rows["/world/truth/masks"] if r["frame"] is not None]
    assert len(masks) == episode.n_frames
    assert any(r["frame"] is None and r["AnnotationContext:context"]
               for r in rows["/world/truth/masks"])


def test_image_frames_decode_to_the_episode_frames(saved: Path, episode: Episode):
    import cv2

    rows = read_rows(saved)["/camera/image"]
    for r in rows[:: max(1, len(rows) // 5)]:
        png = np.frombuffer(bytes(r["EncodedImage:blob"][0]), dtype=np.uint8)
        rgb = cv2.cvtColor(cv2.imdecode(png, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        np.testing.assert_array_equal(rgb, episode.frames[r["frame"]])


def test_object_points_only_where_visible_and_at_the_centre(saved: Path, episode: Episode):
    rows = read_rows(saved)
    truth = episode.truth
    visible = truth.visible()
    for i, name in enumerate(truth.names):
        points = rows[f"/world/truth/objects/{name}"]
        frames = [p["frame"] for p in points]
        assert frames == np.flatnonzero(visible[:, i]).tolist()
        for p in points:
            assert p["Points2D:labels"] == [name]
            uv = np.array(p["Points2D:positions"][0])
            np.testing.assert_allclose(uv, episode.camera.to_px(truth.xy_m[p["frame"], i]),
                                       atol=1e-3)
            u, v = np.rint(uv).astype(int)
            assert episode.masks[p["frame"], v, u] in (i + 1, len(truth.names) + 1)  # or hand
    assert 0 < len(rows["/world/truth/objects/hidden"]) < episode.n_frames
    hand = rows["/world/truth/objects/hand"]
    assert [p["frame"] for p in hand] == list(range(episode.n_frames))  # it stays in view
    np.testing.assert_allclose([p["Points2D:positions"][0] for p in hand],
                               episode.camera.to_px(truth.agent_xy_m), atol=1e-3)


def test_behaviour_logs_at_each_label_change(saved: Path, episode: Episode):
    rows = read_rows(saved)
    for i, name in enumerate(episode.truth.names):
        labels = episode.truth.label[:, i]
        changes = [0] + (np.flatnonzero(np.diff(labels)) + 1).tolist()
        logs = rows[f"/world/truth/behaviours/{name}"]
        assert [r["frame"] for r in logs] == changes
        for r, t in zip(logs, changes, strict=True):
            assert r["TextLog:text"][0].startswith(Behaviour(int(labels[t])).name + ":")


def test_events_and_scene_are_recorded(saved: Path, episode: Episode):
    rows = read_rows(saved)
    events = rows["/world/truth/events"]
    assert sorted(r["frame"] for r in events) == sorted(e.frame for e in episode.truth.events)
    assert all(r["TextLog:text"][0].startswith("collision:") for r in events)
    scene_text = rows["/world/scene"][0]["TextDocument:text"][0]
    assert json.loads(scene_text) == json.loads(episode.spec.to_json())


def test_plots_hold_truth_positions(saved: Path, episode: Episode):
    rows = read_rows(saved)
    for i, name in enumerate(episode.truth.names):
        for k, axis in enumerate(("x_m", "y_m")):
            path = f"/world/truth/plots/{name}/{axis}"
            series = sorted((r for r in rows[path] if r["frame"] is not None),
                            key=lambda r: r["frame"])
            values = [r["Scalars:scalars"][0] for r in series]
            np.testing.assert_allclose(values, episode.truth.xy_m[:, i, k])


def test_recording_has_a_default_blueprint(saved: Path, episode: Episode):
    reader = RrdReader(saved)
    views: dict[str, dict] = {}
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        view_id = chunk.entity_path.removeprefix("/view/").split("/")[0]
        for key in ("ViewBlueprint:display_name", "ViewContents:query"):
            if key in batch.schema.names:
                views.setdefault(view_id, {})[key] = batch.column(key).to_pylist()[0]
    by_name = {v["ViewBlueprint:display_name"][0]: v.get("ViewContents:query", [])
               for v in views.values() if "ViewBlueprint:display_name" in v}
    assert {"/camera/image", "/world/truth/masks"} <= set(by_name["camera + truth"])
    assert set(by_name["truth x (m)"]) == {f"/world/truth/plots/{n}/x_m"
                                           for n in episode.truth.names}
    assert "behaviours" in by_name


def test_same_seed_gives_equal_recordings_another_seed_does_not(saved: Path, tmp_path: Path):
    again = save_episode(episode_for(0), tmp_path / "again.rrd")
    other = save_episode(episode_for(1), tmp_path / "other.rrd")
    same = compare(saved, again)
    assert same.returncode == 0, same.stdout[-2000:] + same.stderr[-2000:]
    assert compare(saved, other).returncode != 0


def test_rerun_off_raises_and_writes_nothing(episode: Episode, tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("RERUN", "off")
    target = tmp_path / "off.rrd"
    with pytest.raises(ImitateError, match="RERUN=off"):
        save_episode(episode, target)
    assert list(tmp_path.iterdir()) == []


def test_save_rejects_bad_paths(episode: Episode, tmp_path: Path):
    with pytest.raises(ImitateError, match=r"\.rrd"):
        save_episode(episode, tmp_path / "episode.txt")
    with pytest.raises(ImitateError, match="does not exist"):
        save_episode(episode, tmp_path / "missing" / "episode.rrd")
    assert list(tmp_path.iterdir()) == []


def test_save_replaces_an_existing_file_atomically(episode: Episode, tmp_path: Path):
    target = tmp_path / "episode.rrd"
    target.write_bytes(b"old")
    save_episode(episode, target)
    assert target.stat().st_size > 1000
    assert [p.name for p in tmp_path.iterdir()] == ["episode.rrd"]


def test_a_streamed_episode_gives_the_recording_of_the_episode_in_memory(saved: Path,
                                                                        tmp_path: Path):
    stream = EpisodeStream(scene(), "hand", lift_away, 0, max_duration_s=1.5)
    seen: list[int] = []
    outcome = save_stream(stream, tmp_path / "streamed.rrd", progress=seen.append)
    assert seen == list(range(1, outcome.n_frames + 1))
    assert outcome.frames.shape[0] == 0 and outcome.truth.n_frames == outcome.n_frames
    same = compare(saved, tmp_path / "streamed.rrd")
    assert same.returncode == 0, same.stdout[-2000:] + same.stderr[-2000:]

