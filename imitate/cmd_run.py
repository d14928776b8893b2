"""`imitate run`: the main job. The whole pipeline on one layout (default: `clean`, 2 items,
seed 0) into one recording whose default layout tells the story."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from correspond.config import default_cache_dir
from imitate.args import add_model_arguments, config_option, output_path
from imitate.summary import progress_bar, versioned
from observe.records import PERCEPTION
from world.errors import ImitateError, TaskFailed
from world.files import AtomicFiles, check_writable, same_path
from world.tasks import TASKS
from world.visuals import VISUALS

DEFAULT_OUT = "imitate-run.rrd"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run",
        help="the whole pipeline end to end into one recording (the main job)",
        description="Demonstrate a task with the hand, perceive it from the frames, learn the "
        "pusher's correspondence, execute the learned policy, map each observed behaviour to "
        "the pusher's actions, and write one Rerun recording with a layout that shows it all.",
    )
    p.add_argument("--task", choices=TASKS, default="clean", help="task (default clean)")
    p.add_argument("--seed", type=config_option("imitate.story.StoryConfig", "seed"), default=0,
                   metavar="N", help="seed (default 0)")
    p.add_argument("--objects", type=config_option("imitate.story.StoryConfig", "n_objects"),
                   default=2, metavar="N",
                   help="items in the layout (default 2; 3 in demo)")
    p.add_argument("--repeats", type=config_option("imitate.story.StoryConfig", "repeats"),
                   default=1, metavar="R",
                   help="demonstrations of the layout by the hand (own speeds, paths, timing; the "
                   "same item order), synchronised by DTW into one model (default 1)")
    p.add_argument("--visuals", choices=VISUALS, default="clean",
                   help="visual difficulty of the demonstration's frames (default clean)")
    p.add_argument("--perception", choices=PERCEPTION, default="auto",
                   help="segmentation: classic, learned, or learned on noisy frames (auto)")
    p.add_argument("--iterations", type=config_option("correspond.config.LearnConfig",
                                                      "iterations"), default=30, metavar="M",
                   help="learning iterations at most; stops after 3 solved in a row (default 30; "
                   "100 in learn)")
    p.add_argument("--episodes", type=config_option("behaviours.sarsa.SarsaConfig", "episodes"),
                   default=2000, metavar="E",
                   help="SARSA episodes per observed behaviour (default 2000; 10000 in behaviours)")
    p.add_argument("--closed-loop", action="store_true",
                   help="execute the learned policy closed loop: read the state back after each "
                   "primitive and search the rest again where it is not the planned one")
    add_model_arguments(p)
    p.add_argument("--out", type=output_path(".rrd"), default=Path(DEFAULT_OUT),
                   metavar="OUT.rrd", help=f"recording to write (default {DEFAULT_OUT})")
    p.add_argument("--report", type=output_path(".json"), default=None, metavar="REPORT.json",
                   help="also write a JSON report: stage timings and the key results")
    p.set_defaults(run=run)


def summary_table(report: dict[str, Any]) -> Table:
    from behaviours.report import kind_text

    learned = report["behaviours"]
    results = {
        "demonstrate": f"{report['demonstration']['frames']} frames, hand "
                       f"{'succeeded' if report['demonstration']['success'] else 'failed'}",
        "observe": f"{report['observe']['tracks']} tracks, "
                   f"{report['observe']['demonstration_states']} time slices, MOTA "
                   f"{report['observe']['tracking']['mota']}",
        "model": f"{report['internal_states']} internal states",
        "learn": f"{report['iterations']} iterations, first reward 0 at "
                 f"{report['first_zero_iteration']}",
        "execute": f"{len(report['execution']['actions'])} actions, reward "
                   f"{report['execution']['reward']:.3f}" + (
                       f", closed loop, searched again {report['execution']['replans']}x"
                       if report["execution"]["closed_loop"] else ""),
        "behaviours": f"{learned['instances']} observed behaviours, {learned['reached']} "
                      f"reached in the physics: {kind_text(learned)}",
        "record": escape(report["out"]),
    }
    table = Table(title=f"imitate run: {report['task']} seed {report['seed']}, "
                        f"{report['objects']} items")
    table.add_column("stage")
    table.add_column("seconds", justify="right")
    table.add_column("result", overflow="fold")
    for stage, seconds in report["stage_seconds"].items():
        table.add_row(stage, f"{seconds:.2f}", results[stage])
    table.add_row("total", f"{report['wall_s']:.2f}", "", style="bold")
    return table


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from behaviours.sarsa import SarsaConfig
    from correspond.config import InternalModelConfig, LearnConfig
    from imitate.story import Progress as StoryProgress
    from imitate.story import StoryConfig, UnsolvableLayout, run_story, story_report, write_story

    if args.report is not None and same_path(args.report, args.out):
        raise ImitateError("--report and --out name the same file; give two paths")
    config = StoryConfig(
        task=args.task, seed=args.seed, n_objects=args.objects, visuals=args.visuals,
        perception=args.perception,
        learn=LearnConfig(iterations=args.iterations, stop_after_solved=3,
                          closed_loop=args.closed_loop),
        model=InternalModelConfig(n_locations=args.locations),
        sarsa=SarsaConfig(episodes=args.episodes), repeats=args.repeats,
    ).validate()
    check_writable(args.out, args.report)
    start = time.perf_counter()
    with AtomicFiles() as files, progress_bar(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
    ) as bar:
        frames = bar.add_task("demonstrate", total=None, info="")
        explore = bar.add_task("explore (internal model)", total=None, info="", visible=False)
        iterations = bar.add_task("learn", total=args.iterations, info="", visible=False)
        behaviours = bar.add_task("behaviours (SARSA)", total=None, info="", visible=False)
        stage_task = {"model": explore, "learn": iterations, "behaviours": behaviours}

        def on_stage(name: str) -> None:
            if name in stage_task:
                bar.update(stage_task[name], visible=True)
            elif name != "demonstrate":
                bar.add_task(name, total=None, info="")

        progress = StoryProgress(
            on_frame=lambda n: bar.update(frames, completed=n),
            on_explore=lambda done, queued: bar.update(explore, completed=done, total=queued),
            on_iteration=lambda r: bar.update(
                iterations, completed=r.iteration + 1,
                info=f"reward {r.current_reward:.3f} / {r.new_reward:.3f}"),
            on_behaviour=lambda done, total: bar.update(behaviours, completed=done, total=total),
            on_stage=on_stage,
        )
        try:
            story = run_story(config, args.cache or default_cache_dir(),
                              np.random.default_rng(config.seed),
                              torch.Generator().manual_seed(config.seed), progress)
        except UnsolvableLayout as exc:
            raise TaskFailed(f"not solvable: {exc}") from None
        bar.add_task("write recording", total=None, info="")
        record_start = time.perf_counter()
        write_story(args.out, story, files)
        record_s = time.perf_counter() - record_start
        report = story_report(story, record_s, args.out, time.perf_counter() - start)
        if args.report is not None:
            files.write_json(args.report, versioned("run", report))
    console = Console(soft_wrap=True)
    console.print(summary_table(report))
    if story.success:
        console.print("[green]success[/]: the pusher put every item at its goal (reward 0)")
    console.print(f"recording: {escape(str(args.out))}")
    console.print(f"view it with: {escape(f'rerun {args.out}')}")
    if args.report is not None:
        console.print(f"report: {escape(str(args.report))}")
    if not story.success:
        raise TaskFailed(f"the pusher's final reward is {story.execution.reward:.3f} (0 puts "
                         "every item at its goal); try more --iterations or another --seed")
    return 0
