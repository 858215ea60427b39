"""Each row's k highest scores under the spec's tie rule (metric spec v1.1): the one ranking every
top-K in vprbench comes from (retrievals, recall@K, streamed blocks)."""

from __future__ import annotations

import numpy as np

try:  # optional compiled top-k (setup.py); the NumPy code of top_k is the reference
    from vprbench.algorithms import _rank as _rank_kernel
except ImportError:  # pragma: no cover - depends on the build
    _rank_kernel = None

#: the compiled top-k keeps k scores per row in order: used up to this k
RANK_KERNEL_MAX_K = 64

TOP_K = 10


def top_k(scores: np.ndarray, k: int = TOP_K, compiled: bool = True) -> np.ndarray:
    """Indices of the k highest scores per row, highest first (-1 padded when n_ref < k).

    Ties go to the lower reference index, at every rank and at the k-th place: the result equals
    ``np.argsort(-scores, axis=1, kind="stable")[:, :k]`` (the tie rule of metric spec v1.1), in
    O(n_ref) per row rather than a full sort. float32 scores without NaN and k up to
    :data:`RANK_KERNEL_MAX_K` go through the compiled one-pass kernel (``algorithms/_rank.c``)
    where it is built and ``compiled`` is True; the NumPy code below gives the same result.
    """
    scores = np.asarray(scores)
    n_query, n_ref = scores.shape
    kk = min(k, n_ref)
    out = np.full((n_query, k), -1, dtype=np.int64)
    if kk == 0 or n_query == 0:
        return out
    fast = compiled and _rank_kernel is not None and scores.dtype == np.float32 and k <= RANK_KERNEL_MAX_K
    if fast and _rank_kernel.top_k_f32(np.ascontiguousarray(scores), out):
        return out
    if kk == n_ref:
        out[:, :kk] = np.argsort(-scores, axis=1, kind="stable")
        return out
    for lo in range(0, n_query, 4096):  # blocks keep the masks small
        block = scores[lo : lo + 4096]
        part = np.argpartition(-block, kk - 1, axis=1)[:, :kk]
        kth = np.take_along_axis(block, part, axis=1).min(axis=1, keepdims=True)
        # where exactly kk scores reach the k-th, the partition holds them all: no tie to break
        idx = np.sort(part, axis=1)  # ascending index within each row
        tied_rows = np.flatnonzero((block >= kth).sum(axis=1) != kk)
        if tied_rows.size:
            idx[tied_rows] = _tied_top(block[tied_rows], kth[tied_rows], kk)
        order = np.argsort(-np.take_along_axis(block, idx, axis=1), axis=1, kind="stable")
        out[lo : lo + len(block), :kk] = np.take_along_axis(idx, order, axis=1)
    return out


def _tied_top(block: np.ndarray, kth: np.ndarray, kk: int) -> np.ndarray:
    """The kk indices per row above ``kth`` plus the lowest-index ones equal to it, ascending."""
    above = block > kth
    tied = block == kth
    need = kk - above.sum(axis=1, keepdims=True)
    chosen = above | (tied & (np.cumsum(tied, axis=1) <= need))
    return np.nonzero(chosen)[1].reshape(len(block), kk)
