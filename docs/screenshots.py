"""Regenerate the viewer screenshots in docs/: the default layouts of `imitate demo`,
`imitate demo --observe` and `imitate run`, as a person opening the recording sees them.

Each recording is made by the command line into a temporary directory, then opened by the
Rerun viewer on a virtual display (`xvfb-run`; on Debian: `apt-get install xvfb
mesa-vulkan-drivers`), which saves a screenshot and exits. The screen is made far larger than
the window so the pointer, which starts at its centre, hovers over nothing.

Run: python docs/screenshots.py [--only demo observe run]   (about a minute per layout)
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2

from imitate.cli import main as imitate
from world.files import write_atomic

DOCS = Path(__file__).resolve().parent
WINDOW = (1600, 1000)  # logical pixels; the viewer draws at twice that
SCREEN = "-screen 0 8000x5000x24"
LAYOUTS = {
    "demo": ["demo", "--task", "clean", "--seed", "0", "--objects", "2"],
    "observe": ["demo", "--task", "clean", "--seed", "0", "--objects", "2", "--observe"],
    "run": ["run"],
}


def screenshot(recording: Path, png: Path) -> None:
    """The viewer's first drawn frame of `recording`, at `WINDOW` size, written to `png`."""
    raw = recording.with_suffix(".png")
    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    subprocess.run(["xvfb-run", "-a", "-s", SCREEN, rerun, str(recording), "--screenshot-to",
                    str(raw), "--window-size", f"{WINDOW[0]}x{WINDOW[1]}"],
                   check=True, capture_output=True, timeout=900)
    image = cv2.resize(cv2.imread(str(raw)), WINDOW, interpolation=cv2.INTER_AREA)
    ok, encoded = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise RuntimeError(f"PNG encoding of {raw} failed")
    write_atomic(png, lambda f: f.write(encoded.tobytes()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", choices=sorted(LAYOUTS), default=list(LAYOUTS))
    args = parser.parse_args()
    if shutil.which("xvfb-run") is None:
        sys.exit("xvfb-run is missing: apt-get install xvfb mesa-vulkan-drivers")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.only:
            recording = Path(tmp) / f"{name}.rrd"
            code = imitate([*LAYOUTS[name], "--out", str(recording)])
            if code != 0:
                sys.exit(f"imitate {' '.join(LAYOUTS[name])} exited {code}")
            png = DOCS / f"screenshot-{name}.png"
            screenshot(recording, png)
            print(f"wrote {png}")


if __name__ == "__main__":
    main()
