"""Recordings and disks that are not what a command needs, shared by the tests: valid .rrd
files with the wrong contents, damaged bytes, links that lead nowhere, and a disk that fills
up (`FullDisk`)."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import cv2
import numpy as np
import rerun as rr

from observe.log import log_frames
from world.record import IMAGE_PATH, default_blueprint, write_recording


def write_without_images(path: Path) -> None:
    """A verified recording with a scene document and no `camera/image` frames."""
    write_recording(path, "no-images", "no images", default_blueprint(()),
                    lambda rec: rec.log("world/scene", rr.TextDocument("{}"), static=True))


def write_frames(path: Path, frames: np.ndarray, period_s: float = 1 / 30) -> None:
    """A recording holding only these RGB frames (no scene, no truth)."""
    write_recording(path, "frames-only", "frames", default_blueprint(()),
                    lambda rec: log_frames(rec, frames, period_s))


def write_blank_frames(path: Path) -> None:
    """Twenty frames of plain grey: nothing to perceive."""
    write_frames(path, np.full((20, 64, 120, 3), 200, np.uint8))


def write_tiny_frames(path: Path) -> None:
    """Five frames of 1x1 px."""
    write_frames(path, np.zeros((5, 1, 1, 3), np.uint8))


def write_corrupt_png(path: Path) -> None:
    """One `camera/image` PNG whose image data fails its CRC (libpng complains on fd 2)."""
    ok, png = cv2.imencode(".png", np.zeros((40, 40, 3), np.uint8))
    assert ok
    blob = bytearray(png.tobytes())
    blob[60:70] = b"\xff" * 10

    def log(rec: rr.RecordingStream) -> None:
        rec.set_time("frame", sequence=0)
        rec.set_time("time", duration=0.0)
        rec.log(IMAGE_PATH, rr.EncodedImage(contents=bytes(blob), media_type="image/png"))

    write_recording(path, "corrupt-png", "corrupt png", default_blueprint(()), log)


def truncate(source: Path, path: Path, keep: float = 0.5) -> None:
    """The first `keep` fraction of `source`'s bytes."""
    data = source.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def message_starts(data: bytes) -> list[int]:
    """Where each message of an .rrd stream starts: after the 12-byte file header, each
    message is a 16-byte header (kind, length: little-endian u64) and its payload. The walk
    must end on the 32-byte stream footer, or the framing is not the one assumed here."""
    starts, offset = [], 12
    while offset + 16 <= len(data) - 32:
        starts.append(offset)
        offset += 16 + int.from_bytes(data[offset + 8 : offset + 16], "little")
    assert data[:4] == b"RRF2" and offset == len(data) - 32, "not Rerun's RRF2 framing"
    return starts


def cut_at_message(source: Path, path: Path, into_header: int = 0) -> None:
    """`source` cut where its middle message starts, plus `into_header` bytes of that
    message's header: a scan of it reads as a whole recording with fewer frames."""
    data = source.read_bytes()
    starts = message_starts(data)
    path.write_bytes(data[: starts[len(starts) // 2] + into_header])


def cut_footer(source: Path, path: Path) -> None:
    """`source` without its last 32 bytes (the stream footer's tail)."""
    path.write_bytes(source.read_bytes()[:-32])


def flip_middle(source: Path, path: Path, n: int = 100) -> None:
    """`source` with `n` bytes in its middle inverted."""
    data = bytearray(source.read_bytes())
    mid = len(data) // 2
    data[mid : mid + n] = bytes(255 - b for b in data[mid : mid + n])
    path.write_bytes(bytes(data))


def damage_header(source: Path, path: Path) -> None:
    """`source` with the bytes after its FourCC and version (the encoding options) inverted.
    (Rerun's format has no checksums: bytes flipped inside a chunk's data read back silently,
    so the damage a reader can be asked to notice is to the structure.)"""
    data = bytearray(source.read_bytes())
    data[8:12] = bytes(255 - b for b in data[8:12])
    path.write_bytes(bytes(data))


def random_bytes(path: Path, n: int = 5000) -> None:
    path.write_bytes(np.random.default_rng(0).integers(0, 256, n, dtype=np.uint8).tobytes())


def symlink_loop(path: Path) -> None:
    """`path` -> its partner -> `path`."""
    partner = path.with_name(f"{path.stem}-partner{path.suffix}")
    path.symlink_to(partner.name)
    partner.symlink_to(path.name)


def dangling_symlink(path: Path) -> None:
    path.symlink_to(path.with_name("gone.rrd").name)


class FullDisk:
    """Stands in for `open` in `world.files`: files opened for writing hold at most `capacity`
    bytes, then every write raises ENOSPC as a full disk does (what lands before stays)."""

    def __init__(self, capacity: int = 0, suffixes: tuple[str, ...] = ()):
        self.capacity = capacity
        self.suffixes = suffixes  # only temp files of targets ending so; every file if empty
        self.failures = 0

    def __call__(self, file, mode="r", *args, **kwargs):
        f = open(file, mode, *args, **kwargs)  # noqa: SIM115 -- returned to the caller
        target = Path(file).name.rsplit(".", 2)[0]
        if "r" in mode or (self.suffixes and not target.endswith(self.suffixes)):
            return f
        return _FillingFile(f, self)


class _FillingFile:
    def __init__(self, f, disk: FullDisk):
        self._f, self._disk, self._written = f, disk, 0

    def write(self, data) -> int:
        room = self._disk.capacity - self._written
        if len(data) > room:
            self._f.write(data[:max(room, 0)])
            self._written = self._disk.capacity
            self._disk.failures += 1
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self._written += len(data)
        return self._f.write(data)

    def __getattr__(self, name):
        return getattr(self._f, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self._f.close()


class RefusingDisk:
    """Stands in for `open` in `world.files`: opening a file for writing fails with `err`
    (EACCES: a directory this user may not write, which root cannot be shown with chmod)."""

    def __init__(self, err: int = errno.EACCES):
        self.err = err

    def __call__(self, file, mode="r", *args, **kwargs):
        if "r" not in mode:
            raise OSError(self.err, os.strerror(self.err), str(file))
        return open(file, mode, *args, **kwargs)  # noqa: SIM115 -- returned to the caller
