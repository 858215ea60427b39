"""The sweep's tables: tidy results (one row per cell and metric), spread over seeds, bootstrap.

``results`` has one row per (cell, metric) with the method label, options, dataset, pair, seed,
the parallel worker count, the vprbench version and the schema version. ``summary`` has one row
per (method, pair, metric): the number of cells (seeds) and the mean, standard deviation (n - 1),
min and max over them; with a bootstrap, a 95% interval of the seed mean of auc_pr and recall@1
from resampling the queries (the same resample for every seed of a group).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from vprbench.core.errors import UserError
from vprbench.core.metric_columns import in_group, view, view_keys
from vprbench.sweep.spec import Cell

BOOTSTRAPPED = view_keys("bootstrap")
RESULT_COLUMNS = (
    "key",
    "cell",
    "method",
    "method_label",
    "options",
    "dataset",
    "pair",
    "reference",
    "query",
    "seed",
    "seeded",
    "metric",
    "value",
    "parallel_workers",
    "timing_parallel",
    "vprbench_version",
    "schema_version",
)


def cell_rows(cell: Cell, folder: Path, marker: dict) -> list[dict[str, Any]]:
    """The tidy rows of one complete cell, from its metrics.json."""
    from vprbench.results.result_schema import check_metrics, read_json_object

    metrics = check_metrics(read_json_object(folder / "metrics.json"), folder / "metrics.json")
    timing, model = metrics.get("timing", {}), metrics.get("model", {})
    workers = int((marker.get("parallel") or {}).get("workers", 1))
    base = {
        "key": cell.key,
        "cell": folder.name,
        "method": cell.method.name,
        "method_label": cell.method.label,
        "options": json.dumps(cell.method.options, sort_keys=True),
        "dataset": cell.pair.resolved["dataset"] or "folders",
        "pair": cell.pair.name,
        "reference": cell.pair.resolved["reference"],
        "query": cell.pair.resolved["query"],
        "seed": cell.seed,
        "seeded": cell.method.seeded,
        "parallel_workers": workers,
        "vprbench_version": marker.get("vprbench"),
        "schema_version": marker.get("schema_version"),
    }
    rows = []
    # the declared sweep view: the metrics (recall@K of --recall-at's other K after them), the
    # timings (marked where cells ran in parallel) and the model size
    shown = view("sweep", metrics)
    parts = ((metrics, in_group(shown, ""), False), (timing, in_group(shown, "timing"), True))
    parts += ((model, in_group(shown, "model"), False),)
    for group, names, parallel_marked in parts:
        for name in names:
            value = group.get(name)
            rows.append(
                {
                    **base,
                    "metric": name,
                    "value": np.nan if value is None else float(value),
                    "timing_parallel": bool(parallel_marked and workers > 1),
                }
            )
    return rows


def results_table(rows: list[dict[str, Any]]) -> pd.DataFrame:
    frame = pd.DataFrame(rows, columns=list(RESULT_COLUMNS))
    frame["seed"] = frame["seed"].astype("Int64")
    frame["value"] = frame["value"].astype("float64")
    return frame


def write_results(frame: pd.DataFrame, store) -> None:
    """results.parquet and results.csv, each written atomically."""
    import io

    buf = io.BytesIO()
    frame.to_parquet(buf, index=False)
    store.write_bytes("results.parquet", buf.getvalue())
    store.write_text("results.csv", frame.to_csv(index=False))


def summary_table(results: pd.DataFrame, boot: dict | None = None) -> pd.DataFrame:
    """mean, sd, min, max per (method_label, pair, metric) over the cells (seeds), in plan order."""
    cols = [
        "method_label",
        "pair",
        "metric",
        "n",
        "mean",
        "sd",
        "min",
        "max",
        "boot_low",
        "boot_high",
        "timing_parallel",
    ]
    if results.empty:
        return pd.DataFrame(columns=cols + ["schema_version"])
    grouped = results.groupby(["method_label", "pair", "metric"], sort=False)
    out = grouped["value"].agg(n="count", mean="mean", sd="std", min="min", max="max").reset_index()
    out["timing_parallel"] = grouped["timing_parallel"].any().values
    out["boot_low"] = np.nan
    out["boot_high"] = np.nan
    for (label, pair, metric), (lo, hi) in (boot or {}).items():
        sel = (out["method_label"] == label) & (out["pair"] == pair) & (out["metric"] == metric)
        out.loc[sel, ["boot_low", "boot_high"]] = [lo, hi]
    out = out[cols]
    from vprbench.results.schema import SCHEMA_VERSION

    out.insert(len(cols), "schema_version", SCHEMA_VERSION)
    return out


# ---- bootstrap over queries --------------------------------------------------------------------


def read_queries(folder: Path, marker: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per query from matches.csv and the marker: correct, confidence, counted, in the PR curve."""
    from vprbench.results.result_schema import check_matches

    path = folder / "matches.csv"
    try:
        table = check_matches(pd.read_csv(path), path)
    except (OSError, ValueError) as exc:
        raise UserError(f"cannot read {str(path)!r} ({' '.join(str(exc).split())[:80]}); re-run") from None
    correct = table["correct"].to_numpy().astype(bool)
    conf = pd.to_numeric(table["score"], errors="coerce").to_numpy(dtype=np.float64)
    conf = np.where((table["ref_index"].to_numpy() >= 0) & ~np.isnan(conf), conf, -np.inf)
    counted = np.ones(correct.size, dtype=bool)
    counted[np.asarray(marker.get("not_counted", []), dtype=np.int64)] = False
    in_curve = counted.copy()
    in_curve[np.asarray(marker.get("ignored", []), dtype=np.int64)] = False
    return correct, conf, counted, in_curve


def _metrics_of(correct, conf, in_curve, draw) -> tuple[float, float]:
    from vprbench.results.evaluate import auc_pr, pr_curve

    c, s, k = correct[draw], conf[draw], in_curve[draw]
    return auc_pr(pr_curve(c[k], s[k], draw.size)), float(c.mean()) if draw.size else 0.0


def bootstrap_group(cells: list[tuple], n_boot: int, seed: int) -> dict[str, dict[str, Any]]:
    """95% percentile intervals from ``n_boot`` resamples of the counted queries.

    ``cells`` holds (correct, confidence, counted, in_curve) per seed of one (method, pair). Every
    resample draws the same query positions for all seeds (paired), so the interval of the seed
    mean reflects the queries, not the seeds. Returns ``{"cells": [per cell {metric: (lo, hi)}],
    "mean": {metric: (lo, hi)}}``.
    """
    rng = np.random.default_rng([seed, n_boot])
    counted_idx = [np.flatnonzero(c[2]) for c in cells]
    paired = len({idx.size for idx in counted_idx}) == 1
    values = np.empty((n_boot, len(cells), 2))
    for b in range(n_boot):
        n0 = counted_idx[0].size
        shared = rng.integers(0, n0, n0) if paired and n0 else None
        for j, (correct, conf, _, in_curve) in enumerate(cells):
            idx = counted_idx[j]
            pick = shared if shared is not None else rng.integers(0, max(idx.size, 1), idx.size)
            values[b, j] = _metrics_of(correct, conf, in_curve, idx[pick])

    def interval(v: np.ndarray) -> tuple[float, float]:
        lo, hi = np.percentile(v, [2.5, 97.5])
        return float(lo), float(hi)

    per_cell = [{m: interval(values[:, j, i]) for i, m in enumerate(BOOTSTRAPPED)} for j in range(len(cells))]
    mean = {m: interval(values[:, :, i].mean(axis=1)) for i, m in enumerate(BOOTSTRAPPED)}
    return {"cells": per_cell, "mean": mean}


def bootstrap_rows(done: list[tuple[Cell, Path, dict]], n_boot: int) -> tuple[list[dict], dict]:
    """Per-cell interval rows for the results table, and the group intervals for the summary."""
    from vprbench.sweep.spec import cell_key

    groups: dict[tuple[str, str], list[tuple[Cell, Path, dict]]] = {}
    for item in done:
        groups.setdefault((item[0].method.label, item[0].pair.name), []).append(item)
    rows, summary = [], {}
    for (label, pair), items in groups.items():
        data = [read_queries(folder, marker) for _, folder, marker in items]
        seed = int(cell_key({"bootstrap": [label, pair]})[:8], 16)
        result = bootstrap_group(data, n_boot, seed)
        for (cell, folder, marker), intervals in zip(items, result["cells"]):
            base = cell_rows(cell, folder, marker)[0]
            for metric, (lo, hi) in intervals.items():
                for suffix, value in (("boot_low", lo), ("boot_high", hi)):
                    rows.append(
                        {**base, "metric": f"{metric}_{suffix}", "value": value, "timing_parallel": False}
                    )
        for metric, interval in result["mean"].items():
            summary[(label, pair, metric)] = interval
    return rows, summary
