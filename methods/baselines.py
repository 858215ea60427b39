"""Single-frame baselines."""

from __future__ import annotations

import numpy as np

from vprbench.errors import UserError
from vprbench.algorithms.patchnorm import PATCH_NORMALISED_DEFAULTS, PatchNormalised
from vprbench.algorithms.sad import sad_matrix
from vprbench.method import MatchResult, Method
from vprbench.registry import register_method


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
    summary = "patch-normalised 64x32 SAD, nearest neighbour (single frame)"
    default_config = {**PATCH_NORMALISED_DEFAULTS, "confidence": "distance", "rwindow": 10}

    def check_config(self) -> None:
        if self.config["confidence"] not in ("distance", "ratio"):
            raise UserError(f"sad: confidence must be 'distance' or 'ratio', got {self.config['confidence']!r}")
        if self.config["patch"] < 2:
            raise UserError(f"sad: patch must be >= 2 pixels, got {self.config['patch']}")

    def match(self, reference_features, query_features) -> MatchResult:
        with self.timer("difference"):
            distance = sad_matrix(query_features, reference_features)
        scores = -distance
        if self.config["confidence"] == "distance":
            return MatchResult.from_scores(scores)
        return MatchResult.from_scores(scores, confidence=ratio_confidence(distance, self.config["rwindow"]))


def ratio_confidence(distance: np.ndarray, rwindow: int) -> np.ndarray:
    """``second / best - 1`` per row, the second-best taken outside ``rwindow`` around the best."""
    n_query, n_ref = distance.shape
    best = distance.argmin(axis=1)
    cols = np.arange(n_ref)
    outside = np.abs(cols[None, :] - best[:, None]) > rwindow // 2
    second = np.where(outside, distance, np.inf).min(axis=1)
    best_d = distance[np.arange(n_query), best].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(best_d > 0, second / best_d - 1.0, np.where(second > 0, 1e9, 0.0))
    return np.where(np.isfinite(ratio), ratio, 1e9)
