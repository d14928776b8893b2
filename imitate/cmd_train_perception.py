"""`imitate train-perception`: train the learned segmenter on frames and masks the world makes."""

from __future__ import annotations

import argparse
import time

from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

from imitate.args import config_option, int_in, output_path
from imitate.summary import print_rows, progress_bar
from world.files import check_writable
from world.visuals import VISUALS

DEFAULT_EPISODES = 24
DEFAULT_STEPS = 2000


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train-perception",
        help="train the learned segmenter on generated demonstrations; write its weights",
        description="Generate scripted demonstrations at the given visuals (tasks in turn), "
        "take frames and the classes their masks give, train the segmenter (seeded: the same "
        "arguments give the same weights) and write the weights file.",
    )
    p.add_argument("--visuals", choices=VISUALS, nargs="+", default=["hard"],
                   help="visuals presets, taken in turn per episode (default hard)")
    p.add_argument("--episodes", type=config_option("observe.learned.TrainConfig", "episodes"),
                   default=DEFAULT_EPISODES, metavar="N",
                   help=f"demonstrations to learn from (default {DEFAULT_EPISODES})")
    p.add_argument("--steps", type=config_option("observe.learned.TrainConfig", "steps"),
                   default=DEFAULT_STEPS, metavar="S",
                   help=f"optimiser steps (default {DEFAULT_STEPS})")
    p.add_argument("--seed", type=int_in(0), default=0, metavar="N",
                   help="seed for the scenes, the initial weights and the crops (default 0)")
    p.add_argument("--threads", type=int_in(1, 64), default=1, metavar="T",
                   help="torch threads (default 1: on a busy machine more threads run slower)")
    p.add_argument("--out", type=output_path(".pt"), required=True, metavar="WEIGHTS.pt",
                   help="weights file to write")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from observe.learned import (
        TrainConfig,
        config_dict,
        save_weights,
        train_segmenter,
        training_set,
    )

    config = TrainConfig(episodes=args.episodes, steps=args.steps).validate()
    visuals = tuple(args.visuals)
    torch.set_num_threads(args.threads)
    start = time.perf_counter()
    check_writable(args.out)
    with progress_bar(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("{task.fields[info]}"), TimeElapsedColumn()) as bar:
        bar.add_task(f"simulate {config.episodes} demonstrations", total=None, info="")
        data = training_set(visuals, config, np.random.default_rng(args.seed))
        job = bar.add_task("train", total=config.steps, info="")
        net = train_segmenter(
            data, config, torch.Generator().manual_seed(args.seed),
            lambda step, loss: bar.update(job, completed=step, info=f"loss {loss:.3f}"))
        h, w = data.frames.shape[1:3]
        save_weights(net, args.out, w, h, config_dict(config, visuals, args.seed))
    print_rows("imitate train-perception", [
        ("visuals", " ".join(visuals)),
        ("training frames", f"{len(data.frames)} from {config.episodes} demonstrations"),
        ("steps", str(config.steps)),
        ("seconds", f"{time.perf_counter() - start:.0f}"),
        ("weights", escape(str(args.out))),
    ], 18)
    return 0
