"""The robustness report: every method on the pair as given and under standard query resamplings.

It answers "how much of a sequence method's score is the alignment?": per method, auc_pr and
recall@1 in each condition, the drop from the original pair, and for every sequence method the gain
over its own single-frame front end and over the ``prior`` control (which sees appearance only for
its first frames and then assumes the nominal speed).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import pandas as pd

from .registry import list_methods, method_class
from .resample import resample_pair
from .runner import RunResult, run_method
from .traverse import DatasetPair

CONTROL = "prior"


def conditions(n_query: int) -> list[tuple[str, dict[str, Any]]]:
    """The standard set: the pair as given, three speeds, an offset, pauses, and reverse."""
    return [
        ("original", {}),
        ("speed 0.5", {"speed": 0.5}),
        ("speed 1.5", {"speed": 1.5}),
        ("speed 2", {"speed": 2.0}),
        (f"offset {max(1, n_query // 4)}", {"offset": max(1, n_query // 4)}),
        ("pauses", {"pauses": 5, "pause_length": 10}),
        ("reverse", {"reverse": True}),
    ]


def method_set(names: list[str]) -> list[str]:
    """The chosen methods plus what the report compares them with: front ends and the control."""
    out = list(dict.fromkeys(names))
    for name in list(out):
        front = getattr(method_class(name), "front_end", None)
        if front and front not in out and front in list_methods():
            out.append(front)
    if CONTROL not in out and CONTROL in list_methods():
        out.append(CONTROL)
    return out


@dataclass
class RobustnessResult:
    table: pd.DataFrame  # tidy: condition, method, metric, value
    runs: dict[tuple[str, str], RunResult]


def run_robustness(
    names: list[str],
    configs: dict[str, dict],
    pair: DatasetPair,
    seed: int,
    repeats: int,
    warmup: int,
    use_cache: bool,
    progress=None,
    on_run: Callable[[str, RunResult], None] | None = None,
) -> RobustnessResult:
    """Run every method in every condition; ``on_run(condition, run)`` sees each finished run."""
    rows, runs = [], {}
    for cond, options in conditions(len(pair.query)):
        cond_pair = resample_pair(pair, options)
        for name in names:
            run = run_method(
                name,
                configs.get(name, {}),
                cond_pair,
                seed=seed,
                repeats=repeats,
                warmup=warmup,
                use_cache=use_cache,
                progress=progress,
            )
            runs[(cond, name)] = run
            for metric in ("auc_pr", "recall_at_1", "recall_at_100_precision"):
                rows.append(
                    {
                        "condition": cond,
                        "method": run.method.label,
                        "name": name,
                        "metric": metric,
                        "value": run.metrics[metric],
                        "n_queries": run.metrics["n_queries"],
                    }
                )
            if on_run:
                on_run(cond, run)
    return RobustnessResult(pd.DataFrame(rows), runs)


def derived(table: pd.DataFrame) -> pd.DataFrame:
    """Drops from the original and gains over the front end and over the control (tidy)."""
    extra = []
    by = {(r.condition, r.name, r.metric): r.value for r in table.itertuples()}
    labels = dict(zip(table["name"], table["method"]))
    conds = list(dict.fromkeys(table["condition"]))
    for (cond, name, metric), value in by.items():
        base = by.get((conds[0], name, metric))
        if base is not None and cond != conds[0]:
            extra.append((cond, labels[name], name, f"{metric}_drop", base - value))
        cls = method_class(name)
        if getattr(cls, "sequential", False) and name != CONTROL:
            front = getattr(cls, "front_end", None)
            if front and (cond, front, metric) in by:
                extra.append(
                    (
                        cond,
                        labels[name],
                        name,
                        f"{metric}_gain_over_front_end",
                        value - by[(cond, front, metric)],
                    )
                )
            if (cond, CONTROL, metric) in by:
                extra.append(
                    (
                        cond,
                        labels[name],
                        name,
                        f"{metric}_gain_over_prior",
                        value - by[(cond, CONTROL, metric)],
                    )
                )
    return pd.DataFrame(extra, columns=["condition", "method", "name", "metric", "value"])


def pivot(table: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Methods x conditions for one metric, conditions in run order."""
    sub = table[table["metric"] == metric]
    conds = list(dict.fromkeys(table["condition"]))
    methods = list(dict.fromkeys(sub["method"]))
    return sub.pivot(index="method", columns="condition", values="value").reindex(
        index=methods, columns=conds
    )


def markdown(table: pd.DataFrame, title: str) -> str:
    """The report: values, drops and gains as methods x conditions tables."""
    full = pd.concat([table, derived(table)], ignore_index=True)
    sections = [
        f"# Robustness: {title}\n",
        "Each column resamples the query before any method runs (`vprbench.resample`); the "
        "ground truth follows the frames shown. `prior` sees appearance for its first 10 "
        "queries only, then assumes one place per frame.\n",
    ]
    blocks = [
        ("auc_pr", "auc_pr"),
        ("recall_at_1", "recall@1"),
        ("auc_pr_drop", "auc_pr drop from the original (positive = worse)"),
        ("auc_pr_gain_over_front_end", "sequence methods: auc_pr gain over their single-frame front end"),
        ("auc_pr_gain_over_prior", "sequence methods: auc_pr gain over `prior`"),
    ]
    for metric, heading in blocks:
        p = pivot(full, metric)
        if p.empty:
            continue
        cols = list(p.columns)
        lines = [f"## {heading}\n", "| method | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
        for method, row in p.iterrows():
            cells = [
                "–" if pd.isna(v) else (f"{v:+.3f}" if "drop" in metric or "gain" in metric else f"{v:.3f}")
                for v in row
            ]
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
        sections.append("\n".join(lines) + "\n")
    return "\n".join(sections)


def plot(table: pd.DataFrame, path: Path, title: str) -> None:
    """Conditions x methods heat map of auc_pr, each cell annotated."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    p = pivot(table, "auc_pr")
    fig, ax = plt.subplots(figsize=(max(4.8, 1.6 + 1.05 * p.shape[0]), 1.4 + 0.45 * p.shape[1]), dpi=110)
    im = ax.imshow(p.T.values.astype(float), vmin=0, vmax=1, cmap="viridis", aspect="auto")
    ax.set_xticks(range(p.shape[0]), p.index, rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(p.shape[1]), p.columns, fontsize=8)
    for i in range(p.shape[0]):
        for j in range(p.shape[1]):
            v = p.iloc[i, j]
            ax.text(
                i,
                j,
                "–" if pd.isna(v) else f"{v:.2f}",
                ha="center",
                va="center",
                fontsize=7,
                color="white" if (not pd.isna(v) and v < 0.6) else "black",
            )
    ax.set_title(f"auc_pr under query resampling\n{title}", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.04)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
