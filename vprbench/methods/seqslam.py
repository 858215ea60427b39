"""SeqSLAM (Milford & Wyeth, ICRA 2012) with OpenSeqSLAM's defaults."""

from __future__ import annotations

from vprbench.algorithms.sad import aligned_rows, sad_matrix
from vprbench.api import (
    KEEP_SCORES_LIMIT,
    PATCH_NORMALISED_OPTIONS,
    DifferenceRows,
    MatchResult,
    Method,
    Option,
    PatchNormalised,
    SequenceBackEnd,
    register_method,
    sequence_options,
)


@register_method
class SeqSLAM(SequenceBackEnd, PatchNormalised, Method):
    """SeqSLAM: patch-normalised 64x32 SAD, local contrast enhancement, sequence search.

    Every default is OpenSeqSLAM's (2013 MATLAB code, ``defaultParameters.m``), checked against its
    own output by ``tests/methods/test_openseqslam_golden.py`` at ds 10, 11 and 20 on three real pairs.

    Front end: grey and resize to ``width`` x ``height`` (64 x 32) with ``interpolation``; the
    default ``matlab-lanczos3`` is MATLAB's ``rgb2gray`` (0.2989/0.5870/0.1140) and
    ``imresize(..., 'lanczos3')``, antialiased when shrinking, because that is what OpenSeqSLAM
    runs (OpenCV's ``lanczos`` does not antialias and picks other matches; ``area``, ``linear``,
    ``cubic``, ``nearest`` are OpenCV's, with OpenCV's grey). Then ``patch`` x ``patch`` patch
    normalisation ``127 + round((p - mean) / std)`` as uint8 (a flat patch gives 0), and the
    difference matrix ``D`` = mean absolute difference per pixel, exact (integer SAD on bytes, in
    blocks of queries, as the back end asks for rows). OpenSeqSLAM divides the SAD by the number
    of images instead; contrast enhancement and the ratio are scale invariant, so matches and
    confidences are the same.

    Back end (:mod:`vprbench.api.seqsearch`, shared with other front ends): contrast
    enhancement over ``R`` = 10 reference rows; centred search of ``ds`` = 10 frames, rounded up
    to even (``even_ds``); OpenSeqSLAM's velocity grid (``vgrid=moves``: moves from ``vmin * ds``
    up to ``vmax * ds`` in steps of 1, v = move / ds, so 0.8 .. 1.2 at ds = 10 and 9.6/12 ..
    13.6/12 at ds = 11, run as 12); best match with the ratio test outside
    ``Rwindow`` = 10 (inclusive window); confidence = 1 - best / second. The switches ``search``,
    ``even_ds``, ``rounding``, ``vgrid``, ``enhance_window``, ``ratio_window`` and ``precision``
    select other published variants (pySeqSLAM, OpenSeqSLAM2-like, the paper's causal search;
    table in seqsearch), and ``block`` (0 = automatic) only bounds memory. The first ds/2 and last
    ds/2 queries have no full sequence and stay unmatched. ``keep_scores=auto`` keeps S only up to
    25 M entries (``true``/``false`` force it); without S, recall@5/10 come from the top 10.
    """

    name = "seqslam"
    about = (
        "SeqSLAM with OpenSeqSLAM's defaults at every ds, checked against OpenSeqSLAM's own output: 64x32"
        " MATLAB lanczos3, patch-normalised SAD, contrast enhancement (R = 10), centred sequence search "
        "ds = 10 (odd ds rounded up to even), OpenSeqSLAM's velocity grid (0.8–1.2), ratio test outside "
        "Rwindow = 10 (inclusive); confidence 1 − best/second"
    )
    temporal = "yes (0.8–1.2 places per frame)"
    list_order = 20
    summary = "SeqSLAM (OpenSeqSLAM defaults): patch-normalised SAD + sequence search"
    #: computes an exact uint8 SAD (`vprbench info` names the kernel)
    exact_sad = True
    sequential = True
    front_end = "sad"
    seeded = False
    streams_scores = True
    options = {
        **PATCH_NORMALISED_OPTIONS,
        **sequence_options(),
        "keep_scores": Option(
            "auto", "keep the full score matrix (auto: up to 25 M entries)", choices=("auto", "true", "false")
        ),
    }

    def match(self, reference_features, query_features) -> MatchResult:
        n_query, n_ref = len(query_features), len(reference_features)
        # every block of rows reads all references: put them on cache lines once, not per block
        reference_features, query_features = aligned_rows(reference_features), aligned_rows(query_features)
        difference = DifferenceRows(
            (n_query, n_ref), lambda a, b: sad_matrix(query_features[a:b], reference_features)
        )
        keep = self.config["keep_scores"]
        keep_scores = keep == "true" or (keep == "auto" and n_query * n_ref <= KEEP_SCORES_LIMIT)
        return self.sequence_match(difference, keep_scores=keep_scores)
