"""Nearest-neighbour matching of two descriptor sets, dense or streamed by size.

Up to :data:`vprbench.api.method.KEEP_SCORES_LIMIT` entries S is computed whole (float64, then kept as
float32) as it always was. Above it S is never held: :func:`vprbench.algorithms.knn.knn_topk` keeps
each query's :func:`vprbench.api.method.rank_width` best references from blocked float32 products
(``l1``: blocks of the SAD kernel), and the result carries ``topk`` + ``topk_scores`` and no S. The
best match is the first of the top-K and its confidence its score.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import vprbench.api.method as method_module
from vprbench.algorithms.descriptors import descriptor_similarity
from vprbench.api.method import MatchResult, rank_width


def fits_dense(n_query: int, n_ref: int) -> bool:
    """Whether S of this size is kept whole (the limit is read at call time)."""
    return n_query * n_ref <= method_module.KEEP_SCORES_LIMIT


def streamed_topk(
    query: np.ndarray, reference: np.ndarray, metric: str, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """(indices, scores) of the ``k`` best references per query without S (``metric`` as
    :func:`descriptor_similarity` names it)."""
    if metric == "l1":
        from vprbench.algorithms.ranking import top_k
        from vprbench.algorithms.sad import sad_matrix
        from vprbench.algorithms.topk_stream import stream_topk

        def block(qs: slice, rs: slice) -> np.ndarray:
            return -sad_matrix(query[qs], reference[rs]).astype(np.float32)

        n_query, n_ref = len(query), len(reference)
        return stream_topk(block, n_query, n_ref, k, block_query=1024, block_ref=16384, rank=top_k)
    from vprbench.algorithms.knn import knn_topk

    return knn_topk(query, reference, k, metric)


def result_from_topk(indices: np.ndarray, scores: np.ndarray) -> MatchResult:
    """A result without S: best = the first of each query's top-K, confidence its score."""
    best = indices[:, 0].astype(np.int64) if indices.shape[1] else np.full(len(indices), -1)
    confidence = np.where(best >= 0, scores[:, 0].astype(np.float64), -np.inf)
    return MatchResult(best=best, confidence=confidence, topk=indices, topk_scores=scores)


def match_descriptor_sets(query: np.ndarray, reference: np.ndarray, metric: str = "cosine") -> MatchResult:
    """Nearest neighbour of every query: dense S where it fits, else the streamed top-K."""
    if fits_dense(len(query), len(reference)):
        return MatchResult.from_scores(descriptor_similarity(query, reference, metric))
    return result_from_topk(*streamed_topk(query, reference, metric, rank_width()))


def topk_of_rows(
    query: Any, reference: Any, rows: slice, metric: str, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """The streamed top-``k`` of queries ``rows`` over every reference (``reference`` may be
    memory-mapped: it is read one block at a time)."""
    return streamed_topk(np.asarray(query[rows]), reference, metric, k)
