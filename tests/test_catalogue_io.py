"""The catalogue of named bad inputs for files, disks, recordings, caches, killed runs and
determinism (issue 19): every case runs the real `imitate` command and checks its exit code
(README, "Exit codes"), that stderr holds exactly one line and nothing a library printed
itself (no traceback, no Rust log line, no libpng line, no numpy warning), and what is left
at --out (nothing after a failure; no temp file either way).

Disks fill up for real on a tiny tmpfs where the machine lets the suite mount one (else those
cases skip and say why), and everywhere through `FullDisk`, a writer that fails on purpose.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from bad_recordings import (
    FullDisk,
    RefusingDisk,
    cut_at_message,
    cut_footer,
    damage_header,
    dangling_symlink,
    random_bytes,
    symlink_loop,
    truncate,
    write_blank_frames,
    write_corrupt_png,
    write_tiny_frames,
    write_without_images,
)

import world.files
from correspond.internal_model import CACHE_FIELDS
from imitate.cli import main
from world.files import TEMP_NAME, read_npz_checked, write_npz_atomic
from world.generate import generate_scene

RERUN = Path(sys.executable).with_name("rerun")
ROOT = Path(__file__).resolve().parents[1]
STRAY = ("Traceback", "WARN", "ERROR", "libpng", "RuntimeWarning", "re_sdk", "re_log")
DEMO = ("demo", "--task", "clean", "--seed", "0", "--objects", "1")
MATCH = ("demo", "--task", "clean", "--seed", "0", "--objects", "1", "--for-pusher", "--match",
         "--iterations", "1", "--locations", "3", "--cache", "{cache}")
SMALL = ("--objects", "1", "--locations", "3", "--cache", "{cache}")
RUN = ("run", *SMALL, "--iterations", "1", "--episodes", "10")
LEARN = ("learn", "--task", "clean", "--seed", "0", *SMALL, "--iterations", "1")
BEHAVIOURS = ("behaviours", "--task", "clean", "--seed", "0", "--demos", "1", "--unseen", "0",
              "--new", "1", "--episodes", "10", "--library", "{tmp}/lib", *SMALL)
OUT = ("--out", "{out}")
OUT_REPORT = ("--out", "{out}", "--report", "{report}")


@dataclass
class Env:
    """One case's world: its directory, the shared inputs, and where the outputs go."""

    tmp: Path
    demo_rrd: Path
    caches: dict[str, Path]
    out_dir: Path
    monkeypatch: pytest.MonkeyPatch
    cache: Path  # the shared cache; a case that damages it works on its own copy
    disk: FullDisk | None = None
    argv: list[str] = field(default_factory=list)

    @property
    def out(self) -> Path:
        return self.out_dir / "out.rrd"

    @property
    def report(self) -> Path:
        return self.out_dir / "out.json"

    @property
    def cache_file(self) -> Path:
        return self.cache / self.caches["file"].name

    @property
    def input(self) -> Path:
        return self.tmp / "in.rrd"

    def fill(self, text: str) -> str:
        return text.format(tmp=self.tmp, out=self.out, report=self.report, cache=self.cache,
                           input=self.input, demo=self.demo_rrd, proc="/proc/imitate-catalogue")


@dataclass(frozen=True)
class Case:
    name: str
    argv: tuple[str, ...]
    code: int
    says: str  # a fragment of the one stderr line ("" when stderr must be empty)
    prepare: Callable[[Env], None] | None = None
    outputs: bool = False  # the outputs exist afterwards (success, warnings, a failed task)
    check: Callable[[Env], None] | None = None
    marks: tuple = field(default_factory=tuple)


# ---- preparations -------------------------------------------------------------------------

def own_cache(env: Env) -> None:
    env.cache = env.tmp / "cache"
    shutil.copytree(env.caches["dir"], env.cache)


def full_disk(capacity: int = 64 * 1024, suffixes: tuple[str, ...] = ()) -> Callable[[Env], None]:
    def prepare(env: Env) -> None:
        env.disk = FullDisk(capacity, suffixes)
        env.monkeypatch.setattr(world.files, "open", env.disk, raising=False)

    return prepare


def permission_denied(env: Env) -> None:
    env.monkeypatch.setattr(world.files, "open", RefusingDisk(), raising=False)


def tmpfs(env: Env, options: str = "size=16k") -> None:
    """--out on a real 16 KiB tmpfs (or a read-only one): no recording fits."""
    env.out_dir = env.tmp / "mnt"
    env.out_dir.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(env.out_dir)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.strip() or 'not root'}); the "
                    "FullDisk cases cover a full disk instead")


def read_only_tmpfs(env: Env) -> None:
    tmpfs(env, "ro,size=16k")


def input_from(make: Callable[[Path], None]) -> Callable[[Env], None]:
    def prepare(env: Env) -> None:
        make(env.input)

    return prepare


def input_derived(make: Callable[[Path, Path], None]) -> Callable[[Env], None]:
    def prepare(env: Env) -> None:
        make(env.demo_rrd, env.input)

    return prepare


def input_directory(env: Env) -> None:
    env.input.mkdir()


def input_text(env: Env) -> None:
    env.input.write_text("a text file, renamed\n")


def input_empty(env: Env) -> None:
    env.input.write_bytes(b"")


def input_copy(env: Env) -> None:
    shutil.copy(env.demo_rrd, env.input)


def input_link_to_out(env: Env) -> None:
    shutil.copy(env.demo_rrd, env.out)
    env.input.symlink_to(env.out)


def stale_temp(env: Env) -> None:
    """A temp file left beside --out by a killed run, whose pid is gone."""
    (env.out_dir / f".out.rrd.{dead_pid()}-0123abcd.tmp").write_bytes(b"half a recording")


def live_temp(env: Env) -> None:
    """A temp file of a live process (this one) beside --out: another run's, being written."""
    (env.out_dir / f".out.rrd.{os.getpid()}-0123abcd.tmp").write_bytes(b"being written")


def out_is_directory(env: Env) -> None:
    env.out.mkdir()


def damaged_cache(damage: Callable[[Path, Env], None]) -> Callable[[Env], None]:
    def prepare(env: Env) -> None:
        own_cache(env)
        damage(env.cache_file, env)

    return prepare


def flip_member_data(path: Path, env: Env, member: str = "successors.npy") -> None:
    """Invert 8 bytes in the middle of one array's compressed data (not in the zip headers,
    which the reader may never look at)."""
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo(member)
    data = bytearray(path.read_bytes())
    name_len, extra_len = struct.unpack("<HH", data[info.header_offset + 26:
                                                    info.header_offset + 30])
    mid = info.header_offset + 30 + name_len + extra_len + info.compress_size // 2
    data[mid:mid + 8] = bytes(255 - b for b in data[mid:mid + 8])
    path.write_bytes(bytes(data))


def rewritten(change: Callable[[dict], dict]) -> Callable[[Path, Env], None]:
    """The cache file re-saved with `change` applied to its arrays (a valid checksum)."""
    def damage(path: Path, env: Env) -> None:
        arrays = read_npz_checked(path)
        path.unlink()
        write_npz_atomic(path, change(arrays))

    return damage


def without_key(arrays: dict) -> dict:
    return {k: v for k, v in arrays.items() if k != "key"}


def wrong_shape(arrays: dict) -> dict:
    return {**arrays, "successors": arrays["successors"][:, :-1]}


def other_keys_model(path: Path, env: Env) -> None:
    shutil.copy(env.caches["other"], path)


def no_checksum(path: Path, env: Env) -> None:
    arrays = read_npz_checked(path)
    np.savez(path, **arrays)


def cache_path_is_directory(env: Env) -> None:
    env.cache = env.tmp / "cache"
    env.cache.mkdir()
    env.cache_file.mkdir()


def cache_dir_is_a_file(env: Env) -> None:
    env.cache = env.tmp / "cache"
    env.cache.write_text("not a directory\n")


def narrow_bins_scene(env: Env) -> None:
    """A scene whose bins are narrower than its item: the hand drops it and it stays out."""
    scene = json.loads(generate_scene("clean", 0, 1).to_json())
    for b in scene["bins"]:
        b["width_m"] = 0.06
    item = scene["objects"][0]
    item["size_m"] = 0.25
    item["y_m"] = scene["arena"]["floor_y_m"] + 0.126
    (env.tmp / "narrow.json").write_text(json.dumps(scene))


# ---- checks -------------------------------------------------------------------------------

def dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def no_temp_left(env: Env) -> None:
    for directory in {env.out_dir, env.tmp, env.cache if env.cache.is_dir() else env.tmp}:
        left = [p.name for p in directory.iterdir() if TEMP_NAME.match(p.name)
                or p.name.startswith("tmp")]
        assert left == [], left


def stale_removed(env: Env) -> None:
    assert not [p for p in env.out_dir.iterdir() if p.name.endswith("0123abcd.tmp")]


def live_kept(env: Env) -> None:
    assert (env.out_dir / f".out.rrd.{os.getpid()}-0123abcd.tmp").read_bytes() == b"being written"
    (env.out_dir / f".out.rrd.{os.getpid()}-0123abcd.tmp").unlink()


def cache_healed(env: Env) -> None:
    arrays = read_npz_checked(env.cache_file)
    assert str(arrays["key"]) == env.caches["file"].stem.removeprefix("internal-")
    assert set(CACHE_FIELDS) <= set(arrays)
    assert all(p.name.startswith("internal-") for p in env.cache.iterdir())


def cache_directory_kept(env: Env) -> None:
    assert env.cache_file.is_dir() and list(env.cache_file.iterdir()) == []
    assert [p.name for p in env.cache.iterdir()] == [env.cache_file.name]  # nothing else saved


def failed_demo_reported(env: Env) -> None:
    assert json.loads(env.report.read_text())["success"] is False


def ten_items_succeeded(env: Env) -> None:
    report = json.loads(env.report.read_text())
    assert report["success"] is True and report["objects"] == 10
    assert report["duration_s"] > 60.0, "longer than the fixed limit the hand used to have"


def disk_filled(env: Env) -> None:
    assert env.disk is not None and env.disk.failures >= 1


def twice_equal(env: Env) -> None:
    """The same command again into a second file: plain `rerun rrd compare` finds them equal
    (and it tells a different recording apart)."""
    again = env.out.with_name("again.rrd")
    argv = [a.replace(str(env.out), str(again)) for a in env.argv]
    assert main(argv) == 0
    same = subprocess.run([str(RERUN), "rrd", "compare", str(env.out), str(again)],
                          capture_output=True, text=True)
    assert same.returncode == 0, same.stdout[-2000:] + same.stderr[-2000:]
    other = subprocess.run([str(RERUN), "rrd", "compare", str(env.out), str(env.demo_rrd)],
                           capture_output=True, text=True)
    assert other.returncode != 0


# ---- the catalogue ------------------------------------------------------------------------

SPACE = "No space left on device"
UNREADABLE = "not a readable Rerun .rrd file"

CASES = [
    # full disks, by a writer that fails on purpose (everywhere)
    Case("demo-full-disk", (*DEMO, *OUT), 1, SPACE, full_disk(), check=disk_filled),
    Case("demo-report-full-disk", (*DEMO, *OUT_REPORT), 1, SPACE, full_disk(0, (".json",)),
         check=disk_filled),
    Case("demo-observe-full-disk", (*DEMO, "--observe", *OUT_REPORT), 1, SPACE, full_disk()),
    Case("observe-full-disk", ("observe", "{demo}", *OUT_REPORT), 1, SPACE, full_disk()),
    Case("observe-report-full-disk", ("observe", "{demo}", *OUT_REPORT), 1, SPACE,
         full_disk(0, (".json",)), check=disk_filled),
    Case("run-full-disk", (*RUN, *OUT_REPORT), 1, SPACE, full_disk()),
    Case("learn-full-disk", (*LEARN, *OUT_REPORT), 1, SPACE, full_disk()),
    Case("behaviours-full-disk", (*BEHAVIOURS, *OUT_REPORT), 1, SPACE,
         full_disk(64 * 1024, (".rrd", ".json")), check=disk_filled),
    # full and read-only disks for real
    Case("demo-tmpfs-full", (*DEMO, *OUT), 1, SPACE, tmpfs),
    Case("demo-report-tmpfs-full", (*DEMO, *OUT_REPORT), 1, SPACE, tmpfs),
    Case("observe-tmpfs-full", ("observe", "{demo}", *OUT_REPORT), 1, SPACE, tmpfs),
    Case("run-tmpfs-full", (*RUN, *OUT_REPORT), 1, SPACE, tmpfs),
    Case("learn-tmpfs-full", (*LEARN, *OUT_REPORT), 1, SPACE, tmpfs),
    Case("behaviours-tmpfs-full", (*BEHAVIOURS, *OUT_REPORT), 1, SPACE, tmpfs),
    Case("demo-read-only-dir", (*DEMO, *OUT), 1, "Read-only file system", read_only_tmpfs),
    Case("demo-out-permission-denied", (*DEMO, *OUT_REPORT), 1, "Permission denied",
         permission_denied),
    Case("observe-out-permission-denied", ("observe", "{demo}", *OUT), 1, "Permission denied",
         permission_denied),
    # paths that cannot be written or are wrong
    Case("demo-out-under-proc", (*DEMO, "--out", "{proc}.rrd"), 1, "cannot write"),
    Case("demo-report-under-proc", (*DEMO, "--out", "{out}", "--report", "{proc}.json"), 1,
         "cannot write"),
    Case("observe-out-under-proc", ("observe", "{demo}", "--out", "{proc}.rrd"), 1,
         "cannot write"),
    Case("run-out-under-proc", ("run", "--out", "{proc}.rrd"), 1, "cannot write"),
    Case("demo-out-is-directory", (*DEMO, *OUT), 2, "is a directory", out_is_directory,
         outputs=True, check=lambda env: list(env.out.iterdir()) == []),
    Case("demo-out-parent-missing", (*DEMO, "--out", "{tmp}/missing/out.rrd"), 2,
         "does not exist"),
    Case("demo-out-wrong-suffix", (*DEMO, "--out", "{tmp}/out.txt"), 2, "must end in .rrd"),
    Case("demo-report-not-json", (*DEMO, "--out", "{out}", "--report", "{out}"), 2,
         "must end in .json"),
    Case("observe-out-is-input", ("observe", "{input}", "--out", "{input}"), 2,
         "names the input", input_copy, outputs=True),
    Case("observe-input-links-to-out", ("observe", "{input}", *OUT), 2, "names the input",
         input_link_to_out, outputs=True),
    Case("behaviours-library-is-a-file", (*BEHAVIOURS, *OUT_REPORT), 2, "is a file",
         lambda env: (env.tmp / "lib").write_text("x")),
    Case("rerun-off", (*DEMO, *OUT_REPORT), 2, "RERUN=off",
         lambda env: env.monkeypatch.setenv("RERUN", "off")),
    # killed runs
    Case("stale-temp-of-a-killed-run", (*DEMO, *OUT), 0, "", stale_temp, outputs=True,
         check=stale_removed),
    Case("temp-of-a-live-run-kept", (*DEMO, *OUT), 0, "", live_temp, outputs=True,
         check=live_kept),
    # recordings as input
    Case("observe-missing", ("observe", "{input}", *OUT), 2, "does not exist"),
    Case("observe-random-bytes", ("observe", "{input}", *OUT), 2, UNREADABLE,
         input_from(random_bytes)),
    Case("observe-empty-file", ("observe", "{input}", *OUT), 2, UNREADABLE, input_empty),
    Case("observe-text-file", ("observe", "{input}", *OUT), 2, UNREADABLE, input_text),
    Case("observe-truncated", ("observe", "{input}", *OUT), 2, "cut short",
         input_derived(truncate)),
    Case("observe-cut-at-a-message", ("observe", "{input}", *OUT), 2, "cut short",
         input_derived(cut_at_message)),
    Case("observe-damaged-header", ("observe", "{input}", *OUT), 2, UNREADABLE,
         input_derived(damage_header)),
    Case("observe-symlink-loop", ("observe", "{input}", *OUT), 2, "symbolic link",
         input_from(symlink_loop)),
    Case("observe-dangling-symlink", ("observe", "{input}", *OUT), 2, "symbolic link",
         input_from(dangling_symlink)),
    Case("observe-directory", ("observe", "{input}", *OUT), 2, "not a file", input_directory),
    Case("observe-no-images", ("observe", "{input}", *OUT), 2, "no camera/image frames",
         input_from(write_without_images)),
    Case("observe-blank-frames", ("observe", "{input}", *OUT), 2, "no object was found",
         input_from(write_blank_frames)),
    Case("observe-tiny-frames", ("observe", "{input}", *OUT), 2, "too small",
         input_from(write_tiny_frames)),
    Case("observe-corrupt-png", ("observe", "{input}", *OUT), 2, "not a decodable image",
         input_from(write_corrupt_png)),
    Case("view-missing", ("view", "{input}"), 2, "does not exist"),
    Case("view-not-rrd", ("view", "{tmp}/notes.txt"), 2, "not an .rrd recording",
         lambda env: (env.tmp / "notes.txt").write_text("x")),
    Case("view-random-bytes", ("view", "{input}"), 2, UNREADABLE, input_from(random_bytes)),
    Case("view-empty-file", ("view", "{input}"), 2, UNREADABLE, input_empty),
    Case("view-truncated", ("view", "{input}"), 2, "cut short", input_derived(truncate)),
    Case("view-footer-cut", ("view", "{input}"), 2, "cut short", input_derived(cut_footer)),
    Case("view-damaged-header", ("view", "{input}"), 2, UNREADABLE,
         input_derived(damage_header)),
    Case("view-symlink-loop", ("view", "{input}"), 2, "symbolic link",
         input_from(symlink_loop)),
    # the internal-model cache heals itself
    Case("cache-truncated", (*MATCH, *OUT), 0, "is damaged",
         damaged_cache(lambda p, env: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])),
         outputs=True, check=cache_healed),
    Case("cache-bit-flipped", (*MATCH, *OUT), 0, "is damaged",
         damaged_cache(flip_member_data), outputs=True, check=cache_healed),
    Case("cache-empty", (*MATCH, *OUT), 0, "is damaged (it is empty)",
         damaged_cache(lambda p, env: p.write_bytes(b"")), outputs=True, check=cache_healed),
    Case("cache-random-bytes", (*MATCH, *OUT), 0, "not an .npz archive",
         damaged_cache(lambda p, env: random_bytes(p)), outputs=True, check=cache_healed),
    Case("cache-no-checksum", (*MATCH, *OUT), 0, "no checksum", damaged_cache(no_checksum),
         outputs=True, check=cache_healed),
    Case("cache-missing-key", (*MATCH, *OUT), 0, "lacks key",
         damaged_cache(rewritten(without_key)), outputs=True, check=cache_healed),
    Case("cache-wrong-shape", (*MATCH, *OUT), 0, "wrong shapes",
         damaged_cache(rewritten(wrong_shape)), outputs=True, check=cache_healed),
    Case("cache-another-keys-model", (*MATCH, *OUT), 0, "holds the model of key",
         damaged_cache(other_keys_model), outputs=True, check=cache_healed),
    Case("cache-path-is-directory", (*MATCH, *OUT), 0, "is a directory, not a file",
         cache_path_is_directory, outputs=True, check=cache_directory_kept),
    Case("cache-dir-is-a-file", (*MATCH, *OUT), 0, "cannot be used", cache_dir_is_a_file,
         outputs=True),
    Case("cache-dir-under-proc", (*MATCH[:-1], "/proc/imitate-cache", *OUT), 0,
         "cannot be used", outputs=True),
    # demonstrations and their failures
    Case("demo-ten-items", ("demo", "--task", "sort", "--seed", "3", "--objects", "10",
                            *OUT_REPORT), 0, "", outputs=True, check=ten_items_succeeded),
    Case("demo-hand-fails", ("demo", "--scene", "{tmp}/narrow.json", "--seed", "0",
                             *OUT_REPORT), 1, "the hand did not finish", narrow_bins_scene,
         outputs=True, check=failed_demo_reported),
    # determinism: plain `rerun rrd compare`
    Case("demo-same-seed-equal", (*DEMO, *OUT), 0, "", outputs=True, check=twice_equal),
    Case("demo-observe-same-seed-equal", (*DEMO, "--observe", *OUT), 0, "", outputs=True,
         check=twice_equal),
    Case("observe-same-input-equal", ("observe", "{demo}", *OUT), 0, "", outputs=True,
         check=twice_equal),
    Case("run-same-seed-equal", (*RUN, *OUT), 0, "", outputs=True, check=twice_equal),
]


@pytest.fixture(scope="module")
def shared(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, dict[str, Path]]]:
    """A demo recording and an internal-model cache (plus another key's model file)."""
    base = tmp_path_factory.mktemp("shared")
    demo = base / "demo.rrd"
    assert main(["demo", "--task", "clean", "--seed", "3", "--objects", "2",
                 "--out", str(demo)]) == 0
    cache, other = base / "cache", base / "other"
    for directory, seed in ((cache, "0"), (other, "1")):
        argv = [a.format(cache=directory) for a in MATCH]
        argv[argv.index("--seed") + 1] = seed
        assert main([*argv, "--out", str(base / "match.rrd")]) in (0, 1)  # the cache is made
    caches = {"dir": cache, "file": next(cache.glob("internal-*.npz")),
              "other": next(other.glob("internal-*.npz"))}
    yield demo, caches


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_named_bad_input(case: Case, shared, tmp_path: Path, capfd: pytest.CaptureFixture,
                         monkeypatch: pytest.MonkeyPatch):
    demo, caches = shared
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    env = Env(tmp_path, demo, caches, out_dir, monkeypatch, caches["dir"])
    try:
        if case.prepare is not None:
            case.prepare(env)
        env.argv = [env.fill(a) for a in case.argv]
        capfd.readouterr()
        code = main(env.argv)
        monkeypatch.undo()
        _, err = capfd.readouterr()
        assert code == case.code, err
        lines = err.splitlines()
        if case.says:
            assert len(lines) == 1 and case.says in lines[0], err
            assert lines[0].startswith("imitate"), err
        else:
            assert lines == [], err
        assert not any(word in err for word in STRAY), err
        if not case.outputs:
            assert not env.out.exists() and not env.report.exists()
        if case.check is not None:
            case.check(env)
        no_temp_left(env)
    finally:
        if env.out_dir.is_mount():
            subprocess.run(["umount", str(env.out_dir)], check=False)


KILLED_DEMO = """
import os, signal, sys
import world.files
from imitate.cli import main

def killed(self):  # SIGKILL at the worst moment: every file written, none renamed yet
    os.kill(os.getpid(), signal.SIGKILL)

world.files.AtomicFiles.commit = killed
sys.exit(main(sys.argv[1:]))
"""


def killed_run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", KILLED_DEMO, *argv], cwd=cwd,
                          capture_output=True, text=True)


def temps(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if TEMP_NAME.match(p.name))


def test_sigkill_before_the_rename_leaves_temps_the_next_run_cleans(tmp_path: Path):
    argv = [*DEMO, "--out", "out.rrd", "--report", "out.json"]
    killed = killed_run(argv, tmp_path)
    assert killed.returncode == -signal.SIGKILL
    left = temps(tmp_path)
    assert len(left) == 2 and not (tmp_path / "out.rrd").exists(), left
    again = subprocess.run([sys.executable, "-m", "imitate.cli", *argv], cwd=tmp_path,
                           capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert again.stderr == ""
    assert temps(tmp_path) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json", "out.rrd"]


def test_sigkill_of_a_running_demo_leaves_nothing_at_out(tmp_path: Path):
    argv = ["demo", "--task", "clean", "--seed", "0", "--objects", "6",
            "--out", "out.rrd", "--report", "out.json"]
    child = subprocess.Popen([sys.executable, "-m", "imitate.cli", *argv], cwd=tmp_path,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(3.0)  # imported and simulating (or, on a fast machine, already writing)
    child.send_signal(signal.SIGKILL)
    child.wait()
    if child.returncode == -signal.SIGKILL:  # both or neither, whenever the kill came
        assert (tmp_path / "out.rrd").exists() == (tmp_path / "out.json").exists()
    again = subprocess.run([sys.executable, "-m", "imitate.cli", *argv], cwd=tmp_path,
                           capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert temps(tmp_path) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json", "out.rrd"]
