"""``vprbench list --markdown``: the README's method and dataset tables, written from the registry.

Each row comes from the plugin's class (``about``, ``temporal``, ``size_note``; ``layout``,
``truth_note``; ``list_order``), so a built-in is one file and its README row lives beside its code.
The README holds the output between :data:`BEGIN` and :data:`END` lines; a test fails where they differ.
"""

from __future__ import annotations

from typing import Any, Iterable

METHOD_HEADER = ("name", "what it is", "temporal", "Table I (N = 1 000): layers / params / neurons")
DATASET_HEADER = ("name", "layout", "default pair", "ground truth")
KINDS = ("methods", "datasets")


def BEGIN(kind: str) -> str:  # noqa: N802 - reads as the marker it is
    """The line before a generated table in the README."""
    return f"<!-- vprbench list {kind} --markdown: written from the plugins' classes, edit those -->"


END = "<!-- end of vprbench list --markdown -->"


def _table(header: tuple[str, ...], rows: Iterable[tuple[str, ...]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def method_row(cls: Any) -> tuple[str, str, str, str]:
    """A method's row: name, what it is, how it is temporal, its Table I size."""
    temporal = cls.temporal or ("yes" if cls.sequential else "no")
    return (f"`{cls.name}`", cls.about or cls.summary, temporal, cls.size_note)


def dataset_row(cls: Any) -> tuple[str, str, str, str]:
    """A dataset's row: name, the files it reads, its default pair, its ground truth."""
    tolerance = f"{cls.default_tolerance:g}"
    by_unit = {"frames": f"±{tolerance} frames", "metres": f"{tolerance} m"}
    default_truth = by_unit.get(cls.tolerance_unit, "the file")
    pair = f"{cls.default_reference} → {cls.default_query}"
    return (f"`{cls.name}`", cls.layout or cls.needs, pair, cls.truth_note or default_truth)


def markdown_table(kind: str, builtin: bool = False) -> str:
    """The table of every registered plugin of ``kind`` ('methods' or 'datasets'), in list order;
    ``builtin``: only vprbench's own (the README's table, whatever else is installed)."""
    from vprbench.core.registry import dataset_class, list_datasets, list_methods, method_class

    if kind == "methods":
        classes = [method_class(n) for n in list_methods()]
    else:
        classes = [dataset_class(n) for n in list_datasets()]
    if builtin:
        classes = [c for c in classes if c.__module__.startswith(f"vprbench.{kind}.")]
    row = method_row if kind == "methods" else dataset_row
    return _table(
        METHOD_HEADER if kind == "methods" else DATASET_HEADER, map(row, sorted(classes, key=_order))
    )


def _order(cls: Any) -> tuple[int, str]:
    return (cls.list_order, cls.name)


def readme_table(readme: str, kind: str) -> str | None:
    """The generated table of ``kind`` as the README holds it (between the markers), or None."""
    lines = readme.splitlines()
    try:
        start = lines.index(BEGIN(kind)) + 1
        stop = lines.index(END, start)
    except ValueError:
        return None
    return "\n".join(lines[start:stop]).strip("\n")
