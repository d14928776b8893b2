"""`imitate bench`: speed figures as a JSON object or a table."""

from __future__ import annotations

import argparse
import json

from rich.console import Console
from rich.table import Table

from imitate.bench import BENCHMARKS, run_benchmarks


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench",
        help="measure speed figures (frames/s etc.), one core each",
        description="Run the speed benchmarks and print their figures: one core each, but "
        "generate_fps (2 workers) and perception_learned_fps (2 processes).",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true",
                   help="short runs (a smoke check; figures are rougher)")
    p.add_argument("--only", nargs="+", choices=sorted(BENCHMARKS), metavar="KEY",
                   help=f"run only these keys: {', '.join(sorted(BENCHMARKS))}")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    results = run_benchmarks(args.only, quick=args.quick)
    if args.json:
        print(json.dumps(results, indent=2, sort_keys=True))
        return 0
    table = Table(title="imitate bench" + (" (quick)" if args.quick else ""))
    table.add_column("key")
    table.add_column("value", justify="right")
    for key, value in results.items():
        table.add_row(key, "n/a" if value is None else f"{value:,.1f}")
    Console().print(table)
    return 0
