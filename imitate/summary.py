"""The closing lines of `imitate demo`, `observe`, `learn` and `behaviours`: a bold title, then
one aligned `key: value` row each (rich markup allowed in values; escape paths with
`rich.markup.escape`); and the progress display the commands show while they work."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rich.console import Console
from rich.progress import Progress, ProgressColumn


def progress_bar(*columns: str | ProgressColumn) -> Progress:
    """A transient progress display on stderr, off where stderr is not a terminal (a log file
    or a pipe gets neither a bar nor a stray blank line)."""
    console = Console(stderr=True)
    return Progress(*columns, console=console, transient=True, disable=not console.is_terminal)


def print_rows(title: str, rows: Sequence[tuple[str, str]], width: int) -> None:
    """Print `title` and the rows to standard output, keys padded to `width` columns."""
    console = Console(soft_wrap=True)
    console.print(f"[bold]{title}[/]")
    for key, value in rows:
        console.print(f"  [bold]{key + ':':<{width}}[/]{value}")


REPORT_SCHEMA_VERSION = 1  # raised when a key docs/design.md lists moves or changes meaning


def versioned(command: str, report: dict[str, Any]) -> dict[str, Any]:
    """`report` as a command writes it, with `schema_version` and `command` beside its keys
    (docs/design.md, "Reports")."""
    return {"schema_version": REPORT_SCHEMA_VERSION, "command": command, **report}
