"""Metric spec v1.2: the multi-match PR curve against VPR_Tutorial's createPR formulas, auc_pr_multi
in metrics.json, the report and the sweep summary, and results of spec v1.1 still read."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import run_cli

from vprbench.api.method import MatchResult
from vprbench.groundtruth.groundtruth import GroundTruth
from vprbench.results.evaluate import SPEC_VERSION, auc_pr, evaluate, multi_match_pr


def _tutorial_pr(S_db_q, GThard, GTsoft, thresholds):
    """VPR_Tutorial's createPR(matching='multi') (evaluation/metrics.py), written out from its
    formulas on its [db x q] layout, at the given thresholds instead of its 100 evenly spaced ones."""
    GT = GThard.astype(bool)
    S = S_db_q.copy()
    if GTsoft is not None:
        S[GTsoft.astype(bool) & ~GT] = S.min()
    GTP = np.count_nonzero(GT)
    P, R = [1.0], [0.0]
    for t in thresholds:
        B = S >= t
        TP = np.count_nonzero(GT & B)
        FP = np.count_nonzero((~GT) & B)
        P.append(TP / (TP + FP))
        R.append(TP / GTP)
    return np.array(P), np.array(R)


def _case(seed, soft):
    rng = np.random.default_rng(seed)
    n_q, n_r = 17, 23
    S = np.round(rng.random((n_q, n_r)), 2)  # ties across pairs
    hard = rng.random((n_q, n_r)) < 0.08
    hard[np.arange(n_q), np.arange(n_q)] = True
    soft_m = hard | (rng.random((n_q, n_r)) < 0.1) if soft else None
    ignore = GroundTruth.from_matrix(soft_m & ~hard, n_q, n_r) if soft else None
    gt = GroundTruth.from_matrix(hard, n_q, n_r)
    gt.ignore = ignore
    return S, hard, soft_m, gt


@pytest.mark.parametrize("soft", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_multi_match_pr_equals_vpr_tutorial_formulas(seed, soft):
    S, hard, soft_m, gt = _case(seed, soft)
    curve = multi_match_pr(S, gt)
    S_t = S.T  # VPR_Tutorial: references in rows
    adjusted = S_t.copy()
    if soft:
        adjusted[soft_m.T & ~hard.T] = S_t.min()
    thresholds = np.unique(adjusted)[::-1]  # every distinct score, highest first
    P, R = _tutorial_pr(S_t, hard.T, None if soft_m is None else soft_m.T, thresholds)
    assert np.allclose(curve.precision, P, rtol=0, atol=1e-12)
    assert np.allclose(curve.recall, R, rtol=0, atol=1e-12)
    assert auc_pr(curve) == pytest.approx(np.trapezoid(P, R), abs=1e-12)  # VPR_Tutorial's AUC
    # at VPR_Tutorial's own 100 evenly spaced thresholds, each of its points is one of ours
    P100, R100 = _tutorial_pr(
        S_t, hard.T, None if soft_m is None else soft_m.T, np.linspace(S.max(), S.min(), 100)
    )
    for t, p, r in zip(np.linspace(S.max(), S.min(), 100), P100[1:], R100[1:]):
        i = np.flatnonzero(curve.threshold >= t)[-1]
        assert abs(curve.precision[i] - p) < 1e-12 and abs(curve.recall[i] - r) < 1e-12


def test_multi_match_hand_computed_and_unmatched_rows_never_accepted():
    S = np.array([[0.9, 0.2], [0.8, 0.8], [-np.inf, -np.inf]])
    gt = GroundTruth.from_sets([[0], [1], [1]], 2)
    curve = multi_match_pr(S, gt)
    # thresholds 0.9 (TP), 0.8 (one TP one FP together), 0.2 (FP); 3 true pairs
    assert list(curve.threshold[1:]) == [0.9, 0.8, 0.2]
    assert np.allclose(curve.precision, [1, 1, 2 / 3, 2 / 4])
    assert np.allclose(curve.recall, [0, 1 / 3, 2 / 3, 2 / 3])


def test_evaluate_reports_auc_pr_multi_only_with_scores():
    S, _, _, gt = _case(0, False)
    full, _, _ = evaluate(MatchResult.from_scores(S), gt)
    assert full["auc_pr_multi"] == pytest.approx(auc_pr(multi_match_pr(S.astype(np.float32), gt)))
    lean, _, _ = evaluate(MatchResult.from_scores(S, keep_scores=False), gt)
    assert lean["auc_pr_multi"] is None
    assert "precision_at_1" not in full  # the same number as recall@K: not reported twice
    assert SPEC_VERSION == "1.2"


def test_v12_metrics_in_metrics_json_report_and_files(tmp_path, capsys):
    out = tmp_path / "r"
    code, stdout, err = run_cli(
        capsys, "run", "--dataset", "synthetic", "--set", "n=30", "--warmup", "0", "--output", str(out)
    )
    assert code == 0, err
    assert "AUC multi" in stdout
    metrics = json.loads((out / "metrics.json").read_text())
    config = json.loads((out / "config.json").read_text())
    assert config["metric_spec"] == "1.2" and 0 < metrics["auc_pr_multi"] <= 1
    rows = np.genfromtxt(out / "pr_curve_multi.csv", delimiter=",", names=True)
    assert rows["precision"][0] == 1 and rows["recall"][0] == 0
    assert np.trapezoid(rows["precision"], rows["recall"]) == pytest.approx(
        metrics["auc_pr_multi"], abs=1e-12
    )
    code, md, _ = run_cli(capsys, "report", str(out))
    assert code == 0 and "auc_pr_multi" in md
    # a run folder of spec v1.1 (no auc_pr_multi) still reads, without the column
    old = tmp_path / "old"
    old.mkdir()
    for name in ("config.json", ".vprbench-result"):
        (old / name).write_bytes((out / name).read_bytes())
    m_old = {k: v for k, v in metrics.items() if k != "auc_pr_multi"}
    (old / "metrics.json").write_text(json.dumps(m_old))
    code, text, err = run_cli(capsys, "report", str(old), "--format", "json")
    assert code == 0, err
    (row,) = json.loads(text)
    assert "auc_pr_multi" not in row and row["auc_pr"] == pytest.approx(metrics["auc_pr"])


@pytest.mark.slow
def test_sweep_summary_has_auc_pr_multi(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(
        '[sweep]\nseeds = [0]\nwarmup = 0\n\n[[method]]\nname = "sad"\n\n'
        '[[pair]]\ndataset = "synthetic"\noptions = { n = 20 }\n'
    )
    out = tmp_path / "sw"
    code, stdout, err = run_cli(capsys, "sweep", str(spec), "--output", str(out), "--json")
    assert code == 0, err
    import pandas as pd

    summary = pd.read_csv(out / "summary.csv")
    assert (summary["metric"] == "auc_pr_multi").any()
    assert "auc_pr, multi-match" in (out / "report.md").read_text()
    doc = json.loads(stdout)
    assert doc["command"] == "sweep" and any(r["metric"] == "auc_pr_multi" for r in doc["rows"])
    assert "AUC multi" in err
