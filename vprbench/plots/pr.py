"""Precision-recall curves: every method in one panel, then one small panel per method."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, BinaryIO

import numpy as np

from ..evaluate import PRCurve, auc_pr
from .style import DPI, auc_label, caption, looks, pyplot, save, short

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


def _frame(ax: Any, small: bool = False) -> None:
    # a little room around [0, 1] so that a curve along R = 0 or P = 1 is not hidden by the axes' frame
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.03, 1.05)
    ax.grid(alpha=0.3, linewidth=0.6)
    ax.tick_params(labelsize=6 if small else 8)


def draw_pr(curves: dict[str, PRCurve] | list[PRLine], title: str = "", note: str = "") -> Any:
    """The PR figure (not saved): one panel with every curve, and with two or more methods one small
    panel per method. ``note`` is added to the caption."""
    plt = pyplot()
    lines = as_lines(curves)
    look = looks([ln.label for ln in lines])
    order = legend_order(lines)
    n = len(lines)
    if n <= 1:
        fig = plt.figure(figsize=(5.6, 4.4), dpi=DPI)
        main = fig.add_axes((0.12, 0.2, 0.84, 0.7))
    else:
        ncols = min(n, 4)
        nrows = math.ceil(n / ncols)
        height = 4.6 + 2.0 * nrows + 0.5
        fig = plt.figure(figsize=(10.0, height), dpi=DPI)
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
    _frame(main)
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
            _frame(ax, small=True)
            ax.set_title(auc_label(short(ln.label, 30), ln.auc), fontsize=7.5, color=lk.colour)
            if k % ncols:
                ax.tick_params(labelleft=False)
            if k < n - ncols:
                ax.tick_params(labelbottom=False)
    caption(fig, PR_CAPTION + (PR_CAPTION_MANY if n > 1 else "") + (" " + note if note else ""))
    return fig


def legend_labels(fig: Any) -> list[str]:
    """The legend entries of a figure drawn by :func:`draw_pr`."""
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]


def plot_pr_curves(
    curves: dict[str, PRCurve] | list[PRLine],
    path: str | os.PathLike | BinaryIO,
    title: str = "",
    note: str = "",
) -> list[str]:
    """Write the PR figure of :func:`draw_pr` as PNG; returns its legend entries."""
    fig = draw_pr(curves, title, note)
    labels = legend_labels(fig)
    save(fig, path)
    return labels


def read_pr_csv(path: str | os.PathLike) -> PRCurve:
    """A run folder's ``pr_curve.csv`` (``threshold,precision,recall``) as a :class:`PRCurve`."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=np.float64)
    return PRCurve(threshold=data[:, 0], precision=data[:, 1], recall=data[:, 2])
