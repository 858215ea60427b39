"""Plots: precision-recall curves (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

from .evaluate import PRCurve


def plot_pr_curves(curves: dict[str, PRCurve], path: Path, title: str = "") -> None:
    """One PNG with a step PR curve per method (recall on x, precision on y)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    wide = len(curves) > 1
    fig, ax = plt.subplots(figsize=(7.2 if wide else 5.5, 4.2), dpi=110)
    for label, curve in curves.items():
        ax.plot(curve.recall, curve.precision, drawstyle="steps-post", label=label, linewidth=1.6)
    ax.set_xlim(0, 1.0)
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("recall (share of all queries)")
    ax.set_ylabel("precision")
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=9)
    if wide:  # many curves: the legend goes beside the plot, not over the curves
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    else:
        ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
