"""Terminal tables a person reads at a glance: fitted to the terminal's width, best values marked.

A table is a list of :class:`Column` and rows of values. Columns keep a fixed order; when the table
is wider than the terminal, name columns (method, pair) are abbreviated in the middle first, then
the columns with the lowest ``keep`` are left out, and the caption says which. Every number is
written by :mod:`vprbench.core.formatting`; the best value of a column (per group, e.g. per pair) gets a
``*``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from vprbench.core.formatting import as_number, fmt_metric
from vprbench.core.metric_columns import MetricColumn, is_count, view

MARK = "*"
#: name columns are cut to this many characters before any column is left out, and at most to LABEL_MIN
LABEL_CAP = 24
LABEL_MIN = 10
#: columns kept at any width (names, counts)
KEEP_ALWAYS = 98


@dataclass(frozen=True)
class Column:
    """One table column: the row key it shows, its heading, how long it stays when the table must
    narrow (higher: longer), which value is best (``"high"``, ``"low"`` or none) and whether it is
    a name (left-aligned, abbreviated)."""

    key: str
    head: str
    keep: int
    better: str = ""
    label: bool = False


def metric_column(col: MetricColumn) -> Column:
    """The terminal column of a declared metric (:mod:`vprbench.core.metric_columns`)."""
    return Column(col.key, col.short, col.keep, col.better)


def run_columns(rows: list[dict], names: tuple[Column, ...] = (Column("method", "method", 100, label=True),)):
    """The columns of a table of runs: ``names``, then the declared terminal view of the metrics
    (recall@K for each K the rows hold, the multi-match AUC where a row has it, the timings)."""
    present = {k for row in rows for k in row}
    return [*names, *(metric_column(c) for c in view("terminal", present))]


def abbreviate(text: str, width: int) -> str:
    """``text`` cut in the middle to ``width`` characters (``gardens-point:d…night_right``)."""
    if len(text) <= width:
        return text
    if width <= 1:
        return text[:width]
    head = (width - 1 + 1) // 2
    tail = width - 1 - head
    return text[:head] + "…" + (text[-tail:] if tail else "")


def best_cells(
    rows: list[dict], columns: list[Column], value: Callable[[dict, str], Any], group: Callable[[dict], Any]
) -> set[tuple[int, str]]:
    """(row index, key) of each column's best value within each group of rows; nothing where a
    group has fewer than two values or all are equal."""
    marks = set()
    for col in columns:
        if col.better not in ("high", "low"):
            continue
        groups: dict[Any, list[tuple[int, float]]] = {}
        for i, row in enumerate(rows):
            number = as_number(value(row, col.key), finite=True)
            if number is not None:
                groups.setdefault(group(row), []).append((i, number))
        for members in groups.values():
            values = [v for _, v in members]
            if len(values) < 2 or min(values) == max(values):
                continue
            best = max(values) if col.better == "high" else min(values)
            marks |= {(i, col.key) for i, v in members if v == best}
    return marks


def cell_text(row: dict, key: str) -> str:
    """A cell as :func:`fmt_metric` writes it; a declared count that is whole as a whole number (a
    count read beside a missing one arrives as a float)."""
    value = row.get(key)
    number = as_number(value, finite=True)
    if is_count(key) and number is not None and number.is_integer():
        return str(int(number))
    return fmt_metric(value)


def _width(columns: list[Column], cells: list[dict[str, str]]) -> int:
    """The characters a rich table with the default box needs: each column, its padding and borders."""
    widths = [max([len(c.head), *(len(row[c.key]) for row in cells)]) for c in columns]
    return sum(widths) + 3 * len(columns) + 1


def fit_columns(
    columns: list[Column], cells: list[dict[str, str]], width: int
) -> tuple[list[Column], list[dict[str, str]], list[str]]:
    """The columns and cells that fit ``width``: name columns cut to :data:`LABEL_CAP`, then the
    least kept columns left out, then names cut down to :data:`LABEL_MIN`; the headings left out."""
    shown, dropped = list(columns), []

    def cut(rows: list[dict[str, str]], cap: int) -> list[dict[str, str]]:
        labels = {c.key for c in shown if c.label}
        return [{k: abbreviate(v, cap) if k in labels else v for k, v in row.items()} for row in rows]

    if _width(shown, cells) > width:
        cells = cut(cells, LABEL_CAP)
    while _width(shown, cells) > width:
        optional = [c for c in shown if not c.label and c.keep < KEEP_ALWAYS]
        if len(optional) <= 1:  # the first metric stays
            break
        least = min(optional, key=lambda c: c.keep)
        shown.remove(least)
        dropped.append(least)
    for col in sorted(dropped, key=lambda c: -c.keep):  # a narrower column left out early may fit again
        trial = [c for c in columns if c in shown or c is col]
        if _width(trial, cells) <= width:
            shown = trial
            dropped.remove(col)
    cap = LABEL_CAP
    while _width(shown, cells) > width and cap > LABEL_MIN:
        cap -= 1
        cells = cut(cells, cap)
    return shown, cells, [c.head for c in dropped]


def fitted_table(
    title: str,
    columns: list[Column],
    rows: list[dict],
    width: int,
    text: Callable[[dict, str], str] | None = None,
    value: Callable[[dict, str], Any] | None = None,
    group: Callable[[dict], Any] = lambda row: None,
    note: str = "",
    per: str = "pair",
):
    """A rich table of ``rows`` (dicts) in ``columns``, fitted to ``width``. ``text(row, key)``
    writes a cell (default: the formatter), ``value(row, key)`` gives the number that decides the
    best (default: the row's value); best values are marked within each ``group(row)`` (``per``
    names what a group is)."""
    from rich.markup import escape
    from rich.table import Table

    text = text or cell_text
    value = value or (lambda row, key: row.get(key))
    marks = best_cells(rows, columns, value, group) if len(rows) > 1 else set()
    cells = [
        {c.key: text(row, c.key) + (MARK if (i, c.key) in marks else "") for c in columns}
        for i, row in enumerate(rows)
    ]
    shown, cells, dropped = fit_columns(columns, cells, width)
    notes = [note] if note else []
    if any(key in {c.key for c in shown} for _, key in marks):
        notes.append(
            f"{MARK} best in its column" + (f" per {per}" if len({group(r) for r in rows}) > 1 else "")
        )
    if dropped:
        notes.append(
            f"left out to fit {width} columns: {', '.join(dropped)} "
            "(widen the terminal; the result's files hold every column)"
        )
    table = Table(title=escape(title), title_style="bold", caption=escape("; ".join(notes)) or None)
    for c in shown:
        table.add_column(
            escape(c.head),
            justify="left" if c.label else "right",
            no_wrap=True,
            overflow="ellipsis",
        )
    for row in cells:
        table.add_row(*[escape(row[c.key]) for c in shown])
    return table
