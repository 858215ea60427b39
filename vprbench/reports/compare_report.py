"""The folder-level files of ``vprbench compare``: summary.csv, report.md and the figures."""

from __future__ import annotations

from pathlib import Path

from vprbench.run.runner import RunResult
from vprbench.data.traverse import DatasetPair


def write_compare_files(
    folder: Path,
    runs: list[tuple[RunResult, Path]],
    pair: DatasetPair,
    seed: int,
    repeats: int,
    warmup: int,
    full_axes: bool = False,
) -> None:
    """summary.csv, the figures and report.md of a compare folder whose run folders are written
    (figure axes fitted to the data unless ``full_axes``)."""
    from vprbench.reports.report import markdown_table, tidy_table, wide_table

    wide = wide_table([sub for _, sub in runs])
    wide["run"] = [sub.relative_to(folder).as_posix() for _, sub in runs]
    tidy_table(wide).to_csv(folder / "summary.csv", index=False)
    sections = [
        f"# vprbench compare: {pair.label}\n",
        f"{len(pair.query)} queries against {len(pair.reference)} references; ground truth: "
        f"{pair.ground_truth.description}; seed {seed}, {repeats} timed repeat(s) after {warmup} "
        "warm-up.\n",
        markdown_table(wide),
    ]
    sections += figure_sections(folder, runs, pair, full_axes)
    sections += inspect_sections(folder, runs, pair)
    (folder / "report.md").write_text("\n".join(sections))


def figure_sections(
    folder: Path, runs: list[tuple[RunResult, Path]], pair: DatasetPair, full_axes: bool = False
) -> list[str]:
    """Write the compare figures into ``folder``; the markdown that shows them."""
    from vprbench.plots import AucBar, PRLine, SizePoint, plot_auc_bars, plot_auc_vs_size, plot_pr_curves
    from vprbench.plots.captions import compare_captions

    aucs = [(r, r.method.label, r.metrics["auc_pr"]) for r, _ in runs]
    lines = [PRLine(label, r.curve, auc) for r, label, auc in aucs]
    plot_pr_curves(lines, folder / "pr_curves.png", pair.label, full_axes=full_axes)
    bars = [AucBar(label, auc) for _, label, auc in aucs]
    plot_auc_bars(bars, folder / "auc_bars.png", pair.label, full_axes)
    points = [SizePoint(label, auc, r.model.get("params"), r.model.get("layers")) for r, label, auc in aucs]
    plot_auc_vs_size(points, folder / "auc_vs_size.png", pair.label, full_axes=full_axes)
    return compare_captions(full_axes)


def inspect_sections(folder: Path, runs: list[tuple[RunResult, Path]], pair: DatasetPair) -> list[str]:
    """Pictures of each run's failures (written into its run folder); the markdown that shows them."""
    from vprbench.core.errors import UserError
    from vprbench.reports.inspect_write import FILES, inspect_run

    sections = [
        "## Failures\n",
        "Per method: its most confident wrong matches and its score matrix "
        "(`vprbench inspect` wrote them into the method's folder, with inspect.md).\n",
    ]
    cache: dict = {}  # thumbnails shared by the methods: the same frames are read once
    for run, sub in runs:
        try:
            done = inspect_run(sub, cache=cache)
        except UserError as exc:  # the pictures are extras: the results stand without them
            sections.append(f"### {run.method.label}\n\nNo pictures: {exc}\n")
            continue
        rel = sub.relative_to(folder).as_posix()
        sections += [
            f"### {run.method.label}\n",
            f"![{run.method.label}: confident failures]({rel}/{FILES['failures']})\n",
            f"![{run.method.label}: score matrix]({rel}/{FILES['scores']})\n",
            f"{done.caption}\n",
        ]
    return sections
