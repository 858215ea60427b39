"""Exact nearest neighbours of descriptors: each query's top-K references, S never held whole.

S (n_query x n_ref) is computed block by block as float32 matrix products on NumPy's BLAS (its
threads sized by :mod:`vprbench.core.threads`): reference blocks in ascending order, each against every
query block. A block's first pass ranks it with :func:`~vprbench.algorithms.ranking.top_k`; then each query
keeps the K-th best score seen so far as a threshold, and only the entries of a block above it (a
handful per query) are merged into the running top-K. The result is the top-K of the float32 S under
the tie rule of metric spec v1.1 (highest score first, ties to the lower reference index): a later
block's entry equal to the K-th best has a higher index, so it never enters. No approximation is
made; the float32 scores themselves may differ in their last bit from a product of other shapes
(BLAS kernels sum in other orders), as any float32 S does. Memory: O(n_query x K + one block + one
reference block).

Scores: ``cosine`` = the inner product of the L2-normalised rows (norms in float64, a zero row scores
0 with everything); ``ip`` = the raw inner product; ``l2`` = minus the Euclidean distance, ranked
on ``2 q.r - |r|^2`` (the same order for one query); the kept pairs' distances are then
computed from the rows in float64.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from vprbench.algorithms.topk_stream import merge_topk

METRICS = ("cosine", "ip", "l2")
#: entries of one block of S (2048 queries x 8192 references: 64 MB of float32)
BLOCK_ENTRIES = 2048 * 8192
BLOCK_QUERY = 2048
#: a product of fewer query rows is computed on this many (zero rows added): OpenBLAS takes another
#: kernel for a few rows, whose float32 sums differ in the last bit, and a query's scores would then
#: depend on how many queries share its block (a pair split into query blocks must give the same)
MIN_PRODUCT_ROWS = 16


def _unit_rows(x: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length (norms in float64, zero rows stay zero), as float32."""
    x64 = np.asarray(x, dtype=np.float64)
    norms = np.linalg.norm(x64, axis=1, keepdims=True)
    return (x64 / np.maximum(norms, 1e-12)).astype(np.float32)


def _prepare(x: np.ndarray, metric: str, role: str) -> np.ndarray:
    """Rows as the product needs them: unit rows (cosine), as given (ip), or for l2 the query with a
    column of ones and the reference as ``[2 r, -|r|^2]`` (one product gives ``2 q.r - |r|^2``)."""
    if metric == "cosine":
        return _unit_rows(x)
    x32 = np.ascontiguousarray(x, dtype=np.float32)
    if metric == "ip":
        return x32
    if role == "query":
        return np.hstack([x32, np.ones((len(x32), 1), np.float32)])
    sq = np.einsum("ij,ij->i", x32.astype(np.float64), x32.astype(np.float64))
    return np.hstack([2.0 * x32, (-sq[:, None]).astype(np.float32)])


class _RunningTopK:
    """Per query the K best (index, score) so far, best first; blocks arrive in ascending reference
    order for each query."""

    def __init__(self, n_query: int, k: int, pool: ThreadPoolExecutor | None = None) -> None:
        self.k = k
        self.pool = pool
        self.indices = np.full((n_query, k), -1, dtype=np.int64)
        self.scores = np.full((n_query, k), -np.inf, dtype=np.float32)

    def add(self, q0: int, r0: int, block: np.ndarray, mask: np.ndarray) -> None:
        from vprbench.algorithms.ranking import top_k

        rows = slice(q0, q0 + block.shape[0])
        idx, sc = self.indices[rows], self.scores[rows]
        thr = sc[:, -1:]
        if np.isneginf(thr).any():  # a query without K references yet: rank the whole block
            local = top_k(block, self.k)
            local_sc = np.take_along_axis(block, np.maximum(local, 0), axis=1)
            local_sc[local < 0] = -np.inf
            glob = np.where(local < 0, -1, local + r0)
            self.indices[rows], self.scores[rows] = merge_topk(idx, sc, glob, local_sc, self.k)
            return
        flat = _above(block, np.ascontiguousarray(thr), mask, self.pool)
        if not flat.size:
            return
        cand_row, cand_col = np.divmod(flat, block.shape[1])
        cand_sc = block.ravel()[flat]
        touched = np.unique(cand_row)
        k = self.k
        all_row = np.concatenate([np.repeat(touched, k), cand_row])
        all_idx = np.concatenate([idx[touched].ravel(), cand_col + r0])
        all_sc = np.concatenate([sc[touched].ravel(), cand_sc])
        order = np.lexsort((all_idx, -all_sc, all_row))
        starts = np.searchsorted(all_row[order], touched)
        keep = order[(starts[:, None] + np.arange(k)[None, :]).ravel()]
        idx[touched] = all_idx[keep].reshape(-1, k)
        sc[touched] = all_sc[keep].reshape(-1, k)


def _above(
    block: np.ndarray, thr: np.ndarray, mask: np.ndarray, pool: ThreadPoolExecutor | None
) -> np.ndarray:
    """Flat indices of the entries of ``block`` above their row's threshold, ascending; the rows
    are split over ``pool``'s threads (NumPy releases the GIL in both passes)."""

    def part(rows: slice) -> np.ndarray:
        np.greater(block[rows], thr[rows], out=mask[rows])
        return np.flatnonzero(mask[rows]) + rows.start * block.shape[1]

    n = len(block)
    workers = pool._max_workers if pool is not None else 1
    if workers < 2 or n < 2 * workers:
        return part(slice(0, n))
    step = -(-n // workers)
    return np.concatenate(list(pool.map(part, [slice(lo, min(n, lo + step)) for lo in range(0, n, step)])))


def knn_topk(
    query: np.ndarray,
    reference: np.ndarray,
    k: int,
    metric: str = "cosine",
    block_query: int = BLOCK_QUERY,
    block_entries: int = BLOCK_ENTRIES,
) -> tuple[np.ndarray, np.ndarray]:
    """(indices int64, scores float32), each (n_query, k): the k best references per query, best
    first, -1 / -inf padded where n_ref < k. ``reference`` may be a memory-mapped array: it is read
    one block at a time."""
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {METRICS}, got {metric!r}")
    if k < 1:
        raise ValueError(f"k must be at least 1, got {k}")
    n_query, n_ref = len(query), len(reference)
    q = _prepare(query, metric, "query")
    threads = max(1, min(4, os.cpu_count() or 1))  # the run's thread policy sets os.cpu_count
    pool = ThreadPoolExecutor(threads) if threads > 1 else None
    acc = _RunningTopK(n_query, k, pool)
    bq = max(1, min(block_query, n_query))
    br = max(k, block_entries // bq)
    buf = np.empty(bq * min(br, max(n_ref, 1)), dtype=np.float32)
    mask = np.empty(buf.size, dtype=bool)
    try:
        for r0 in range(0, n_ref, br):
            ref = _prepare(reference[r0 : r0 + br], metric, "reference")
            for q0 in range(0, n_query, bq):
                qb = q[q0 : q0 + bq]
                block = buf[: len(qb) * len(ref)].reshape(len(qb), len(ref))
                if len(qb) < MIN_PRODUCT_ROWS:  # BLAS sums a product of few rows in another order
                    padded = np.zeros((MIN_PRODUCT_ROWS, qb.shape[1]), dtype=np.float32)
                    padded[: len(qb)] = qb
                    block[:] = (padded @ ref.T)[: len(qb)]
                else:
                    np.matmul(qb, ref.T, out=block)
                acc.add(q0, r0, block, mask[: block.size].reshape(block.shape))
    finally:
        if pool is not None:
            pool.shutdown()
    indices, scores = acc.indices, acc.scores
    if metric == "l2":
        indices, scores = _l2_scores(query, reference, indices, scores)
    return indices, scores


def _l2_scores(
    query: np.ndarray, reference: np.ndarray, indices: np.ndarray, ranked: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Minus the Euclidean distance of each kept pair (float64 from the rows, then float32),
    reordered under the tie rule (the distance can make two ranked values equal)."""
    dist = np.full(indices.shape, -np.inf, dtype=np.float32)
    for lo in range(0, len(indices), 1024):
        idx = indices[lo : lo + 1024]
        q = np.asarray(query[lo : lo + 1024], dtype=np.float64)[:, None, :]
        r = np.asarray(reference[np.maximum(idx, 0).ravel()], dtype=np.float64).reshape(*idx.shape, -1)
        part = -np.sqrt(((q - r) ** 2).sum(axis=2)).astype(np.float32)
        dist[lo : lo + 1024] = np.where(idx < 0, -np.inf, part)
    key_idx = np.where(indices < 0, np.iinfo(np.int64).max, indices)
    order = np.lexsort((key_idx, -dist), axis=1)
    return np.take_along_axis(indices, order, axis=1), np.take_along_axis(dist, order, axis=1)
