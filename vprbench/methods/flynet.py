"""FlyNet (Chancán et al., RA-L 2020) and FlyNet+SeqSLAM: FlyNet's softmax, alone or through SeqSLAM.

The FNA is :mod:`vprbench.algorithms.fna`, the classifier and model files
:mod:`vprbench.api.torchtrain`, the sequence search :mod:`vprbench.api.seqsearch`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vprbench.algorithms.fna import FNA_OPTIONS
from vprbench.api import (
    TRAIN_OPTIONS,
    FlyNetSoftmax,
    MatchResult,
    Option,
    SequenceBackEnd,
    register_method,
    sequence_options,
)

DIFFERENCES = ("neglog", "one_minus")


@register_method
class FlyNet(FlyNetSoftmax):
    """FlyNet: FNA (2048 -> 64, binary, top-50% WTA) and an FC softmax layer, one unit per place.

    Frames: grey, 64 x 32 (w x h), INTER_AREA, pixels in [0, 1]. FNA: each of ``fna_units`` (64)
    outputs sums exactly ``int(fna_fraction * 2048)`` = 204 inputs drawn without replacement
    (seeded from the method seed; the matrix is saved with the model); WTA keeps exactly the top
    ``wta`` = 50% as a binary code (ties to the lower unit). FC: ``Linear(64, N)`` without bias
    (64k parameters for N = 1 000, as Table I), initialised uniform(+-1/8) from a torch Generator
    seeded by the method seed; trained with Adam (``lr`` 0.001) and cross-entropy, one class per
    reference frame, full batch, ``epochs`` (200) steps. S = the query's softmax over places; the
    confidence is its largest probability. ``save_model=PATH`` writes the model after training;
    ``load_model=PATH`` reads one instead of training (same reference length).
    """

    name = "flynet"
    about = (
        "FlyNet algorithm (FNA: 64 units each summing 204 of 2 048 pixels, top-50% winner-take-all, "
        "binary) + one softmax unit per place, trained with Adam (lr 0.001, full batch, 200 epochs) on "
        "the reference"
    )
    size_note = "2 / 64 000 / 1 064"
    list_order = 30
    summary = "FNA (2048->64 sparse binary, WTA 50%) + trained FC softmax, single frame"
    options = {**FNA_OPTIONS, **TRAIN_OPTIONS}
    #: S is a softmax over every place, not a per-pair score, and torch's product of a block of
    #: queries does not round like the whole product's: a streamed S would not equal the dense one
    #: bit for bit (training holds an n_ref x n_ref logit matrix anyway)
    streams = False

    @classmethod
    def conformance_config(cls, workdir, pair) -> dict[str, Any]:
        """128 FNA units: with the paper's 64, seed 0 maps a few near-duplicate Nordland summer
        frames (32-37, 47-48; 6-8 grey levels apart) to the same binary code, which no classifier
        can then tell apart, so query = reference cannot be exact for them."""
        return {"fna_units": 128}


@register_method
class FlyNetSeqSLAM(SequenceBackEnd, FlyNet):
    """FlyNet's scores through the SeqSLAM back end (``vprbench.api.seqsearch``), ds = 20 as the paper.

    The difference matrix SeqSLAM needs (lower = more similar) is ``-log p`` of FlyNet's softmax
    (``difference=neglog``, the default: sums along a trajectory are then sums of log-likelihoods)
    or ``1 - p`` (``difference=one_minus``). The SeqSLAM options (``ds``, ``vmin``, ``vmax``,
    ``vstep``, ``R``, ``Rwindow``) are the back end's, with ds = 20; match and confidence are the
    back end's (queries within ds/2 of either end are left unmatched).

    Velocities searched: SeqSLAM's, forward only, ``vmin``..``vmax`` (0.8 to 1.2 places per query, on
    the back end's default grid: OpenSeqSLAM's whole moves over ds, steps of 0.05 at ds = 20);
    pauses, other speeds and a reversed query fall outside them and score low.
    """

    name = "flynet+seqslam"
    about = (
        "FlyNet's softmax as SeqSLAM's difference (−log p) with ds = 20, as the paper, through "
        "OpenSeqSLAM's search (velocities 0.8–1.2 on its grid: steps of 1/ds)"
    )
    temporal = "yes (0.8–1.2)"
    size_note = "2 / 64 000 / 1 064"
    list_order = 40
    summary = "FlyNet softmax scores through SeqSLAM sequence search (ds=20)"
    sequential = True
    front_end = "flynet"
    options = {
        **FNA_OPTIONS,
        **TRAIN_OPTIONS,
        "difference": Option(
            "neglog", "SeqSLAM's difference from the softmax p: -log p or 1 - p", choices=DIFFERENCES
        ),
        **sequence_options(ds=20),
    }

    def match(self, reference_features, query_features) -> MatchResult:
        p = self.probabilities(query_features).astype(np.float64)
        if self.opts.difference == "neglog":
            difference = -np.log(np.maximum(p, np.finfo(np.float64).tiny))
        else:
            difference = 1.0 - p
        with self.timer("seqslam"):
            return self.sequence_match(difference)
