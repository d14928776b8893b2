"""Measure issue 5's behaviour targets; prints the report's headline figures as JSON.

    python benchmarks/behaviour_targets.py [--demos 20] [--unseen 10] [--seed 0]

Targets: behaviour_success >= 0.9 over the instances in the demonstrations; generic policies
succeed on >= 80% of the unseen layouts; library_speedup >= 2 on a new seed of clean.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from behaviours.run import BehaviourConfig, run_behaviours
from correspond.config import default_cache_dir
from imitate.cmd_behaviours import report_of


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--demos", type=int, default=20)
    p.add_argument("--unseen", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as library:
        outcome = run_behaviours("clean", a.seed, a.demos, BehaviourConfig(n_unseen=a.unseen),
                                 default_cache_dir(), Path(library))
    report = report_of(outcome, time.perf_counter() - start)
    keys = ("demos", "behaviour_instances", "behaviour_success", "behaviour_optimal",
            "generic_unseen_success", "generic_unseen_instance_success", "library_speedup",
            "library", "per_behaviour", "wall_s")
    print(json.dumps({k: report[k] for k in keys}, indent=2))


if __name__ == "__main__":
    main()
