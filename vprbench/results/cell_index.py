"""The one layout of a result that holds several runs: ``index.json`` beside ``cells/``.

Compare, robustness and sweep folders are each::

    FOLDER/
      index.json      what the folder is (kind) and every cell: its folder under cells/, the
                      method (name, label), the pair, the condition and the seed
      cells/NAME/     one ordinary run folder per cell, with its own ``.vprbench-result``
      ...             the kind's own tables and figures (summary.csv, robustness.csv, sweep.json, ...)

``report`` and ``inspect`` read every kind through :func:`read_index` and :func:`cell_folder`; the
layouts written before the index existed (a compare's run folders beside summary.csv, a robustness
folder's ``runs/CONDITION/METHOD/[seed-S/]``, a sweep's cells listed only in sweep.json) are read by
:mod:`vprbench.reports.result_layout`. A cell's name is one plain path component
(:func:`cell_name`); an index naming anything else (``..``, a path, a hidden name) is refused in one
line, and a cell folder that is a symbolic link is never followed.
"""

from __future__ import annotations

import json
import os
import stat
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from vprbench.core.config import safe_name
from vprbench.core.errors import UserError

INDEX = "index.json"
CELLS = "cells"
#: the kinds of result an index describes
INDEX_KINDS = ("compare", "robustness", "sweep")
#: the fields of a cell written even when None (the others are left out then)
KEPT = ("pair", "seed")


@dataclass(frozen=True)
class IndexedCell:
    """One cell of an index: ``folder`` is its name under ``cells/``; ``key`` a sweep cell's key."""

    folder: str
    method: str
    label: str
    pair: str | None = None
    condition: str = "original"
    seed: int | None = None
    key: str | None = None


@dataclass(frozen=True)
class ResultIndex:
    kind: str
    cells: tuple[IndexedCell, ...]


def cell_name(label: str, condition: str | None = None, seed: int | None = None) -> str:
    """The folder name of a compare or robustness cell: the method's label, after its condition in
    a folder of several conditions (``CONDITION__LABEL``), and ``__seed-S`` for a run per seed."""
    name = safe_name(label) if condition is None else f"{safe_name(condition)}__{safe_name(label)}"
    return name + ("" if seed is None else f"__seed-{seed}")


def index_document(kind: str, cells: list[IndexedCell]) -> dict[str, Any]:
    """The JSON of an index (what :func:`write_index` writes)."""
    from vprbench import __version__
    from vprbench.results.schema import SCHEMA_VERSION

    if kind not in INDEX_KINDS:
        raise ValueError(f"index kind must be one of {INDEX_KINDS}, got {kind!r}")
    names = [c.folder for c in cells]
    if len(set(names)) != len(names):
        twice = sorted(n for n in names if names.count(n) > 1)[0]
        raise ValueError(f"two cells of one {kind} share the folder {twice!r}")
    return {
        "written_by": "vprbench",
        "schema_version": SCHEMA_VERSION,
        "vprbench": __version__,
        "kind": kind,
        "cells": [{k: v for k, v in asdict(c).items() if v is not None or k in KEPT} for c in cells],
    }


def index_text(kind: str, cells: list[IndexedCell]) -> str:
    """The index as text: one line per cell, so that it reads (and diffs) as a list."""
    data = index_document(kind, cells)
    rows = [json.dumps(c) for c in data.pop("cells")]
    head = json.dumps(data)[:-1]
    return head + ', "cells": [' + ("\n  " + ",\n  ".join(rows) + "\n" if rows else "") + "]}\n"


def write_index(folder: str | os.PathLike, kind: str, cells: list[IndexedCell]) -> None:
    """Write ``folder/index.json`` (a folder being built: its atomic rename or its marker makes it
    final) and sync it."""
    path = Path(folder) / INDEX
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(index_text(kind, cells))
        fh.flush()
        os.fsync(fh.fileno())


def has_index(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` has an ``index.json`` of its own (a regular file, not a link)."""
    try:
        return stat.S_ISREG(os.lstat(Path(folder) / INDEX).st_mode)
    except OSError:
        return False


def _bad(path: Path, why: str) -> UserError:
    return UserError(
        f"{str(path)!r} {why}; the file was damaged or not written by vprbench: re-run to rebuild the folder"
    )


def _text(entry: dict, key: str, path: Path, optional: bool = False) -> str | None:
    value = entry.get(key)
    if value is None and optional:
        return None
    if not isinstance(value, str) or not value or len(value) > 1000:
        raise _bad(path, f"has a cell whose {key!r} is {value!r:.40}, not a text")
    return value


def _checked_name(value: Any, path: Path) -> str:
    bad = (
        not isinstance(value, str)
        or not value
        or value.startswith(".")
        or "/" in value
        or "\\" in value
        or "\x00" in value
        or len(value.encode("utf-8", "surrogateescape")) > 255
    )
    if bad:
        raise _bad(path, f"names the cell folder {value!r:.60}, not one plain name under {CELLS}/")
    return value


def read_index(folder: str | os.PathLike) -> ResultIndex:
    """The index of ``folder``, every field checked (a newer ``schema_version`` is one line saying
    to upgrade; anything damaged is one line naming the file)."""
    from vprbench.results.result_schema import read_json_object

    path = Path(folder) / INDEX
    data = read_json_object(path)  # no link, size bound, valid JSON object, known schema_version
    kind, cells = data.get("kind"), data.get("cells")
    if data.get("written_by") != "vprbench" or kind not in INDEX_KINDS or not isinstance(cells, list):
        kinds = ", ".join(INDEX_KINDS)
        raise _bad(path, f"is not the index vprbench writes (kind one of {kinds}, a list of cells)")
    out, seen = [], set()
    for entry in cells:
        if not isinstance(entry, dict):
            raise _bad(path, f"has a cell that is a {type(entry).__name__}, not an object")
        name = _checked_name(entry.get("folder"), path)
        if name in seen:
            raise _bad(path, f"names the cell folder {name!r} twice")
        seen.add(name)
        seed = entry.get("seed")
        if seed is not None and (type(seed) is not int or not 0 <= seed < 2**32):
            raise _bad(path, f"has a cell whose seed is {seed!r:.40}, not a whole number in [0, 2**32)")
        out.append(
            IndexedCell(
                name,
                _text(entry, "method", path),
                _text(entry, "label", path),
                _text(entry, "pair", path, optional=True),
                _text(entry, "condition", path, optional=True) or "original",
                seed,
                _text(entry, "key", path, optional=True),
            )
        )
    return ResultIndex(kind, tuple(out))


def cell_folder(folder: str | os.PathLike, cell: IndexedCell) -> Path | None:
    """The folder of ``cell`` under ``folder/cells/``, or None when it is not there (not written
    yet, or not a real folder: a symbolic link there is never followed)."""
    path = Path(folder) / CELLS / cell.folder
    try:
        if os.path.islink(Path(folder) / CELLS) or not stat.S_ISDIR(os.lstat(path).st_mode):
            return None
    except OSError:
        return None
    return path


def cells_folder_hint(path: str | os.PathLike) -> str | None:
    """When ``path`` is the ``cells/`` folder of a multi-run result, what to give instead (the
    result itself, or one of its cells); else None."""
    path = Path(path)
    if path.name != CELLS or not has_index(path.parent):
        return None
    try:
        names = sorted(p.name for p in path.iterdir() if not p.name.startswith("."))[:2]
    except OSError:
        names = []
    example = f" or one of its cells ({', '.join(repr(str(path / n)) for n in names)})" if names else ""
    return f"{str(path)!r} is the cells/ folder of the result {str(path.parent)!r}: give that folder{example}"
