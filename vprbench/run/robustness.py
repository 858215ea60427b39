"""The robustness report: every method on the pair as given and under standard query resamplings.

It answers "how much of a sequence method's score is the alignment?": per method, auc_pr and
recall@1 in each condition, the drop from the original pair, and for every sequence method the gain
over its own single-frame front end and over the ``prior`` control (which sees appearance only for
its first frames and then assumes the nominal speed).

With ``seeds`` every seeded method runs once per seed (a method whose class says ``seeded = False``
once); drops and gains are taken per seed (a seeded method against its front end's run with the same
seed, against an unseeded method's one run) and then summarised as ``mean ± sd [min, max]``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import pandas as pd

from vprbench.core.metric_columns import view_keys
from vprbench.core.registry import list_methods, method_class
from vprbench.data.traverse import DatasetPair
from vprbench.run.plan import conditions
from vprbench.run.runner import RunResult, RunSettings

__all__ = ["conditions", "method_set", "run_robustness", "robustness_table"]

CONTROL = "prior"
METRICS = view_keys("robustness")  # the declared columns kept per condition
KEYS = ["condition", "method", "name", "metric"]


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


def seed_plan(name: str, seed: int, seeds: list[int] | None) -> list[tuple[int, int | None]]:
    """(seed to run with, seed to record) per run of ``name``: one run with ``seed``, recorded as
    None, without ``seeds`` or for a method whose class says ``seeded = False``; else one per seed."""
    if seeds is None or not getattr(method_class(name), "seeded", True):
        return [(seed, None)]
    return [(s, s) for s in seeds]


def n_runs(names: list[str], seeds: list[int] | None) -> int:
    """How many runs :func:`run_robustness` makes: every condition, method and seed."""
    return sum(len(seed_plan(name, 0, seeds)) for name in names) * len(conditions(4))


def seeds_text(seeds: list[int]) -> str:
    """``0-4`` for a run of consecutive seeds, else ``0, 2, 7``."""
    if len(seeds) > 1 and seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(map(str, seeds))


@dataclass
class RobustnessResult:
    table: pd.DataFrame  # tidy: condition, method, name, [seed,] metric, value, n_queries
    runs: dict[tuple[str, str, int | None], RunResult]  # (condition, name, seed; None: unseeded/one seed)


def run_robustness(
    names: list[str],
    configs: dict[str, dict],
    pair: DatasetPair,
    settings: RunSettings | None = None,
    progress=None,
    on_run: Callable[[str, RunResult, int | None], None] | None = None,
    seeds: list[int] | None = None,
    **fields: Any,
) -> RobustnessResult:
    """Run every method in every condition by ``settings`` (:class:`RunSettings`, any of whose
    fields ``fields`` replaces), seeded ones once per seed of ``seeds`` (None: every method once,
    with the settings' seed, and no ``seed`` column); ``on_run(condition, run, seed)`` sees each
    finished run (seed None: the method's only run)."""
    from types import SimpleNamespace

    from vprbench.run.execute import in_process
    from vprbench.run.plan import Plan, plan_cells, robustness_conditions

    settings = replace(settings or RunSettings(), **fields)
    methods = [
        SimpleNamespace(name=n, label=n, seeded=getattr(method_class(n), "seeded", True)) for n in names
    ]
    pairs = [SimpleNamespace(name=pair.label, condition=c) for c in robustness_conditions(len(pair.query))]
    plan = Plan(plan_cells(methods, pairs, seeds), settings, None if seeds is None else tuple(seeds))
    records, runs = [], {}
    for done in in_process(plan, pair, {n: configs.get(n, {}) for n in names}, progress):
        cond, name, tag = done.cell.condition.name, done.cell.method.name, done.cell.seed
        runs[(cond, name, tag)] = done.run
        records.append((cond, name, done.label, tag, done.metrics))
        if on_run:
            on_run(cond, done.run, tag)
    return RobustnessResult(robustness_table(records, seeds), runs)


def robustness_table(records: list[tuple[str, str, str, int | None, dict]], seeds: Any) -> pd.DataFrame:
    """The tidy table of finished runs, each (condition, method name, label, seed or None, its
    metrics): condition, method, name, [seed (``seeds`` not None),] metric, value, n_queries."""
    rows = []
    for cond, name, label, tag, metrics in records:
        for metric in METRICS:
            row: dict[str, Any] = {"condition": cond, "method": label, "name": name}
            if seeds is not None:
                row["seed"] = tag
            row.update(metric=metric, value=metrics[metric], n_queries=metrics["n_queries"])
            rows.append(row)
    table = pd.DataFrame(rows)
    if seeds is not None:
        table["seed"] = table["seed"].astype("Int64")  # empty for unseeded methods
    return table


def derived(table: pd.DataFrame) -> pd.DataFrame:
    """Drops from the original and gains over the front end and over the control (tidy), per seed:
    a run is paired with the other method's run of the same seed, or with its only run if unseeded."""
    with_seed = "seed" in table.columns
    seeds = table["seed"] if with_seed else [None] * len(table)
    by = {
        (r.condition, r.name, r.metric, None if pd.isna(s) else int(s)): r.value
        for r, s in zip(table.itertuples(), seeds)
    }
    labels = dict(zip(table["name"], table["method"]))
    first = table["condition"].iloc[0] if len(table) else None

    def other(cond: str, name: str, metric: str, seed: int | None) -> float | None:
        value = by.get((cond, name, metric, seed))
        return by.get((cond, name, metric, None)) if value is None else value

    extra = []
    for (cond, name, metric, seed), value in by.items():
        base = other(first, name, metric, seed)
        if base is not None and cond != first:
            extra.append((cond, labels[name], name, seed, f"{metric}_drop", base - value))
        cls = method_class(name)
        if getattr(cls, "sequential", False) and name != CONTROL:
            for suffix, versus in (("front_end", getattr(cls, "front_end", None)), ("prior", CONTROL)):
                ref = other(cond, versus, metric, seed) if versus else None
                if ref is not None:
                    extra.append(
                        (cond, labels[name], name, seed, f"{metric}_gain_over_{suffix}", value - ref)
                    )
    out = pd.DataFrame(extra, columns=["condition", "method", "name", "seed", "metric", "value"])
    if with_seed:
        out["seed"] = out["seed"].astype("Int64")
        return out
    return out.drop(columns="seed")


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    """Per condition, method and metric over its rows (one per seed): n, mean, sd (n - 1), min, max."""
    if table.empty:
        return pd.DataFrame(columns=[*KEYS, "n", "mean", "sd", "min", "max"])
    groups = table.groupby(KEYS, sort=False)["value"]
    return groups.agg(n="size", mean="mean", sd="std", min="min", max="max").reset_index()


def _grid(table: pd.DataFrame, metric: str, values: Callable[[Any], Any]) -> pd.DataFrame:
    """Methods x conditions of ``values(summary row)`` for one metric, in run order."""
    sel = summarise(table[table["metric"] == metric])
    conds = list(dict.fromkeys(table["condition"]))
    methods = list(dict.fromkeys(sel["method"]))
    got = {(r.method, r.condition): values(r) for r in sel.itertuples()}
    return pd.DataFrame([[got.get((m, c)) for c in conds] for m in methods], index=methods, columns=conds)


def pivot(table: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Methods x conditions for one metric (the mean over seeds), conditions in run order."""
    return _grid(table, metric, lambda r: r.mean).astype(float)


def cell(row: Any, signed: bool = False, brief: bool = False) -> str:
    """A summary row as a table cell: its value for one run, ``mean ± sd [min, max]`` over seeds
    (``brief``: ``mean ± sd``)."""
    from vprbench.core.formatting import no_minus_zero

    fmt = "+.3f" if signed else ".3f"
    if pd.isna(row.mean):
        return "–"
    if row.n <= 1:
        return no_minus_zero(f"{row.mean:{fmt}}")
    text = f"{row.mean:{fmt}} ± {row.sd:.3f}"
    return no_minus_zero(text if brief else f"{text} [{row.min:{fmt}}, {row.max:{fmt}}]")


def cells(table: pd.DataFrame, metric: str, brief: bool = False) -> pd.DataFrame:
    """Methods x conditions of formatted cells (drops and gains signed; "–" where none)."""
    signed = "drop" in metric or "gain" in metric
    return _grid(table, metric, lambda r: cell(r, signed, brief)).fillna("–")


def markdown(table: pd.DataFrame, title: str, seeds: list[int] | None = None) -> str:
    """The report: values, drops and gains as methods x conditions tables."""
    full = pd.concat([table, derived(table)], ignore_index=True)
    sections = [
        f"# Robustness: {title}" + (f" (seeds {seeds_text(seeds)})" if seeds else "") + "\n",
        "Each column resamples the query before any method runs (`vprbench.data.resample`); the "
        "ground truth follows the frames shown. `prior` sees appearance for its first 10 "
        "queries only, then assumes one place per frame.\n",
    ]
    if seeds:
        sections.append(
            f"Seeded methods ran once per seed ({seeds_text(seeds)}) on the same pair and resamplings; "
            "their cells are mean ± sd [min, max] over the seeds (sd with n − 1). Drops and gains are "
            "taken per seed (against a seeded front end's run with the same seed, against an unseeded "
            "method's single run), then summarised. Unseeded methods (sad, seqslam, prior, ...) ran "
            "once: their cells are that run's value.\n"
        )
    blocks = [
        ("auc_pr", "auc_pr"),
        ("recall_at_1", "recall@1"),
        ("auc_pr_drop", "auc_pr drop from the original (positive = worse)"),
        ("auc_pr_gain_over_front_end", "sequence methods: auc_pr gain over their single-frame front end"),
        ("auc_pr_gain_over_prior", "sequence methods: auc_pr gain over `prior`"),
    ]
    for metric, heading in blocks:
        p = cells(full, metric)
        if p.empty:
            continue
        cols = list(p.columns)
        lines = [f"## {heading}\n", "| method | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
        for method, row in p.iterrows():
            lines.append(f"| {method} | " + " | ".join(row) + " |")
        sections.append("\n".join(lines) + "\n")
    return "\n".join(sections)


def plot(
    table: pd.DataFrame, path: Path, title: str, seeds: list[int] | None = None, full_axes: bool = False
) -> None:
    """Write :func:`heat_map` as PNG to ``path``."""
    heat_map(table, title, seeds, full_axes).savefig(path)


def heat_map(table: pd.DataFrame, title: str, seeds: list[int] | None = None, full_axes: bool = False) -> Any:
    """Conditions x methods heat map of auc_pr (the mean over seeds), each cell annotated (± sd); the
    colour scale spans the values shown (rounded out to 0.1; ``full_axes``: 0-1), stated in the title."""
    from vprbench.core.formatting import fmt_like, fmt_metric
    from vprbench.plots.style import data_span, new_figure

    p = pivot(table, "auc_pr")
    sd = _grid(table[table["metric"] == "auc_pr"], "auc_pr", lambda r: r.sd if r.n > 1 else None)
    spread = bool(sd.notna().to_numpy().any())
    row_h = 0.62 if spread else 0.45
    fig = new_figure((max(4.8, 1.6 + 1.05 * p.shape[0]), 1.4 + row_h * p.shape[1]), dpi=110)
    ax = fig.subplots()
    lo, hi = data_span(p.to_numpy(dtype=float), full_axes, floor=True)
    im = ax.imshow(p.T.values.astype(float), vmin=lo, vmax=hi, cmap="viridis", aspect="auto")
    ax.set_xticks(range(p.shape[0]), p.index, rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(p.shape[1]), p.columns, fontsize=8)
    for i in range(p.shape[0]):
        for j in range(p.shape[1]):
            v, s = p.iloc[i, j], sd.iloc[i, j]
            text = fmt_metric(v) + ("" if pd.isna(s) or pd.isna(v) else f"\n±{fmt_like(s, fmt_metric(v))}")
            ax.text(
                i,
                j,
                text,
                ha="center",
                va="center",
                fontsize=7,
                **({} if pd.isna(s) else {"linespacing": 0.95}),
                color="white" if (not pd.isna(v) and v < lo + 0.6 * (hi - lo)) else "black",
            )
    what = f"mean ± sd over seeds {seeds_text(seeds)}" if seeds and spread else ""
    scale = f"colours span {lo:.1f}–{hi:.1f}" + ("" if (lo, hi) == (0.0, 1.0) else ", fitted to the values")
    heading = "auc_pr under query resampling" + (f" ({what})" if what else "")
    ax.set_title(f"{heading}\n{title}\n{scale}", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.04, label="auc_pr")
    fig.tight_layout()
    return fig
