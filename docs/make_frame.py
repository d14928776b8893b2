"""Regenerate docs/frame.png: a frame of `imitate demo --task clean --seed 0` while the hand
carries its first item, upscaled 2x with nearest-neighbour so the pixels stay crisp.

Run: python docs/make_frame.py
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from world.demonstrator import run_demonstration
from world.generate import generate_scene

OUT = Path(__file__).with_name("frame.png")


def main() -> None:
    episode = run_demonstration(generate_scene("clean", 0, 3), seed=0)
    carried = np.flatnonzero(episode.truth.grasped.any(axis=1))
    first_run = carried[: np.argmax(np.diff(np.append(carried, -1)) != 1) + 1]
    frame = episode.frames[int(first_run[len(first_run) * 2 // 3])]
    big = cv2.resize(frame, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(OUT), cv2.cvtColor(big, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {OUT} ({OUT.stat().st_size / 1024:.1f} KiB)")


if __name__ == "__main__":
    main()
