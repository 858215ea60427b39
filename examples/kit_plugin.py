"""A third-party method plugin written against the plugin kit alone (``vprbench.api``).

Two methods: ``example-cosine`` (cosine similarity of mean-free grey thumbnails, nearest neighbour)
and ``example-cosine+seqslam`` (the same scores through SeqSLAM's sequence search, the back end the
built-in ``seqslam`` uses). To use them from a package of your own, name this module in the
entry-point group ``vprbench.methods``::

    [project.entry-points."vprbench.methods"]
    example = "kit_plugin"

then ``vprbench list methods`` shows both, and ``vprbench check example-cosine`` runs the
conformance checks on them (``tests/test_plugin_kit.py`` does exactly that).
"""

from __future__ import annotations

import numpy as np

from vprbench.api import (
    MatchResult,
    Method,
    Option,
    Preprocess,
    SequenceBackEnd,
    register_method,
    sequence_options,
)

THUMBNAIL = {
    "width": Option(32, "thumbnail width, pixels", low=4, high=1024),
    "height": Option(16, "thumbnail height, pixels", low=4, high=1024),
}


@register_method
class ExampleCosine(Method):
    """Grey ``width`` x ``height`` thumbnails (OpenCV's area filter), mean removed and L2-normalised;
    S = their cosine similarity, each query matched to its most similar reference."""

    name = "example-cosine"
    summary = "cosine similarity of mean-free grey thumbnails, nearest neighbour (kit example)"
    seeded = False
    options = THUMBNAIL

    def preprocess(self) -> Preprocess:
        return Preprocess(width=self.opts.width, height=self.opts.height, grey=True, interpolation="area")

    def extract(self, images, traverse, role) -> np.ndarray:
        x = images.reshape(len(images), -1).astype(np.float32)
        x -= x.mean(axis=1, keepdims=True)
        return x / (np.linalg.norm(x, axis=1, keepdims=True) + 1e-9)

    def match(self, reference_features, query_features) -> MatchResult:
        return MatchResult.from_scores(query_features @ reference_features.T)


@register_method
class ExampleCosineSeqSLAM(SequenceBackEnd, ExampleCosine):
    """``example-cosine``'s S through SeqSLAM's sequence search on the difference 1 - S (ds = 6)."""

    name = "example-cosine+seqslam"
    summary = "example-cosine's scores through SeqSLAM's sequence search (kit example)"
    sequential = True
    front_end = "example-cosine"
    options = {**THUMBNAIL, **sequence_options(ds=6)}

    def match(self, reference_features, query_features) -> MatchResult:
        scores = query_features @ reference_features.T
        return self.sequence_match(1.0 - scores.astype(np.float64))
