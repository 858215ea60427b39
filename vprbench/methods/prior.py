"""A control for sequence methods: how much is the alignment alone worth?"""

from __future__ import annotations

import numpy as np

from vprbench.algorithms.sad import sad_matrix
from vprbench.api import (
    KEEP_SCORES_LIMIT,
    PATCH_NORMALISED_OPTIONS,
    MatchResult,
    Method,
    Option,
    PatchNormalised,
    rank_width,
    register_method,
)


@register_method
class Prior(PatchNormalised, Method):
    """Appearance for the first ``k`` queries only, then dead reckoning at a fixed ``velocity``.

    The first ``k`` queries are compared with every reference by the ``sad`` front end (grey
    ``width`` x ``height``, ``patch`` x ``patch`` patch normalisation, mean absolute difference).
    The start ``s`` is the reference that minimises the summed difference along the trajectory
    ``s + round(j * velocity)``, j = 0..k-1, among starts whose trajectory stays on the reference.
    From then on appearance is ignored: query q is matched to ``s + round(q * velocity)``, clipped to
    the last reference. It searches one velocity only (``velocity``, 1 place per frame by default):
    it cannot follow pauses, other speeds or a reversed drive, and scores low there, as it should.

    Confidence: ``-q``, i.e. trust decays with every frame since the appearance-based start, so the
    PR curve accepts the queries nearest the start first. S is ``-|r - match(q)|``: the references
    ranked by their distance from the dead-reckoned place.

    Its score on a pair shows what the alignment alone is worth: a sequence method that does not
    beat ``prior`` is exploiting the alignment, not appearance over time.
    """

    name = "prior"
    about = (
        "control: `sad` for the first 10 queries to pick a start, then one place per query, appearance "
        "ignored; confidence decays with every frame since the start"
    )
    temporal = "yes (exactly 1)"
    list_order = 80
    summary = "control: sad for the first k queries, then a fixed speed, appearance ignored"
    #: computes an exact uint8 SAD (`vprbench info` names the kernel)
    exact_sad = True
    sequential = True
    seeded = False
    options = {
        "k": Option(10, "queries compared by appearance to find the start", low=1, high=100_000),
        "velocity": Option(1.0, "places per frame after the start", low=1e-3, high=1000.0),
        **PATCH_NORMALISED_OPTIONS,
    }

    #: S = -|r - match(q)| is a plain per-pair score: any block of it alone (:meth:`score_block`)
    streams = True
    #: its own match ranks each query's nearest references without S past KEEP_SCORES_LIMIT
    streams_scores = True

    def dead_reckoned(self, reference_features, query_features) -> np.ndarray:
        """match(q) of every query (computed once per pair of features)."""
        seen = getattr(self, "_best_for", None)
        if seen is not None and seen[0] is reference_features and seen[1] is query_features:
            return self._best
        n_ref, n_query = len(reference_features), len(query_features)
        k, velocity = min(self.opts.k, n_query), self.opts.velocity
        with self.timer("difference"):
            distance = sad_matrix(query_features[:k], reference_features)
        with self.timer("start"):
            steps = np.rint(np.arange(k) * velocity).astype(np.int64)
            n_starts = max(n_ref - int(steps[-1]), 1)
            rows = np.minimum(np.arange(n_starts)[:, None] + steps[None, :], n_ref - 1)
            cost = distance[np.arange(k)[None, :], rows].sum(axis=1)
            start = int(cost.argmin())
        self._best = np.minimum(start + np.rint(np.arange(n_query) * velocity).astype(np.int64), n_ref - 1)
        self._best_for = (reference_features, query_features)
        return self._best

    def score_block(self, reference_features, query_features, rows: slice, cols: slice) -> np.ndarray:
        best = self.dead_reckoned(reference_features, query_features)[rows]
        return -np.abs(np.arange(cols.start, cols.stop)[None, :] - best[:, None]).astype(np.float32)

    def finish_streamed(self, reference_features, query_features, indices, scores) -> MatchResult:
        """Confidence ``-q`` (not the top-1 score, which is 0 for every query)."""
        result = super().finish_streamed(reference_features, query_features, indices, scores)
        result.confidence = -np.arange(len(indices), dtype=np.float64)
        return result

    def match(self, reference_features, query_features) -> MatchResult:
        n_ref, n_query = len(reference_features), len(query_features)
        best = self.dead_reckoned(reference_features, query_features)
        confidence = -np.arange(n_query, dtype=np.float64)
        topk = _nearest_refs(best, n_ref, rank_width())
        topk_scores = np.where(topk >= 0, -np.abs(topk - best[:, None]), -np.inf).astype(np.float32)
        scores = None
        if n_query * n_ref <= KEEP_SCORES_LIMIT:
            scores = -np.abs(np.arange(n_ref)[None, :] - best[:, None]).astype(np.float32)
        return MatchResult(
            best=best, confidence=confidence, topk=topk, scores=scores, topk_scores=topk_scores
        )


def _nearest_refs(best: np.ndarray, n_ref: int, k: int) -> np.ndarray:
    """Per query, the k references nearest ``best`` (best first, then +-1, +-2, ...)."""
    offsets = np.zeros(2 * k + 1, dtype=np.int64)
    offsets[1::2] = -np.arange(1, k + 1)
    offsets[2::2] = np.arange(1, k + 1)
    cand = best[:, None] + offsets[None, :]
    out = np.full((len(best), k), -1, dtype=np.int64)
    for q in range(len(best)):  # k is small; the valid candidates keep their order
        valid = cand[q][(cand[q] >= 0) & (cand[q] < n_ref)][:k]
        out[q, : valid.size] = valid
    return out
