"""Each query's top-K references and their scores: what recall@K, precision@K, retrievals.npz and
pairs.txt are all computed from (one ranking, so the files reproduce the metrics).

The ranking is the spec's tie rule (S highest first, ties to the lower reference index) with the
method's own best match first. It comes from S when the result keeps S, else from the method's
own top-k list (:attr:`MatchResult.topk`), which the harness widens to the run's largest K
(:func:`vprbench.api.method.ranking_width`) so that it is exact for every method.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vprbench.api.method import MatchResult, top_k


@dataclass
class Retrievals:
    """``indices`` (n_query, k) int64, -1 padded (unmatched queries: all -1); ``scores`` float32, the
    S value of each entry (-inf padded; NaN where the method gave a reference but no score)."""

    indices: np.ndarray
    scores: np.ndarray

    @property
    def k(self) -> int:
        return int(self.indices.shape[1])


def retrievals(result: MatchResult, k: int) -> Retrievals:
    """The top ``k`` references of every query (see the module doc). Without S the list is as wide
    as the method's own (at most ``k``); a narrower list than ``k`` means K beyond it is unknown."""
    best = result.best
    if result.scores is not None:
        reuse = result.topk_of_scores and result.topk is not None and result.topk.shape[1] >= k
        idx = result.topk[:, :k] if reuse else top_k(result.scores, k)
        sc = None
    elif result.topk is not None:
        idx = result.topk[:, :k]
        sc = result.topk_scores[:, :k] if result.topk_scores is not None else None
    else:
        idx = np.full((len(best), 0), -1, dtype=np.int64)
        sc = None
    idx, sc = best_first(idx, best, sc)
    if result.scores is not None:
        rows = np.arange(len(best))[:, None]
        sc = result.scores[rows, np.maximum(idx, 0)].astype(np.float32)
    elif sc is None:
        sc = np.full(idx.shape, np.nan, dtype=np.float32)
    sc = np.where(idx >= 0, sc, -np.inf).astype(np.float32)
    return Retrievals(indices=idx.astype(np.int64), scores=sc)


def best_first(
    topk: np.ndarray, best: np.ndarray, scores: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """``topk`` (and its ``scores``) with each matched query's own best match first, the rest in
    their order, and no references for unmatched queries: recall@1 from the list is then the spec's
    recall@1. A best match missing from the list comes in with score NaN (unknown)."""
    topk = topk.copy()
    scores = None if scores is None else scores.astype(np.float32, copy=True)
    topk[best < 0] = -1
    if not topk.shape[1]:
        return topk, scores
    for q in np.flatnonzero((best >= 0) & (topk[:, 0] != best)):  # rare: ties or a sequence back end
        keep = topk[q] != best[q]
        topk[q] = np.r_[best[q], topk[q][keep]][: topk.shape[1]]
        if scores is not None:
            own = scores[q][~keep]
            scores[q] = np.r_[own[0] if own.size else np.nan, scores[q][keep]][: topk.shape[1]]
    return topk, scores


def recall_at_k(ret: Retrievals, gt, counted: np.ndarray, k: int) -> float:
    """Share of counted queries with a correct reference among their k first retrievals."""
    if not counted.any():
        return 0.0
    q = np.flatnonzero(counted)
    hits = gt.contains(q[:, None], ret.indices[q, :k]).any(axis=1)
    return float(hits.mean())
