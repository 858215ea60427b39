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
    """An AUC to 3 decimals (``–`` when unknown)."""
    return "–" if value is None or not math.isfinite(float(value)) else f"{float(value):.3f}"


def auc_label(label: str, auc: float, note: str = "") -> str:
    """A legend entry: ``seqslam  AUC 0.829`` (+ ``  (note)``)."""
    return f"{label}  AUC {fmt_auc(auc)}" + (f"  ({note})" if note else "")


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed), imported only when a figure is drawn."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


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
    """Write ``fig`` as PNG to a path or a binary file object (fixed size: figsize x DPI), then close it."""
    plt = pyplot()
    try:
        fig.savefig(out, format="png", dpi=DPI)
    finally:
        plt.close(fig)
