"""vprbench's figures: PR curves, AUC bars and AUC against model size (matplotlib, no display needed)."""

from vprbench.plots.bars import AucBar, plot_auc_bars
from vprbench.plots.pr import PRLine, plot_pr_curves, read_pr_csv
from vprbench.plots.size import SizePoint, plot_auc_vs_size

__all__ = [
    "AucBar",
    "PRLine",
    "SizePoint",
    "plot_auc_bars",
    "plot_auc_vs_size",
    "plot_pr_curves",
    "read_pr_csv",
]
