"""`imitate model`: build (or load from the cache) the pusher's internal model of a layout,
exploring in the physics on local worker processes or Ray, and check it against direct
simulation."""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

from correspond.config import default_cache_dir
from correspond.presets import PRESETS, layout_of
from imitate.args import add_engine_arguments, add_model_arguments, int_in, output_path
from imitate.summary import print_rows, progress_bar, versioned
from world.engine import Engine, EngineConfig
from world.errors import TaskFailed
from world.files import check_writable, write_json_atomic
from world.tasks import TASKS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "model",
        help="build the pusher's internal model of a layout in the physics, in parallel",
        description="Explore the pusher's internal model of one layout in the physics "
        "(breadth-first, each level's simulations fanned out to worker processes or Ray "
        "tasks), cache it, print its size, simulations and time, and re-simulate sampled "
        "(state, action) pairs directly to check the stored outcomes.",
    )
    p.add_argument("--task", choices=TASKS, required=True, help="task of the layout")
    p.add_argument("--seed", type=int_in(0), required=True, metavar="N",
                   help="seed of the layout (the same layout as demo --for-pusher)")
    p.add_argument("--objects", type=int_in(1, 6), default=None, metavar="K",
                   help="items in the layout (default 2, a preset sets its own; 3 in demo)")
    p.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="a layout family: thesis = the thesis's scale (13,000+ states)")
    add_engine_arguments(p)
    p.add_argument("--verify", type=int_in(0, 1_000_000), default=0, metavar="P",
                   help="re-simulate P random (state, action) pairs directly and count "
                   "mismatches with the stored model (default 0)")
    add_model_arguments(p, locations_default=None)
    p.add_argument("--report", type=output_path(".json"), required=True, metavar="REPORT.json",
                   help="JSON report to write (internal_states, simulations, seconds, "
                   "mismatches, ...)")
    p.set_defaults(run=run)


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the local workers, once their
    pool has shut down): on a shared machine it tells the work apart from the waiting."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from correspond.internal_model import cached_internal_model, check_locations, verify_model

    engine_config = EngineConfig(args.engine, args.workers, args.ray_address).validate()
    spec, config = layout_of(args.task, args.seed, args.preset, args.objects, args.locations)
    check_locations(spec, config.n_locations)
    check_writable(args.report)
    built = False
    cpu_before = _cpu_seconds()
    with Engine(engine_config), progress_bar(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("states"), TimeElapsedColumn(),
    ) as bar:
        explore = bar.add_task("explore", total=None)

        def progress(rows: int, states: int) -> None:
            nonlocal built
            built = True
            bar.update(explore, completed=rows, total=states)

        start = time.perf_counter()
        model = cached_internal_model(spec, config, np.random.default_rng(args.seed),
                                      args.cache or default_cache_dir(), progress)
        seconds = time.perf_counter() - start
        if args.verify:
            bar.update(explore, description="verify", completed=0, total=None)
            check = verify_model(spec, config, model, args.verify,
                                 np.random.default_rng(args.seed))
    cpu_all = _cpu_seconds() - cpu_before
    report: dict[str, Any] = {
        "task": args.task, "seed": args.seed, "preset": args.preset,
        "objects": len(spec.objects), "locations": config.n_locations,
        "arena_width_m": spec.arena.width_m, "bins": len(spec.bins),
        "internal_states": model.n_states, "actions": len(model.action_names),
        "simulations": model.simulations, "seconds": round(seconds, 2), "built": built,
        "cpu_seconds": round(cpu_all, 2),  # build and verification, every process
        "engine": args.engine, "workers": args.workers,
        "verified_pairs": check.pairs if args.verify else 0,
        "mismatches": len(check.mismatches) if args.verify else 0,
        "mismatch_examples": [
            {"state": list(s), "action": a, "stored": list(x), "simulated": list(y)}
            for s, a, x, y in (check.mismatches[:10] if args.verify else ())
        ],
    }
    write_json_atomic(args.report, versioned("model", report))
    rows = [
        ("internal states", f"{model.n_states:,} x {len(model.action_names)} actions"),
        ("simulations", f"{model.simulations:,}" + ("" if built else " (loaded from cache)")),
        ("time", f"{seconds:.1f} s with {args.workers} {args.engine} worker(s), "
                 f"{cpu_all:.1f} CPU s in all"),
    ]
    if args.verify:
        rows.append(("verified", f"{check.pairs:,} pairs, {len(check.mismatches)} mismatches"))
    rows.append(("report", escape(str(args.report))))
    print_rows("imitate model", rows, 17)
    if report["mismatches"]:
        raise TaskFailed(f"{report['mismatches']} of {check.pairs} re-simulated pairs differ "
                         "from the stored model (the report lists examples)")
    return 0
