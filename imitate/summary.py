"""The closing lines of `imitate demo`, `observe`, `learn` and `behaviours`: a bold title, then
one aligned `key: value` row each (rich markup allowed in values; escape paths with
`rich.markup.escape`)."""

from __future__ import annotations

from collections.abc import Sequence

from rich.console import Console


def print_rows(title: str, rows: Sequence[tuple[str, str]], width: int) -> None:
    """Print `title` and the rows to standard output, keys padded to `width` columns."""
    console = Console(soft_wrap=True)
    console.print(f"[bold]{title}[/]")
    for key, value in rows:
        console.print(f"  [bold]{key + ':':<{width}}[/]{value}")
