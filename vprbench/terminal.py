"""Terminal output: rich consoles, metrics tables and progress bars."""

from __future__ import annotations

import re
import shutil
import sys
from typing import Any, Callable


def make_console(stderr: bool = False):
    """A rich console on stdout (or stderr) that never interprets markup in our strings."""
    from rich.console import Console

    stream = sys.stderr if stderr else sys.stdout
    width = None if stream.isatty() else 132  # pipes and CI logs get full tables
    return Console(stderr=stderr, highlight=False, width=width)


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


def metrics_table(rows: list[dict], title: str):
    """The metrics and timing of one or more runs as a rich table."""
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=escape(title), title_style="bold", show_lines=False)
    ks = sorted({int(k[10:]) for row in rows for k in row if re.fullmatch(r"recall_at_\d+", k)} | {1})
    cols = [
        ("method", "method"),
        ("auc_pr", "AUC-PR"),
        *([("auc_pr_multi", "AUC multi")] if any("auc_pr_multi" in row for row in rows) else []),
        ("average_precision", "AP"),
        *[(f"recall_at_{k}", f"R@{k}") for k in ks],
        ("recall_at_100_precision", "R@100%P"),
        ("max_f1", "maxF1"),
        ("extract_s", "extract s"),
        ("match_s", "match s"),
        ("per_query_s", "s/query"),
    ]
    if sys.stdout.isatty() and shutil.get_terminal_size().columns < 120:  # a narrow terminal
        narrow = {"auc_pr_multi", "average_precision", "recall_at_10", "extract_s", "match_s"}
        cols = [c for c in cols if c[0] not in narrow]
    for key, head in cols:
        table.add_column(
            head, justify="left" if key == "method" else "right", no_wrap=key != "method", overflow="fold"
        )
    for row in rows:
        table.add_row(*[escape(cell(row.get(key))) for key, _ in cols])
    return table


def cell(value) -> str:
    """A number as the tables show it (3 decimals, or scientific when tiny)."""
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.3f}" if abs(value) >= 0.001 or value == 0 else f"{value:.1e}"
    return str(value)


def metrics_row(run) -> dict:
    """One table row from a RunResult."""
    return {
        "method": run.method.label,
        **run.metrics,
        **{k: run.timing[k] for k in ("extract_s", "match_s", "per_query_s")},
    }
