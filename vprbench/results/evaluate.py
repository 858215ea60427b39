"""Metric spec v1.2: tolerance-based precision-recall over one best match per query, and recall@K.

Only queries with at least one correct reference count (``n_pos``). A query the method could not
match counts as a wrong match with confidence -inf. Thresholds are the distinct confidences,
descending; at threshold t the accepted queries are those with confidence >= t (ties together).
P = TP / (TP + FP) and R = TP / n_pos: recall is divided by the number of queries, not by the
number of correct matches, so a method that is right for 10% of queries reaches at most R = 0.1.
Where the ground truth carries an ``ignore`` set (VPR_Tutorial's soft-only matches, behind an
option), a query whose best match lies only in it is left out of precision (neither TP nor FP) and
still counts in the recall denominator; recall@K is unchanged.

v1.1 adds: the tie rule of recall@K (references ranked by S, highest first, ties to the lower
reference index, the method's best match being the first of that ranking), recall@K for any K
(``recall_at``), and VPR-Bench's Extended Precision, ``EP = (P at the first threshold + recall at
precision 1) / 2``, with recall as everywhere here (over all counted queries).

v1.2 adds the multi-match PR curve of VPR_Tutorial's ``createPR(S, GThard, GTsoft,
matching='multi')`` at every distinct score (:func:`multi_match_pr`) and its area ``auc_pr_multi``.
precision@K in VPR-Bench's sense (a query "recommends" its top K; the recommendation is relevant
when one of them is a true reference; every counted query recommends) is the same number as
recall@K and is not reported a second time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vprbench.api.method import MatchResult
from vprbench.core.metric_columns import view_keys
from vprbench.groundtruth.groundtruth import GroundTruth

#: the metrics of the spec in metrics.json order, from the one declared table of metric columns
METRIC_KEYS = view_keys("evaluator")
#: the K of recall@K reported unless ``--recall-at`` says otherwise
DEFAULT_RECALL_AT = (1, 5, 10)
#: a larger K is refused (recall@K past a few hundred says nothing about place recognition)
MAX_RECALL_AT = 1000
SPEC_VERSION = "1.2"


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


def extended_precision(curve: PRCurve) -> float:
    """VPR-Bench's EP: (precision at the first threshold + the largest recall at precision 1) / 2.

    The first threshold is the highest confidence (its ties accepted together); when its
    precision is below 1 no threshold reaches precision 1 and the second term is 0.
    """
    if curve.precision.size < 2:
        return 0.0
    return float((curve.precision[1] + recall_at_100_precision(curve)) / 2.0)


def parse_recall_at(value) -> tuple[int, ...]:
    """``--recall-at``: ``"1,5,10,20"`` (or a list of ints) as sorted distinct K, 1 always included."""
    from vprbench.core.errors import UserError

    items = value if isinstance(value, (list, tuple)) else str(value).split(",")
    ks = []
    for item in items:
        text = str(item).strip()
        if isinstance(item, bool) or not text.isdigit() or not 1 <= int(text) <= MAX_RECALL_AT:
            raise UserError(
                f"--recall-at takes whole numbers from 1 to {MAX_RECALL_AT} separated by commas, "
                f"got {str(value)!r}; e.g. --recall-at 1,5,10,20"
            )
        ks.append(int(text))
    return tuple(sorted(set(ks) | {1}))


def multi_match_pr(scores: np.ndarray, gt: GroundTruth) -> PRCurve:
    """VPR_Tutorial's multi-match PR curve (``createPR(..., matching='multi')``) at every distinct
    score instead of 100 evenly spaced ones: every (query, reference) pair with S >= t is accepted
    (ties together); TP counts accepted true pairs, P = TP / accepted, R = TP / (all true pairs).
    Pairs only in the ``ignore`` set (VPR_Tutorial's GTsoft & ~GThard) get min(S), as
    VPR_Tutorial sets them. -inf entries (the rows of unmatched queries) are never accepted.
    Two sorts (all scores, and the few true pairs' scores) and no per-threshold pass."""
    flat = np.asarray(scores).reshape(-1)
    if flat.dtype not in (np.float32, np.float64):
        flat = flat.astype(np.float64)
    true_keys = _pair_keys(gt)
    if gt.ignore is not None:
        soft = np.setdiff1d(_pair_keys(gt.ignore), true_keys, assume_unique=True)
        finite = flat[np.isfinite(flat)]
        soft = soft[np.isfinite(flat[soft])]
        if soft.size and finite.size:
            flat = flat.copy()
            flat[soft] = finite.min()
    values = np.sort(flat)  # ascending, -inf first
    values = values[np.searchsorted(values, -np.inf, side="right") :]
    positives = np.sort(flat[true_keys])
    positives = positives[np.isfinite(positives)]
    first = np.flatnonzero(np.r_[True, values[1:] != values[:-1]]) if values.size else np.zeros(0, np.int64)
    thresholds = values[first][::-1].astype(np.float64)  # distinct scores, highest first
    accepted = (values.size - first)[::-1].astype(np.float64)
    tp = (positives.size - np.searchsorted(positives, values[first], side="left"))[::-1].astype(np.float64)
    n_true = true_keys.size
    recall = tp / n_true if n_true else np.zeros_like(tp)
    return PRCurve(
        threshold=np.r_[np.inf, thresholds], precision=np.r_[1.0, tp / accepted], recall=np.r_[0.0, recall]
    )


def _pair_keys(gt: GroundTruth) -> np.ndarray:
    """``q * n_ref + r`` of every true (query, reference) pair: flat indices into S, sorted."""
    return np.repeat(np.arange(gt.n_query, dtype=np.int64), np.diff(gt.indptr)) * gt.n_ref + gt.indices


def query_correctness(result: MatchResult, gt: GroundTruth) -> np.ndarray:
    """``correct(q) = b(q) in T(q)`` for every query (unmatched queries are wrong)."""
    return gt.contains(np.arange(gt.n_query), result.best)


def evaluate(
    result: MatchResult,
    gt: GroundTruth,
    recall_at: tuple[int, ...] = DEFAULT_RECALL_AT,
    curves: dict[str, PRCurve] | None = None,
) -> tuple[dict, PRCurve, np.ndarray]:
    """Metrics of spec v1.1, the PR curve, and per-query correctness (all queries).

    recall@K (K > 1) ranks each query's references by S when the result keeps S (so that
    similarity.npy reproduces it), else uses the method's own top-``TOP_K`` list; a K beyond
    that list with no S is reported as None, and so is ``auc_pr_multi`` (it needs every score).
    ``curves``, when given, receives the multi-match curve as ``"multi"``. Ground truth in which
    no query has a true reference is refused (UserError): every metric would be 0 whatever the method did.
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
    multi = multi_match_pr(result.scores, gt) if result.scores is not None else None
    if curves is not None and multi is not None:
        curves["multi"] = multi
    metrics = {
        "auc_pr": auc_pr(curve),
        "auc_pr_multi": auc_pr(multi) if multi is not None else None,
        "average_precision": average_precision(curve),
        "recall_at_1": float(correct[counted].mean()) if n_pos else 0.0,
        **{f"recall_at_{k}": None for k in recall_at if k > 1},
        "recall_at_100_precision": recall_at_100_precision(curve),
        "max_f1": max_f1(curve),
        "extended_precision": extended_precision(curve),
        "n_queries": n_pos,
        "n_queries_total": int(gt.n_query),
        "n_unmatched": int((result.best < 0).sum()),
    }
    if gt.ignore is not None:
        metrics["n_ignored"] = int((counted & ~in_curve).sum())
    ks = [k for k in recall_at if k > 1]
    if ks:
        from vprbench.results.retrievals import recall_at_k, retrievals

        ret = retrievals(result, min(max(ks), gt.n_ref))
        for k in ks:
            if ret.k >= min(k, gt.n_ref):  # a list of every reference serves any K
                metrics[f"recall_at_{k}"] = recall_at_k(ret, gt, counted, k)
    return metrics, curve, correct
