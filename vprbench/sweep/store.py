"""The results store of a sweep folder.

Layout::

    SWEEP_DIR/
      sweep.json          the spec as given and the plan (every cell's key, folder and settings)
      index.json          every planned cell as every multi-run folder lists them
                          (:mod:`vprbench.results.cell_index`)
      cells/<label>__<pair>__s<seed>-<key>/
                          the ordinary run folder of one cell (config.json, metrics.json,
                          matches.csv, similarity.npy, pr_curve.csv/png), then its one marker,
                          ``.vprbench-result``, with the cell's record under ``cell``
      results.parquet     tidy: one row per cell and metric (also results.csv)
      failed.csv          the cells whose method raised, with the error
      summary.csv         per method, pair and metric: mean, sd, min, max over seeds (+ bootstrap)
      report.md, report.json

A cell is built in a hidden temporary folder beside its final one: its files are synced, then its
one marker is written (once, last, itself synced: the ``.vprbench-result`` of every result folder,
kind ``run``, with the cell's record: key, status, method, pair, seed, parallel workers, the
queries left out), then the folder is renamed into place, so a cell folder either is complete or
does not exist. A cell whose method failed has only its marker (kind ``failed-cell``, ``status =
"failed"`` and the error) and is rerun by ``--retry-failed``. Cells written before the record moved
into the marker kept it in a second file, ``cell.json``; they are read as they are (a newer
``schema_version`` in either is one line saying to upgrade). Cells are found by the key at the end
of their folder's name: a cell dropped from the spec keeps its folder (and is left out of the
tables), so adding it back costs nothing. Only one sweep writes to a folder at a time (an advisory
lock on ``.lock``).
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import os
import shutil
from pathlib import Path
from typing import Any, Iterable, Iterator

from vprbench.core.errors import UserError
from vprbench.core.output_consts import MARKER
from vprbench.core.result_marker import MAX_MARKER_BYTES, OLD_CELL_MARKER, write_marker
from vprbench.core.safe_io import _fsync_dir, _fsync_tree, _place_folder, make_temp_folder, signals_deferred
from vprbench.sweep.nofollow import open_dir, open_lock, read_at, refuse_links, write_at
from vprbench.sweep.spec import Cell, Spec

CELLS = "cells"
#: the longest traceback a failed cell's marker keeps (its end, where the error is)
TRACEBACK_CHARS = 20_000


class Store:
    """A sweep folder: which cells are done or failed, writing cells, and the lock. Files are opened
    relative to the folder's descriptor without following links (:mod:`vprbench.sweep.nofollow`)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.cells_dir = self.root / CELLS
        self._lock_fd: int | None = None
        self._fd: int | None = None

    # ---- opening ------------------------------------------------------------------------------

    def open(self, inputs: Iterable[Any] = ()) -> list[str]:
        """Check the folder by the output rules of every command (new, empty or a sweep folder
        vprbench wrote; away from ``inputs``; no symbolic link in it), create it, take the lock and
        remove stale temporary folders (returned)."""
        from vprbench.core.output_checks import check_sweep_output

        check_sweep_output(self.root, inputs)
        refuse_links(self.root)
        _check_plan_version(self.root / "sweep.json")
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            self._fd = open_dir(self.root)
            if not os.path.lexists(self.cells_dir):
                os.mkdir(CELLS, dir_fd=self._fd)
            lock = open_lock(self._fd)
        except OSError as exc:
            self._close_fd()
            raise UserError(
                f"cannot open the sweep folder {str(self.root)!r} ({exc.strerror or exc}); a link "
                "planted in it is never followed: remove it or choose another --output"
            ) from None
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(lock)
            self._close_fd()
            raise UserError(
                f"another sweep is writing to {str(self.root)!r}; wait for it to finish "
                "or choose another --output"
            ) from None
        self._lock_fd = lock
        stale = []
        for folder in (self.cells_dir, self.root):
            for entry in list(os.scandir(folder)):
                name = entry.name
                if name.startswith(".") and (".tmp-" in name or ".old-" in name or name.endswith(".tmp")):
                    if entry.is_dir(follow_symlinks=False):
                        shutil.rmtree(entry.path, ignore_errors=True)
                    else:
                        Path(entry.path).unlink(missing_ok=True)
                    stale.append(name)
        return stale

    def _close_fd(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def close(self) -> None:
        if self._lock_fd is not None:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = None
        self._close_fd()

    def __enter__(self) -> "Store":
        self.open()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ---- reading ------------------------------------------------------------------------------

    def markers(self) -> dict[str, tuple[Path, dict]]:
        """key -> (folder, marker) of every cell folder with a readable marker (a symbolic link
        anywhere in the folder's layout is refused in one line)."""
        out: dict[str, tuple[Path, dict]] = {}
        if not self.cells_dir.is_dir():
            return out
        refuse_links(self.root)
        try:
            cells_fd = open_dir(self.cells_dir)
        except OSError:
            return out
        try:
            for name in sorted(os.listdir(cells_fd)):
                if name.startswith("."):
                    continue
                try:
                    fd = open_dir(name, dir_fd=cells_fd)
                except OSError:  # not a folder, or a link
                    continue
                try:
                    marker = read_cell(fd, self.cells_dir / name)
                finally:
                    os.close(fd)
                if marker is not None and marker.get("key") == name.rsplit("-", 1)[-1]:
                    out[marker["key"]] = (self.cells_dir / name, marker)
        finally:
            os.close(cells_fd)
        return out

    # ---- writing ------------------------------------------------------------------------------

    def new_temp(self, cell: Cell) -> Path:
        """A fresh hidden folder beside the cell's final one."""
        return make_temp_folder(self.cells_dir, f".{cell.key}.tmp-")

    def commit(self, cell: Cell, tmp: Path, marker: dict) -> Path:
        """Sync every file of ``tmp``, write its one marker last (synced, with the cell's record
        ``marker``), and rename it to the cell's folder with the project's no-replace rename
        (:mod:`vprbench.core.safe_io`), after moving a failed or unmarked folder with the same key
        aside; another folder there is never replaced."""
        _fsync_tree(tmp)
        write_marker(tmp, "run" if marker.get("status") == "ok" else "failed-cell", cell=marker)
        _fsync_dir(tmp)
        final = self.cells_dir / cell.folder_name
        with signals_deferred():
            old = [
                p
                for p in self.cells_dir.iterdir()
                if not p.name.startswith(".") and p.name.rsplit("-", 1)[-1] == cell.key
            ]
            trash = None
            if old:
                trash = make_temp_folder(self.cells_dir, f".{cell.key}.old-")
                for i, path in enumerate(old):
                    os.rename(path, trash / str(i))
            _place_folder(tmp, final)
            _fsync_dir(self.cells_dir)
        if trash is not None:
            shutil.rmtree(trash, ignore_errors=True)
        return final

    def write_outcome(self, cell: Cell, outcome: dict, tmp: Path | None = None) -> Path:
        """A cell folder from a worker's outcome (files as bytes, or already in ``tmp``): the files
        go into the hidden temporary folder, which :meth:`commit` syncs and renames as a whole."""
        tmp = tmp if tmp is not None else self.new_temp(cell)
        try:
            if outcome.get("status") == "ok":
                for name, data in (outcome.get("files") or {}).items():
                    if "/" in name or "\\" in name or name in ("", ".", "..", MARKER, OLD_CELL_MARKER):
                        raise RuntimeError(f"worker returned an unexpected file name {name!r}")
                    (tmp / name).write_bytes(data)
            else:  # a failed cell keeps only its marker
                for path in tmp.iterdir():
                    shutil.rmtree(path) if path.is_dir() else path.unlink()
            return self.commit(cell, tmp, marker_for(cell, outcome))
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def write_plan(self, spec: Spec, cells: list[Cell], command: str) -> None:
        """sweep.json: the spec as given and every planned cell; index.json: the cells as every
        multi-run folder lists them (:mod:`vprbench.results.cell_index`)."""
        from vprbench import __version__
        from vprbench.results.cell_index import INDEX, IndexedCell, index_text
        from vprbench.results.schema import SCHEMA_VERSION

        plan = {
            "schema_version": SCHEMA_VERSION,
            "vprbench": __version__,
            "name": spec.name,
            "spec_file": spec.source,
            "command": command,
            "spec": spec.raw,
            "seeds": spec.seeds,
            "repeats": spec.repeats,
            "warmup": spec.warmup,
            "cells": [
                {
                    "key": c.key,
                    "folder": c.folder_name,
                    "method": c.method.label,
                    "pair": c.pair.name,
                    "seed": c.seed,
                }
                for c in cells
            ],
        }
        self.write_text("sweep.json", json.dumps(plan, indent=2, default=str) + "\n")
        indexed = [
            IndexedCell(
                c.folder_name,
                c.method.name,
                c.method.label,
                c.pair.name,
                c.pair.condition.name,
                c.seed,
                c.key,
            )
            for c in cells
        ]
        self.write_text(INDEX, index_text("sweep", indexed))

    def write_text(self, name: str, text: str) -> None:
        self.write_bytes(name, text.encode("utf-8"))

    def write_bytes(self, name: str, data: bytes) -> None:
        """Write ``name`` (or ``SUB/name``) of the sweep folder, relative to its descriptor."""
        if self._fd is None:
            raise RuntimeError("the sweep folder is not open")
        sub, _, base = name.rpartition("/")
        if not sub:
            write_at(self._fd, base, data)
            return
        if not os.path.lexists(self.root / sub):
            os.mkdir(sub, dir_fd=self._fd)
        fd = open_dir(sub, dir_fd=self._fd)
        try:
            write_at(fd, base, data)
        finally:
            os.close(fd)


def _check_plan_version(path: Path) -> None:
    """A sweep folder being resumed holds the plan of a vprbench that this one reads (sweep.json's
    ``schema_version``; a newer one is one line saying to upgrade)."""
    from vprbench.results.result_schema import check_schema_version

    try:
        data = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None
    except (OSError, ValueError, RecursionError):
        return  # check_sweep_output refused a plan it could not read
    if isinstance(data, dict):
        check_schema_version(data, path)


def read_cell(fd: int, folder: Path) -> dict | None:
    """The record of the cell folder open as ``fd``, schema-checked: from its marker, or from the
    ``cell.json`` of a cell written before the record moved into the marker; None when it has
    neither (a damaged one, or one of a newer vprbench, is one line naming the file)."""
    from vprbench.core.result_marker import refuse_newer_marker
    from vprbench.results.result_schema import check_cell_marker, damaged

    path = folder / MARKER
    data = _parse_json(read_at(fd, MARKER, MAX_MARKER_BYTES), path)
    if data is not None and not (isinstance(data, dict) and data.get("written_by") == "vprbench"):
        raise damaged(path, "(the whole file)", data, "the JSON object vprbench writes")
    if data is not None and "cell" in data:
        refuse_newer_marker(data, path)
        return check_cell_marker(data["cell"], path)
    old = _parse_json(read_at(fd, OLD_CELL_MARKER), folder / OLD_CELL_MARKER)
    return None if old is None else check_cell_marker(old, folder / OLD_CELL_MARKER)


def _parse_json(data: bytes | None, path: Path) -> Any:
    """``data`` as JSON (a damaged file is one line naming it); None when there is no file."""
    from vprbench.results.result_schema import damaged

    if data is None:
        return None
    try:
        return json.loads(data)
    except (ValueError, RecursionError):
        raise damaged(path, "(the whole file)", data[:20], "the JSON object vprbench writes") from None


def marker_for(cell: Cell, outcome: dict) -> dict:
    """The record of a cell (under ``cell`` in its marker): what it is, where it ran, how it ended."""
    from vprbench import __version__
    from vprbench.results.schema import SCHEMA_VERSION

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
        trace = outcome.get("traceback")
        if isinstance(trace, str) and len(trace) > TRACEBACK_CHARS:
            trace = "…" + trace[-TRACEBACK_CHARS:]
        marker.update(error=outcome.get("error", "unknown error"), traceback=trace)
    return marker


def iter_planned(
    cells: list[Cell], markers: dict[str, tuple[Path, dict]]
) -> Iterator[tuple[Cell, Path, dict]]:
    """The planned cells that have a marker, in plan order."""
    for cell in cells:
        if cell.key in markers:
            folder, marker = markers[cell.key]
            yield cell, folder, marker
