"""The markdown that shows the figures in report.md, with what each one shows."""

from __future__ import annotations

PR = (
    "Precision-recall curves; the legend gives each method's auc_pr, highest first. Lines join the points "
    "straight (the trapezoid auc_pr measures) and nothing is shifted: markers are staggered along each "
    "line so that curves which coincide (e.g. along P = 1) stay visible, and the small panels show each "
    "method alone over the others in grey, with a dot where its curve ends (every query accepted)."
)
PR_SEEDS = (
    " A seeded method with several seeds is drawn bold for the seed whose auc_pr is the median (the lower "
    "of the two middle ones for an even count), its other seeds thin in the same colour; its legend "
    "entry gives the mean auc_pr over the seeds, the statistic of the bars and the tables."
)
FITTED = (
    " Axes are fitted to the data (the caption in each figure gives the ranges); --full-axes draws the "
    "full 0-1 frame."
)
BARS = "auc_pr per method, highest first (the PR legend's order)."
BARS_SEEDS = (
    "auc_pr per method, highest first (the PR legend's order): the mean over seeds, error bars ± 1 sd "
    "(n - 1), a dot per seed."
)
SIZE = (
    "auc_pr against model size (as in the FlyNet paper's Fig. 2 and 13): learned parameters on a log axis, "
    "circle area proportional to the number of layers; methods without layers (algorithmic matching such "
    "as SeqSLAM) are diamonds, and those without learned parameters (0 or not reported) sit in the left "
    "panel."
)
SIZE_SEEDS = " The AUC is the mean over seeds, with ± 1 sd error bars."


def block(path: str, alt: str, text: str) -> str:
    """One figure in markdown: the image, then its caption."""
    return f"![{alt}]({path})\n\n*{text}*\n"


def compare_captions(full_axes: bool = False) -> list[str]:
    """The figure section of a compare folder's report.md."""
    return [
        "## Figures\n",
        block("pr_curves.png", "PR curves", PR + ("" if full_axes else FITTED)),
        block("auc_bars.png", "AUC per method", BARS),
        block("auc_vs_size.png", "AUC against model size", SIZE),
    ]


def sweep_captions(
    pairs: list[tuple[str, dict[str, str]]], seeds: bool, full_axes: bool = False
) -> list[str]:
    """The figure section of a sweep's report.md: per pair, its ``{"pr"|"auc"|"size": file}``."""
    fitted = "" if full_axes else FITTED
    parts = [
        "## Figures\n",
        f"- PR curves (`figures/pr_<pair>.png`): {PR}{PR_SEEDS if seeds else ''}{fitted}",
        f"- AUC bars (`figures/auc_<pair>.png`): {BARS_SEEDS if seeds else BARS}",
        f"- AUC against model size (`figures/size_<pair>.png`): {SIZE}{SIZE_SEEDS if seeds else ''}\n",
    ]
    for pair, files in pairs:
        shown = f"`{pair}`" if "`" not in pair else pair
        parts += [
            f"### {shown}\n",
            f"![PR curves]({files['pr']})\n",
            f"![AUC per method]({files['auc']})\n",
            f"![AUC against model size]({files['size']})\n",
        ]
    return parts
