"""The one declared table of metric columns (``vprbench.core.metric_columns``): the evaluator, the
terminal table, summary.csv, report.md and the sweep's tables read their columns from it."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli

from vprbench.api.method import MatchResult
from vprbench.core import metric_columns as mc
from vprbench.groundtruth.groundtruth import GroundTruth
from vprbench.results.evaluate import METRIC_KEYS, evaluate

pytestmark = pytest.mark.usefixtures("own_cache")


def test_every_view_names_declared_columns_of_known_kinds() -> None:
    for name, entries in mc.VIEWS.items():
        for entry in entries:
            if entry not in (mc.RECALL_FAMILY, mc.RECALL_ALL):
                assert mc.is_declared(entry.rstrip("?")), (name, entry)
    keys = [c.key for c in mc.COLUMNS]
    assert len(keys) == len(set(keys)) and len({c.short for c in mc.COLUMNS}) == len(keys)
    for col in mc.COLUMNS:
        assert col.fmt in mc.FORMATS and col.group in mc.GROUPS and col.better in ("high", "low", "")
        assert col.short and col.long and (col.unit == "") == (col.fmt == "share")
    with pytest.raises(KeyError, match="not a declared metric column"):
        mc.column("auc_roc")


def test_every_key_the_evaluator_returns_is_declared_and_every_declared_key_is_produced() -> None:
    rng = np.random.default_rng(0)
    scores = rng.random((12, 30))
    scores[3] = -np.inf  # one unmatched query
    valid = np.ones(12, dtype=bool)
    valid[3] = False
    result = MatchResult.from_scores(scores, valid=valid)
    hard = GroundTruth.from_sets([[q, q + 1] for q in range(12)], 30)
    soft = GroundTruth.from_sets([[q + 2] for q in range(12)], 30)
    gt = GroundTruth(hard.indptr, hard.indices, 30, "test", ignore=soft)
    metrics, _, _ = evaluate(result, gt, recall_at=(1, 5, 10, 20))
    assert all(mc.is_declared(k) for k in metrics), [k for k in metrics if not mc.is_declared(k)]
    top_level = {c.key for c in mc.COLUMNS if c.group == ""}
    assert top_level <= set(metrics), top_level - set(metrics)  # no declared column the evaluator lacks
    assert "recall_at_20" in metrics and mc.column("recall_at_20").short == "R@20"
    # the spec's keys in metrics.json order are the evaluator view
    assert METRIC_KEYS == mc.view_keys("evaluator") == tuple(k for k in metrics if k in METRIC_KEYS)


def test_views_place_recall_at_k_and_optional_columns() -> None:
    held = {"auc_pr", "recall_at_1", "recall_at_3", "recall_at_20", "n_unmatched"}
    report = mc.view_keys("report", held)
    ks = ("recall_at_1", "recall_at_3", "recall_at_5", "recall_at_10")
    assert report[:6] == ("auc_pr", "average_precision", *ks)
    assert "auc_pr_multi" not in report and "extended_precision" not in report and "n_unmatched" in report
    terminal = mc.view_keys("terminal", held)
    assert terminal.index("recall_at_3") == terminal.index("recall_at_10") + 1  # other K after R@10
    sweep = mc.view_keys("sweep", held)
    assert sweep.index("recall_at_3") == sweep.index("n_unmatched") + 1
    every, some = mc.view_keys("report"), mc.view_keys("report", ())
    assert {"auc_pr_multi", "extended_precision", "n_unmatched"} == set(every) - set(some)


def _fake_run(folder: Path, extra: dict | None = None) -> Path:
    """A run folder as report reads it: metrics.json and config.json."""
    folder.mkdir(parents=True)
    metrics = {"method": "sad", "dataset": "synthetic", **{k: 0.5 for k in mc.VIEWS["evaluator"]}}
    metrics.update(n_queries=12, n_queries_total=12, n_unmatched=0, **(extra or {}))
    metrics["timing"] = {"extract_s": 0.1, "match_s": 0.2, "per_query_s": 0.01, "peak_rss_mb": 100.0}
    metrics["model"] = {"params": 0, "layers": 0, "neurons": 0}
    (folder / "metrics.json").write_text(json.dumps(metrics))
    (folder / "config.json").write_text(json.dumps({"seed": 0, "dataset": {}}))
    return folder


def test_the_report_terminal_and_sweep_tables_follow_the_table(tmp_path: Path, monkeypatch) -> None:
    """Reorder a view and relabel a column: every user shows the change (none keeps its own list)."""
    from vprbench.core.fitted_table import run_columns
    from vprbench.reports.report import markdown_columns, tidy_table, wide_table
    from vprbench.sweep.report import markdown_report
    from vprbench.sweep.spec_parse import parse_spec
    from vprbench.sweep.tables import cell_rows

    run = _fake_run(tmp_path / "run", {"recall_at_20": 0.75})
    report = list(mc.VIEWS["report"])
    report.remove("max_f1")
    monkeypatch.setitem(mc.VIEWS, "report", ("max_f1", *report))
    monkeypatch.setitem(mc.VIEWS, "report_markdown", ("max_f1", "recall_at_*"))
    monkeypatch.setitem(mc.VIEWS, "terminal", ("recall_at_1", "auc_pr"))
    monkeypatch.setitem(mc.VIEWS, "sweep", ("max_f1", "recall_at_K", "per_query_s"))
    monkeypatch.setitem(mc._BY_KEY, "auc_pr", mc.MetricColumn("auc_pr", "AUC!", "auc!", "share", "high", ""))
    wide = wide_table([run])
    metrics = list(dict.fromkeys(tidy_table(wide)["metric"]))
    assert metrics[:4] == ["max_f1", "auc_pr", "auc_pr_multi", "average_precision"]
    assert "recall_at_20" in metrics
    ks = ["recall_at_1", "recall_at_5", "recall_at_10", "recall_at_20"]
    assert markdown_columns(wide) == ["dataset", "method", "seed", "tolerance", "max_f1", *ks]
    heads = [c.head for c in run_columns([{"auc_pr": 1.0}])]
    assert heads == ["method", "R@1", "AUC!"]
    summary = pd.DataFrame(
        [
            {"method_label": "sad", "pair": "p", "metric": m, "n": 1, "mean": 0.5, "timing_parallel": False}
            for m in ("auc_pr", "recall_at_1")
        ]
    )
    [cell] = parse_spec({"method": [{"name": "prior"}], "pair": [{"dataset": "synthetic"}]}, tmp_path).cells()
    assert [r["metric"] for r in cell_rows(cell, run, {})] == ["max_f1", *ks, "per_query_s"]
    monkeypatch.setitem(mc.VIEWS, "sweep_sections", ("recall_at_1", "auc_pr"))
    text = markdown_report(summary, [], "t", [])
    assert text.index("## recall@1") < text.index("## auc!")


SYNTH_COMPARE = ("--dataset", "synthetic", "--set", "n=12", "--warmup", "0", "--recall-at", "1,5,10,20")


def test_compare_files_keep_their_columns_in_the_declared_order(tmp_path: Path, capsys) -> None:
    """summary.csv's metric rows, report.md's header and the terminal table of a compare come from
    the table, in the order the files have always had (written out here, so a change shows)."""
    out = tmp_path / "cmp"
    code, stdout, err = run_cli(
        capsys, "compare", *SYNTH_COMPARE, "--method", "sad", "--method", "seqslam", "--output", str(out)
    )
    assert code == 0, err
    rows = list(csv.DictReader(open(out / "summary.csv")))
    metrics = list(dict.fromkeys(r["metric"] for r in rows))
    expected = (
        "auc_pr auc_pr_multi average_precision recall_at_1 recall_at_5 recall_at_10 recall_at_20 "
        "recall_at_100_precision max_f1 extended_precision n_unmatched n_queries "
        "extract_s match_s per_query_s peak_rss_mb params layers neurons"
    ).split()
    assert metrics == expected == list(mc.view_keys("report", expected))
    lines = (out / "report.md").read_text().splitlines()
    header = next(line for line in lines if line.startswith("| dataset"))
    shown = [*expected[:11], "extract_s", "match_s", "per_query_s", "params"]
    assert header == "| " + " | ".join(["dataset", "method", "seed", "tolerance", *shown]) + " |"
    heads = [mc.column(k).short for k in mc.view_keys("terminal", expected)]
    assert heads[:8] == ["AUC-PR", "AUC multi", "AP", "R@1", "R@5", "R@10", "R@20", "R@100%P"]
    line = next(line for line in (stdout + err).splitlines() if "┃ method" in line)
    shown_heads = [h.strip() for h in line.split("┃")[1:-1]]
    assert len(shown_heads) >= 5 and shown_heads == [h for h in ["method", *heads] if h in shown_heads]
