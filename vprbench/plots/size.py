"""AUC against model size (the FlyNet paper's Fig. 2 / Fig. 13): parameters on a log axis, auc_pr up,
circle area proportional to the number of layers."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, BinaryIO

from vprbench.plots.style import caption, data_span, fmt_auc, looks, new_figure, save, short, span_note

SIZE_CAPTION = (
    "x: learned parameters (log scale); methods with none (0 or not reported) sit in the left panel. "
    "y: auc_pr{over}. Circle area ∝ number of layers; diamonds: no layers (algorithmic matching, "
    "e.g. SeqSLAM){sd}."
)


@dataclass
class SizePoint:
    """One method: its auc_pr (or mean over seeds, with ``sd``) and its model size from metrics.json."""

    label: str
    auc: float
    params: float | None = None
    layers: float | None = None
    sd: float = math.nan


def _positive(value: float | None) -> bool:
    return value is not None and math.isfinite(float(value)) and float(value) > 0


def _area_unit(points: list[SizePoint]) -> float:
    most = max((float(p.layers) for p in points if _positive(p.layers)), default=1.0)
    return min(45.0, 1100.0 / most)  # points² per layer: the largest circle about 1100 pt²


def _scatter(ax: Any, xs: list[float], points: list[SizePoint], look: dict, unit: float) -> None:
    for x, p in zip(xs, points):
        colour = look[p.label].colour
        if math.isfinite(p.sd):
            ax.errorbar(
                [x], [p.auc], yerr=[p.sd], fmt="none", ecolor=colour, elinewidth=1, capsize=3, zorder=2
            )
        if _positive(p.layers):
            ax.scatter(
                [x],
                [p.auc],
                s=unit * float(p.layers),
                color=colour,
                alpha=0.55,
                edgecolor="black",
                linewidth=0.7,
                zorder=3,
            )
        else:
            ax.scatter(
                [x], [p.auc], s=42, marker="D", color=colour, edgecolor="black", linewidth=0.7, zorder=3
            )


def _radius_pt(p: SizePoint, unit: float) -> float:
    return math.sqrt(unit * float(p.layers) if _positive(p.layers) else 42.0) / 2


def _place_labels(fig: Any, items: list[tuple[Any, float, float, str, str, float]]) -> None:
    """Label each point (axes, x, y, text, colour, marker radius in pt) to its right, moving a label up
    or down (with a leader line) until it covers no other label or marker and stays inside its panel."""
    from matplotlib.transforms import Bbox

    renderer = fig.canvas.get_renderer()
    px = fig.dpi / 72.0
    obstacles = []
    for ax, x, y, _, _, r in items:
        cx, cy = ax.transData.transform((x, y))
        obstacles.append(Bbox.from_extents(cx - r * px, cy - r * px, cx + r * px, cy + r * px))
    placed = []
    for ax, x, y, text, colour, r in sorted(items, key=lambda item: -item[2]):
        t = ax.annotate(
            text,
            (x, y),
            xytext=(r + 4, 0),
            textcoords="offset points",
            fontsize=7,
            va="center",
            color=colour,
            annotation_clip=False,
        )
        box = t.get_window_extent(renderer)
        frame = ax.get_window_extent(renderer)
        shift = 0.0
        for step in range(0, 160):
            shift = (step + 1) // 2 * 3.0 * (1 if step % 2 else -1)  # 0, +3, -3, +6, -6 ... pixels
            moved = box.translated(0, shift)
            inside = moved.y0 >= frame.y0 and moved.y1 <= frame.y1
            if inside and not any(moved.overlaps(o) for o in placed + obstacles):
                break
        t.set_position((r + 4, shift / px))
        placed.append(box.translated(0, shift))
        if shift:  # a leader line from the moved label back to its point
            ax.annotate(
                "",
                (x, y),
                xytext=(r + 3, shift / px),
                textcoords="offset points",
                annotation_clip=False,
                arrowprops={"arrowstyle": "-", "lw": 0.5, "color": "#999999", "shrinkA": 0, "shrinkB": r},
            )


def draw_auc_vs_size(
    points: list[SizePoint], title: str = "", over_seeds: bool = False, full_axes: bool = False
) -> Any:
    """The figure (not saved): a left panel for methods without learned parameters, a log-x panel for
    the others, sharing the AUC axis (fitted to the data unless ``full_axes``)."""
    sd = [p.sd if math.isfinite(p.sd) else 0.0 for p in points]
    span = data_span([v for p, s in zip(points, sd) for v in (p.auc - s, p.auc + s)], full_axes, floor=True)
    look = looks([p.label for p in points])
    none = [p for p in points if not _positive(p.params)]
    some = [p for p in points if _positive(p.params)]
    unit = _area_unit(points)
    fig = new_figure((8.4, 5.2))
    left_w = (max(1.3, 0.3 * len(none) + 0.8) if none else 0.0) / 8.4
    longest = max((len(f"{short(p.label, 22)}  AUC {fmt_auc(p.auc)}") for p in points), default=10)
    key_w = 0.055 * longest + 0.5  # inches the key beside the panels needs (7 pt text)
    x0, top, bottom, right = 0.08, 0.9, 0.24, 1 - key_w / 8.4
    axes = []
    if none:
        ax0 = fig.add_axes((x0, bottom, left_w if some else right - x0, top - bottom))
        axes.append(ax0)
    if some:
        start = x0 + left_w + (0.02 if none else 0.0)
        ax1 = fig.add_axes((start, bottom, right - start, top - bottom), sharey=axes[0] if axes else None)
        axes.append(ax1)
    items = []
    if none:
        xs = list(range(len(none)))
        _scatter(ax0, xs, none, look, unit)
        ax0.set_xlim(-0.6, len(none) - 0.4 + (1.0 if not some else 0.8))
        ax0.set_xticks([])
        ax0.set_xlabel("no learned\nparameters", fontsize=8)
        items += [
            (ax0, x, p.auc, short(p.label, 26), look[p.label].colour, _radius_pt(p, unit))
            for x, p in zip(xs, none)
        ]
    if some:
        xs = [float(p.params) for p in some]
        _scatter(ax1, xs, some, look, unit)
        ax1.set_xscale("log")
        lo, hi = math.log10(min(xs)), math.log10(max(xs))
        ax1.set_xlim(10 ** (math.floor(lo) - 0.3), 10 ** (math.ceil(hi) + 0.6 if hi - lo < 2 else hi + 0.8))
        ax1.set_xlabel("learned parameters (log scale)", fontsize=9)
        ax1.grid(alpha=0.3, which="major")
        items += [
            (ax1, x, p.auc, short(p.label, 26), look[p.label].colour, _radius_pt(p, unit))
            for x, p in zip(xs, some)
        ]
        if none:
            ax1.tick_params(labelleft=False)
    height = span[1] - span[0]
    for ax in axes:
        ax.set_ylim(span[0] - 0.04 * height, span[1] + 0.1 * height)
        ax.grid(alpha=0.3, axis="y")
        ax.tick_params(labelsize=8)
    axes[0].set_ylabel("auc_pr" + (" (mean over seeds)" if over_seeds else ""), fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10, x=(x0 + right) / 2, y=0.97)
    _legend(fig, axes[-1], points, unit, right + 0.015)
    _place_labels(fig, items)
    text = SIZE_CAPTION.format(
        over=" (mean over seeds)" if over_seeds else "",
        sd="; error bars ± 1 sd over seeds" if any(math.isfinite(p.sd) for p in points) else "",
    )
    caption(fig, " ".join(t for t in (text, span_note("The auc_pr", span)) if t))
    return fig


def _legend(fig: Any, ax: Any, points: list[SizePoint], unit: float, x: float) -> None:
    """The size key beside the panels: a few layer counts, the diamond, and each method's AUC."""
    from matplotlib.lines import Line2D

    counts = sorted({int(float(p.layers)) for p in points if _positive(p.layers)})
    keys = counts if len(counts) <= 4 else [counts[0], counts[len(counts) // 2], counts[-1]]
    handles = [
        ax.scatter(
            [], [], s=unit * k, color="#bbbbbb", edgecolor="black", linewidth=0.7, label=f"{k} layer(s)"
        )
        for k in keys
    ]
    if any(not _positive(p.layers) for p in points):
        handles.append(
            Line2D(
                [],
                [],
                marker="D",
                linestyle="none",
                color="#bbbbbb",
                markeredgecolor="black",
                markersize=6,
                label="no layers",
            )
        )
    look = looks([p.label for p in points])
    for p in points:
        handles.append(
            Line2D(
                [],
                [],
                marker="o",
                linestyle="none",
                color=look[p.label].colour,
                markersize=5,
                label=f"{short(p.label, 22)}  AUC {fmt_auc(p.auc)}",
            )
        )
    fig.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(x, 0.9),
        fontsize=7,
        frameon=False,
        labelspacing=1.1,
        borderaxespad=0,
        handletextpad=0.8,
    )


def plot_auc_vs_size(
    points: list[SizePoint],
    path: str | os.PathLike | BinaryIO,
    title: str = "",
    over_seeds: bool = False,
    full_axes: bool = False,
) -> None:
    """Write the figure of :func:`draw_auc_vs_size` as PNG."""
    save(draw_auc_vs_size(points, title, over_seeds, full_axes), path)
