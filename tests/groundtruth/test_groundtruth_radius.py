"""Ground truth by radius over positions (two KD-trees, no n x n matrix) equals the brute-force sets."""

import numpy as np
import pytest

from vprbench.groundtruth.groundtruth import GroundTruth


def brute(q: np.ndarray, r: np.ndarray, metres: float) -> list[list[int]]:
    d2 = ((q[:, None, :] - r[None, :, :]) ** 2).sum(axis=2)
    return [np.flatnonzero(row <= metres * metres).tolist() for row in d2]


@pytest.mark.parametrize("metres", [0.0, 1.0, 25.0])
def test_equals_brute_force_with_points_on_the_circle(metres):
    rng = np.random.default_rng(0)
    q = rng.integers(0, 60, size=(200, 2)).astype(np.float64)  # integer grid: exact distances
    r = np.concatenate([rng.integers(0, 60, size=(400, 2)), q[:50] + [15, 20], q[50:60]]).astype(np.float64)
    gt = GroundTruth.distance_tolerance(q, r, metres)
    want = brute(q, r, metres)
    assert [gt.refs(i).tolist() for i in range(len(q))] == want
    assert gt.n_query == 200 and gt.n_ref == len(r) and "distance tolerance" in gt.description
    if metres == 25.0:
        assert all(400 + i in gt.refs(i) for i in range(50))  # r[400 + i] is exactly 25 m away


def test_no_references_or_no_queries():
    q = np.zeros((3, 2))
    gt = GroundTruth.distance_tolerance(q, np.zeros((0, 2)), 5.0)
    assert gt.n_query == 3 and gt.n_ref == 0 and not gt.has_positive.any()
    gt = GroundTruth.distance_tolerance(np.zeros((0, 2)), q, 5.0)
    assert gt.n_query == 0 and gt.n_ref == 3


def test_many_positions_sorted_per_query():
    rng = np.random.default_rng(1)
    r = rng.uniform(0, 300, size=(5000, 2))
    q = rng.uniform(0, 300, size=(700, 2))
    gt = GroundTruth.distance_tolerance(q, r, 12.5)
    want = brute(q, r, 12.5)
    assert [gt.refs(i).tolist() for i in range(len(q))] == want
    assert gt.indices.size > 700 * 3  # a few references per query
