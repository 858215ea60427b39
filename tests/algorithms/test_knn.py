"""Blocked exact nearest neighbours equal the top-K of the dense float32 S, ties included."""

import os

import numpy as np
import pytest

from vprbench.algorithms.knn import _unit_rows, knn_topk
from vprbench.algorithms.ranking import top_k


def dense_scores(q: np.ndarray, r: np.ndarray, metric: str) -> np.ndarray:
    if metric == "cosine":
        return _unit_rows(q) @ _unit_rows(r).T
    if metric == "ip":
        return q.astype(np.float32) @ r.astype(np.float32).T
    diff = q.astype(np.float64)[:, None, :] - r.astype(np.float64)[None, :, :]
    return -np.sqrt((diff**2).sum(axis=2)).astype(np.float32)


def expected(q, r, k, metric):
    s = dense_scores(q, r, metric)
    idx = top_k(s, k)
    sc = np.take_along_axis(s, np.maximum(idx, 0), axis=1)
    sc[idx < 0] = -np.inf
    return idx, sc


def exact_rows(rng, n: int) -> np.ndarray:
    """Rows of four entries +-1 among eight (norm exactly 2): every score below is exact in float32,
    so equal scores are bit-equal whatever block or BLAS kernel computed them."""
    out = np.zeros((n, 8), dtype=np.float32)
    for row in out:
        row[rng.choice(8, 4, replace=False)] = rng.choice([-1.0, 1.0], 4)
    return out


@pytest.mark.parametrize("metric", ["cosine", "ip", "l2"])
@pytest.mark.parametrize("seed", range(3))
def test_blocks_equal_dense_with_heavy_ties(metric, seed):
    rng = np.random.default_rng(seed)
    q, r = exact_rows(rng, 41), exact_rows(rng, 300)  # 9 distinct scores: ties everywhere
    r[50:60] = r[7]
    q[5] = r[7]
    idx, sc = knn_topk(q, r, 10, metric, block_query=8, block_entries=8 * 23)
    want_idx, want_sc = expected(q, r, 10, metric)
    np.testing.assert_array_equal(idx, want_idx)
    np.testing.assert_array_equal(sc, want_sc)
    first = np.flatnonzero((r == r[7]).all(axis=1))[:10]
    assert idx[5].tolist()[: len(first)] == first.tolist()  # the copies of itself, lowest index first


@pytest.mark.parametrize("threads", [1, 3])
def test_random_descriptors_any_block_shape_and_thread_count(monkeypatch, threads):
    """Float scores: BLAS may round one entry differently in blocks of other shapes (by 1e-7), so
    the scores are compared to that, the ranking exactly (no near-ties at this size)."""
    monkeypatch.setattr(os, "cpu_count", lambda: threads)
    rng = np.random.default_rng(4)
    q = rng.standard_normal((70, 32)).astype(np.float32)
    r = rng.standard_normal((2000, 32)).astype(np.float32)
    want = expected(q, r, 7, "cosine")
    for bq, entries in [(70, 70 * 2000), (16, 16 * 250), (1, 300)]:
        idx, sc = knn_topk(q, r, 7, "cosine", block_query=bq, block_entries=entries)
        np.testing.assert_array_equal(idx, want[0])
        np.testing.assert_allclose(sc, want[1], rtol=0, atol=1e-6)


def test_fewer_references_than_k_pads_and_zero_rows_score_zero():
    q = np.array([[1.0, 0.0], [0.0, 0.0]], dtype=np.float32)
    r = np.array([[0.0, 2.0], [3.0, 0.0], [0.0, 0.0]], dtype=np.float32)
    idx, sc = knn_topk(q, r, 5, "cosine")
    assert idx.tolist() == [[1, 0, 2, -1, -1], [0, 1, 2, -1, -1]]
    assert sc[0, :3].tolist() == [1.0, 0.0, 0.0] and np.isneginf(sc[:, 3:]).all()
    assert sc[1, :3].tolist() == [0.0, 0.0, 0.0]


def test_memory_mapped_reference(tmp_path):
    rng = np.random.default_rng(5)
    q = rng.standard_normal((20, 16)).astype(np.float32)
    r = rng.standard_normal((500, 16)).astype(np.float32)
    np.save(tmp_path / "r.npy", r)
    mapped = np.load(tmp_path / "r.npy", mmap_mode="r")
    idx, sc = knn_topk(q, mapped, 10, "l2", block_query=7, block_entries=7 * 60)
    want = expected(q, r, 10, "l2")
    np.testing.assert_array_equal(idx, want[0])
    np.testing.assert_allclose(sc, want[1], rtol=1e-6)


def test_bad_arguments():
    q = np.zeros((2, 3), np.float32)
    with pytest.raises(ValueError, match="metric"):
        knn_topk(q, q, 1, "l1")
    with pytest.raises(ValueError, match="k must"):
        knn_topk(q, q, 0)
