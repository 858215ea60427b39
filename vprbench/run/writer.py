"""Writing a run folder: the files of the run contract (:mod:`vprbench.core.output` has the rules
for writing them safely), its configuration and metrics records, and its PR figure."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import BinaryIO, Iterable

import numpy as np

from vprbench.core.output import _UNSET, FreeName, atomic_folder, clear_pending, write_file_atomic, write_json
from vprbench.core.output_checks import check_free_space
from vprbench.core.output_consts import SIMILARITY_LIMIT, InputPath
from vprbench.core.result_marker import write_marker
from vprbench.results.provenance import provenance
from vprbench.run.runner import RunResult


def run_config(run: RunResult) -> dict:
    from vprbench.results.run_record import absolute_paths, damaged_record, traverse_record
    from vprbench.results.schema import SCHEMA_VERSION

    return {
        "schema_version": SCHEMA_VERSION,
        "method": {
            "name": run.method.name,
            "label": run.method.label,
            "config": run.method.config,
            **run.method.record(),
        },
        "dataset": run.pair.config
        | {"label": run.pair.label, "n_reference": len(run.pair.reference), "n_query": len(run.pair.query)}
        | {"absolute_paths": absolute_paths(run.pair.config)}
        | damaged_record(run.pair),
        **run.settings,
        "traverses": traverse_record(run.pair),
        "provenance": provenance() | ({"load_average": run.load} if run.load else {}),
    }


def run_metrics(run: RunResult, similarity_note: str | None, export_notes: Iterable[str] = ()) -> dict:
    from vprbench.results.schema import SCHEMA_VERSION

    data = {
        "schema_version": SCHEMA_VERSION,
        "method": run.method.label,
        "dataset": run.pair.label,
        **run.metrics,
        "timing": run.timing,
        "model": run.model,
    }
    if similarity_note:
        data["similarity_note"] = similarity_note
    if export_notes:
        data["export_notes"] = list(export_notes)
    return data


#: figures of a run folder that ``write_run(figure=False)`` leaves to :func:`add_run_figure`
RUN_FIGURES = ("pr_curve.png",)


def write_run_files(run: RunResult, folder: Path, figure: bool = True, marker: bool = True) -> None:
    """Write every file of the run contract into ``folder`` (which must exist), the marker last;
    without ``figure``, all but ``pr_curve.png`` (:func:`add_run_figure` draws it later); without
    ``marker``, all but the marker (:func:`atomic_folder` writes it when ``folder`` is its own)."""
    from vprbench.groundtruth.truth_file import NAME as TRUTH_NAME
    from vprbench.groundtruth.truth_file import write_truth
    from vprbench.results.exports import descriptor_bytes, write_exports

    res = run.result
    n_entries = len(run.pair.query) * len(run.pair.reference)
    if run.descriptors is not None:  # known only now: checked before anything is written
        check_free_space(folder / "descriptors", descriptor_bytes(run) + (1 << 20), "the run folder")
    note = None
    if res.scores is None and run.settings.get("scores") == "streamed":
        note = (
            "similarity.npy not written and auc_pr_multi absent (it needs every score): S was streamed "
            "in blocks and only each query's top-K kept"
        )
    elif res.scores is None:
        note = "similarity.npy not written: the method does not keep its full score matrix"
    elif n_entries > SIMILARITY_LIMIT:
        note = f"similarity.npy not written: {n_entries} entries exceed the limit of {SIMILARITY_LIMIT}"
    else:
        np.save(folder / "similarity.npy", res.scores.astype(np.float32, copy=False))
        np.save(folder / "unmatched.npy", res.best < 0)  # their rows of S are -inf
    write_truth(run.pair.ground_truth, folder / TRUTH_NAME)
    export_notes = write_exports(run, folder)
    write_json(folder / "config.json", run_config(run))
    write_json(folder / "metrics.json", run_metrics(run, note, export_notes))
    with open(folder / "matches.csv", "w") as fh:
        fh.write("query_index,ref_index,score,correct\n")
        for q, (b, s, c) in enumerate(zip(res.best, res.confidence, run.correct)):
            fh.write(f"{q},{int(b)},{_num(s)},{int(bool(c))}\n")
    curves = [("pr_curve.csv", run.curve)]
    if run.multi_curve is not None:
        curves.append(("pr_curve_multi.csv", run.multi_curve))
    for name, c in curves:
        with open(folder / name, "w") as fh:
            fh.write("threshold,precision,recall\n")
            for t, p, r in zip(c.threshold, c.precision, c.recall):
                fh.write(f"{_num(t)},{_num(p)},{_num(r)}\n")
    if figure:
        draw_run_figure(run, folder / "pr_curve.png")
    if marker:
        write_marker(folder, "run", () if figure else RUN_FIGURES)


def draw_run_figure(run: RunResult, target: str | os.PathLike | BinaryIO) -> None:
    """The run's ``pr_curve.png`` (to a path or a binary file object)."""
    from vprbench.core.formatting import fmt_metric
    from vprbench.plots import plot_pr_curves

    plot_pr_curves(
        {run.method.label: run.curve},
        target,
        title=f"{run.pair.label}  (auc_pr {fmt_metric(run.metrics['auc_pr'])})",
    )


def add_run_figure(run: RunResult, folder: str | os.PathLike) -> Path:
    """Draw ``pr_curve.png`` into the finished run folder written by ``write_run(figure=False)``.

    The figure is the one file a run adds after its marker: it is drawn from the result already
    on disk and written atomically, so a run folder is never half-written, and its results are
    safe (and reported) before matplotlib is imported. Until it is written the marker lists it as
    ``pending``; then the marker is rewritten without it (same id), the folder's last file again.
    An interrupted drawing leaves a finished run whose marker says its picture is pending."""
    path = write_file_atomic(
        Path(folder) / "pr_curve.png", lambda fh: draw_run_figure(run, fh), what="figure", into_result=True
    )
    clear_pending(folder, "pr_curve.png")
    return path


def _num(value: float) -> str:
    v = float(value)
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


def write_run(
    run: RunResult,
    path: Path,
    force: bool = False,
    inputs: Iterable[InputPath] = (),
    seen: str | None = _UNSET,
    free: FreeName | None = None,
    figure: bool = True,
    checked: bool = False,
) -> Path:
    """Write a run folder atomically (see :func:`atomic_folder`, which writes its one marker) and
    return where it went; without ``figure``, all but the PR figure, which :func:`add_run_figure`
    draws once the result is safe. ``checked``: the caller checked ``path`` (``check_output``)."""
    pending = () if figure else RUN_FIGURES
    with atomic_folder(path, force, "run", inputs, seen, pending, free=free, checked=checked) as tmp:
        write_run_files(run, tmp, figure, marker=False)
    return free.path if free is not None else Path(path)
