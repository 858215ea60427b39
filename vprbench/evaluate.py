"""Metric spec v1: tolerance-based precision-recall over one best match per query, and recall@K.

Only queries with at least one correct reference count (``n_pos``). A query the method could not
match counts as a wrong match with confidence -inf. Thresholds are the distinct confidences,
descending; at threshold t the accepted queries are those with confidence >= t (ties together).
P = TP / (TP + FP) and R = TP / n_pos: recall is divided by the number of queries, not by the
number of correct matches, so a method that is right for 10% of queries reaches at most R = 0.1.
Where the ground truth carries an ``ignore`` set (VPR_Tutorial's soft-only matches, behind an
option), a query whose best match lies only in it is left out of precision (neither TP nor FP) and
still counts in the recall denominator; recall@K is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .groundtruth import GroundTruth
from .method import MatchResult

METRIC_KEYS = (
    "auc_pr",
    "average_precision",
    "recall_at_1",
    "recall_at_5",
    "recall_at_10",
    "recall_at_100_precision",
    "max_f1",
    "n_queries",
)


@dataclass
class PRCurve:
    """Points of the PR curve in threshold order, the start point (R=0, P=1, t=+inf) first."""

    threshold: np.ndarray
    precision: np.ndarray
    recall: np.ndarray


def pr_curve(correct: np.ndarray, confidence: np.ndarray, n_pos: int) -> PRCurve:
    """The PR curve of spec v1 from per-query correctness and confidence (counted queries only)."""
    correct = np.asarray(correct, dtype=bool)
    confidence = np.asarray(confidence, dtype=np.float64)
    order = np.argsort(-confidence, kind="stable")
    conf_sorted, corr_sorted = confidence[order], correct[order]
    tp_cum = np.cumsum(corr_sorted)
    # the last index of each run of equal confidence: ties are accepted together
    if conf_sorted.size:
        last = np.flatnonzero(np.r_[conf_sorted[1:] != conf_sorted[:-1], True])
    else:
        last = np.zeros(0, dtype=np.int64)
    tp = tp_cum[last].astype(np.float64)
    accepted = (last + 1).astype(np.float64)
    precision = tp / accepted
    recall = tp / n_pos if n_pos else np.zeros_like(tp)
    return PRCurve(
        threshold=np.r_[np.inf, conf_sorted[last]], precision=np.r_[1.0, precision], recall=np.r_[0.0, recall]
    )


def auc_pr(curve: PRCurve) -> float:
    """Trapezoid area under the points in order of increasing recall, start point included."""
    order = np.argsort(curve.recall, kind="stable")
    r, p = curve.recall[order], curve.precision[order]
    return float(np.sum(np.diff(r) * (p[1:] + p[:-1]) / 2.0))


def average_precision(curve: PRCurve) -> float:
    """Sum over thresholds of (R_k - R_{k-1}) * P_k, with R_0 = 0."""
    return float(np.sum(np.diff(curve.recall) * curve.precision[1:]))


def recall_at_100_precision(curve: PRCurve) -> float:
    """The largest recall reached at precision 1 (0 if none)."""
    perfect = curve.precision[1:] == 1.0
    return float(curve.recall[1:][perfect].max()) if perfect.any() else 0.0


def max_f1(curve: PRCurve) -> float:
    """The largest 2PR / (P + R) over the thresholds (0 where P + R = 0)."""
    p, r = curve.precision[1:], curve.recall[1:]
    denom = p + r
    f1 = np.divide(2 * p * r, denom, out=np.zeros_like(denom), where=denom > 0)
    return float(f1.max()) if f1.size else 0.0


def recall_at_k(topk: np.ndarray, gt: GroundTruth, counted: np.ndarray, k: int) -> float:
    """Share of counted queries with a correct reference among their k highest-scoring ones."""
    if not counted.any():
        return 0.0
    q = np.flatnonzero(counted)
    cols = topk[q, :k]
    hits = gt.contains(q[:, None], cols).any(axis=1)
    return float(hits.mean())


def query_correctness(result: MatchResult, gt: GroundTruth) -> np.ndarray:
    """``correct(q) = b(q) in T(q)`` for every query (unmatched queries are wrong)."""
    return gt.contains(np.arange(gt.n_query), result.best)


def evaluate(result: MatchResult, gt: GroundTruth) -> tuple[dict, PRCurve, np.ndarray]:
    """Metrics of spec v1, the PR curve, and per-query correctness (all queries).

    Ground truth in which no query has a true reference is refused (UserError): every metric would
    be 0 whatever the method did.
    """
    gt.require_positive()
    correct = query_correctness(result, gt)
    counted = gt.has_positive
    n_pos = int(counted.sum())
    confidence = np.where(result.best >= 0, result.confidence, -np.inf)
    in_curve = counted
    if gt.ignore is not None:  # best match only in the ignore set: neither TP nor FP (recall: a miss)
        ignored = counted & ~correct & gt.ignore.contains(np.arange(gt.n_query), result.best)
        in_curve = counted & ~ignored
    curve = pr_curve(correct[in_curve], confidence[in_curve], n_pos)
    metrics = {
        "auc_pr": auc_pr(curve),
        "average_precision": average_precision(curve),
        "recall_at_1": float(correct[counted].mean()) if n_pos else 0.0,
        "recall_at_5": None,
        "recall_at_10": None,
        "recall_at_100_precision": recall_at_100_precision(curve),
        "max_f1": max_f1(curve),
        "n_queries": n_pos,
        "n_queries_total": int(gt.n_query),
        "n_unmatched": int((result.best < 0).sum()),
    }
    if gt.ignore is not None:
        metrics["n_ignored"] = int((counted & ~in_curve).sum())
    topk = result.topk
    if topk is None and result.scores is not None:
        from .method import top_k

        topk = top_k(result.scores)
    if topk is not None:
        for k in (5, 10):
            if topk.shape[1] >= k:
                metrics[f"recall_at_{k}"] = recall_at_k(topk, gt, counted, k)
    return metrics, curve, correct
