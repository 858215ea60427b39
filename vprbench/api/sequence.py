"""SeqSLAM's sequence search as the back end of any method with a difference matrix.

:class:`SequenceBackEnd` is the one glue between a method and :mod:`vprbench.api.seqsearch`:
``seqslam`` (patch-normalised SAD), ``flynet+seqslam`` (FlyNet's softmax) and the external methods
with ``backend=seqslam`` all use it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vprbench.algorithms.seqtraj import (
    SEQSLAM_DEFAULTS,
    seqslam_min_length,
    seqslam_option_specs,
    seqslam_options,
    seqslam_unmatched,
)
from vprbench.api.method import MatchResult
from vprbench.api.seqsearch import DifferenceRows, seqslam_match
from vprbench.core.options import Option


def sequence_options(ds: int | None = None, prefix: str = "") -> dict[str, Option]:
    """The back end's options to put in a method's ``options`` (``ds``: another default length,
    ``prefix``: the start of each doc, e.g. ``"backend=seqslam: "``)."""
    return seqslam_option_specs(ds=ds, prefix=prefix)


class SequenceBackEnd:
    """Mixin (before ``Method`` in the bases) for a method matched by SeqSLAM's sequence search.

    The method declares :func:`sequence_options` among its ``options`` and calls
    :meth:`sequence_match` with its difference matrix (lower = more similar). The mixin checks the
    back end's options across each other, and gives the method's shortest traverse and the queries
    left unmatched at the sequence ends. A method that searches only under an option overrides
    :meth:`uses_sequence` (the external methods: ``backend=seqslam``).
    """

    config: dict[str, Any]
    timer: Any

    def uses_sequence(self) -> bool:
        """Whether this instance matches through the sequence search (default: always)."""
        return True

    def sequence_config(self) -> dict[str, Any]:
        """The back end's options from ``self.config``."""
        return {k: self.config[k] for k in SEQSLAM_DEFAULTS}

    def check_config(self) -> None:
        super().check_config()  # type: ignore[misc]
        seqslam_options(**self.sequence_config())  # the checks across options (vmin <= vmax, R != 1)

    def min_length(self) -> int:
        if self.uses_sequence():
            return int(seqslam_min_length(**self.sequence_config()))
        return super().min_length()  # type: ignore[misc]

    def max_unmatched(self, n_query: int) -> int:
        if self.uses_sequence():
            return int(seqslam_unmatched(n_query, **self.sequence_config()))
        return super().max_unmatched(n_query)  # type: ignore[misc]

    def sequence_match(
        self, difference: np.ndarray | DifferenceRows, keep_scores: bool = True
    ) -> MatchResult:
        """SeqSLAM on ``difference`` (n_query, n_ref) with this method's options and timer."""
        return seqslam_match(difference, timer=self.timer, keep_scores=keep_scores, **self.sequence_config())
