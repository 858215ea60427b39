"""The ``.vprbench-result`` marker: written last into every result folder vprbench makes, so a
folder without it is never a finished result and ``--force`` may replace only folders that have it.

A sweep cell has this one marker too: kind ``run`` for a complete cell (an ordinary run folder),
``failed-cell`` for a cell whose method failed (the folder holds only the marker), with the cell's
record (key, status, method, pair, seed, ...) under ``cell``. Cells written before the record
moved into the marker kept it in a second file, ``cell.json`` (:data:`OLD_CELL_MARKER`), which
the sweep's store still reads."""

from __future__ import annotations

import datetime as _dt
import json
import os
import secrets
import stat
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from vprbench.core.errors import UserError
from vprbench.core.output_consts import MARKER, MARKER_SCHEMA, RESULT_KINDS

# ---- the marker ------------------------------------------------------------------------------------

#: a marker larger than this is not one of vprbench's (a failed cell's record holds its traceback)
MAX_MARKER_BYTES = 1 << 20
#: the second marker of a sweep cell written before its record moved into the one marker (read only)
OLD_CELL_MARKER = "cell.json"


def _marker_data(folder: str | os.PathLike) -> dict | None:
    """The marker file of ``folder`` as a JSON object of vprbench's, any schema (None: none)."""
    path = Path(folder) / MARKER
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > MAX_MARKER_BYTES:
            return None
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    return data if isinstance(data, dict) and data.get("written_by") == "vprbench" else None


def read_marker(folder: str | os.PathLike) -> dict | None:
    """The marker of a vprbench result folder, or None when ``folder`` has no valid one."""
    data = _marker_data(folder)
    if data is not None and data.get("schema") == MARKER_SCHEMA and data.get("kind") in RESULT_KINDS:
        return data
    return None


def check_marker_version(folder: str | os.PathLike) -> None:
    """Refuse (one line) a result whose marker a newer vprbench wrote (a ``schema`` above
    ``MARKER_SCHEMA``), which :func:`read_marker` would not know; every older marker reads."""
    data = _marker_data(folder)
    if data is not None:
        refuse_newer_marker(data, Path(folder) / MARKER)


def refuse_newer_marker(data: dict, path: str | os.PathLike) -> None:
    """One line when the marker ``data`` (read from ``path``) has a ``schema`` above ``MARKER_SCHEMA``."""
    schema = data.get("schema")
    if isinstance(schema, int) and not isinstance(schema, bool) and schema > MARKER_SCHEMA:
        raise newer_vprbench(path, "schema", schema, MARKER_SCHEMA, data.get("version"))


def newer_vprbench(path: str | os.PathLike, field: str, value: int, known: int, by: Any = None) -> UserError:
    """The one line for a file of a newer vprbench: which file, which version, what to do."""
    from vprbench import __version__

    who = f"vprbench {by}" if isinstance(by, str) and by else "a newer vprbench"
    return UserError(
        f"{os.fspath(path)!r} was written by {who} ({field} {value}; this vprbench {__version__} reads "
        f"up to {known}): upgrade vprbench (pip install -U vprbench) to read it"
    )


#: every name a sweep folder holds (hidden temporary names aside); see vprbench.sweep.store
SWEEP_NAMES = frozenset(
    {
        "sweep.json",
        "index.json",
        "cells",
        "figures",
        "results.parquet",
        "results.csv",
        "failed.csv",
        "summary.csv",
        "report.md",
        "report.json",
        ".lock",
    }
)


def is_sweep_folder(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` is a sweep folder vprbench wrote: a real folder (no symbolic link) whose
    ``sweep.json`` is a regular file holding the plan vprbench writes (version, spec, cells)."""
    path = Path(folder) / "sweep.json"
    try:
        if os.path.islink(folder) or not os.path.isdir(folder):
            return False
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > 256 * 2**20:
            return False
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return False
    return (
        isinstance(data, dict)
        and isinstance(data.get("vprbench"), str)
        and isinstance(data.get("schema_version"), int)
        and isinstance(data.get("spec"), dict)
        and isinstance(data.get("cells"), list)
    )


def is_result(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` is a complete result folder written by vprbench."""
    return os.path.isdir(folder) and not os.path.islink(folder) and read_marker(folder) is not None


def write_marker(
    folder: str | os.PathLike, kind: str, pending: tuple[str, ...] = (), cell: dict | None = None
) -> None:
    """Write the marker (the last file of every result folder) and sync it. ``pending`` names files
    (figures) still to be drawn into the finished result; :func:`clear_pending` removes them when
    they are. ``cell``: a sweep cell's record (:func:`vprbench.sweep.store.marker_for`)."""
    from vprbench import __version__

    if kind not in RESULT_KINDS:
        raise ValueError(f"result kind must be one of {RESULT_KINDS}, got {kind!r}")
    data = {
        "written_by": "vprbench",
        "schema": MARKER_SCHEMA,
        "kind": kind,
        "version": __version__,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "id": secrets.token_hex(8),
    }
    if pending:
        data["pending"] = list(pending)
    if cell is not None:
        data["cell"] = cell
    with open(Path(folder) / MARKER, "w", encoding="utf-8") as fh:
        fh.write(json.dumps(data, default=str) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def is_vprbench_npz(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a model file vprbench wrote: an .npz archive whose ``meta`` entry is a
    JSON object saying so (``written_by``), or naming the method, its kind and config."""
    try:
        if not os.path.isfile(path) or not zipfile.is_zipfile(path):
            return False
        with np.load(path, allow_pickle=False) as data:
            if "meta" not in data.files:
                return False
            meta = json.loads(str(data["meta"]))
    except Exception:  # noqa: BLE001 (any unreadable file is simply not ours)
        return False
    return isinstance(meta, dict) and (
        meta.get("written_by") == "vprbench" or {"method", "kind", "config"} <= set(meta)
    )
