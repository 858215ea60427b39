"""Metric spec v1 on hand-computed cases and against scikit-learn."""

import numpy as np
import pytest

from vprbench.api.method import MatchResult
from vprbench.groundtruth.groundtruth import GroundTruth
from vprbench.results.evaluate import (
    auc_pr,
    average_precision,
    evaluate,
    max_f1,
    pr_curve,
    recall_at_100_precision,
)


def result(best, conf, topk=None):
    return MatchResult(
        best=np.asarray(best),
        confidence=np.asarray(conf, dtype=float),
        topk=None if topk is None else np.asarray(topk),
    )


def gt_identity(n, k=0):
    return GroundTruth.frame_tolerance(n, n, k)


def test_hand_computed_curve_and_metrics():
    # 4 queries, exact ground truth; correct: q0 (0.9), q2 (0.5); wrong: q1 (0.7), q3 (0.1)
    res = result([0, 3, 2, 0], [0.9, 0.7, 0.5, 0.1])
    m, curve, correct = evaluate(res, gt_identity(4))
    assert correct.tolist() == [True, False, True, False]
    np.testing.assert_allclose(curve.recall, [0, 0.25, 0.25, 0.5, 0.5])
    np.testing.assert_allclose(curve.precision, [1, 1, 0.5, 2 / 3, 0.5])
    # trapezoids: (0->.25: 1,1) = .25 ; (.25->.25) = 0 ; (.25->.5: .5, 2/3) = .25*(7/6)/2 ; vertical = 0
    assert m["auc_pr"] == pytest.approx(0.25 + 0.25 * (0.5 + 2 / 3) / 2)
    assert m["average_precision"] == pytest.approx(0.25 * 1 + 0.25 * 2 / 3)
    assert m["recall_at_1"] == 0.5
    assert m["recall_at_100_precision"] == 0.25
    assert m["max_f1"] == pytest.approx(max(2 * 1 * 0.25 / 1.25, 2 * (2 / 3) * 0.5 / (2 / 3 + 0.5)))
    assert m["n_queries"] == 4


def test_ties_are_accepted_together():
    res = result([0, 9, 2, 9], [0.8, 0.8, 0.8, 0.2])  # three tied at 0.8: 2 right, 1 wrong
    m, curve, _ = evaluate(res, GroundTruth.frame_tolerance(4, 10, 0, query_to_ref=np.arange(4)))
    np.testing.assert_allclose(curve.recall, [0, 0.5, 0.5])
    np.testing.assert_allclose(curve.precision, [1, 2 / 3, 0.5])
    assert m["recall_at_100_precision"] == 0.0


def test_all_right_and_all_wrong():
    m, _, _ = evaluate(result([0, 1, 2], [3, 2, 1]), gt_identity(3))
    assert m["auc_pr"] == pytest.approx(1.0) and m["average_precision"] == pytest.approx(1.0)
    assert m["recall_at_100_precision"] == 1.0 and m["max_f1"] == pytest.approx(1.0)
    m, _, _ = evaluate(result([1, 2, 0], [3, 2, 1]), gt_identity(3))
    assert m["auc_pr"] == 0.0 and m["average_precision"] == 0.0 and m["max_f1"] == 0.0
    assert m["recall_at_1"] == 0.0 and m["recall_at_100_precision"] == 0.0


def test_unmatched_queries_count_as_wrong_with_lowest_confidence():
    res = result([-1, 1, 2, -1], [-np.inf, 0.9, 0.8, -np.inf])
    m, curve, correct = evaluate(res, gt_identity(4))
    assert m["n_queries"] == 4 and m["n_unmatched"] == 2
    assert m["recall_at_1"] == 0.5
    assert curve.recall.max() == 0.5  # recall denominator is all 4 queries
    assert curve.threshold[-1] == -np.inf and curve.precision[-1] == 0.5
    assert m["auc_pr"] == pytest.approx(0.5)


def test_queries_without_true_reference_are_not_counted():
    gt = GroundTruth.from_sets([[0], [], [2]], 3)
    m, _, _ = evaluate(result([0, 1, 0], [0.9, 0.95, 0.1]), gt)
    assert m["n_queries"] == 2
    assert m["recall_at_1"] == 0.5
    assert m["recall_at_100_precision"] == 0.5


def test_recall_at_k_uses_topk():
    topk = np.array([[3, 0, 1, 2, 4, 5, 6, 7, 8, 9], [9, 8, 7, 6, 5, 4, 3, 2, 1, 0]])
    gt = GroundTruth.from_sets([[0], [1]], 10)
    m, _, _ = evaluate(result([3, 9], [1, 1], topk), gt)
    assert m["recall_at_1"] == 0.0
    assert m["recall_at_5"] == 0.5  # q0 finds 0 at rank 2; q1 finds 1 only at rank 9
    assert m["recall_at_10"] == 1.0


def test_matches_scikit_learn_precision_recall_curve():
    from sklearn.metrics import precision_recall_curve

    rng = np.random.default_rng(3)
    n = 300
    correct = rng.random(n) < 0.4
    conf = np.round(rng.random(n) + 0.5 * correct, 2)  # rounding makes ties
    curve = pr_curve(correct, conf, n)
    p_sk, r_sk, t_sk = precision_recall_curve(correct, conf, drop_intermediate=False)
    r_sk = r_sk * correct.sum() / n  # sklearn divides by the correct matches; spec v1 by all queries
    ours = {t: (p, r) for t, p, r in zip(curve.threshold[1:], curve.precision[1:], curve.recall[1:])}
    assert len(t_sk) > 50
    for t, p, r in zip(t_sk, p_sk[:-1], r_sk[:-1]):
        assert ours[t] == pytest.approx((p, r))
    assert set(t_sk) <= set(ours)
    # AP of sklearn with rescaled recall is our average_precision
    from sklearn.metrics import average_precision_score

    assert average_precision(curve) == pytest.approx(
        average_precision_score(correct, conf) * correct.sum() / n
    )


def test_metric_helpers_edge_cases():
    curve = pr_curve(np.zeros(0, dtype=bool), np.zeros(0), 0)
    assert auc_pr(curve) == 0.0 and max_f1(curve) == 0.0 and recall_at_100_precision(curve) == 0.0
