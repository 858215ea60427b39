"""Per-query top-K of a score matrix that is never held whole: blocks in, exact top-K out.

The score matrix S (n_query x n_ref) is produced block by block (query rows x reference columns,
in any order); each block's own top-K is merged into a running top-K per query. The result equals
the top-K of the dense S under the tie rule of metric spec v1.1: highest score first, ties to the
lower reference index, at every rank and at the K-th place. Memory is O(n_query x K + one block).

Padding: where a query has fewer than K references, indices are -1 and scores -inf (as
:func:`vprbench.algorithms.ranking.top_k` pads).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

#: (block, k) -> indices of the k best columns per row, best first (-1 padded), spec tie rule
RankFn = Callable[[np.ndarray, int], np.ndarray]

_PAD = np.iinfo(np.int64).max  # sorts after every real index among equal scores


def rank_block(block: np.ndarray, k: int) -> np.ndarray:
    """NumPy reference ranking of one block (a full stable sort; callers pass a faster ``rank``)."""
    n_ref = block.shape[1]
    out = np.full((block.shape[0], k), -1, dtype=np.int64)
    kk = min(k, n_ref)
    if kk:
        out[:, :kk] = np.argsort(-block, axis=1, kind="stable")[:, :kk]
    return out


def merge_topk(
    idx_a: np.ndarray, sc_a: np.ndarray, idx_b: np.ndarray, sc_b: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """The top ``k`` of two candidate lists per row (indices global, -1 = none), spec tie rule.

    Neither list needs to be sorted, and their reference ranges may come in any order: the order
    is by score (descending), then by reference index (ascending).
    """
    idx = np.concatenate([idx_a, idx_b], axis=1)
    sc = np.concatenate([sc_a, sc_b], axis=1).astype(np.float32, copy=False)
    key_idx = np.where(idx < 0, _PAD, idx)
    key_sc = np.where(idx < 0, np.inf, -sc)  # padding after real -inf entries
    order = np.lexsort((key_idx, key_sc), axis=1)[:, :k]
    out_idx = np.take_along_axis(idx, order, axis=1)
    out_sc = np.take_along_axis(sc, order, axis=1)
    out_sc[out_idx < 0] = -np.inf
    if out_idx.shape[1] < k:  # fewer candidates than k: pad
        pad = k - out_idx.shape[1]
        out_idx = np.pad(out_idx, ((0, 0), (0, pad)), constant_values=-1)
        out_sc = np.pad(out_sc, ((0, 0), (0, pad)), constant_values=-np.inf)
    return out_idx, out_sc


class TopKAccumulator:
    """Running top-K per query; :meth:`add` takes one block of S at (query offset, ref offset)."""

    def __init__(self, n_query: int, k: int, rank: RankFn = rank_block) -> None:
        if k < 1:
            raise ValueError(f"k must be at least 1, got {k}")
        self.k = int(k)
        self.rank = rank
        self.indices = np.full((n_query, self.k), -1, dtype=np.int64)
        self.scores = np.full((n_query, self.k), -np.inf, dtype=np.float32)

    def add(self, q0: int, r0: int, block: np.ndarray) -> None:
        block = np.asarray(block)
        rows = slice(q0, q0 + block.shape[0])
        local = self.rank(block, self.k)
        local_sc = np.take_along_axis(block, np.maximum(local, 0), axis=1).astype(np.float32)
        local_sc[local < 0] = -np.inf
        glob = np.where(local < 0, -1, local + r0)
        self.indices[rows], self.scores[rows] = merge_topk(
            self.indices[rows], self.scores[rows], glob, local_sc, self.k
        )


def block_slices(n: int, size: int) -> Iterator[slice]:
    """Consecutive slices of at most ``size`` covering range(n)."""
    size = max(1, int(size))
    for lo in range(0, n, size):
        yield slice(lo, min(n, lo + size))


def stream_topk(
    score_block: Callable[[slice, slice], np.ndarray],
    n_query: int,
    n_ref: int,
    k: int,
    block_query: int = 4096,
    block_ref: int = 65536,
    rank: RankFn = rank_block,
) -> tuple[np.ndarray, np.ndarray]:
    """(indices, scores), each (n_query, k), of S given by ``score_block(query_slice, ref_slice)``."""
    acc = TopKAccumulator(n_query, k, rank)
    for qs in block_slices(n_query, block_query):
        for rs in block_slices(n_ref, block_ref):
            acc.add(qs.start, rs.start, score_block(qs, rs))
    return acc.indices, acc.scores
