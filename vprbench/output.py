"""The run-output contract: config.json, metrics.json, matches.csv, similarity.npy, pr_curve.csv/png.

Folders are built under a temporary name beside the target and renamed into place at the end, so
an interrupted run never leaves a half-written result that looks complete, and an existing result
is replaced only when the user says ``--force``.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .errors import UserError
from .provenance import provenance
from .runner import RunResult

#: above this many entries S is not written (a note in metrics.json says so)
SIMILARITY_LIMIT = 25_000_000
RUN_FILES = ("config.json", "metrics.json", "matches.csv", "similarity.npy", "pr_curve.csv", "pr_curve.png")


def check_output(path: Path, force: bool) -> None:
    """Refuse to write over an existing, non-empty folder unless ``force``."""
    if path.exists() and not path.is_dir():
        raise UserError(f"output {str(path)!r} is a file; give a folder path for the results")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise UserError(
            f"output folder {str(path)!r} already holds results; choose another --output or pass --force"
        )


@contextmanager
def atomic_folder(path: Path, force: bool) -> Iterator[Path]:
    """Yield a temporary folder that becomes ``path`` only if the block finishes."""
    path = Path(path)
    check_output(path, force)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-", dir=path.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if path.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old-", dir=path.parent))
        os.replace(path, old / "previous")
    os.replace(tmp, path)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(_json_safe(data), indent=2, sort_keys=False) + "\n")


def run_config(run: RunResult) -> dict:
    return {
        "method": {"name": run.method.name, "label": run.method.label, "config": run.method.config},
        "dataset": run.pair.config | {"label": run.pair.label, "n_reference": len(run.pair.reference),
                                      "n_query": len(run.pair.query)},
        **run.settings,
        "provenance": provenance(),
    }


def run_metrics(run: RunResult, similarity_note: str | None) -> dict:
    data = {"method": run.method.label, "dataset": run.pair.label, **run.metrics,
            "timing": run.timing, "model": run.model}
    if similarity_note:
        data["similarity_note"] = similarity_note
    return data


def write_run_files(run: RunResult, folder: Path) -> None:
    """Write every file of the run contract into ``folder`` (which must exist)."""
    from .plots import plot_pr_curves

    res = run.result
    n_entries = len(run.pair.query) * len(run.pair.reference)
    note = None
    if res.scores is None:
        note = "similarity.npy not written: the method does not keep its full score matrix"
    elif n_entries > SIMILARITY_LIMIT:
        note = f"similarity.npy not written: {n_entries} entries exceed the limit of {SIMILARITY_LIMIT}"
    else:
        np.save(folder / "similarity.npy", res.scores.astype(np.float32, copy=False))
    write_json(folder / "config.json", run_config(run))
    write_json(folder / "metrics.json", run_metrics(run, note))
    with open(folder / "matches.csv", "w") as fh:
        fh.write("query_index,ref_index,score,correct\n")
        for q, (b, s, c) in enumerate(zip(res.best, res.confidence, run.correct)):
            fh.write(f"{q},{int(b)},{_num(s)},{int(bool(c))}\n")
    with open(folder / "pr_curve.csv", "w") as fh:
        fh.write("threshold,precision,recall\n")
        c = run.curve
        for t, p, r in zip(c.threshold, c.precision, c.recall):
            fh.write(f"{_num(t)},{_num(p)},{_num(r)}\n")
    plot_pr_curves({run.method.label: run.curve}, folder / "pr_curve.png",
                   title=f"{run.pair.label}  (auc_pr {run.metrics['auc_pr']:.3f})")


def _num(value: float) -> str:
    v = float(value)
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


def write_run(run: RunResult, path: Path, force: bool = False) -> Path:
    """Write a run folder atomically."""
    with atomic_folder(path, force) as tmp:
        write_run_files(run, tmp)
    return Path(path)
