"""What every vprbench figure shares: one look per method, AUC labels, figure set-up and saving."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, BinaryIO

DPI = 100
#: colour, line style and marker cycles of coprime lengths: no two of the first 70 methods look alike
COLOURS = (
    "#1f77b4",
    "#d62728",
    "#2ca02c",
    "#ff7f0e",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#17becf",
    "#7f7f7f",
    "#bcbd22",
)
LINESTYLES = ("-", "--", "-.", (0, (1, 1.2)), (0, (5, 1.5, 1, 1.5, 1, 1.5)), (0, (3, 1)), (0, (7, 2)))
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*", "h")


@dataclass(frozen=True)
class Look:
    """How one method is drawn in every figure of a report."""

    colour: str
    linestyle: Any
    marker: str


def looks(labels: list[str]) -> dict[str, Look]:
    """A distinct look per label, fixed by its position in ``labels`` (the method order)."""
    out = {}
    for i, label in enumerate(dict.fromkeys(labels)):
        out[label] = Look(
            COLOURS[i % len(COLOURS)], LINESTYLES[i % len(LINESTYLES)], MARKERS[i % len(MARKERS)]
        )
    return out


def fmt_auc(value: float) -> str:
    """An AUC as every table writes it (:func:`vprbench.core.formatting.fmt_metric`; ``–`` when unknown)."""
    from vprbench.core.formatting import fmt_metric

    return "–" if value is None or not math.isfinite(float(value)) else fmt_metric(value)


def auc_label(label: str, auc: float, note: str = "") -> str:
    """A legend entry: ``seqslam  AUC 0.829`` (+ ``  (note)``)."""
    return f"{label}  AUC {fmt_auc(auc)}" + (f"  ({note})" if note else "")


def new_figure(figsize: tuple[float, float], dpi: float = DPI) -> Any:
    """An empty figure on matplotlib's Agg canvas (its object API: no pyplot, no display, no global
    state); matplotlib is imported here, when a figure is drawn, never before."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _nice_up(value: float) -> float:
    step = 0.05 if value <= 0.3 else 0.1
    return min(1.0, max(step, math.ceil(value / step - 1e-9) * step))


def data_span(values: Any, full: bool = False, floor: bool = False) -> tuple[float, float]:
    """The part of [0, 1] that a score axis shows: the whole of it with ``full`` (or without data),
    else from 0 (``floor``: from the lowest value, rounded down to 0.1) up to the highest value
    rounded up (to 0.05 below 0.3, to 0.1 above), at least 0.1 wide."""
    import numpy as np

    data = np.asarray(values, dtype=np.float64).ravel()
    data = np.clip(data[np.isfinite(data)], 0.0, 1.0)
    if full or not data.size:
        return 0.0, 1.0
    hi = _nice_up(float(data.max()))
    lo = math.floor(float(data.min()) * 10 + 1e-9) / 10 if floor else 0.0
    if hi - lo < 0.1:
        lo = max(0.0, hi - 0.1)
        hi = max(hi, lo + 0.1)
    return lo, hi


def span_note(name: str, span: tuple[float, float]) -> str:
    """A caption's words for a fitted axis (nothing for the full 0-1 frame)."""
    if span == (0.0, 1.0):
        return ""
    return f"{name} axis fitted to the data ({span[0]:.2f}–{span[1]:.2f}; --full-axes draws 0–1)."


def short(label: str, width: int = 34) -> str:
    """``label`` cut to ``width`` characters (for panel titles and point labels)."""
    return label if len(label) <= width else label[: width - 1] + "…"


def caption(fig: Any, text: str) -> None:
    """A small grey caption at the bottom left of ``fig``."""
    import textwrap

    if text:
        wrapped = textwrap.fill(
            text, width=int(fig.get_figwidth() * 19)
        )  # about 19 characters an inch at 7 pt
        fig.text(0.01, 0.008, wrapped, fontsize=7, color="#555555", ha="left", va="bottom")


def save(fig: Any, out: str | os.PathLike | BinaryIO) -> None:
    """Write ``fig`` as PNG to a path or a binary file object (fixed size: figsize x DPI)."""
    fig.savefig(out, format="png", dpi=DPI)
