"""The one atomic writer (`world.files`): temp file, fsync, verify, rename; both or neither;
stale temp files of dead runs cleaned; checksummed .npz; and recordings verified before they
land (`world.record.write_recording`)."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from bad_recordings import FullDisk, flip_middle
from rerun.chunk import RrdReader

import world.files
import world.record
from world.errors import CorruptFile, EnvironmentFailure, ImitateError
from world.files import (
    CHECKSUM_KEY,
    TEMP_NAME,
    AtomicFiles,
    arrays_digest,
    check_writable,
    read_npz_checked,
    remove_stale_temps,
    same_path,
    write_json_atomic,
    write_npz_atomic,
    write_text_atomic,
)
from world.record import default_blueprint, verify_recording, write_recording


def temps(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if TEMP_NAME.match(p.name))


def dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_write_lands_whole_and_leaves_no_temp(tmp_path: Path):
    path = write_json_atomic(tmp_path / "r.json", {"b": 1, "a": [1, 2]})
    assert path.read_text() == '{\n  "a": [\n    1,\n    2\n  ],\n  "b": 1\n}\n'
    assert temps(tmp_path) == []


def test_a_failing_fill_leaves_the_old_file_and_no_temp(tmp_path: Path):
    target = tmp_path / "r.txt"
    target.write_text("old")

    def fill(f) -> None:
        f.write(b"half")
        raise RuntimeError("killed mid-write")

    with pytest.raises(RuntimeError, match="mid-write"):
        world.files.write_atomic(target, fill)
    assert target.read_text() == "old" and temps(tmp_path) == []


def test_a_full_disk_is_an_environment_failure_naming_the_file(tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(world.files, "open", FullDisk(4), raising=False)
    with pytest.raises(EnvironmentFailure, match="No space left on device") as err:
        write_text_atomic(tmp_path / "r.txt", "more than four bytes")
    assert "r.txt" in str(err.value) and "free some space" in str(err.value)
    assert list(tmp_path.iterdir()) == []


def test_files_of_a_group_land_both_or_neither(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(world.files, "open", FullDisk(0, (".json",)), raising=False)
    with pytest.raises(EnvironmentFailure), AtomicFiles() as files:
        files.write_text(tmp_path / "recording.rrd", "the recording")
        files.write_json(tmp_path / "report.json", {"it": "describes"})
    assert list(tmp_path.iterdir()) == []


def test_a_failed_rename_removes_the_files_already_renamed(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch):
    real = os.replace

    def replace(src, dst) -> None:
        if str(dst).endswith(".json"):
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        real(src, dst)

    monkeypatch.setattr(world.files.os, "replace", replace)
    with pytest.raises(EnvironmentFailure, match="report.json"), AtomicFiles() as files:
        files.write_text(tmp_path / "a.rrd", "first")
        files.write_text(tmp_path / "report.json", "second")
    assert list(tmp_path.iterdir()) == []


def test_an_exception_in_the_block_discards_the_staged_files(tmp_path: Path):
    with pytest.raises(KeyError), AtomicFiles() as files:
        files.write_text(tmp_path / "a.rrd", "staged")
        raise KeyError("later")
    assert list(tmp_path.iterdir()) == []


def test_stale_temps_of_dead_runs_go_and_others_stay(tmp_path: Path):
    dead = tmp_path / f".out.rrd.{dead_pid()}-0123abcd.tmp"
    live = tmp_path / f".out.rrd.{os.getpid()}-0123abcd.tmp"
    unrelated = tmp_path / ".out.rrd.notes.tmp"
    for p in (dead, live, unrelated):
        p.write_text("x")
    write_text_atomic(tmp_path / "other.txt", "a write into the directory")
    assert not dead.exists() and live.exists() and unrelated.exists()
    assert remove_stale_temps(tmp_path) == []


def test_check_writable_fails_early_and_leaves_nothing(tmp_path: Path):
    check_writable(tmp_path / "out.rrd", None)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(EnvironmentFailure, match="cannot write '/proc/"):
        check_writable(Path("/proc/imitate-test.rrd"))
    with pytest.raises(EnvironmentFailure, match="a file stands where a directory should be"):
        (tmp_path / "f").write_text("x")
        check_writable(tmp_path / "f" / "out.rrd")


def test_same_path_follows_links_and_survives_loops(tmp_path: Path):
    (tmp_path / "a.rrd").write_text("x")
    (tmp_path / "b.rrd").symlink_to("a.rrd")
    (tmp_path / "l1.rrd").symlink_to("l2.rrd")
    (tmp_path / "l2.rrd").symlink_to("l1.rrd")
    assert same_path(tmp_path / "a.rrd", tmp_path / "b.rrd")
    assert not same_path(tmp_path / "l1.rrd", tmp_path / "a.rrd")


ARRAYS = {"q": np.arange(12.0).reshape(3, 4), "names": np.array(["a", "bc"]), "n": np.array(3)}


@pytest.mark.parametrize("compressed", [True, False])
def test_npz_round_trips_with_its_checksum(tmp_path: Path, compressed: bool):
    path = write_npz_atomic(tmp_path / "m.npz", ARRAYS, compressed)
    back = read_npz_checked(path)
    assert sorted(back) == sorted(ARRAYS)
    for name, a in ARRAYS.items():
        assert np.array_equal(back[name], a) and back[name].dtype == a.dtype
    assert temps(tmp_path) == []


def edited(path: Path) -> None:
    """One value changed, the checksum of the old values kept."""
    np.savez(path, **{**ARRAYS, "n": np.array(4), CHECKSUM_KEY: np.array(arrays_digest(ARRAYS))})


@pytest.mark.parametrize(
    ("damage", "problem"),
    [
        (lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]), "does not read"),
        (lambda p: flip_middle(p, p, 4), "is damaged"),
        (lambda p: p.write_bytes(b""), "it is empty"),
        (lambda p: p.write_bytes(os.urandom(300)), "not an .npz archive"),
        (lambda p: np.savez(p, **ARRAYS), "no checksum"),
        (lambda p: edited(p), "do not match its checksum"),
    ],
    ids=["truncated", "bit-flipped", "empty", "random-bytes", "no-checksum", "edited"],
)
def test_a_damaged_npz_is_named_and_said_what_is_wrong(tmp_path: Path, damage, problem):
    path = write_npz_atomic(tmp_path / "m.npz", ARRAYS, compressed=False)
    damage(path)
    with pytest.raises(CorruptFile, match=problem) as err:
        read_npz_checked(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def log_points(rec) -> None:
    for t in range(30):
        rec.set_time("frame", sequence=t)
        rec.log("points", rr.Points2D([[t, t]]))


def test_a_recording_is_read_back_before_it_lands(tmp_path: Path, monkeypatch):
    path = write_recording(tmp_path / "a.rrd", "id", "name", default_blueprint(()), log_points)
    verify_recording(path)
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(path.read_bytes()[:-32])
    with pytest.raises(EnvironmentFailure, match="without footer"):
        verify_recording(cut)
    half = tmp_path / "half.rrd"
    half.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(EnvironmentFailure, match="does not read back"):
        verify_recording(half)


@pytest.mark.parametrize("category, lands", [(ResourceWarning, True), (UserWarning, False)])
def test_a_warning_while_reading_back_fails_the_recording_unless_it_is_a_leak_elsewhere(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, category, lands):
    path = write_recording(tmp_path / "a.rrd", "id", "name", default_blueprint(()), log_points)

    def warning_reader(p):
        warnings.warn("raised while the file is read", category, stacklevel=2)
        return RrdReader(p)

    monkeypatch.setattr(world.record, "RrdReader", warning_reader)
    if lands:
        verify_recording(path)
    else:
        with pytest.raises(EnvironmentFailure, match="incomplete"):
            verify_recording(path)


def test_a_recording_cut_by_a_full_disk_never_lands(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch):
    disk = FullDisk(2000)
    monkeypatch.setattr(world.files, "open", disk, raising=False)
    with pytest.raises(EnvironmentFailure, match="No space left on device"):
        write_recording(tmp_path / "a.rrd", "id", "name", default_blueprint(()), log_points)
    assert disk.failures == 1 and list(tmp_path.iterdir()) == []


def test_a_recording_path_must_be_an_rrd_in_an_existing_directory(tmp_path: Path):
    with pytest.raises(ImitateError, match="must end in .rrd"):
        write_recording(tmp_path / "a.txt", "id", "n", default_blueprint(()), log_points)
    with pytest.raises(ImitateError, match="does not exist"):
        write_recording(tmp_path / "no" / "a.rrd", "id", "n", default_blueprint(()), log_points)


def log_mixed(rec) -> None:
    """Static and temporal rows at one entity, and two archetypes at another: the kinds of
    rows Rerun's batcher emitted in hash order."""
    rec.log("masks", rr.AnnotationContext([rr.AnnotationInfo(id=0, label="background")]),
            static=True)
    for t in range(20):
        rec.set_time("frame", sequence=t)
        rec.log("masks", rr.SegmentationImage(np.full((4, 4), t % 3, np.uint8)))
        rec.log("graph", rr.GraphNodes([f"n{t}"], labels=[f"node {t}"]))
        rec.log("graph", rr.GraphEdges([(f"n{t}", f"n{max(t - 1, 0)}")], graph_type="directed"))


WRITE_MIXED = """
import sys
from pathlib import Path
sys.path.insert(0, {tests!r})
from test_files import log_mixed
from world.record import default_blueprint, write_recording
write_recording(Path(sys.argv[1]), "id", "n", default_blueprint(()), log_mixed)
"""


def test_same_data_gives_recordings_plain_compare_finds_equal(tmp_path: Path):
    """Each write in its own process (Rerun's hash order changes between processes, not
    within one); without `OrderedStream` about one pair in three differed."""
    rerun = Path(sys.executable).with_name("rerun")
    script = WRITE_MIXED.format(tests=str(Path(__file__).parent))
    paths = [tmp_path / f"w{k}.rrd" for k in range(6)]
    for path in paths:
        subprocess.run([sys.executable, "-c", script, str(path)], check=True)
    for path in paths[1:]:
        same = subprocess.run([str(rerun), "rrd", "compare", str(paths[0]), str(path)],
                              capture_output=True, text=True)
        assert same.returncode == 0, same.stderr[-1500:]
