"""The runs a compare, robustness or sweep folder holds, for ``report`` and ``inspect``.

Every such folder vprbench writes now is ``index.json`` beside ``cells/``
(:mod:`vprbench.results.cell_index`): the index names each cell's folder, method, pair, condition
and seed, and each cell is an ordinary run folder with its own marker. Folders written before the
index existed are read in their own layout, tested on committed fixtures
(``tests/fixtures/schema/``):

- compare: one run folder per method beside ``summary.csv``;
- robustness: ``runs/CONDITION/METHOD/``, or ``runs/CONDITION/METHOD/seed-S/`` with ``--seeds``;
- sweep: the cells listed in ``sweep.json`` (one or two markers per cell).

Each run comes with its origin columns (kind, pair, condition, and a sweep cell's seed and parallel
workers), the same whichever layout it was read from; a sweep's failed cells come apart.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vprbench.core.errors import UserError
from vprbench.results.cell_index import cell_folder, has_index, read_index

#: a robustness.csv larger than this is not one vprbench wrote
MAX_TABLE_BYTES = 16 << 20


@dataclass
class HeldRuns:
    """The runs of one multi-run folder: (run folder, origin columns) each, and failed sweep cells."""

    runs: list[tuple[Path, dict]] = field(default_factory=list)
    failed: list[dict] = field(default_factory=list)


def origin(kind: str, condition: str = "", pair: str | None = None, **more: Any) -> dict:
    """The origin columns of a run in a report (pair None: the run's own dataset label)."""
    return {"kind": kind, "pair": pair, "condition": condition, **more}


def held_runs(folder: Path, kind: str) -> HeldRuns:
    """The runs of the ``kind`` folder ``folder`` (``compare``, ``robustness`` or ``sweep``), read
    through its index, or in the layout written before the index existed (a sweep's plan,
    sweep.json, is checked either way: a damaged one is one line naming it)."""
    plan = _sweep_plan(folder) if kind == "sweep" else None
    if has_index(folder):
        return _indexed(folder, kind)
    if kind == "compare":
        return HeldRuns([(p, origin("compare")) for p in _subfolders(folder) if is_run(p)])
    if kind == "robustness":
        return HeldRuns(_runs_folder(folder))
    return _sweep_cells(folder, [c.get("key") for c in plan or []])


def is_run(folder: Path) -> bool:
    """Whether ``folder`` is a real folder (not a link) holding a finished run's marker."""
    from vprbench.core.result_marker import is_result, read_marker

    return is_result(folder) and (read_marker(folder) or {}).get("kind") == "run"


def _indexed(folder: Path, kind: str) -> HeldRuns:
    index = read_index(folder)
    if index.kind != kind:
        raise UserError(
            f"{str(folder / 'index.json')!r} describes a {index.kind} folder, but the folder is a {kind} "
            "folder; the file was damaged or not written by vprbench: re-run to rebuild the folder"
        )
    if kind == "sweep":
        return _sweep_cells(folder, [c.key for c in index.cells])
    held = HeldRuns()
    for cell in index.cells:
        path = cell_folder(folder, cell)
        if path is None or not is_run(path):
            continue
        if kind == "compare":
            held.runs.append((path, origin("compare")))
        else:
            held.runs.append((path, origin("robustness", cell.condition, cell.pair)))
    return held


def _sweep_cells(folder: Path, keys: list[Any]) -> HeldRuns:
    """The cells of a sweep by key, in plan order: complete ones as runs (an unseeded method's
    without a seed), failed ones apart (a cell's record comes from its marker, or from the
    ``cell.json`` of a cell written before the record moved into the marker)."""
    from vprbench.reports.report import dig
    from vprbench.sweep.store import Store

    held = HeldRuns()
    markers = Store(folder).markers()
    for key in keys:
        if not isinstance(key, str) or key not in markers:
            continue
        run, marker = markers[key]
        seed = marker.get("seed") if type(marker.get("seed")) is int else None
        if marker.get("status") == "ok" and (run / "metrics.json").is_file():
            workers = dig(marker, "parallel", "workers")
            held.runs.append((run, origin("sweep", seed=seed, parallel_workers=workers)))
        else:
            label, pair = dig(marker, "method", "label"), dig(marker, "pair", "name")
            held.failed.append({"method_label": label, "pair": pair, "seed": seed, "error": marker.get("error")})
    return held


def _sweep_plan(folder: Path) -> list[dict]:
    """The cells of a sweep's plan as sweep.json lists them."""
    from vprbench.results.result_schema import read_json_object

    cells = read_json_object(folder / "sweep.json").get("cells")
    if not isinstance(cells, list) or not all(isinstance(c, dict) for c in cells):
        raise UserError(f"{str(folder / 'sweep.json')!r} has no list of cells; rerun the sweep to rebuild it")
    return cells


def _subfolders(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if not p.name.startswith(".") and p.is_dir())


def _condition_names(folder: Path) -> dict[str, str]:
    """Folder name -> condition name, from robustness.csv (the folders are safe names of them)."""
    from vprbench.core.config import safe_name

    path = folder / "robustness.csv"
    try:
        if path.stat().st_size > MAX_TABLE_BYTES:
            return {}
        with open(path, newline="", encoding="utf-8") as fh:
            names = [row.get("condition") for row in csv.DictReader(fh)]
    except (OSError, ValueError, csv.Error):
        return {}
    return {safe_name(n): n for n in dict.fromkeys(names) if isinstance(n, str) and n}


def _runs_folder(folder: Path) -> list[tuple[Path, dict]]:
    """A robustness folder written before index.json: ``runs/CONDITION/METHOD/`` (or
    ``.../METHOD/seed-S/``), conditions in run order; their pair is the one every condition
    resamples (the original condition's dataset label)."""
    from vprbench.reports.report import dig
    from vprbench.results.result_schema import read_json_object

    names = _condition_names(folder)
    order = list(names)
    conditions = _subfolders(folder / "runs") if (folder / "runs").is_dir() else []
    conditions.sort(key=lambda p: (order.index(p.name) if p.name in order else len(order), p.name))
    runs = []
    for cond in conditions:
        for method in _subfolders(cond):
            inner = [method] if is_run(method) else [s for s in _subfolders(method) if is_run(s)]
            runs += [(run, origin("robustness", names.get(cond.name, cond.name))) for run in inner]
    original = [run for run, o in runs if o["condition"] == "original"]
    pair = dig(read_json_object(original[0] / "metrics.json"), "dataset") if original else None
    for _, o in runs:
        o["pair"] = pair if isinstance(pair, str) else None
    return runs
