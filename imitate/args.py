"""Argument types shared by subcommands: each rejects a bad value with a message naming it,
the valid range and the fix (argparse turns it into one line and exit code 2)."""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from world.errors import ImitateError
from world.fields import FieldError, check_fields, kinds_of


def int_in(lo: int, hi: int | None = None) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < lo or (hi is not None and value > hi):
            where = f"[{lo}, {hi}]" if hi is not None else f">= {lo}"
            raise argparse.ArgumentTypeError(f"{value} is outside the valid range {where}")
        return value

    return parse


def config_option(config: str, name: str) -> Callable[[str], Any]:
    """An option that sets field `name` of `config` ("package.module.Class"): the text is read
    as the field's type and checked by the config's own rules, so the range is stated once, in
    the config. The module is imported when the option is given: building the parser stays
    light."""

    def parse(text: str) -> Any:
        module, cls_name = config.rsplit(".", 1)
        cls = getattr(importlib.import_module(module), cls_name)
        kind = kinds_of(cls)[name].base
        try:
            value = kind(text)
        except ValueError:
            noun = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {noun}") from None
        probe = replace(cls(), **{name: value})
        try:
            if hasattr(cls, "FIELDS"):
                check_fields(probe)
            else:
                probe.validate()
        except FieldError as exc:
            raise argparse.ArgumentTypeError(exc.brief) from None
        except ImitateError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return value

    return parse


def output_path(suffix: str) -> Callable[[str], Path]:
    """A file to be written: the right suffix, in a directory that exists, not a directory."""

    def parse(text: str) -> Path:
        path = Path(text)
        if path.suffix != suffix:
            raise argparse.ArgumentTypeError(f"{text!r} must end in {suffix}")
        if path.is_dir():
            raise argparse.ArgumentTypeError(f"{text!r} is a directory; give a file name")
        if not path.parent.is_dir():
            raise argparse.ArgumentTypeError(
                f"directory {str(path.parent)!r} does not exist; create it first"
            )
        return path

    return parse


def input_file(suffixes: tuple[str, ...]) -> Callable[[str], Path]:
    def parse(text: str) -> Path:
        path = Path(text)
        if not path.is_file():
            raise argparse.ArgumentTypeError(f"file {text!r} does not exist")
        if path.suffix not in suffixes:
            raise argparse.ArgumentTypeError(f"{text!r} must end in one of {', '.join(suffixes)}")
        return path

    return parse


def add_model_arguments(p: argparse.ArgumentParser, locations_default: int | None = 10) -> None:
    """--locations and --cache: the pusher's internal model, for the subcommands that build it
    (`locations_default` None: a preset or the subcommand chooses)."""
    from correspond.config import default_cache_dir

    default = "10, a preset sets its own" if locations_default is None else locations_default
    p.add_argument("--locations", type=config_option("correspond.config.InternalModelConfig",
                                                     "n_locations"), default=locations_default,
                   metavar="L", help=f"discrete floor locations of the internal model (default "
                   f"{default}; a layout allows as many as its items fit side by side)")
    p.add_argument("--cache", type=Path, default=None, metavar="DIR",
                   help=f"internal-model cache (default {default_cache_dir()})")


def add_engine_arguments(p: argparse.ArgumentParser) -> None:
    """--workers, --engine and --ray-address: where a subcommand's independent jobs run."""
    from world.engine import ENGINES

    p.add_argument("--workers", type=config_option("world.engine.EngineConfig", "workers"),
                   default=1, metavar="W",
                   help="worker processes (local) or CPUs of a Ray started here (default 1)")
    p.add_argument("--engine", choices=ENGINES, default="local",
                   help="local worker processes, or Ray tasks (pip install -e \".[ray]\")")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="a running Ray cluster (host:port, ray://host:port or auto)")


def add_picture_arguments(p: argparse.ArgumentParser) -> None:
    """--visuals, --noise and --impulse: what the camera's pictures look like (applied by
    `world.visuals.with_picture`)."""
    from world.spec import CameraConfig
    from world.visuals import VISUALS

    p.add_argument("--visuals", choices=VISUALS, default=None,
                   help="visual difficulty: camera noise and blur, lighting drift, textured "
                   "floor and background, distractors, a look-alike pair (hard); --noise and "
                   "--impulse override its noise")
    camera = CameraConfig.FIELDS
    p.add_argument("--noise", type=config_option("world.spec.CameraConfig", "noise_sigma"),
                   default=None, metavar="SIGMA",
                   help=f"camera Gaussian noise sigma, {camera['noise_sigma'].interval()}")
    p.add_argument("--impulse", type=config_option("world.spec.CameraConfig", "impulse_fraction"),
                   default=None, metavar="FRACTION",
                   help="camera impulse noise: this fraction of the pixels of every frame turns "
                   f"black or white (dead and hot pixels), {camera['impulse_fraction'].interval()}")


def add_perception_arguments(p: argparse.ArgumentParser) -> None:
    """--perception and --weights: which segmentation perception runs."""
    from observe.records import PERCEPTION

    p.add_argument("--perception", choices=PERCEPTION, default="auto",
                   help="segmentation: colour thresholds (classic), the learned segmenter "
                   "(learned), or learned where the frames are noisy (auto, the default)")
    p.add_argument("--weights", type=input_file((".pt",)), default=None, metavar="WEIGHTS.pt",
                   help="learned segmenter weights (default: the ones shipped with imitate)")


def check_perception_arguments(args: argparse.Namespace) -> None:
    if args.weights is not None and args.perception == "classic":
        raise ImitateError("--weights applies to --perception learned or auto; drop one of them")
