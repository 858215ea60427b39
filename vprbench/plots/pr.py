"""Precision-recall curves: every method in one panel, then one small panel per method."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, BinaryIO

import numpy as np

from vprbench.plots.style import auc_label, caption, data_span, looks, new_figure, save, short, span_note
from vprbench.results.evaluate import PRCurve, auc_pr

#: markers sit every MARK_STEP of the panel diagonal along a line, each method starting a bit later
MARK_STEP = 0.14
PR_CAPTION = "Lines join the PR points straight (the trapezoid that auc_pr measures); nothing is shifted."
PR_CAPTION_MANY = (
    " Markers are staggered along each line so that curves which coincide (e.g. along P = 1) stay visible. "
    "Small panels: each method alone (colour; the dot: where it ends) over all the others (grey)."
)


@dataclass
class PRLine:
    """One method's curve (drawn bold), its auc_pr, and optional thin curves (e.g. its other seeds)."""

    label: str
    curve: PRCurve
    auc: float
    others: tuple[PRCurve, ...] = ()
    note: str = ""


def as_lines(curves: dict[str, PRCurve] | list[PRLine]) -> list[PRLine]:
    """A ``{label: curve}`` mapping as :class:`PRLine` (auc_pr computed from each curve)."""
    if isinstance(curves, dict):
        return [PRLine(label, c, auc_pr(c)) for label, c in curves.items()]
    return list(curves)


def legend_order(lines: list[PRLine]) -> list[PRLine]:
    """Highest auc_pr first; ties keep the method order."""
    return sorted(lines, key=lambda ln: -ln.auc if math.isfinite(ln.auc) else math.inf)


def spans(lines: list[PRLine], full: bool = False) -> tuple[tuple[float, float], tuple[float, float]]:
    """The recall and precision ranges the panels show: fitted to every curve drawn (bold and thin),
    or the full 0-1 frame with ``full``."""
    curves = [c for ln in lines for c in (ln.curve, *ln.others)]
    recall = np.concatenate([np.asarray(c.recall, float) for c in curves]) if curves else []
    precision = np.concatenate([np.asarray(c.precision, float) for c in curves]) if curves else []
    return data_span(recall, full), data_span(precision, full, floor=True)


def _frame(ax: Any, x: tuple[float, float], y: tuple[float, float], small: bool = False) -> None:
    # a little room around the ranges so that a curve along R = 0 or P = 1 is not hidden by the frame
    ax.set_xlim(x[0] - 0.02 * (x[1] - x[0]), x[1] + 0.02 * (x[1] - x[0]))
    ax.set_ylim(y[0] - 0.03 * (y[1] - y[0]), y[1] + 0.05 * (y[1] - y[0]))
    ax.grid(alpha=0.3, linewidth=0.6)
    ax.tick_params(labelsize=6 if small else 8)


def draw_pr(
    curves: dict[str, PRCurve] | list[PRLine], title: str = "", note: str = "", full_axes: bool = False
) -> Any:
    """The PR figure (not saved): one panel with every curve, and with two or more methods one small
    panel per method, all on the same ranges (fitted to the data unless ``full_axes``). ``note`` is
    added to the caption."""
    lines = as_lines(curves)
    x, y = spans(lines, full_axes)
    look = looks([ln.label for ln in lines])
    order = legend_order(lines)
    n = len(lines)
    if n <= 1:
        fig = new_figure((5.6, 4.4))
        main = fig.add_axes((0.12, 0.2, 0.84, 0.7))
    else:
        ncols = min(n, 4)
        nrows = math.ceil(n / ncols)
        height = 4.6 + 2.0 * nrows + 0.5
        fig = new_figure((10.0, height))
        gs = fig.add_gridspec(
            nrows,
            ncols,
            left=0.07,
            right=0.98,
            top=(2.0 * nrows + 0.25) / height,
            bottom=0.95 / height,
            hspace=0.5,
            wspace=0.12,
        )
        # the legend beside the main panel takes what its longest entry needs (about 0.06 in a character)
        longest = max(len(auc_label(ln.label, ln.auc, ln.note)) for ln in lines)
        legend_w = min(0.06 * longest + 0.6, 5.0) / 10.0
        main = fig.add_axes((0.07, (2.0 * nrows + 1.1) / height, 0.93 - legend_w - 0.03, 3.4 / height))
    for i, ln in enumerate(order):  # highest AUC first, so shorter runs along P = 1 are drawn on top
        lk = look[ln.label]
        for other in ln.others:
            main.plot(other.recall, other.precision, color=lk.colour, linewidth=0.7, alpha=0.35)
        main.plot(
            ln.curve.recall,
            ln.curve.precision,
            color=lk.colour,
            linestyle=lk.linestyle,
            linewidth=1.6,
            marker=lk.marker if n > 1 else None,
            markersize=5,
            markerfacecolor="white",
            markeredgewidth=1.2,
            markevery=(0.01 + MARK_STEP * (i % n) / n, MARK_STEP),
            label=auc_label(ln.label, ln.auc, ln.note),
        )
    _frame(main, x, y)
    main.set_xlabel("recall (share of all queries)", fontsize=9)
    main.set_ylabel("precision", fontsize=9)
    if title:
        main.set_title(title, fontsize=10)
    if n <= 1:
        main.legend(fontsize=8, loc="lower left")
    else:
        main.legend(
            fontsize=8, loc="upper left", bbox_to_anchor=(1.015, 1.0), borderaxespad=0, framealpha=0.9
        )
        for k, ln in enumerate(lines):
            ax = fig.add_subplot(gs[k // ncols, k % ncols])
            for other_ln in lines:
                if other_ln is not ln:
                    ax.plot(other_ln.curve.recall, other_ln.curve.precision, color="#c8c8c8", linewidth=0.8)
            lk = look[ln.label]
            for other in ln.others:
                ax.plot(other.recall, other.precision, color=lk.colour, linewidth=0.7, alpha=0.45)
            ax.plot(ln.curve.recall, ln.curve.precision, color=lk.colour, linewidth=1.6)
            # where the curve ends (all queries accepted): findable even for a curve squeezed against R = 0
            ax.plot(ln.curve.recall[-1:], ln.curve.precision[-1:], "o", color=lk.colour, markersize=4)
            _frame(ax, x, y, small=True)
            ax.set_title(auc_label(short(ln.label, 30), ln.auc), fontsize=7.5, color=lk.colour)
            if k % ncols:
                ax.tick_params(labelleft=False)
            if k < n - ncols:
                ax.tick_params(labelbottom=False)
    fitted = " ".join(t for t in (span_note("Recall", x), span_note("Precision", y)) if t)
    parts = [PR_CAPTION + (PR_CAPTION_MANY if n > 1 else ""), note, fitted]
    caption(fig, " ".join(p for p in parts if p))
    return fig


def legend_labels(fig: Any) -> list[str]:
    """The legend entries of a figure drawn by :func:`draw_pr`."""
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]


def plot_pr_curves(
    curves: dict[str, PRCurve] | list[PRLine],
    path: str | os.PathLike | BinaryIO,
    title: str = "",
    note: str = "",
    full_axes: bool = False,
) -> list[str]:
    """Write the PR figure of :func:`draw_pr` as PNG; returns its legend entries."""
    fig = draw_pr(curves, title, note, full_axes)
    labels = legend_labels(fig)
    save(fig, path)
    return labels


def read_pr_csv(path: str | os.PathLike) -> PRCurve:
    """A run folder's ``pr_curve.csv`` (``threshold,precision,recall``) as a :class:`PRCurve`."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=np.float64)
    return PRCurve(threshold=data[:, 0], precision=data[:, 1], recall=data[:, 2])
