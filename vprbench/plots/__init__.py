"""vprbench's figures: PR curves, AUC bars and AUC against model size (matplotlib, no display needed)."""

from .bars import AucBar, plot_auc_bars
from .pr import PRLine, plot_pr_curves, read_pr_csv
from .size import SizePoint, plot_auc_vs_size

__all__ = [
    "AucBar",
    "PRLine",
    "SizePoint",
    "plot_auc_bars",
    "plot_auc_vs_size",
    "plot_pr_curves",
    "read_pr_csv",
]
