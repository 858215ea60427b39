"""Terminal output: rich consoles, metrics tables and progress bars."""

from __future__ import annotations

import os
import shutil
import sys
from typing import Any, Callable


def table_width(stderr: bool = False) -> int:
    """The width tables are fitted to: ``COLUMNS`` where set, else the terminal's width, else 132
    (pipes and CI logs get full tables)."""
    stream = sys.stderr if stderr else sys.stdout
    columns = os.environ.get("COLUMNS", "")
    if columns.isdigit() and int(columns) > 0:
        return int(columns)
    return shutil.get_terminal_size().columns if stream.isatty() else 132


def make_console(stderr: bool = False):
    """A rich console on stdout (or stderr) that never interprets markup in our strings."""
    from rich.console import Console

    return Console(stderr=stderr, highlight=False, width=table_width(stderr))


def progress_factory() -> tuple[Any, Callable[[str, int], Callable[[int], None]] | None]:
    """A rich progress display on stderr when it is a terminal; nothing otherwise."""
    if not sys.stderr.isatty():
        return None, None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    progress = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=make_console(stderr=True),
        transient=True,
    )

    def factory(description: str, total: int) -> Callable[[int], None]:
        task = progress.add_task(description, total=total)
        done = [0]

        def tick(n: int = 1) -> None:
            done[0] += n
            progress.advance(task, n)
            if done[0] >= total:  # finished bars leave, so long comparisons stay readable
                progress.remove_task(task)

        return tick

    return progress, factory


def metrics_table(rows: list[dict], title: str, width: int | None = None):
    """The metrics and timing of one or more runs as a rich table fitted to ``width`` (default:
    :func:`table_width`): one row per method, the best value of each column marked."""
    from vprbench.core.fitted_table import fitted_table, run_columns

    return fitted_table(title, run_columns(rows), rows, width or table_width())


def cell(value) -> str:
    """A number as the tables show it (:func:`vprbench.core.formatting.fmt_metric`)."""
    from vprbench.core.formatting import fmt_metric

    return fmt_metric(value)


def metrics_row(run) -> dict:
    """One table row from a RunResult."""
    return {
        "method": run.method.label,
        **run.metrics,
        **{k: run.timing[k] for k in ("extract_s", "match_s", "per_query_s")},
    }
