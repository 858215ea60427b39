"""A sweep's figures, per pair: PR curves, AUC bars and AUC against model size, from its cell folders."""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from vprbench.core.config import safe_name
from vprbench.plots.bars import AucBar, plot_auc_bars
from vprbench.plots.captions import sweep_captions
from vprbench.plots.pr import PRLine, plot_pr_curves, read_pr_csv
from vprbench.plots.size import SizePoint, plot_auc_vs_size
from vprbench.results.evaluate import PRCurve

FIGURES = "figures"
SEEDS_NOTE = (
    "Legend: each method's mean auc_pr over its seeds (the statistic of the bars and the tables); "
    "bold: the seed whose auc_pr is the median, thin: the other seeds."
)


@dataclass
class CellResult:
    """What the figures need of one complete cell."""

    seed: int | None
    auc: float
    curve: PRCurve
    params: float | None
    layers: float | None


def read_cell(folder: Path, seed: int | None) -> CellResult:
    """A complete cell's auc_pr and model size (metrics.json) and PR curve (pr_curve.csv)."""
    metrics = json.loads((folder / "metrics.json").read_text())
    model = metrics.get("model") or {}
    auc = metrics.get("auc_pr")
    return CellResult(
        seed,
        math.nan if auc is None else float(auc),
        read_pr_csv(folder / "pr_curve.csv"),
        model.get("params"),
        model.get("layers"),
    )


def median_index(results: list[CellResult]) -> int:
    """The cell whose auc_pr is the median (the lower middle one for an even count; ties: first seed)."""
    order = sorted(range(len(results)), key=lambda i: (results[i].auc, i))
    return order[(len(order) - 1) // 2]


def pair_series(methods: dict[str, list[CellResult]]) -> tuple[list[PRLine], list[AucBar], list[SizePoint]]:
    """One pair's PR lines (bold: the median seed, thin: the others), AUC bars (mean, sd with n - 1,
    each seed) and size points, a method each. One statistic in all three figures and the tables:
    the mean auc_pr over seeds (the PR legend too, which orders the methods by it)."""
    lines, bars, points = [], [], []
    for label, results in methods.items():
        aucs = [r.auc for r in results]
        mid = median_index(results)
        others = tuple(r.curve for i, r in enumerate(results) if i != mid)
        sd = float(np.std(aucs, ddof=1)) if len(aucs) > 1 else math.nan
        mean = float(np.mean(aucs))
        note = f"mean of {len(results)} seeds; bold: seed {results[mid].seed}" if len(results) > 1 else ""
        lines.append(PRLine(label, results[mid].curve, mean, others, note))
        bars.append(AucBar(label, mean, sd, aucs if len(aucs) > 1 else []))
        points.append(SizePoint(label, mean, results[mid].params, results[mid].layers, sd))
    return lines, bars, points


def pair_figures(
    pair: str, methods: dict[str, list[CellResult]], full_axes: bool = False
) -> dict[str, Callable[[Any], Any]]:
    """The three figures of one pair: kind -> a function that draws it into a file object."""
    lines, bars, points = pair_series(methods)
    seeds = any(len(r) > 1 for r in methods.values())
    note = SEEDS_NOTE if seeds else ""
    return {
        "pr": lambda fh: plot_pr_curves(lines, fh, pair, note, full_axes),
        "auc": lambda fh: plot_auc_bars(bars, fh, pair, full_axes),
        "size": lambda fh: plot_auc_vs_size(points, fh, pair, over_seeds=seeds, full_axes=full_axes),
    }


def file_stems(pairs: list[str]) -> dict[str, str]:
    """A distinct file-name stem per pair name (``safe_name``, then ``-2``, ``-3`` ... on a clash)."""
    out: dict[str, str] = {}
    taken: set[str] = set()
    for pair in pairs:
        stem, k = safe_name(pair), 1
        while (stem if k == 1 else f"{stem}-{k}") in taken:
            k += 1
        out[pair] = stem if k == 1 else f"{stem}-{k}"
        taken.add(out[pair])
    return out


def sweep_figures(
    done: list[tuple[Any, Path, dict]], write: Callable[[str, bytes], None], full_axes: bool = False
) -> list[str]:
    """Draw ``figures/pr_<pair>.png``, ``auc_<pair>.png`` and ``size_<pair>.png`` for every pair of the
    complete cells ``done`` ((cell, folder, marker) in plan order) through ``write(name, png_bytes)``;
    returns the report.md section that shows them (nothing when no cell is complete)."""
    by_pair: dict[str, dict[str, list[CellResult]]] = {}
    for cell, folder, _ in done:
        methods = by_pair.setdefault(cell.pair.name, {})
        methods.setdefault(cell.method.label, []).append(read_cell(Path(folder), cell.seed))
    if not by_pair:
        return []
    stems = file_stems(list(by_pair))
    shown = []
    for pair, methods in by_pair.items():
        files = {}
        for kind, draw in pair_figures(pair, methods, full_axes).items():
            buf = io.BytesIO()
            draw(buf)
            name = f"{kind}_{stems[pair]}.png"
            write(name, buf.getvalue())
            files[kind] = f"{FIGURES}/{name}"
        shown.append((pair, files))
    seeds = any(len(r) > 1 for m in by_pair.values() for r in m.values())
    return sweep_captions(shown, seeds, full_axes)
