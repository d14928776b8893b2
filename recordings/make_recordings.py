"""Regenerate the reference recordings: `python recordings/make_recordings.py [--out DIR] [NAME]`.

Each scene is one `imitate demo --for-pusher ... --match` run (frames, truth, perception's
outputs and matching's outputs in one .rrd), with the seeds and arguments below. Same arguments,
same bytes of data: `rerun rrd compare` finds a regenerated file equal to the committed one.
See README.md in this directory.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Scene:
    """One reference recording: `imitate demo` arguments and the file name they are saved as."""

    name: str
    task: str
    seed: int
    objects: int
    noise_sigma: float | None = None
    impulse_fraction: float | None = None

    @property
    def file_name(self) -> str:
        return f"{self.name}.rrd"

    def demo_args(self, out_dir: Path, cache_dir: Path | None = None) -> list[str]:
        args = ["demo", "--task", self.task, "--seed", str(self.seed),
                "--objects", str(self.objects), "--for-pusher"]
        if self.noise_sigma is not None:
            args += ["--noise", f"{self.noise_sigma:g}"]
        if self.impulse_fraction is not None:
            args += ["--impulse", f"{self.impulse_fraction:g}"]
        if cache_dir is not None:
            args += ["--cache", str(cache_dir)]
        return args + ["--out", str(out_dir / self.file_name), "--match"]


SCENES = (
    Scene("clean_seed0", "clean", 0, 2),
    Scene("sort_seed9", "sort", 9, 2),
    Scene("throw_seed1_impulse", "throw", 1, 2, impulse_fraction=0.0025),
)


def scene_named(name: str) -> Scene:
    for scene in SCENES:
        if scene.name == name:
            return scene
    raise KeyError(name)


def make(scene: Scene, out_dir: Path, cache_dir: Path | None = None) -> Path:
    """Write one scene's recording into `out_dir` through the `imitate demo` command line;
    internal models come from `cache_dir` (default: the usual cache), built there if absent."""
    from imitate.cli import main

    args = scene.demo_args(out_dir, cache_dir)
    code = main(args)
    if code != 0:
        raise RuntimeError(f"imitate {' '.join(args)} exited with {code}")
    return out_dir / scene.file_name


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"scenes to make (default all: {', '.join(s.name for s in SCENES)})")
    parser.add_argument("--out", type=Path, default=HERE, metavar="DIR",
                        help="directory to write into (default: this directory)")
    args = parser.parse_args(argv)
    known = {s.name for s in SCENES}
    unknown = [n for n in args.names if n not in known]
    if unknown:
        parser.error(f"unknown scene(s) {', '.join(unknown)}; choose from {', '.join(known)}")
    if not args.out.is_dir():
        parser.error(f"--out {str(args.out)!r} is not a directory; create it first")
    for scene in (scene_named(n) for n in args.names) if args.names else SCENES:
        path = make(scene, args.out)
        print(f"{path}  {path.stat().st_size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
