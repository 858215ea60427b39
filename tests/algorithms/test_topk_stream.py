"""Streamed top-K equals the dense top-K under the spec's tie rule, in any block order."""

import numpy as np
import pytest

from vprbench.algorithms.ranking import top_k
from vprbench.algorithms.topk_stream import TopKAccumulator, block_slices, merge_topk, stream_topk


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("k", [1, 5, 12])
def test_streamed_topk_equals_dense_with_many_ties(seed, k):
    rng = np.random.default_rng(seed)
    n_q, n_r = 37, 53
    s = rng.integers(0, 4, size=(n_q, n_r)).astype(np.float32)  # heavy ties
    s[3] = -np.inf  # an unmatched query row
    dense = top_k(s, k)
    idx, sc = stream_topk(lambda q, r: s[q, r], n_q, n_r, k, block_query=8, block_ref=7, rank=top_k)
    np.testing.assert_array_equal(idx, dense)
    want = np.take_along_axis(s, np.maximum(dense, 0), axis=1)
    want[dense < 0] = -np.inf
    np.testing.assert_array_equal(sc, want)


def test_block_order_does_not_matter_and_k_beyond_n_ref_pads():
    rng = np.random.default_rng(1)
    s = rng.integers(0, 3, size=(9, 6)).astype(np.float32)
    acc = TopKAccumulator(9, 8, rank=top_k)
    blocks = [(q, r) for q in block_slices(9, 4) for r in block_slices(6, 2)]
    for q, r in reversed(blocks):  # right-most references first
        acc.add(q.start, r.start, s[q, r])
    np.testing.assert_array_equal(acc.indices, top_k(s, 8))
    assert (acc.indices[:, 6:] == -1).all() and np.isneginf(acc.scores[:, 6:]).all()


def test_merge_prefers_the_lower_index_on_equal_scores():
    idx, sc = merge_topk(
        np.array([[9, -1]]), np.array([[1.0, -np.inf]]), np.array([[4, 2]]), np.array([[1.0, 1.0]]), 2
    )
    assert idx.tolist() == [[2, 4]] and sc.tolist() == [[1.0, 1.0]]
