"""Reports across result folders: one row per run, as markdown, tidy CSV or JSON.

``vprbench report`` takes run, compare, robustness and sweep folders in any mix (which runs each
holds: :mod:`vprbench.cli.report`); every run found is one row, with columns that say where it came
from (``kind``, ``pair``, ``condition``, ``seed``, ``tolerance``).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import pandas as pd

from vprbench.core.errors import UserError
from vprbench.core.metric_columns import RECALL_AT, in_group, view, view_keys
from vprbench.results.result_schema import read_json_object

#: the timing and model numbers of a run row, from the declared report view
TIMING_COLUMNS = in_group(view("report"), "timing")
MODEL_COLUMNS = in_group(view("report"), "model")
#: every metric column of the report (recall@K of any K besides)
METRIC_COLUMNS = view_keys("report")
#: where a run came from (report tables only) and what its config.json says
ORIGIN_COLUMNS = ("kind", "pair", "condition")
CONFIG_COLUMNS = ("seed", "tolerance", "tolerance_unit")
GT_BY_TOLERANCE = ("frame tolerance", "distance tolerance")


def _scalar(value) -> bool:
    """What a metrics.json cell may hold: a number, a name, or nothing."""
    return value is None or isinstance(value, (bool, int, float, str))


def dig(data: Any, *keys: str) -> Any:
    """``data[k1][k2]...``, or None where a level is missing or not an object."""
    for key in keys:
        data = data.get(key) if isinstance(data, dict) else None
    return data


def _metric_names(keys: Iterable[str]) -> list[str]:
    """The metric columns of runs with these keys (the declared report view): recall@K for every K
    (ordered by K), the optional metrics where present."""
    return list(in_group(view("report", keys), ""))


def _config_columns(folder: Path) -> dict:
    """seed, the tolerance (only where the ground truth came from it) and vprbench's version."""
    path = folder / "config.json"
    config = read_json_object(path) if path.is_file() else {}
    dataset = config.get("dataset") if isinstance(config.get("dataset"), dict) else {}
    row = {
        "seed": config.get("seed"),
        "tolerance": dataset.get("tolerance"),
        "tolerance_unit": dataset.get("tolerance_unit"),
        "vprbench_version": dig(config, "provenance", "vprbench"),
    }
    bad = [k for k, v in row.items() if not _scalar(v)]
    if bad:
        raise UserError(f"{str(path)!r}: {bad[0]!r} is not a number or a name; re-run to rebuild it")
    truth = dataset.get("ground_truth")
    from_file = dataset.get("ground_truth_file") or (
        isinstance(truth, str) and not truth.startswith(GT_BY_TOLERANCE)
    )
    if from_file or row["tolerance"] is None or row["tolerance_unit"] not in ("frames", "metres"):
        row["tolerance"] = row["tolerance_unit"] = None
    row["metric_spec"] = _metric_spec(config, path)  # read, not shown (the table keeps its columns)
    return row


def _spec_order(spec: str) -> tuple[int, ...]:
    return tuple(int(part) for part in spec.split("."))


def _metric_spec(config: dict, path: Path) -> str | None:
    """The metric spec a run was scored under (config.json's ``metric_spec``; None in runs written
    before the field): a newer one than this vprbench's is one line saying to upgrade."""
    from vprbench import __version__
    from vprbench.results.evaluate import SPEC_VERSION
    from vprbench.results.result_schema import damaged

    spec = config.get("metric_spec")
    if spec is None:
        return None
    if not isinstance(spec, str) or not re.fullmatch(r"\d{1,4}(\.\d{1,4}){0,3}", spec):
        raise damaged(path, "metric_spec", spec, 'a version such as "1.2"')
    if _spec_order(spec) > _spec_order(SPEC_VERSION):
        raise UserError(
            f"{str(path)!r} was scored under metric spec {spec}; this vprbench {__version__} knows up to "
            f"{SPEC_VERSION}: upgrade vprbench (pip install -U vprbench) to read it"
        )
    return spec


def _warn_mixed_specs(rows: list[dict]) -> None:
    """One warning when the runs of one report were scored under different metric specs."""
    specs = sorted({r["metric_spec"] for r in rows if r.get("metric_spec")}, key=_spec_order)
    if len(specs) > 1:
        import warnings

        warnings.warn(
            f"these runs were scored under metric specs {', '.join(specs)} (config.json's metric_spec); "
            f"a metric whose definition changed between them is not comparable across them: re-run "
            f"the older runs to score every run under {specs[-1]}",
            stacklevel=2,
        )


def read_run(folder: str | Path, origin: dict | None = None) -> dict:
    """The wide row of one run folder (metrics.json + config.json), with ``origin``'s columns."""
    folder = Path(folder)
    path = folder / "metrics.json"
    if not path.is_file():
        raise UserError(
            f"{str(folder)!r} is not a run folder: it has no metrics.json (make one with vprbench run)"
        )
    from vprbench.results.result_schema import check_metrics

    metrics = check_metrics(read_json_object(path), path)
    for key in ("timing", "model"):
        if not isinstance(metrics.get(key, {}), dict):
            raise UserError(
                f"{str(path)!r}: {key!r} is a {type(metrics[key]).__name__}, not an object; "
                "re-run to rebuild it"
            )
    names = ["dataset", "method", *_metric_names(metrics)]
    timing, model = metrics.get("timing", {}), metrics.get("model", {})
    bad = [k for k in names if not _scalar(metrics.get(k))]
    bad += [k for k in TIMING_COLUMNS if not _scalar(timing.get(k))]
    bad += [k for k in MODEL_COLUMNS if not _scalar(model.get(k))]
    if bad:
        raise UserError(f"{str(path)!r}: {bad[0]!r} is not a number or a name; re-run to rebuild it")
    row = {k: metrics.get(k) for k in names}
    row.update({k: timing.get(k) for k in TIMING_COLUMNS})
    row.update({k: model.get(k) for k in MODEL_COLUMNS})
    row.update(_config_columns(folder))
    row["run"] = str(folder)
    row.update(origin or {})
    return row


def _is_metric(column: str) -> bool:
    return column in METRIC_COLUMNS or bool(RECALL_AT.fullmatch(column))


def _frame(rows: list[dict]) -> pd.DataFrame:
    """The wide table: who and where, the metrics (recall@K by K), then the run's folder."""
    seen = dict.fromkeys(k for row in rows for k in row)
    head = ["dataset", "method", *(k for k in ORIGIN_COLUMNS if k in seen), *CONFIG_COLUMNS]
    tail = ["run", "vprbench_version", *(["parallel_workers"] if "parallel_workers" in seen else [])]
    columns = [*head, *_metric_names(seen), *TIMING_COLUMNS, *MODEL_COLUMNS, *tail]
    wide = pd.DataFrame(rows, columns=columns)
    seed, kind = wide["seed"], pd.api.types
    if (
        kind.is_numeric_dtype(seed)
        and not kind.is_bool_dtype(seed)
        and ((seed % 1 == 0) & (seed.abs() < 2**53) | seed.isna()).all()
    ):
        wide["seed"] = seed.astype("Int64")  # whole numbers, not 0.0, beside a missing seed
    return wide


def wide_table(folders: Iterable[str | Path]) -> pd.DataFrame:
    """One row per run folder."""
    return _frame([read_run(f) for f in folders])


def tidy_table(wide: pd.DataFrame) -> pd.DataFrame:
    """One row per (dataset, method, run, metric): the form for CSV files and pandas."""
    from vprbench.results.schema import SCHEMA_VERSION

    ids = ["dataset", "method", "run"]
    ids += [c for c in wide.columns if c not in ids and not _is_metric(c)]
    tidy = wide.melt(
        id_vars=ids,
        value_vars=[c for c in wide.columns if _is_metric(c)],
        var_name="metric",
        value_name="value",
    )
    tidy["schema_version"] = SCHEMA_VERSION
    return tidy


# ---- the runs of the report's inputs --------------------------------------------------------------


@dataclass
class Found:
    """The runs of one report input: (run folder, origin columns) each, and a sweep's failed cells."""

    path: Path
    kind: str
    runs: list[tuple[Path, dict]] = field(default_factory=list)
    failed: list[dict] = field(default_factory=list)


def report_table(found: list[Found]) -> pd.DataFrame:
    """The wide table of every run found (each run folder once, in the order given)."""
    rows, seen = [], set()
    for item in found:
        for run, origin in item.runs:
            key = run.resolve()
            if key not in seen:
                seen.add(key)
                rows.append(read_run(run, origin))
    if not rows:
        raise UserError(f"no finished run in {', '.join(repr(str(f.path)) for f in found)}; finish it first")
    _warn_mixed_specs(rows)
    wide = _frame(rows)
    wide["pair"] = wide["pair"].fillna(wide["dataset"])
    if "parallel_workers" in wide:
        wide["parallel_workers"] = (
            pd.to_numeric(wide["parallel_workers"], errors="coerce").fillna(1).astype(int)
        )
    return wide


# ---- text ---------------------------------------------------------------------------------------


def _fmt(value) -> str:
    from vprbench.core.formatting import fmt_metric

    return fmt_metric(value)


def _cell(row: pd.Series, column: str) -> str:
    """One markdown cell (a tolerance with its unit: ``2 m``, ``1 frames``)."""
    if column == "tolerance" and _fmt(row.get("tolerance")) != "–":
        unit = {"metres": "m"}.get(row.get("tolerance_unit"), row.get("tolerance_unit"))
        return f"{float(row['tolerance']):g} {unit}"
    return _fmt(row[column]).replace("|", "\\|") if column in row else "–"


def markdown_columns(wide: pd.DataFrame) -> list[str]:
    """The default columns of the per-run markdown table: who, where, every score, the timings."""
    cols = ["dataset", "method"]
    cols += ["kind"] if "kind" in wide else []
    cols += ["condition"] if "condition" in wide and (wide["condition"].fillna("") != "").any() else []
    return [*cols, "seed", "tolerance", *view_keys("report_markdown", wide.columns)]


def markdown_table(wide: pd.DataFrame, columns: Iterable[str] | None = None) -> str:
    """One row per run (the first two columns are dataset and method)."""
    cols = list(columns or markdown_columns(wide))
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, row in wide.iterrows():
        lines.append("| " + " | ".join(_cell(row, c) for c in cols) + " |")
    return "\n".join(lines) + "\n"


GROUP_KEYS = ("method", "pair", "condition", "tolerance")


def grouped_markdown(wide: pd.DataFrame, found: list[Found]) -> str:
    """One row per (method, pair, condition, tolerance): ``mean ± sd [min, max]`` over its runs."""
    from vprbench.sweep.report import PARALLEL_MARK, spread
    from vprbench.sweep.tables import summary_table

    wide = wide.assign(
        method=wide["method"].fillna("–"),
        pair=wide["pair"].fillna("–"),
        condition=wide["condition"].fillna(""),
        tolerance=[_cell(row, "tolerance") for _, row in wide.iterrows()],
    )
    tidy = tidy_table(wide).rename(columns={"method": "method_label"})
    tidy["value"] = pd.to_numeric(tidy["value"], errors="coerce")
    workers = tidy["parallel_workers"] if "parallel_workers" in tidy else 1
    tidy["timing_parallel"] = tidy["metric"].isin(TIMING_COLUMNS) & (workers > 1)
    stats = {}
    for (condition, tolerance), sub in tidy.groupby(["condition", "tolerance"], sort=False):
        for _, row in summary_table(sub).iterrows():
            stats[(row["method_label"], row["pair"], condition, tolerance, row["metric"])] = row
    metrics = list(view_keys("report_grouped", wide.columns))
    shown = ["method", "pair", *(["condition"] if (wide["condition"] != "").any() else []), "tolerance"]
    lines = [
        "| " + " | ".join([*shown, "runs", "seeds", *metrics]) + " |",
        "|---" * (len(shown) + 2 + len(metrics)) + "|",
    ]
    parallel = False
    rank = {m: i for i, m in enumerate(dict.fromkeys(wide["method"]))}  # methods in the order found
    for key, group in sorted(wide.groupby(list(GROUP_KEYS), sort=False), key=lambda g: rank[g[0][0]]):
        seeds = sorted({str(s) for s in group["seed"].dropna()}, key=lambda s: (len(s), s))
        cells = []
        for metric in metrics:
            row = stats.get((*key, metric))
            mark = f" {PARALLEL_MARK}" if row is not None and row["timing_parallel"] else ""
            parallel = parallel or bool(mark)
            cells.append("–" if row is None or row["n"] == 0 else spread(row) + mark)
        who = dict(zip(GROUP_KEYS, key))
        head = [str(who[c]).replace("|", "\\|") for c in shown]
        lines.append("| " + " | ".join([*head, str(len(group)), ", ".join(seeds) or "–", *cells]) + " |")
    kinds = pd.Series([f.kind for f in found]).value_counts(sort=False)
    counts = ", ".join(f"{n} {k}" for k, n in kinds.items())
    parts = [
        "# vprbench report",
        "",
        f"{len(wide)} run{'s' if len(wide) != 1 else ''} from {len(found)} folder(s) ({counts}): "
        + ", ".join(f"`{f.path}`" for f in found)
        + ".",
        "One row per method, pair, condition and tolerance; cells as `mean ± sd [min, max]` over its runs "
        "(sd with n - 1), a single value where there is one run.",
        "",
        *lines,
        "",
    ]
    if parallel:
        parts += [f"{PARALLEL_MARK} timed while several sweep cells ran at once: compare with care.", ""]
    failed = [cell for f in found for cell in f.failed]
    if failed:
        parts += [f"{len(failed)} sweep cell(s) failed and are left out: see each sweep's report.md.", ""]
    return "\n".join(parts)


def terminal_report(found: list[Found], width: int | None = None):
    """The report as a rich table for a terminal: a single sweep's methods x pairs (mean ± sd over
    seeds), else one row per run (method, pair, condition, seed, every metric that fits)."""
    from vprbench.core.fitted_table import Column, fitted_table, run_columns
    from vprbench.core.terminal import table_width

    width = width or table_width()
    if len(found) == 1 and found[0].kind == "sweep":
        from vprbench.sweep.report import read_summary, terminal_table

        return terminal_table(read_summary(Path(found[0].path)), f"sweep {found[0].path}", width)
    wide = report_table(found)
    rows = [{k: (None if v is pd.NA else v) for k, v in row.items()} for row in wide.to_dict("records")]
    names, same = [Column("method", "method", 100, label=True)], []
    for key, column in (
        ("pair", Column("pair", "pair", 99, label=True)),
        ("condition", Column("condition", "condition", 99, label=True)),
        ("seed", Column("seed", "seed", 98)),
    ):
        values = {_fmt(row.get(key)) for row in rows}
        if len(values) > 1:
            names.append(column)
        elif values - {"–", ""}:  # one value for every run: said once, in the title
            same.append(f"{key} {values.pop()}")
    folders = ", ".join(str(f.path) for f in found)
    return fitted_table(
        f"{len(rows)} run(s) from {folders}" + (f" ({', '.join(same)})" if same else ""),
        run_columns(rows, tuple(names)),
        rows,
        width,
        group=lambda row: (row.get("pair"), row.get("condition")),
        per="pair and condition" if "condition" in {c.key for c in names} else "pair",
    )


def render_found(found: list[Found], fmt: str) -> str:
    """The report text of the inputs' runs in ``fmt`` (markdown, csv, json)."""
    if fmt not in ("markdown", "csv", "json"):
        raise UserError(f"report format must be markdown, csv or json, got {fmt!r}")
    if len(found) == 1 and found[0].kind == "sweep":
        from vprbench.sweep.report import render_sweep

        return render_sweep(found[0].path, fmt)
    wide = report_table(found)
    if fmt == "csv":
        return tidy_table(wide).to_csv(index=False)
    if fmt == "json":
        return json.dumps(json.loads(wide.to_json(orient="records")), indent=2) + "\n"
    if any(f.kind == "sweep" for f in found):
        return grouped_markdown(wide, found)
    return markdown_table(wide)
