"""`imitate learn`: demonstrations -> perception -> the pusher's model -> learned D -> execution."""

from __future__ import annotations

import argparse
import time

from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

from correspond.config import MAX_ITEMS, UPDATES, LearnConfig, default_cache_dir
from correspond.presets import PRESETS, layout_family, preset_named
from imitate.args import add_model_arguments, config_option, int_in, output_path
from imitate.summary import print_rows, progress_bar, versioned
from world.engine import Engine, EngineConfig
from world.errors import ImitateError, TaskFailed
from world.files import AtomicFiles, check_writable, same_path
from world.record import write_recording
from world.tasks import TASKS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "learn",
        help="learn to imitate demonstrations with the pusher (thesis ch. 5)",
        description="Generate demonstrations, observe them from their frames, build the "
        "pusher's internal model by exploring in the physics, learn the distance function from "
        "rewards, and execute the learned policy.",
    )
    p.add_argument("--task", choices=TASKS, required=True, help="task the hand demonstrates")
    p.add_argument("--seed", type=int_in(0), required=True, metavar="N",
                   help="seed for the layouts, their demonstrations, exploration and D")
    p.add_argument("--demos", type=int_in(1, 50), default=1, metavar="K",
                   help="demonstrations (one layout each) learned from together (default 1; 2 in "
                   "behaviours)")
    p.add_argument("--repeats", type=config_option("correspond.run.DemoConfig", "repeats"),
                   default=1, metavar="R",
                   help="demonstrations of each layout by the hand (own speeds, paths, timing; "
                   "the same item order), synchronised by DTW into one model (default 1)")
    p.add_argument("--objects", type=int_in(1, MAX_ITEMS), default=None, metavar="N",
                   help="items per layout (default 2, a preset sets its own; 3 in demo)")
    p.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="a layout family (sets items and locations): thesis = the thesis's "
                   "scale, internal models of 13,000+ states")
    p.add_argument("--workers", type=config_option("world.engine.EngineConfig", "workers"),
                   default=1, metavar="W",
                   help="worker processes exploring the internal models (default 1)")
    p.add_argument("--iterations", type=config_option("correspond.config.LearnConfig",
                                                      "iterations"), default=100, metavar="M",
                   help="learning iterations, all of them run (default 100; 30 at most in run and "
                   "demo --match, which stop once solved)")
    p.add_argument("--update", choices=UPDATES, default="thesis",
                   help="thesis (per-node targets, the default), ranking (pairwise hinge), "
                   "mmp (maximum margin planning: loss-augmented A*, subgradient steps) or none "
                   "(D fixed at its seeded start: an ablation)")
    p.add_argument("--trials", type=config_option("correspond.config.InternalModelConfig",
                                                  "trials"), default=1, metavar="N",
                   help="physics trials per (state, action), perturbed after the first; more than "
                   "one gives outcome probabilities (default 1)")
    p.add_argument("--transfer", type=int_in(0, 100), default=0, metavar="K",
                   help="also test the learned D on K unseen layouts, without training")
    p.add_argument("--closed-loop", action="store_true",
                   help="execute the learned policy closed loop: read the state back after each "
                   "primitive and search the rest again where it is not the planned one")
    add_model_arguments(p, locations_default=None)
    p.add_argument("--out", type=output_path(".rrd"), required=True, metavar="OUT.rrd",
                   help="Rerun recording to write (search trees, rewards, executions)")
    p.add_argument("--report", type=output_path(".json"), required=True, metavar="REPORT.json",
                   help="JSON report to write (rewards per iteration, the final policy's "
                   "result, skipped layouts)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from correspond.log import learn_blueprint, learn_recording_id, log_outcome
    from correspond.report import learn_report
    from correspond.run import DemoConfig, learn_task

    if same_path(args.report, args.out):
        raise ImitateError("--report and --out name the same file; give two paths")
    cache = args.cache or default_cache_dir()
    learn_config = LearnConfig(
        iterations=args.iterations, update=args.update, closed_loop=args.closed_loop,
        layer_heuristic=args.preset is not None and preset_named(args.preset).layer_heuristic,
    ).validate()
    n_objects, model_config, settings = layout_family(args.preset, args.objects, args.locations,
                                                      args.trials)
    check_writable(args.out, args.report)
    start = time.perf_counter()
    with Engine(EngineConfig(workers=args.workers)), AtomicFiles() as files, progress_bar(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
    ) as bar:
        layouts = bar.add_task("demonstrate, observe, explore", total=args.demos, info="")
        iterations = bar.add_task("learn", total=args.iterations, info="")
        outcome = learn_task(
            args.task, args.seed, args.demos, n_objects, learn_config, model_config, cache,
            np.random.default_rng(args.seed), torch.Generator().manual_seed(args.seed),
            n_transfer=args.transfer, settings=settings,
            demo=DemoConfig(repeats=args.repeats).validate(),
            on_layout=lambda n: bar.update(layouts, completed=n),
            on_iteration=lambda r: bar.update(
                iterations, completed=r.iteration + 1,
                info=f"reward {r.current_reward:.3f} / {r.new_reward:.3f}",
            ),
        )
        bar.add_task("write recording", total=None, info="")
        write_recording(
            args.out,
            learn_recording_id(args.task, args.seed, args.demos),
            f"learn {args.task} seed {args.seed}",
            learn_blueprint(),
            lambda rec: log_outcome(rec, outcome),
            files,
        )
        report = learn_report(outcome, args.task, args.seed, time.perf_counter() - start)
        files.write_json(args.report, versioned("learn", report))
    rows = [
        ("layouts", f"{len(outcome.layouts)} (unsolvable, skipped: "
                    f"{report['skipped_unsolvable_seeds']})"),
        ("internal states", str(report["internal_states"])),
        ("final reward", f"{report['final_reward']:.3f} (solved {report['solved_fraction']:.0%})"),
        ("first reward 0 at", str(report["first_zero_iteration"])),
        ("recording", escape(str(args.out))),
        ("report", escape(str(args.report))),
    ]
    if outcome.transfer:
        rows.insert(3, ("transfer solved", f"{report['transfer']['solved_fraction']:.0%}"))
    print_rows("imitate learn", rows, 20)
    if not report["success"]:
        raise TaskFailed(f"the pusher's learned policy solved {report['solved_fraction']:.0%} of "
                         f"the layouts (mean final reward {report['final_reward']:g}; 0 puts every "
                         "item at its goal); try more --iterations or other seeds")
    return 0
