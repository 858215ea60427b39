"""Metric spec v1.1: the recall@K tie rule, --recall-at, Extended Precision, -inf rows for
unmatched queries with unmatched.npy, recall@K recomputed from a run folder's files alone, and the
tolerance recorded only where it was used."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from helpers import run_cli
from sklearn.metrics import precision_recall_curve, top_k_accuracy_score

from vprbench.api.method import MatchResult, top_k
from vprbench.groundtruth.groundtruth import GroundTruth
from vprbench.results.cell_index import read_index
from vprbench.results.evaluate import evaluate, extended_precision, parse_recall_at, pr_curve

# ---- the tie rule ---------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(6))
def test_top_k_is_the_stable_descending_order_with_ties_to_the_lower_index(seed):
    rng = np.random.default_rng(seed)
    n_query, n_ref = 37, int(rng.integers(3, 60))
    scores = rng.integers(0, 4, size=(n_query, n_ref)).astype(np.float32)  # many exact ties
    scores[3] = -np.inf  # a whole row tied
    for k in (1, 2, 5, 10, n_ref, n_ref + 3):
        want = np.argsort(-scores, axis=1, kind="stable")[:, :k]
        got = top_k(scores, k)
        assert np.array_equal(got[:, : want.shape[1]], want), k
        assert (got[:, want.shape[1] :] == -1).all()


def test_tie_rule_matches_scikit_learn_top_k_accuracy_mirrored():
    """scikit-learn's top_k_accuracy_score gives ties to the higher label index (its documented
    rule); reversing the reference order turns that into vprbench's rule, so the two agree
    exactly on reversed columns, ties included, and differ on a constructed tie."""
    rng = np.random.default_rng(3)
    n = 40
    scores = rng.integers(0, 3, size=(n, n)).astype(np.float64)
    gt = GroundTruth.frame_tolerance(n, n, 0)  # one true reference per query: sklearn's setting
    result = MatchResult.from_scores(scores)
    metrics, _, _ = evaluate(result, gt, recall_at=(1, 2, 5, 10))
    labels = np.arange(n)
    for k in (2, 5, 10):
        theirs = top_k_accuracy_score(n - 1 - labels, scores[:, ::-1], k=k, labels=labels)
        assert metrics[f"recall_at_{k}"] == pytest.approx(theirs, abs=1e-15), k
    tie = np.array([[1.0, 1.0, 0.0]])  # the true reference (1) ties with reference 0
    ours, _, _ = evaluate(MatchResult.from_scores(tie), GroundTruth.from_sets([[1]], 3), recall_at=(1,))
    assert ours["recall_at_1"] == 0.0  # lower index wins: reference 0 is chosen
    assert top_k_accuracy_score([1], tie, k=1, labels=[0, 1, 2]) == 1.0  # sklearn: higher index wins


def test_recall_at_1_equals_the_first_of_the_ranking_when_the_best_is_not_the_argmax():
    scores = np.array([[0.9, 0.1, 0.2], [0.1, 0.8, 0.7]])
    result = MatchResult(best=np.array([2, 1]), confidence=np.array([1.0, 1.0]), scores=scores)
    gt = GroundTruth.from_sets([[2], [0]], 3)
    metrics, _, _ = evaluate(result, gt, recall_at=(1, 2, 3))
    assert metrics["recall_at_1"] == 0.5
    assert metrics["recall_at_2"] == 0.5  # query 0: [2, 0]; query 1: [1, 2]
    assert metrics["recall_at_3"] == 1.0


# ---- --recall-at ----------------------------------------------------------------------------------


def test_parse_recall_at():
    assert parse_recall_at("20,5, 5,10") == (1, 5, 10, 20)
    assert parse_recall_at([3]) == (1, 3)
    for bad in ("0", "a", "5,,10", "-1", "1001", "2.5", [True]):
        with pytest.raises(Exception, match="--recall-at takes whole numbers"):
            parse_recall_at(bad)


def test_recall_at_option_end_to_end(tmp_path, capsys):
    out = tmp_path / "r"
    code, _, err = run_cli(
        capsys,
        *["run", "--method", "sad", "--dataset", "synthetic", "--set", "n=30", "--warmup", "0"]
        + ["--recall-at", "2,20", "--output", str(out)],
    )
    assert code == 0, err
    metrics = json.loads((out / "metrics.json").read_text())
    assert {"recall_at_1", "recall_at_2", "recall_at_20"} <= set(metrics)
    assert "recall_at_5" not in metrics
    assert metrics["recall_at_1"] <= metrics["recall_at_2"] <= metrics["recall_at_20"]
    assert json.loads((out / "config.json").read_text())["recall_at"] == [1, 2, 20]
    code, _, err = run_cli(
        capsys, *["run", "--dataset", "synthetic", "--recall-at", "0", "--output", str(tmp_path / "x")]
    )
    assert code == 2 and "whole numbers from 1" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


# ---- Extended Precision ---------------------------------------------------------------------------


def test_extended_precision_hand_computed():
    # confidences 0.9 (right), 0.8 (right), 0.7 (wrong), 0.6 (right); 5 counted queries
    curve = pr_curve([True, True, False, True], [0.9, 0.8, 0.7, 0.6], n_pos=5)
    assert extended_precision(curve) == pytest.approx((1.0 + 2 / 5) / 2)
    # the most confident match is wrong: no threshold reaches P = 1
    curve = pr_curve([False, True, True], [0.9, 0.8, 0.7], n_pos=3)
    assert extended_precision(curve) == pytest.approx((0.0 + 0.0) / 2)
    # a tie at the top, half right: P at the first threshold is 1/2
    curve = pr_curve([True, False, True], [0.9, 0.9, 0.5], n_pos=4)
    assert extended_precision(curve) == pytest.approx(0.5 / 2)
    assert extended_precision(pr_curve([], [], n_pos=0)) == 0.0


@pytest.mark.parametrize("seed", range(5))
def test_extended_precision_agrees_with_vpr_bench_once_recall_is_aligned(seed):
    """VPR-Bench computes EP from scikit-learn's curve, whose recall is over the correct matches;
    vprbench's recall is over all counted queries. Rescaled, the two are the same number."""
    rng = np.random.default_rng(seed)
    n = 60
    correct = rng.random(n) < 0.6
    conf = np.round(rng.random(n), 2) + correct * rng.random(n) * 0.5  # ties, and a signal
    ours = pr_curve(correct, conf, n_pos=n)
    precision, recall, _ = precision_recall_curve(correct, conf)
    p_first = precision[-2]
    r_p1 = recall[np.flatnonzero(precision == 1).min()] if p_first >= 1 else 0.0
    vpr_bench = (p_first + r_p1) / 2
    p1 = ours.precision[1]
    r100 = max(ours.recall[1:][ours.precision[1:] == 1], default=0.0) * n / correct.sum()
    assert (p1 + r100) / 2 == pytest.approx(vpr_bench, abs=1e-12)
    assert extended_precision(ours) == pytest.approx((p1 + r100 * correct.sum() / n) / 2, abs=1e-12)


# ---- unmatched queries in similarity.npy, and recall@K from the files alone --------------------


def _files_recall(folder, ks):
    """recall@K from similarity.npy, unmatched.npy and ground_truth.npz with plain numpy."""
    S = np.load(folder / "similarity.npy")
    unmatched = np.load(folder / "unmatched.npy")
    with np.load(folder / "ground_truth.npz") as gt:
        indptr, indices = gt["indptr"], gt["indices"]
    rank = np.argsort(-S, axis=1, kind="stable")
    counted = np.diff(indptr) > 0
    out = {}
    for k in ks:
        hits = [
            not unmatched[q] and np.isin(rank[q, :k], indices[indptr[q] : indptr[q + 1]]).any()
            for q in np.flatnonzero(counted)
        ]
        out[k] = float(np.mean(hits))
    return out


def _retrievals_recall(folder, ks):
    """recall@K from retrievals.npz and ground_truth.npz alone, with plain numpy."""
    with np.load(folder / "retrievals.npz") as npz:
        idx = npz["indices"]
    with np.load(folder / "ground_truth.npz") as gt:
        indptr, indices = gt["indptr"], gt["indices"]
    counted = np.flatnonzero(np.diff(indptr) > 0)
    return {
        k: float(np.mean([np.isin(idx[q, :k], indices[indptr[q] : indptr[q + 1]]).any() for q in counted]))
        for k in ks
    }


def _check_folders(out, ks):
    """Every run folder of the compare folder ``out`` (its cells, as index.json lists them): -inf
    rows of unmatched queries, and recall@K from similarity.npy and from retrievals.npz equal to
    metrics.json. Returns whether any query was unmatched."""
    some_unmatched = False
    folders = [out / "cells" / c.folder for c in read_index(out).cells]
    assert sorted(p.name for p in (out / "cells").iterdir() if p.is_dir()) == sorted(f.name for f in folders)
    for folder in folders:
        metrics = json.loads((folder / "metrics.json").read_text())
        S = np.load(folder / "similarity.npy")
        unmatched = np.load(folder / "unmatched.npy")
        with open(folder / "matches.csv") as fh:
            refs = np.array([int(r["ref_index"]) for r in csv.DictReader(fh)])
        assert np.array_equal(unmatched, refs < 0), folder.name
        assert (S[unmatched] == -np.inf).all() and np.isfinite(S[~unmatched]).all(), folder.name
        some_unmatched |= bool(unmatched.any())
        assert metrics["n_unmatched"] == int(unmatched.sum())
        for source in (_files_recall(folder, ks), _retrievals_recall(folder, ks)):
            for k, value in source.items():
                assert metrics[f"recall_at_{k}"] == pytest.approx(value, abs=1e-12), (folder.name, k)
    return folders, some_unmatched


#: every built-in method a bare compare runs; fewer training steps keep the FlyNet family quick
FAST = ["--set", "epochs=20", "--warmup", "0", "--recall-at", "1,5,10,20"]


@pytest.mark.slow
def test_unmatched_rows_are_minus_inf_and_recall_at_k_follows_from_the_files(tmp_path, capsys):
    """On Nordland-100, recall@K from similarity.npy, and from retrievals.npz alone, equal
    metrics.json for every built-in method."""
    from vprbench.core.registry import list_methods, method_class

    out = tmp_path / "cmp"
    code, _, err = run_cli(
        capsys,
        *["compare", "--dataset", "nordland-100", "--reference", "summer", "--query", "winter", *FAST]
        + ["--output", str(out)],
    )
    assert code == 0, err
    folders, some_unmatched = _check_folders(out, (1, 5, 10, 20))
    assert len(folders) == len([n for n in list_methods() if method_class(n).in_default_compare])
    assert some_unmatched  # seqslam and flynet+seqslam leave the sequence ends unmatched


@pytest.mark.slow
def test_recall_at_k_from_retrievals_on_gardens_point(tmp_path, capsys, gardens):
    out = tmp_path / "cmp"
    code, _, err = run_cli(
        capsys,
        *["compare", "--dataset", "gardens-point", "--root", str(gardens), "--reference", "day_right"]
        + ["--query", "night_right", *FAST, "--output", str(out)],
    )
    assert code == 0, err
    folders, _ = _check_folders(out, (1, 5, 10, 20))
    assert len(folders) >= 8


# ---- the tolerance only where it was used ---------------------------------------------------------


def test_tolerance_recorded_only_where_used(tmp_path, capsys):
    n = 30
    gt = tmp_path / "gt.npy"
    np.save(gt, np.eye(n, dtype=bool))
    code, _, err = run_cli(
        capsys,
        *["run", "--dataset", "synthetic", "--set", "n=30", "--warmup", "0", "--ground-truth", str(gt)]
        + ["--tolerance", "3", "--output", str(tmp_path / "file")],
    )
    assert code == 0, err
    assert "--tolerance 3 is not used" in err
    dataset = json.loads((tmp_path / "file" / "config.json").read_text())["dataset"]
    assert dataset["tolerance"] is None and dataset["tolerance_unit"] is None
    assert dataset["ground_truth_file"] == str(gt)
    code, _, err = run_cli(
        capsys,
        *["run", "--dataset", "synthetic", "--set", "n=30", "--warmup", "0", "--tolerance", "3"]
        + ["--output", str(tmp_path / "tol")],
    )
    assert code == 0, err
    dataset = json.loads((tmp_path / "tol" / "config.json").read_text())["dataset"]
    assert dataset["tolerance"] == 3 and dataset["tolerance_unit"] == "metres"  # synthetic is positioned
