"""`imitate behaviours`: map observed behaviours to the pusher's actions with SARSA (thesis
ch. 6), learn generic policies over layouts, keep them in a library and measure its speedup."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from rich.console import Console
from rich.markup import escape

from correspond.config import default_cache_dir
from imitate.args import add_model_arguments, config_option, int_in, output_path
from imitate.summary import print_rows, versioned
from world.errors import ImitateError
from world.files import AtomicFiles, check_writable, same_path
from world.tasks import TASKS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "behaviours",
        help="learn a policy per observed behaviour with SARSA, and a library (thesis ch. 6)",
        description="Observe demonstrations, learn D, map each observed behaviour to the "
        "pusher's actions with SARSA, run the policies in the physics, train generic policies "
        "over the layouts, save them as a library and measure how much it speeds up imitation.",
    )
    p.add_argument("--task", choices=TASKS, required=True, help="task the hand demonstrates")
    p.add_argument("--seed", type=int_in(0), required=True, metavar="N",
                   help="seed for the layouts, their demonstrations, D and SARSA")
    p.add_argument("--demos", type=int_in(1, 50), default=2, metavar="K",
                   help="demonstrations (one layout each) whose behaviours are mapped (default 2; "
                   "1 in learn)")
    p.add_argument("--objects", type=config_option("behaviours.run.BehaviourConfig", "n_objects"),
                   default=2, metavar="N", help="items per layout (default 2; 3 in demo)")
    p.add_argument("--unseen", type=config_option("behaviours.run.BehaviourConfig", "n_unseen"),
                   default=10, metavar="K",
                   help="unseen layouts the generic policies are tested on (default 10)")
    p.add_argument("--new", type=config_option("behaviours.run.BehaviourConfig", "n_new"),
                   default=5, metavar="K",
                   help="new layouts the library's speedup is measured on (default 5)")
    p.add_argument("--episodes", type=config_option("behaviours.sarsa.SarsaConfig", "episodes"),
                   default=10000, metavar="E",
                   help="SARSA episodes per behaviour instance (default 10000; 2000 in run)")
    p.add_argument("--library", type=Path, required=True, metavar="DIR",
                   help="directory the behaviour library is written to (library.npz)")
    add_model_arguments(p)
    p.add_argument("--out", type=output_path(".rrd"), required=True, metavar="OUT.rrd",
                   help="Rerun recording to write (policies, rewards, closed-loop runs)")
    p.add_argument("--report", type=output_path(".json"), required=True, metavar="REPORT.json",
                   help="JSON report to write (per-behaviour results, generic_unseen, library, "
                   "library_speedup)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from behaviours.log import behaviours_blueprint, behaviours_recording_id, log_outcome
    from behaviours.report import behaviours_report
    from behaviours.run import BehaviourConfig, run_behaviours
    from behaviours.sarsa import SarsaConfig
    from world.record import write_recording

    if same_path(args.report, args.out):
        raise ImitateError("--report and --out name the same file; give two paths")
    if args.library.exists() and not args.library.is_dir():
        raise ImitateError(f"--library {str(args.library)!r} is a file; give a directory")
    check_writable(args.out, args.report)
    config = BehaviourConfig(n_objects=args.objects, n_locations=args.locations,
                             n_unseen=args.unseen, n_new=args.new,
                             sarsa=SarsaConfig(episodes=args.episodes),
                             d_layouts=min(BehaviourConfig.d_layouts, args.demos)).validate()
    console = Console(soft_wrap=True, stderr=True)

    def say(text: str) -> None:
        if console.is_terminal:  # progress lines for a person watching, not for a log
            console.print(f"[dim]{escape(text)}[/]")

    start = time.perf_counter()
    outcome = run_behaviours(args.task, args.seed, args.demos, config,
                             args.cache or default_cache_dir(), args.library,
                             np.random.default_rng(args.seed),
                             torch.Generator().manual_seed(args.seed),
                             progress=say)
    report = behaviours_report(outcome, time.perf_counter() - start)
    with AtomicFiles() as files:
        write_recording(args.out, behaviours_recording_id(args.task, args.seed, args.demos),
                        f"behaviours {args.task} seed {args.seed}", behaviours_blueprint(),
                        lambda rec: log_outcome(rec, outcome, report), files)
        files.write_json(args.report, versioned("behaviours", report))
    keys = ("behaviour_instances", "behaviour_success", "moving_success",
            "generic_unseen_success", "library_speedup", "library_iteration_speedup")
    rows = [(key, f"{report[key]:.3f}" if isinstance(report[key], float) else str(report[key]))
            for key in keys]
    print_rows("imitate behaviours", rows + [("recording", escape(str(args.out)))], 27)
    return 0
