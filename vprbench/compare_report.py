"""The folder-level files of ``vprbench compare``: summary.csv, report.md and the figures."""

from __future__ import annotations

from pathlib import Path

from .runner import RunResult
from .traverse import DatasetPair


def write_compare_files(
    folder: Path,
    runs: list[tuple[RunResult, Path]],
    pair: DatasetPair,
    seed: int,
    repeats: int,
    warmup: int,
) -> None:
    """summary.csv, the figures and report.md of a compare folder whose run folders are written."""
    from .report import markdown_table, tidy_table, wide_table

    wide = wide_table([sub for _, sub in runs])
    wide["run"] = [sub.name for _, sub in runs]
    tidy_table(wide).to_csv(folder / "summary.csv", index=False)
    sections = [
        f"# vprbench compare: {pair.label}\n",
        f"{len(pair.query)} queries against {len(pair.reference)} references; ground truth: "
        f"{pair.ground_truth.description}; seed {seed}, {repeats} timed repeat(s) after {warmup} "
        "warm-up.\n",
        markdown_table(wide),
    ]
    sections += figure_sections(folder, runs, pair)
    sections += inspect_sections(folder, runs, pair)
    (folder / "report.md").write_text("\n".join(sections))


def figure_sections(folder: Path, runs: list[tuple[RunResult, Path]], pair: DatasetPair) -> list[str]:
    """Write the compare figures into ``folder``; the markdown that shows them."""
    from .plots import plot_pr_curves

    plot_pr_curves({r.method.label: r.curve for r, _ in runs}, folder / "pr_curves.png", title=pair.label)
    return ["![PR curves](pr_curves.png)\n"]


def inspect_sections(folder: Path, runs: list[tuple[RunResult, Path]], pair: DatasetPair) -> list[str]:
    """Pictures of each run's failures (written into its run folder); the markdown that shows them."""
    return []
