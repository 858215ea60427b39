"""The one declared table of metric columns: what each number of ``metrics.json`` is and where it shows.

:data:`COLUMNS` declares every number a run reports, in ``metrics.json``'s order: its key, its short
label (terminal headings), its long label (report headings), how it is written (``fmt``), which way
is better, its unit, where in ``metrics.json`` it lives (``group``: top level, ``timing`` or
``model``) and how long it stays in a terminal table that must narrow (``keep``). recall@K is a
family: K 1, 5 and 10 are declared rows, any other K is :func:`recall_column` (``--recall-at``).

:data:`VIEWS` says which columns each output shows, in its order: the evaluator's metric keys, the
terminal table, the report (``summary.csv``'s metric rows, the markdown of ``report.md`` and
``vprbench report``), a sweep's tidy results and its report sections, the robustness report,
the bootstrap and inspect.md. A view's entry ``"KEY?"`` is shown only where some row has it; ``"recall_at_K"``
stands for recall@K of every other K the rows hold, by K, in its place; ``"recall_at_*"`` for
recall@1, 5 and 10 and every other K the rows hold, all by K. Every user reads its columns here
(:func:`view`, :func:`view_keys`); nothing keeps its own list.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Iterable

#: how a value is written: a share in [0, 1], a whole count, seconds, megabytes, a plain number
FORMATS = ("share", "count", "seconds", "megabytes", "number")
#: where a value lives in metrics.json: top level, or in its "timing" or "model" object
GROUPS = ("", "timing", "model")
#: the placeholders of a view: recall@K of the K it does not name (by K), and every K (by K)
RECALL_FAMILY = "recall_at_K"
RECALL_ALL = "recall_at_*"
RECALL_AT = re.compile(r"recall_at_([1-9][0-9]*)")


@dataclass(frozen=True)
class MetricColumn:
    """One declared number of a run: ``key`` in metrics.json (in ``group``), ``short`` and ``long``
    labels, ``fmt`` (one of :data:`FORMATS`), ``better`` (``"high"``, ``"low"`` or ``""``: neither),
    ``unit`` (``""`` for a share), ``keep`` (terminal: higher stays longer when a table narrows)."""

    key: str
    short: str
    long: str
    fmt: str
    better: str
    unit: str
    keep: int = 0
    group: str = ""


def recall_column(k: int) -> MetricColumn:
    """recall@K for any K (the declared K 1, 5 and 10 keep their own row)."""
    declared = _BY_KEY.get(f"recall_at_{k}")
    return declared or MetricColumn(f"recall_at_{k}", f"R@{k}", f"recall@{k}", "share", "high", "", 34)


_SHARE = ("share", "high", "")
COLUMNS: tuple[MetricColumn, ...] = (
    MetricColumn("auc_pr", "AUC-PR", "auc_pr", *_SHARE, keep=90),
    MetricColumn("auc_pr_multi", "AUC multi", "auc_pr, multi-match", *_SHARE, keep=38),
    MetricColumn("average_precision", "AP", "average precision", *_SHARE, keep=40),
    MetricColumn("recall_at_1", "R@1", "recall@1", *_SHARE, keep=85),
    MetricColumn("recall_at_5", "R@5", "recall@5", *_SHARE, keep=50),
    MetricColumn("recall_at_10", "R@10", "recall@10", *_SHARE, keep=35),
    MetricColumn("recall_at_100_precision", "R@100%P", "recall@100% precision", *_SHARE, keep=60),
    MetricColumn("max_f1", "maxF1", "max F1", *_SHARE, keep=55),
    MetricColumn("extended_precision", "EP", "extended precision", *_SHARE),
    MetricColumn("n_queries", "queries", "counted queries", "count", "", "queries"),
    MetricColumn("n_queries_total", "all queries", "all queries", "count", "", "queries"),
    MetricColumn(
        "n_unmatched", "unmatched", "unmatched queries (the method gave no match)", "count", "", "queries", 80
    ),
    MetricColumn("n_ignored", "ignored", "queries left out of precision", "count", "", "queries"),
    MetricColumn("extract_s", "extract s", "extraction seconds", "seconds", "low", "s", 30, "timing"),
    MetricColumn("match_s", "match s", "matching seconds", "seconds", "low", "s", 25, "timing"),
    MetricColumn("per_query_s", "s/query", "seconds per query", "seconds", "low", "s", 70, "timing"),
    MetricColumn("decode_s", "decode s", "decoding seconds", "seconds", "low", "s", group="timing"),
    MetricColumn("peak_rss_mb", "peak MB", "peak memory (MB)", "megabytes", "low", "MB", group="timing"),
    MetricColumn("params", "params", "learned parameters", "number", "", "parameters", group="model"),
    MetricColumn("layers", "layers", "layers", "number", "", "layers", group="model"),
    MetricColumn("neurons", "neurons", "neurons", "number", "", "neurons", group="model"),
)
_BY_KEY = {c.key: c for c in COLUMNS}

_SPEC = (
    "auc_pr",
    "auc_pr_multi",
    "average_precision",
    "recall_at_1",
    "recall_at_5",
    "recall_at_10",
    "recall_at_100_precision",
    "max_f1",
    "extended_precision",
    "n_queries",
)
_AUC = ("auc_pr", "auc_pr_multi?", "average_precision")
VIEWS: dict[str, tuple[str, ...]] = {
    # the metrics of spec v1.2 the evaluator computes for every run (the counts beside them are in COLUMNS)
    "evaluator": _SPEC,
    # a table of runs on a terminal (vprbench run/compare/report, a sweep's methods x pairs)
    "terminal": (
        *_AUC,
        "recall_at_1",
        "recall_at_5",
        "recall_at_10",
        RECALL_FAMILY,
        "recall_at_100_precision",
        "max_f1",
        "n_unmatched",
        "extract_s",
        "match_s",
        "per_query_s",
    ),
    # one row per run: summary.csv's metric rows (compare, vprbench report --format csv/json)
    "report": (
        *_AUC,
        RECALL_ALL,
        "recall_at_100_precision",
        "max_f1",
        "extended_precision?",
        "n_unmatched?",
        "n_queries",
        "extract_s",
        "match_s",
        "per_query_s",
        "peak_rss_mb",
        "params",
        "layers",
        "neurons",
    ),
    # the per-run markdown table (compare's report.md, vprbench report)
    "report_markdown": (
        *_AUC,
        RECALL_ALL,
        "recall_at_100_precision",
        "max_f1",
        "extended_precision?",
        "n_unmatched?",
        "extract_s",
        "match_s",
        "per_query_s",
        "params",
    ),
    # vprbench report over several folders with a sweep: mean ± sd per method, pair and condition
    "report_grouped": (
        "auc_pr",
        "auc_pr_multi?",
        RECALL_ALL,
        "recall_at_100_precision",
        "max_f1",
        "extended_precision?",
        "n_unmatched?",
        "per_query_s",
    ),
    # a sweep's tidy results.parquet/.csv: one row per cell and metric
    "sweep": (
        *_SPEC,
        "n_unmatched",
        RECALL_FAMILY,
        "extract_s",
        "match_s",
        "per_query_s",
        "decode_s",
        "peak_rss_mb",
        "params",
        "layers",
        "neurons",
    ),
    # a sweep's report.md: one methods x pairs section each (long labels)
    "sweep_sections": (
        "auc_pr",
        "auc_pr_multi",
        "recall_at_1",
        "recall_at_100_precision",
        "per_query_s",
        "n_unmatched",
    ),
    # the sections of a sweep's report.md whose best mean per pair is bold
    "sweep_best": ("auc_pr", "recall_at_1", "recall_at_100_precision", "per_query_s"),
    # compare --robustness: the metrics kept per condition
    "robustness": ("auc_pr", "recall_at_1", "recall_at_100_precision"),
    # a sweep's --bootstrap intervals
    "bootstrap": ("auc_pr", "recall_at_1"),
    # the first line of a run's inspect.md
    "inspect": ("auc_pr", "recall_at_1"),
}


def column(key: str) -> MetricColumn:
    """The declared column of ``key`` (recall@K of any K included); KeyError for an undeclared key."""
    if key in _BY_KEY:
        return _BY_KEY[key]
    match = RECALL_AT.fullmatch(key)
    if match:
        return recall_column(int(match.group(1)))
    raise KeyError(f"{key!r} is not a declared metric column (vprbench.core.metric_columns)")


def is_declared(key: str) -> bool:
    """Whether ``key`` names a declared column (recall@K of any whole K included)."""
    return key in _BY_KEY or RECALL_AT.fullmatch(key) is not None


def recall_ks(keys: Iterable[str]) -> list[int]:
    """The K of every ``recall_at_K`` among ``keys``, sorted (``recall_at_100_precision`` is not one)."""
    return sorted({int(m.group(1)) for k in keys if (m := RECALL_AT.fullmatch(k))})


def view(name: str, present: Iterable[str] | None = None) -> list[MetricColumn]:
    """The columns of view ``name`` in its order. ``present``: the keys the rows hold; a ``KEY?``
    entry is kept only where it is among them, ``recall_at_K`` becomes recall@K for each of their K
    the view does not name, ``recall_at_*`` recall@1, 5, 10 and their K. Without ``present``: every
    entry, no K beyond the declared ones."""
    entries = VIEWS[name]
    keys = None if present is None else set(present)
    fixed = {e.rstrip("?") for e in entries}
    held = recall_ks(keys or ())
    out = []
    for entry in entries:
        if entry == RECALL_FAMILY:
            out += [recall_column(k) for k in held if f"recall_at_{k}" not in fixed]
        elif entry == RECALL_ALL:
            out += [recall_column(k) for k in sorted({*recall_ks(_BY_KEY), *held})]
        elif entry.endswith("?"):
            if keys is None or entry[:-1] in keys:
                out.append(column(entry[:-1]))
        else:
            out.append(column(entry))
    return out


def view_keys(name: str, present: Iterable[str] | None = None) -> tuple[str, ...]:
    """The keys of :func:`view`."""
    return tuple(c.key for c in view(name, present))


def in_group(columns: Iterable[MetricColumn], group: str) -> tuple[str, ...]:
    """The keys of ``columns`` that live in metrics.json's ``group`` (``""``: the top level)."""
    return tuple(c.key for c in columns if c.group == group)


def keys_of(fmt: str) -> tuple[str, ...]:
    """The declared keys written as ``fmt`` (e.g. every count, every share)."""
    return tuple(c.key for c in COLUMNS if c.fmt == fmt)


def is_count(key: str) -> bool:
    """Whether ``key`` is a declared whole count (``n_unmatched``, ``n_queries``, ...)."""
    return key in _BY_KEY and _BY_KEY[key].fmt == "count"
