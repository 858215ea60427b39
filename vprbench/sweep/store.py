"""The results store of a sweep folder.

Layout::

    SWEEP_DIR/
      sweep.json          the spec as given and the plan (every cell's key, folder and settings)
      cells/<label>__<pair>__s<seed>-<key>/
                          the ordinary run folder of one cell (config.json, metrics.json,
                          matches.csv, similarity.npy, pr_curve.csv/png), then ``cell.json``
      results.parquet     tidy: one row per cell and metric (also results.csv)
      failed.csv          the cells whose method raised, with the error
      summary.csv         per method, pair and metric: mean, sd, min, max over seeds (+ bootstrap)
      report.md, report.json

A cell is built in a hidden temporary folder beside its final one; ``cell.json`` (the marker) is
written last, then the folder is renamed into place, so a cell folder either is complete or does not
exist. A marker with ``status = "failed"`` records an error (the folder then holds only the marker)
and is rerun by ``--retry-failed``. Cells are found by the key at the end of their folder's name:
a cell dropped from the spec keeps its folder (and is left out of the tables), so adding it back
costs nothing. Only one sweep writes to a folder at a time (an advisory lock on ``.lock``).
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import os
import shutil
from pathlib import Path
from typing import Any, Iterator

from ..errors import UserError
from ..safe_io import make_temp_file, make_temp_folder
from .spec import Cell

MARKER = "cell.json"
CELLS = "cells"


def _atomic_write_text(path: Path, text: str) -> None:
    fd, tmp = make_temp_file(path.parent, f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    fd, tmp = make_temp_file(path.parent, f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class Store:
    """A sweep folder: which cells are done or failed, writing cells, and the lock."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.cells_dir = self.root / CELLS
        self._lock_fh = None

    # ---- opening ------------------------------------------------------------------------------

    def open(self) -> list[str]:
        """Create the folder, take the lock and remove stale temporary folders (returned)."""
        if self.root.exists() and not self.root.is_dir():
            raise UserError(f"output {str(self.root)!r} is a file; give a folder for the sweep")
        if (
            self.root.is_dir()
            and any(self.root.iterdir())
            and not (self.root / "sweep.json").is_file()
            and not self.cells_dir.is_dir()
        ):
            raise UserError(
                f"output folder {str(self.root)!r} holds other files and is not a sweep "
                "folder; choose an empty or new --output"
            )
        self.cells_dir.mkdir(parents=True, exist_ok=True)
        self._lock_fh = open(self.root / ".lock", "a+")
        try:
            fcntl.flock(self._lock_fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._lock_fh.close()
            self._lock_fh = None
            raise UserError(
                f"another sweep is writing to {str(self.root)!r}; wait for it to finish "
                "or choose another --output"
            ) from None
        stale = []
        for path in list(self.cells_dir.iterdir()) + list(self.root.iterdir()):
            if path.name.startswith(".") and (
                ".tmp-" in path.name or ".old-" in path.name or path.name.endswith(".tmp")
            ):
                shutil.rmtree(path, ignore_errors=True) if path.is_dir() else path.unlink(missing_ok=True)
                stale.append(path.name)
        return stale

    def close(self) -> None:
        if self._lock_fh is not None:
            fcntl.flock(self._lock_fh, fcntl.LOCK_UN)
            self._lock_fh.close()
            self._lock_fh = None

    def __enter__(self) -> "Store":
        self.open()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ---- reading ------------------------------------------------------------------------------

    def markers(self) -> dict[str, tuple[Path, dict]]:
        """key -> (folder, marker) of every cell folder with a readable marker."""
        out = {}
        if not self.cells_dir.is_dir():
            return out
        for folder in sorted(self.cells_dir.iterdir()):
            if folder.name.startswith(".") or not folder.is_dir():
                continue
            marker = read_marker(folder)
            if marker is not None and marker.get("key") == folder.name.rsplit("-", 1)[-1]:
                out[marker["key"]] = (folder, marker)
        return out

    # ---- writing ------------------------------------------------------------------------------

    def new_temp(self, cell: Cell) -> Path:
        """A fresh hidden folder beside the cell's final one."""
        return make_temp_folder(self.cells_dir, f".{cell.key}.tmp-")

    def commit(self, cell: Cell, tmp: Path, marker: dict) -> Path:
        """Write the marker last into ``tmp`` and rename it to the cell's folder (replacing a failed
        or unmarked one with the same key)."""
        _atomic_write_text(tmp / MARKER, json.dumps(marker, indent=2, default=str) + "\n")
        final = self.cells_dir / cell.folder_name
        old = [
            p
            for p in self.cells_dir.iterdir()
            if not p.name.startswith(".") and p.name.rsplit("-", 1)[-1] == cell.key
        ]
        trash = None
        if old:
            trash = make_temp_folder(self.cells_dir, f".{cell.key}.old-")
            for i, path in enumerate(old):
                os.replace(path, trash / str(i))
        os.replace(tmp, final)
        if trash is not None:
            shutil.rmtree(trash, ignore_errors=True)
        return final

    def write_outcome(self, cell: Cell, outcome: dict, tmp: Path | None = None) -> Path:
        """A cell folder from a worker's outcome (files as bytes, or already in ``tmp``)."""
        tmp = tmp if tmp is not None else self.new_temp(cell)
        try:
            if outcome.get("status") == "ok":
                for name, data in (outcome.get("files") or {}).items():
                    if "/" in name or "\\" in name or name in ("", ".", "..", MARKER):
                        raise RuntimeError(f"worker returned an unexpected file name {name!r}")
                    _atomic_write_bytes(tmp / name, data)
            else:  # a failed cell keeps only its marker
                for path in tmp.iterdir():
                    shutil.rmtree(path) if path.is_dir() else path.unlink()
            return self.commit(cell, tmp, marker_for(cell, outcome))
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def write_text(self, name: str, text: str) -> None:
        _atomic_write_text(self.root / name, text)

    def write_bytes(self, name: str, data: bytes) -> None:
        _atomic_write_bytes(self.root / name, data)


def read_marker(folder: Path) -> dict | None:
    try:
        return json.loads((folder / MARKER).read_text())
    except (OSError, ValueError):
        return None


def marker_for(cell: Cell, outcome: dict) -> dict:
    """The ``cell.json`` of a cell: what it is, where it ran, and how it ended."""
    from .. import __version__
    from ..schema import SCHEMA_VERSION

    marker = {
        "schema_version": SCHEMA_VERSION,
        "vprbench": __version__,
        "key": cell.key,
        "status": outcome.get("status", "failed"),
        "method": {
            "name": cell.method.name,
            "label": cell.method.label,
            "options": cell.method.options,
            "seeded": cell.method.seeded,
        },
        "pair": {"name": cell.pair.name, **cell.pair.resolved},
        "seed": cell.seed,
        "repeats": cell.repeats,
        "warmup": cell.warmup,
        "parallel": outcome.get("parallel", {"workers": 1}),
        "host": outcome.get("host"),
        "pid": outcome.get("pid"),
        "elapsed_s": outcome.get("elapsed_s"),
        "finished": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "identity": cell.identity,
    }
    if marker["status"] == "ok":
        marker.update(not_counted=outcome.get("not_counted", []), ignored=outcome.get("ignored", []))
    else:
        marker.update(error=outcome.get("error", "unknown error"), traceback=outcome.get("traceback"))
    return marker


def iter_planned(
    cells: list[Cell], markers: dict[str, tuple[Path, dict]]
) -> Iterator[tuple[Cell, Path, dict]]:
    """The planned cells that have a marker, in plan order."""
    for cell in cells:
        if cell.key in markers:
            folder, marker = markers[cell.key]
            yield cell, folder, marker
