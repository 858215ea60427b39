"""Reports of a sweep folder: summary.csv, report.md, report.json, failed.csv and the terminal table.

Every number over seeds shows as ``mean ± sd [min, max]`` (a single cell, e.g. an unseeded method,
as its value alone); with ``--bootstrap B``, auc_pr and recall@1 also show a 95% interval from
resampling the queries. Timings measured while several cells ran at once are marked with ``‡``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd

from vprbench.core.errors import UserError
from vprbench.core.metric_columns import is_count, view
from vprbench.sweep.spec import Cell
from vprbench.sweep.store import Store, iter_planned

PARALLEL_MARK = "‡"


def spread(row: Any, ci: bool = True, brief: bool = False) -> str:
    """``mean ± sd [min, max]`` of a summary row (its value alone for one cell; ``brief``: without
    ``[min, max]``), + bootstrap; all in the mean's notation (:mod:`vprbench.core.formatting`)."""
    from vprbench.core.formatting import fmt_like, fmt_spread

    mean, sd = row["mean"], row.get("sd")
    if is_count(row.get("metric", "")) and float(mean).is_integer() and not (row["n"] > 1 and sd > 0):
        return str(int(mean))  # a count, the same for every seed
    if row["n"] <= 1:
        text = fmt_spread(row["mean"])
    elif brief:
        text = fmt_spread(row["mean"], row["sd"])
    else:
        text = fmt_spread(row["mean"], row["sd"], row["min"], row["max"])
    lo, hi = row.get("boot_low"), row.get("boot_high")
    if ci and lo is not None and not (isinstance(lo, float) and math.isnan(lo)):
        head = fmt_spread(row["mean"])
        text += f" (95% CI {fmt_like(lo, head)}–{fmt_like(hi, head)})"
    return text


def pivot_markdown(summary: pd.DataFrame, metric: str, methods: list[str], pairs: list[str]) -> str:
    sel = summary[summary["metric"] == metric]
    cells = {(r["method_label"], r["pair"]): r for _, r in sel.iterrows()}
    mark = f" {PARALLEL_MARK}" if bool(sel["timing_parallel"].any()) else ""
    lines = ["| method | " + " | ".join(pairs) + " |", "|---" * (len(pairs) + 1) + "|"]
    best = set()
    bold = [c for c in view("sweep_best") if c.key == metric]  # bold: the best of each pair
    if bold:
        from vprbench.core.fitted_table import best_cells, metric_column

        rows = [{"pair": p, metric: r["mean"]} for (_, p), r in cells.items()]
        col = metric_column(bold[0])
        keys = list(cells)
        best = {keys[i] for i, _ in best_cells(rows, [col], lambda r, k: r[k], lambda r: r["pair"])}
    for m in methods:
        row = [
            ("**{}**" if (m, p) in best else "{}").format(spread(cells[(m, p)]) + mark)
            if (m, p) in cells
            else "–"
            for p in pairs
        ]
        lines.append(f"| `{m}` | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def markdown_report(summary: pd.DataFrame, failed: list[dict], title: str, intro: list[str]) -> str:
    methods = list(dict.fromkeys(summary["method_label"]))
    pairs = list(dict.fromkeys(summary["pair"]))
    parts = [f"# {title}", "", *intro, ""]
    for col in view("sweep_sections"):  # one section per declared column, headed by its long label
        if (summary["metric"] == col.key).any():
            parts += [f"## {col.long}", "", pivot_markdown(summary, col.key, methods, pairs)]
    if bool(summary["timing_parallel"].any()):
        parts += [
            f"{PARALLEL_MARK} timed while several cells ran at once on the same machine(s): "
            "these timings compete for cores and memory bandwidth; compare them with "
            "sequential timings only with care.",
            "",
        ]
    if failed:
        parts += ["## failed cells", "", "| method | pair | seed | error |", "|---|---|---|---|"]
        for f in failed:
            error = str(f["error"]).replace("|", "\\|").replace("\n", " ")
            parts.append(f"| `{f['method_label']}` | {f['pair']} | {_seed(f['seed'])} | {error} |")
        parts.append("")
    return "\n".join(parts)


def _seed(seed: Any) -> str:
    return "–" if seed is None or (isinstance(seed, float) and math.isnan(seed)) else str(seed)


def write_reports(store: Store, spec: Any, cells: list[Cell], opts: Any) -> tuple[pd.DataFrame, pd.DataFrame]:
    """results.parquet/.csv, failed.csv, summary.csv, report.md and report.json of the planned cells."""
    from vprbench.results.schema import report_document
    from vprbench.sweep.tables import bootstrap_rows, cell_rows, results_table, summary_table, write_results

    rows, failed, done = [], [], []
    for cell, folder, marker in iter_planned(cells, store.markers()):
        if marker.get("status") == "ok":
            rows.extend(cell_rows(cell, folder, marker))
            done.append((cell, folder, marker))
        else:
            failed.append(
                {
                    "key": cell.key,
                    "cell": folder.name,
                    "method_label": cell.method.label,
                    "pair": cell.pair.name,
                    "seed": cell.seed,
                    "error": marker.get("error"),
                }
            )
    boot = {}
    if opts.bootstrap:
        boot_rows, boot = bootstrap_rows(done, opts.bootstrap)
        rows.extend(boot_rows)
    results = results_table(rows)
    write_results(results, store)
    store.write_text(
        "failed.csv",
        pd.DataFrame(failed, columns=["key", "cell", "method_label", "pair", "seed", "error"]).to_csv(
            index=False
        ),
    )
    summary = summary_table(results[~results["metric"].str.contains("_boot_")], boot)
    store.write_text("summary.csv", summary.to_csv(index=False))
    workers = sorted({int(w) for w in results["parallel_workers"].dropna()}) if not results.empty else []
    n_missing = len(cells) - len(done) - len(failed)
    intro = [
        f"Sweep `{spec.name}` from `{spec.source or 'compare'}`: {len(cells)} cells "
        f"({len(spec.methods)} method variant(s) × {len(spec.pairs)} pair(s) × seeds "
        f"{', '.join(map(str, spec.seeds))}; unseeded methods once per pair), {len(done)} complete, "
        f"{len(failed)} failed" + (f", {n_missing} not run" if n_missing else "") + ".",
        f"Each cell: {spec.repeats} timed repeat(s) after {spec.warmup} warm-up. Cells as "
        "`mean ± sd [min, max]` over seeds (sd with n - 1); a single value where there is one cell; "
        "bold: the best mean of each pair.",
    ]
    if opts.bootstrap:
        intro.append(
            f"95% CI: percentile bootstrap of the seed mean, {opts.bootstrap} resamples of the "
            "queries (the same resample for every seed)."
        )
    if workers and max(workers) > 1:
        intro.append(f"Cells ran on Dask with {', '.join(map(str, workers))} worker(s) at once.")
    if opts.command:
        intro += ["", "```sh", opts.command, "```"]
    figures = _write_figures(store, done, opts.full_axes)
    report = markdown_report(summary, failed, f"vprbench sweep: {spec.name}", intro)
    store.write_text("report.md", report + ("\n" + "\n".join(figures) if figures else ""))
    doc = report_document(
        "sweep",
        opts.command,
        {
            "summary": json.loads(summary.to_json(orient="records")),
            "failed": failed,
            "cells": len(cells),
            "complete": len(done),
        },
        machine=_machine(workers),
        notes=intro[:3],
    )
    store.write_text("report.json", json.dumps(doc, indent=2) + "\n")
    return results, summary


def _write_figures(store: Store, done: list[tuple[Cell, Path, dict]], full_axes: bool = False) -> list[str]:
    """figures/pr_, auc_ and size_<pair>.png from the complete cells; the report.md section showing them."""
    from vprbench.plots.sweep import FIGURES, sweep_figures

    folder = store.root / FIGURES
    folder.mkdir(exist_ok=True)
    for stale in folder.glob(".*.tmp"):  # left by a sweep killed while it wrote a figure
        stale.unlink(missing_ok=True)
    return sweep_figures(done, lambda name, data: store.write_bytes(f"{FIGURES}/{name}", data), full_axes)


def _machine(workers: list[int]) -> dict:
    from vprbench.results.provenance import provenance

    p = provenance()
    return {
        k: p.get(k)
        for k in ("cpu", "cpu_count", "platform", "python", "torch", "numpy", "vprbench", "git_commit")
    } | {"parallel_workers": workers}


def terminal_table(summary: pd.DataFrame, title: str, width: int | None = None):
    """Methods x pairs with mean ± sd over seeds, as a rich table fitted to ``width`` (default: the
    terminal's): every metric that fits in a fixed order, the best mean per pair marked."""
    from dataclasses import replace

    from vprbench.core.fitted_table import Column, fitted_table, run_columns
    from vprbench.core.terminal import table_width

    parallel = bool(summary[summary["metric"] == "per_query_s"]["timing_parallel"].any())
    names = (
        Column("method", "method", 100, label=True),
        Column("pair", "pair", 99, label=True),
        Column("n", "n", 98),
    )
    index = {(r["method_label"], r["pair"], r["metric"]): r for _, r in summary.iterrows()}
    rows = []
    for method in dict.fromkeys(summary["method_label"]):
        for pair in dict.fromkeys(summary["pair"]):
            if (method, pair, "auc_pr") in index:
                stats = {m: r for (a, b, m), r in index.items() if (a, b) == (method, pair)}
                rows.append({"method": method, "pair": pair, "n": int(stats["auc_pr"]["n"]), **stats})
    pairs = list(dict.fromkeys(summary["pair"]))
    if len(pairs) == 1:  # one pair: said once, in the title
        names = names[:1] + names[2:]
        title = title if pairs[0] in title else f"{title}  ({pairs[0]})"
    metrics = {m for (_, _, m) in index}
    columns = [c for c in run_columns([dict.fromkeys(metrics)], names) if c.key in metrics or c in names]
    if parallel:
        columns = [
            replace(c, head=c.head + f" {PARALLEL_MARK}") if c.key.endswith("_s") else c for c in columns
        ]

    def text(row: dict, key: str) -> str:
        if key in ("method", "pair", "n"):
            return str(row[key])
        stat = row.get(key)
        if stat is None:
            return "–"
        return spread(stat, ci=row["n"] <= 1, brief=True)

    def value(row: dict, key: str):
        stat = row.get(key)
        return stat["mean"] if stat is not None and key not in ("method", "pair", "n") else None

    note = (
        "mean ± sd over seeds (sd with n - 1); report.md adds [min, max]"
        if any(r["n"] > 1 for r in rows)
        else ""
    )
    return fitted_table(
        title, columns, rows, width or table_width(), text, value, group=lambda r: r["pair"], note=note
    )


def is_sweep_folder(path: str | Path) -> bool:
    """Whether ``path`` is a sweep folder: its own marker is sweep.json beside cells/."""
    return (Path(path) / "sweep.json").is_file() and (Path(path) / "cells").is_dir()


def read_summary(folder: Path) -> pd.DataFrame:
    """A sweep folder's summary.csv; a one-line :class:`UserError` where it is missing or unreadable."""
    path = folder / "summary.csv"
    if not path.is_file():
        raise UserError(f"{str(folder)!r} has no summary.csv yet; rerun the sweep to finish it")
    from vprbench.results.result_schema import check_summary

    try:
        return check_summary(pd.read_csv(path), path)
    except (OSError, ValueError) as exc:
        why = " ".join(str(exc).split())[:120]
        raise UserError(f"cannot read {str(path)!r} ({why}); rerun the sweep to rebuild it") from None


def render_sweep(folder: str | Path, fmt: str) -> str:
    """``vprbench report SWEEP_DIR``: methods x pairs with mean ± sd, as markdown, CSV or JSON."""
    folder = Path(folder)
    summary = read_summary(folder)
    if fmt == "csv":
        return summary.to_csv(index=False)
    if fmt == "json":
        return json.dumps(json.loads(summary.to_json(orient="records")), indent=2) + "\n"
    if fmt == "markdown":
        failed_csv = folder / "failed.csv"
        try:
            failed = pd.read_csv(failed_csv).to_dict("records") if failed_csv.is_file() else []
        except (OSError, ValueError) as exc:
            why = " ".join(str(exc).split())[:120]
            raise UserError(
                f"cannot read {str(failed_csv)!r} ({why}); rerun the sweep to rebuild it"
            ) from None
        from vprbench.results.result_schema import read_json_object

        plan = read_json_object(folder / "sweep.json")
        return markdown_report(
            summary,
            failed,
            f"vprbench sweep: {plan.get('name', folder.name)}",
            [f"{len(plan.get('cells', []))} cells; from `{folder}`."],
        )
    raise UserError(f"report format must be markdown, csv or json, got {fmt!r}")
