"""The `imitate` command line: argparse wiring only; every algorithm lives in the packages.

Each subcommand is a module with `register(subparsers)`, which adds its parser and sets
`run=<function(args) -> int>`. Adding a subcommand is one line in `COMMANDS`.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import logging
import os
import sys
import warnings
from collections.abc import Sequence

from world.errors import EnvironmentFailure, ImitateError, TaskFailed

COMMANDS = (
    "imitate.cmd_demo",
    "imitate.cmd_bench",
    "imitate.cmd_learn",
    "imitate.cmd_observe",
    "imitate.cmd_behaviours",
    "imitate.cmd_view",
    "imitate.cmd_run",
    "imitate.cmd_model",
    "imitate.cmd_train_perception",
    "imitate.cmd_generate",
)
INTERNAL_ERROR = 3
DISTRIBUTION = "imitate-sandbox"


class Parser(argparse.ArgumentParser):
    """Reports a usage error as one line on stderr and exits with code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def version() -> str:
    """The installed distribution's version (`unknown` when run from an uninstalled tree)."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def build_parser() -> Parser:
    parser = Parser(
        prog="imitate",
        description="A perception-first sandbox for functional imitation.",
    )
    parser.add_argument("--version", action="version", version=f"imitate {version()}",
                        help="print the version and exit")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(subparsers)
    return parser


def one_line(exc: BaseException) -> str:
    """The error's message on one line."""
    return " ".join(str(exc).split()) or type(exc).__name__


class StderrHandler(logging.Handler):
    """Warnings of the `imitate` logger as `imitate: warning: ...` lines on the current
    stderr (looked up per line, so redirected or captured stderr gets them)."""

    def emit(self, record: logging.LogRecord) -> None:
        print(f"imitate: warning: {' '.join(record.getMessage().split())}", file=sys.stderr)


def setup_logging() -> None:
    logger = logging.getLogger("imitate")
    if not any(isinstance(h, StderrHandler) for h in logger.handlers):
        logger.addHandler(StderrHandler(logging.WARNING))
    logger.propagate = False


def run_command(args: argparse.Namespace) -> int:
    """Run the parsed subcommand under the exit-code policy (README, "Exit codes"): every
    failure is one line on stderr, its code decided by the error's kind, never here ad hoc."""
    try:
        with warnings.catch_warnings():
            if not os.environ.get("IMITATE_DEBUG"):  # numpy's RuntimeWarnings and the like:
                warnings.simplefilter("ignore")  # library lines, not the user's business
            return int(args.run(args) or 0)
    except TaskFailed as exc:
        print(f"imitate: failed: {one_line(exc)}", file=sys.stderr)
        return TaskFailed.exit_code
    except (ImitateError, ValueError) as exc:
        print(f"imitate: error: {one_line(exc)}", file=sys.stderr)
        return ImitateError.exit_code
    except EnvironmentFailure as exc:
        print(f"imitate: error: {one_line(exc)}", file=sys.stderr)
        return EnvironmentFailure.exit_code
    except OSError as exc:
        print(f"imitate: error: {one_line(exc)}", file=sys.stderr)
        return EnvironmentFailure.exit_code
    except MemoryError:
        print("imitate: error: out of memory; use fewer objects, frames or iterations",
              file=sys.stderr)
        return EnvironmentFailure.exit_code
    except KeyboardInterrupt:
        print("imitate: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if os.environ.get("IMITATE_DEBUG"):
            raise
        print(f"imitate: internal error: {type(exc).__name__}: {one_line(exc)} (a bug: please "
              "report it with the command line; IMITATE_DEBUG=1 shows the traceback)",
              file=sys.stderr)
        return INTERNAL_ERROR


def main(argv: Sequence[str] | None = None) -> int:
    """Run one subcommand: exit 0 on success, 2 for bad input, 1 for an environment failure
    or a failed task, each failure one line on stderr."""
    setup_logging()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    return run_command(args)


if __name__ == "__main__":
    sys.exit(main())
