"""Recordings that are valid .rrd files but not what a command needs, shared by the tests."""

from __future__ import annotations

from pathlib import Path

import rerun as rr

from world.record import default_blueprint, write_recording


def write_without_images(path: Path) -> None:
    """A verified recording with a scene document and no `camera/image` frames."""
    write_recording(path, "no-images", "no images", default_blueprint(()),
                    lambda rec: rec.log("world/scene", rr.TextDocument("{}"), static=True))
