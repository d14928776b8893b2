"""`imitate generate`: same bytes whatever the workers or engine, resume after a kill, the
manifest's statuses, bad input as one line with its exit code and nothing half-written."""

from __future__ import annotations

import gc
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from imitate.cli import main
from world.errors import SceneError

pq = pytest.importorskip("pyarrow.parquet")
av = pytest.importorskip("av")

ARGS = ["generate", "--task", "clean", "--seeds", "0:3", "--objects", "1", "--format",
        "lerobot"]


def run(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def digests(root: Path) -> dict[str, str]:
    """sha256 of every file under `root` (temp files included: none may be left)."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def manifest(root: Path) -> list[dict]:
    return [json.loads(line) for line in (root / "manifest.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("generate") / "w1"
    assert main([*ARGS, "--out", str(root), "--workers", "1"]) == 0
    return root


def test_manifest_lists_every_seed(one_worker: Path):
    rows = manifest(one_worker)
    assert [r["seed"] for r in rows] == [0, 1, 2]
    for r in rows:
        assert (r["task"], r["status"], r["reason"], r["success"]) == ("clean", "ok", None, True)
        assert pq.read_metadata(one_worker / r["path"]).num_rows == r["frames"] > 30
    info = json.loads((one_worker / "meta/info.json").read_text())
    assert info["total_frames"] == sum(r["frames"] for r in rows)


def test_two_workers_write_the_same_bytes(one_worker: Path, tmp_path: Path):
    root = tmp_path / "w2"
    assert main([*ARGS, "--out", str(root), "--workers", "2"]) == 0
    assert digests(root) == digests(one_worker)


def test_ray_writes_the_same_bytes(one_worker: Path, tmp_path: Path):
    pytest.importorskip("ray")
    root = tmp_path / "ray"
    assert main([*ARGS, "--out", str(root), "--engine", "ray", "--workers", "2"]) == 0
    assert digests(root) == digests(one_worker)


def test_rerun_skips_done_seeds_and_extends(one_worker: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture):
    root = tmp_path / "grow"
    code, _, err = run(capsys, *ARGS[:4], "0:2", *ARGS[5:], "--out", str(root))
    assert code == 0, err
    code, out, err = run(capsys, *ARGS, "--out", str(root))
    assert code == 0, err
    assert digests(root) == digests(one_worker)  # seed 2 added, episodes renumbered
    code, out, _ = run(capsys, *ARGS, "--out", str(root))
    assert code == 0 and "nothing left to run" in out
    assert digests(root) == digests(one_worker)


def test_seeds_whose_files_went_are_made_again(one_worker: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture):
    import shutil

    root = tmp_path / "copy"
    shutil.copytree(one_worker, root)
    for p in root.rglob("file-001.*"):
        p.unlink()
    code, _, err = run(capsys, *ARGS, "--out", str(root))
    assert code == 0, err
    assert digests(root) == digests(one_worker)
    with (root / "manifest.jsonl").open("a") as f:
        f.write("not json\n")
    code, _, err = run(capsys, *ARGS, "--out", str(root))
    assert code == 2 and "line 4 is not a manifest row" in err


def _ctrl_c_as_in_a_terminal() -> None:
    """The child takes SIGINT as a terminal's Ctrl-C, even if this test process was left
    ignoring it (an ignored signal stays ignored across exec, and Python then installs no
    KeyboardInterrupt handler)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_resume_after_an_interrupt(sig: signal.Signals, one_worker: Path, tmp_path: Path):
    root = tmp_path / "killed"
    # More seeds than `one_worker`'s, and the signal sent as soon as the first episode lands, so
    # it lands while episodes are still being written and made (on a quiet machine the last
    # eight 1-item episodes took under two seconds, and a half-second wait let them finish).
    longer = [a if a != "0:3" else "0:12" for a in ARGS]
    cmd = [sys.executable, "-m", "imitate.cli", *longer, "--out", str(root), "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_ctrl_c_as_in_a_terminal)
    first = root / "meta/episodes/chunk-000/file-000.parquet"
    deadline = time.monotonic() + 300
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, sig)  # the command and its workers, as a terminal's Ctrl-C does
    _, err = proc.communicate()
    if sig == signal.SIGINT:
        assert (proc.returncode, err) == (130, "imitate: interrupted\n")
    assert first.exists()
    for p in root.rglob("*"):  # whatever landed is whole; temp files are hidden
        if p.suffix == ".parquet" and not p.name.startswith("."):
            pq.read_table(p)
        if p.suffix == ".mp4" and not p.name.startswith("."):
            with av.open(str(p)) as c:
                assert sum(1 for _ in c.decode(video=0)) > 30
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    assert [r["status"] for r in manifest(root)] == ["ok"] * 12
    made, alone = digests(root), digests(one_worker)
    episodes = [k for k in alone if k.startswith(("data/", "videos/"))]
    assert episodes and all(made[k] == alone[k] for k in episodes)


def test_skipped_and_failed_seeds(tmp_path: Path, capsys: pytest.CaptureFixture,
                                  monkeypatch: pytest.MonkeyPatch):
    import imitate.cmd_generate as cmd
    import world.hand

    real_scene, real_limit = cmd.generate_scene, world.hand.time_limit_s

    def scene(task: str, seed: int, n: int):
        if seed == 1:
            raise SceneError(f"could not place {n} objects for task {task!r} with seed {seed}")
        return real_scene(task, seed, n)

    calls = []

    def limit(spec) -> float:  # seed 0 gets its time, seed 2 one second
        calls.append(spec)
        return real_limit(spec) if len(calls) == 1 else 1.0

    monkeypatch.setattr(cmd, "generate_scene", scene)
    monkeypatch.setattr(world.hand, "time_limit_s", limit)
    root = tmp_path / "mixed"
    code, out, err = run(capsys, *ARGS, "--out", str(root))
    assert code == 0, err
    rows = {r["seed"]: r for r in manifest(root)}
    assert rows[1]["status"] == "skipped" and "could not place" in rows[1]["reason"]
    assert rows[1]["path"] is None and rows[1]["frames"] == 0
    assert rows[2]["status"] == "failed" and "ran out of time" in rows[2]["reason"]
    assert rows[2]["path"] is None and rows[2]["frames"] == 31
    assert not (root / "data/chunk-000/file-002.parquet").exists()
    assert not list(root.rglob("file-002.*")) and not list(root.rglob("*.tmp"))
    assert rows[0]["status"] == "ok"
    info = json.loads((root / "meta/info.json").read_text())
    assert info["total_episodes"] == 1 and info["total_frames"] == rows[0]["frames"]
    assert "1 ok, 1 failed, 1 skipped" in out


@pytest.mark.parametrize(("seeds", "problem"), [
    ("3:3", "A=3 must be less than B=3"), ("5:2", "A=5 must be less than B=2"),
    ("-1:3", "non-negative"), ("a:b", "must be integers"), ("1.5:3", "must be integers"),
    ("7", "not a seed range"),
])
def test_bad_seed_ranges(seeds: str, problem: str, tmp_path: Path,
                         capsys: pytest.CaptureFixture):
    root = tmp_path / "ds"
    code, _, err = run(capsys, *ARGS[:3], f"--seeds={seeds}", *ARGS[5:], "--out", str(root))
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and problem in err and "--seeds" in err
    assert not root.exists()


def test_out_holding_something_else(tmp_path: Path, capsys: pytest.CaptureFixture):
    (tmp_path / "notes.txt").write_text("mine")
    code, _, err = run(capsys, *ARGS, "--out", str(tmp_path))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "generate.json" in err
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]
    code, _, err = run(capsys, *ARGS, "--out", str(tmp_path / "notes.txt"))
    assert code == 2 and "is a file" in err


def test_out_made_with_other_settings(one_worker: Path, capsys: pytest.CaptureFixture):
    before = digests(one_worker)
    for other in (["--objects", "2"], ["--format", "rrd"], ["--noise", "4"]):
        argv = [*ARGS, "--out", str(one_worker), *other]
        code, _, err = run(capsys, *argv)
        assert code == 2 and len(err.strip().splitlines()) == 1, other
        assert "other settings" in err
    assert digests(one_worker) == before


def test_ray_missing_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture,
                                 monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    root = tmp_path / "ds"
    code, _, err = run(capsys, *ARGS, "--out", str(root), "--engine", "ray")
    assert code == 2 and len(err.strip().splitlines()) == 1 and ".[ray]" in err
    assert not root.exists()


def tmpfs(path: Path, options: str) -> bool:
    path.mkdir()
    if os.geteuid() != 0:
        return False
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
                          capture_output=True)
    return done.returncode == 0


def umount(path: Path) -> None:
    gc.collect()  # objects of earlier tests awaiting collection may hold a file there
    if subprocess.run(["umount", str(path)], capture_output=True).returncode != 0:
        subprocess.run(["umount", "-l", str(path)], check=True)


def test_full_disk_is_one_line_and_leaves_whole_files(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture):
    disk = tmp_path / "disk"
    if not tmpfs(disk, "size=100k"):
        pytest.skip("needs root to mount a small tmpfs")
    try:
        code, _, err = run(capsys, *ARGS, "--out", str(disk / "ds"))
        assert code == 1 and len(err.strip().splitlines()) == 1
        assert "No space left on device" in err
        for p in (disk / "ds").rglob("*"):
            assert not p.name.endswith(".tmp"), p
            if p.suffix == ".parquet":
                pq.read_table(p)
    finally:
        umount(disk)


def test_unwritable_dir_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture):
    disk = tmp_path / "ro"
    if not tmpfs(disk, "size=100k,ro"):
        pytest.skip("needs root to mount a read-only tmpfs")
    try:
        code, _, err = run(capsys, *ARGS, "--out", str(disk / "ds"))
        assert code == 1 and len(err.strip().splitlines()) == 1 and "read-only" in err
        assert list(disk.iterdir()) == []
    finally:
        umount(disk)


def test_rrd_format_writes_one_recording_per_seed(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture):
    from rerun.chunk import RrdReader

    root = tmp_path / "rrd"
    code, _, err = run(capsys, "generate", "--task", "sort", "--seeds", "5:7", "--objects", "1",
                       "--format", "rrd", "--out", str(root), "--workers", "2")
    assert code == 0, err
    rows = manifest(root)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    for r in rows:
        store = RrdReader(root / r["path"]).store()
        images = sum(c.num_rows for c in store.stream() if c.entity_path == "/camera/image")
        assert images == r["frames"]


def test_rrd_failed_seed_leaves_no_recording(tmp_path: Path, capsys: pytest.CaptureFixture,
                                             monkeypatch: pytest.MonkeyPatch):
    import world.hand

    monkeypatch.setattr(world.hand, "time_limit_s", lambda spec: 1.0)
    root = tmp_path / "rrd"
    code, out, err = run(capsys, "generate", "--task", "clean", "--seeds", "0:1", "--objects",
                         "1", "--format", "rrd", "--out", str(root))
    assert code == 0, err
    [row] = manifest(root)
    assert row["status"] == "failed" and "ran out of time" in row["reason"]
    assert row["path"] is None and row["frames"] == 31
    assert not [p for p in (root / "episodes").rglob("*") if p.is_file()]
