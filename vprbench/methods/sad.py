"""SAD: the single-frame baseline on patch-normalised thumbnails."""

from __future__ import annotations

import numpy as np

from vprbench.algorithms.ratio import second_outside, window
from vprbench.algorithms.sad import sad_matrix
from vprbench.api import (
    PATCH_NORMALISED_OPTIONS,
    MatchResult,
    Method,
    Option,
    PatchNormalised,
    best_outside,
    register_method,
)


@register_method
class SAD(PatchNormalised, Method):
    """Sum of absolute differences between patch-normalised thumbnails, nearest neighbour.

    Frames are converted to grey, resized to ``width`` x ``height`` (64 x 32, OpenSeqSLAM's size)
    with ``interpolation``, and patch-normalised over ``patch`` x ``patch`` blocks as in
    OpenSeqSLAM (``127 + round((p - mean) / std)``, uint8; a flat patch gives 0). The distance is
    the mean absolute difference per pixel; S = -distance, so higher is more similar.

    Confidence: with ``confidence=distance`` (default) it is -best distance; with
    ``confidence=ratio`` it is ``second / best - 1``, where *second* is the smallest distance outside
    ``rwindow`` references around the best one (a ratio test, higher = more distinctive).
    """

    name = "sad"
    about = (
        "grey 64x32 by MATLAB's rgb2gray + imresize lanczos3 (OpenSeqSLAM's front end; `--set "
        "interpolation=area` etc. for OpenCV's), 8x8 patch normalisation (OpenSeqSLAM), exact sum of "
        "absolute differences on bytes, nearest neighbour; confidence −distance or a ratio test (`--set "
        "confidence=ratio`)"
    )
    list_order = 10
    summary = "patch-normalised 64x32 SAD, nearest neighbour (single frame)"
    #: computes an exact uint8 SAD (`vprbench info` names the kernel)
    exact_sad = True
    seeded = False
    options = {
        **PATCH_NORMALISED_OPTIONS,
        "confidence": Option(
            "distance", "-best distance, or the ratio test outside rwindow", choices=("distance", "ratio")
        ),
        "rwindow": Option(
            10, "ratio test: skip rwindow // 2 references either side of the best", low=0, high=100_000
        ),
    }

    streams = True

    def score_block(self, reference_features, query_features, rows: slice, cols: slice) -> np.ndarray:
        """S[rows, cols] = -SAD of those queries and references (the same exact integer sums and
        float32 division as the whole matrix)."""
        return -sad_matrix(query_features[rows], reference_features[cols])

    def finish_streamed(self, reference_features, query_features, indices, scores) -> MatchResult:
        """Distance confidence: the top-1 score. Ratio: the second best outside the window comes
        from the top-K where one lies outside it, else from a second pass over those queries."""
        result = super().finish_streamed(reference_features, query_features, indices, scores)
        if self.opts.confidence == "ratio":
            before, after = window(self.opts.rwindow, "inclusive")
            second = -best_outside(self, reference_features, query_features, indices, scores, before, after)
            result.confidence = ratio_from(-scores[:, 0].astype(np.float64), second)
        return result

    def match(self, reference_features, query_features) -> MatchResult:
        with self.timer("difference"):
            distance = sad_matrix(query_features, reference_features)
        scores = -distance
        if self.opts.confidence == "distance":
            return MatchResult.from_scores(scores)
        return MatchResult.from_scores(scores, confidence=ratio_confidence(distance, self.opts.rwindow))


def ratio_confidence(distance: np.ndarray, rwindow: int) -> np.ndarray:
    """``second / best - 1`` per row, the second-best taken outside ``rwindow`` around the best
    (OpenSeqSLAM's inclusive +-rwindow//2): 1e9 where that is infinite (a zero best distance, or
    nothing outside the window), 0 where best and second are both 0."""
    n_query = len(distance)
    best = distance.argmin(axis=1)
    second = second_outside(distance, best, *window(rwindow, "inclusive"), largest=False)
    return ratio_from(distance[np.arange(n_query), best].astype(np.float64), second)


def ratio_from(best_d: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The ratio confidence from the best and second distances (see :func:`ratio_confidence`)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(best_d > 0, second / best_d - 1.0, np.where(second > 0, 1e9, 0.0))
    return np.where(np.isfinite(ratio), ratio, 1e9)
