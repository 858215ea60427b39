"""Reports across run folders: one tidy row per (dataset, method, metric), as markdown, CSV or JSON."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable

import pandas as pd

from .errors import UserError

WIDE_COLUMNS = (
    "dataset",
    "method",
    "auc_pr",
    "average_precision",
    "recall_at_1",
    "recall_at_5",
    "recall_at_10",
    "recall_at_100_precision",
    "max_f1",
    "n_queries",
    "extract_s",
    "match_s",
    "per_query_s",
    "peak_rss_mb",
    "params",
    "layers",
    "neurons",
)
METRIC_COLUMNS = WIDE_COLUMNS[2:]
#: a metrics.json larger than this is not one vprbench wrote
MAX_METRICS_BYTES = 16 << 20


def _scalar(value) -> bool:
    """What a metrics.json cell may hold: a number, a name, or nothing."""
    return value is None or isinstance(value, (bool, int, float, str))


def read_run(folder: str | Path) -> dict:
    """The wide row of one run folder (metrics.json + config.json)."""
    folder = Path(folder)
    path = folder / "metrics.json"
    if not path.is_file():
        raise UserError(
            f"{str(folder)!r} is not a run folder: it has no metrics.json (make one with vprbench run)"
        )
    try:
        if path.stat().st_size > MAX_METRICS_BYTES:
            raise UserError(
                f"{str(path)!r} is {path.stat().st_size} bytes, far more than a metrics.json "
                "holds; re-run to rebuild it"
            )
        metrics = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, RecursionError) as exc:
        why = "nested too deeply" if isinstance(exc, RecursionError) else " ".join(str(exc).split())[:120]
        raise UserError(f"{str(path)!r} is not valid JSON ({why}); re-run to rebuild it") from None
    except OSError as exc:
        raise UserError(f"cannot read {str(path)!r} ({exc.strerror or exc}); check its permissions") from None
    if not isinstance(metrics, dict):
        raise UserError(
            f"{str(path)!r} holds a JSON {type(metrics).__name__}, not the object of metrics "
            "vprbench writes; re-run to rebuild it"
        )
    for key in ("timing", "model"):
        if not isinstance(metrics.get(key, {}), dict):
            raise UserError(
                f"{str(path)!r}: {key!r} is a {type(metrics[key]).__name__}, not an object; "
                "re-run to rebuild it"
            )
    bad = [k for k in WIDE_COLUMNS if not _scalar(metrics.get(k))]
    bad += [
        k
        for part in ("timing", "model")
        for k, v in metrics.get(part, {}).items()
        if k in WIDE_COLUMNS and not _scalar(v)
    ]
    if bad:
        raise UserError(f"{str(path)!r}: {bad[0]!r} is not a number or a name; re-run to rebuild it")
    timing, model = metrics.get("timing", {}), metrics.get("model", {})
    row = {k: metrics.get(k) for k in WIDE_COLUMNS if k not in timing and k not in model}
    row.update({k: timing.get(k) for k in ("extract_s", "match_s", "per_query_s", "peak_rss_mb")})
    row.update({k: model.get(k) for k in ("params", "layers", "neurons")})
    row["run"] = str(folder)
    return row


def wide_table(folders: Iterable[str | Path]) -> pd.DataFrame:
    rows = [read_run(f) for f in folders]
    return pd.DataFrame(rows, columns=list(WIDE_COLUMNS) + ["run"])


def tidy_table(wide: pd.DataFrame) -> pd.DataFrame:
    """One row per (dataset, method, metric): the form for CSV files and pandas."""
    from .schema import SCHEMA_VERSION

    tidy = wide.melt(
        id_vars=["dataset", "method", "run"],
        value_vars=list(METRIC_COLUMNS),
        var_name="metric",
        value_name="value",
    )
    tidy["schema_version"] = SCHEMA_VERSION
    return tidy


def _fmt(value) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return "–"
    if isinstance(value, float):
        return f"{value:.3f}" if abs(value) >= 0.001 or value == 0 else f"{value:.2e}"
    return str(value)


def markdown_table(wide: pd.DataFrame, columns: Iterable[str] | None = None) -> str:
    cols = list(
        columns
        or (
            "dataset",
            "method",
            "auc_pr",
            "average_precision",
            "recall_at_1",
            "recall_at_5",
            "recall_at_100_precision",
            "max_f1",
            "extract_s",
            "match_s",
            "per_query_s",
            "params",
        )
    )
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, row in wide.iterrows():
        lines.append("| " + " | ".join(_fmt(row[c]) if c in row else "–" for c in cols) + " |")
    return "\n".join(lines) + "\n"


def render(folders: list[str | Path], fmt: str) -> str:
    """The report text in ``fmt`` (markdown, csv, json)."""
    wide = wide_table(folders)
    if fmt == "markdown":
        return markdown_table(wide)
    if fmt == "csv":
        return tidy_table(wide).to_csv(index=False)
    if fmt == "json":
        return json.dumps(json.loads(wide.to_json(orient="records")), indent=2) + "\n"
    raise UserError(f"report format must be markdown, csv or json, got {fmt!r}")
