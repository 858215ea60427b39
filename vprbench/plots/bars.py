"""AUC bars: one horizontal bar of auc_pr per method; over seeds the mean, sd error bars, seed dots."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, BinaryIO

from vprbench.core.formatting import fmt_spread
from vprbench.plots.style import caption, data_span, looks, new_figure, save, short, span_note

BARS_CAPTION = (
    "Bars: auc_pr per method, highest first as in the PR legend (over seeds: the mean, error bar ± 1 sd "
    "with n - 1, one dot per seed, dots spread up and down within the bar only so that equal values stay "
    "apart)."
)
BARS_CAPTION_ONE = "Bars: auc_pr per method, highest first as in the PR legend."


@dataclass
class AucBar:
    """One method's bar: ``mean`` (its auc_pr, or the mean over seeds), ``sd`` and the seeds' values."""

    label: str
    mean: float
    sd: float = math.nan
    values: list[float] = field(default_factory=list)


def _has_sd(bar: AucBar) -> bool:
    return len(bar.values) > 1 and math.isfinite(bar.sd)


def bar_order(bars: list[AucBar]) -> list[AucBar]:
    """Highest mean first, as the PR legend orders its entries; ties keep the method order."""
    return sorted(bars, key=lambda b: -b.mean if math.isfinite(b.mean) else math.inf)


def _end(bar: AucBar) -> float:
    mean = bar.mean if math.isfinite(bar.mean) else 0.0
    return max([mean + (bar.sd if _has_sd(bar) else 0.0), *bar.values])


def draw_auc_bars(bars: list[AucBar], title: str = "", full_axes: bool = False) -> Any:
    """The bar figure (not saved): methods top to bottom by auc_pr, highest first (colours by the
    given method order, as in every figure); the x axis fitted to the data unless ``full_axes``."""
    look = looks([b.label for b in bars])
    bars = bar_order(bars)
    span = data_span([_end(b) for b in bars], full_axes)
    n = max(len(bars), 1)
    height = 1.45 + 0.36 * n
    fig = new_figure((7.4, height))
    longest = max((len(short(b.label)) for b in bars), default=6)
    left = min(0.2 + 0.072 * longest, 3.2) / 7.4
    ax = fig.add_axes((left, 0.85 / height, 0.97 - left, 1 - 1.3 / height))
    ys = list(range(len(bars)))[::-1]  # the first method on top
    ax.barh(
        ys,
        [b.mean for b in bars],
        height=0.62,
        color=[look[b.label].colour for b in bars],
        alpha=0.85,
        edgecolor="black",
        linewidth=0.5,
    )
    spread = [(b, y) for b, y in zip(bars, ys) if _has_sd(b)]
    if spread:
        ax.errorbar(
            [b.mean for b, _ in spread],
            [y for _, y in spread],
            xerr=[b.sd for b, _ in spread],
            fmt="none",
            ecolor="black",
            elinewidth=1.1,
            capsize=4,
        )
    for b, y in zip(bars, ys):
        if len(b.values) > 1:
            k = len(b.values)
            dy = [0.22 * (2 * j / (k - 1) - 1) for j in range(k)]  # within the bar, never along x
            ax.scatter(
                b.values, [y + d for d in dy], s=14, color="white", edgecolor="black", linewidth=0.8, zorder=3
            )
        text = fmt_spread(b.mean, b.sd if _has_sd(b) else None)
        ax.text(_end(b) + 0.015 * span[1], y, text, va="center", fontsize=7.5)
    ax.set_yticks(ys, [short(b.label) for b in bars], fontsize=8)
    ax.set_xlim(0, 1.25 * span[1])  # the room right of the longest bar holds its value
    ticks = [t for t in ax.xaxis.get_major_locator().tick_values(0, span[1]) if -1e-9 <= t <= span[1] + 1e-9]
    ax.set_xticks(ticks)
    ax.set_ylim(-0.6, len(bars) - 0.4)
    ax.set_xlabel("auc_pr", fontsize=9)
    ax.grid(axis="x", alpha=0.3)
    ax.tick_params(axis="x", labelsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    text = BARS_CAPTION if any(len(b.values) > 1 for b in bars) else BARS_CAPTION_ONE
    caption(fig, " ".join(t for t in (text, span_note("The x", span)) if t))
    return fig


def plot_auc_bars(
    bars: list[AucBar], path: str | os.PathLike | BinaryIO, title: str = "", full_axes: bool = False
) -> None:
    """Write the bar figure of :func:`draw_auc_bars` as PNG."""
    save(draw_auc_bars(bars, title, full_axes), path)
