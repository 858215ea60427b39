"""The options and matching shared by the methods that take their front end from outside vprbench.

:class:`ExternalMethod` is not a method itself: ``external-descriptors``, ``external-similarity``
and ``external-command`` build on it. It brings a similarity ``metric`` (where the method compares
descriptors), an optional SeqSLAM ``backend`` with the back end's own options, and the model-size
options that only fill the report columns.
"""

from __future__ import annotations

import numpy as np

from vprbench.algorithms.descriptors import descriptor_similarity
from vprbench.algorithms.patchnorm import patch_normalise
from vprbench.algorithms.resize import Preprocess
from vprbench.api.method import MatchResult, Method
from vprbench.api.sequence import SequenceBackEnd, sequence_options
from vprbench.core.errors import UserError
from vprbench.core.options import Option
from vprbench.data.images import load_traverse
from vprbench.data.traverse import Traverse

METRICS = ("cosine", "l2", "l1")
BACKENDS = ("none", "seqslam")

SIZE_OPTIONS = {
    "params": Option(0, "trainable parameters of the outside model (report column only)", low=0, high=10**13),
    "layers": Option(0, "layers of the outside model (report column only)", low=0, high=10**6),
    "neurons": Option(0, "neurons of the outside model (report column only)", low=0, high=10**13),
}


def metric_option() -> dict[str, Option]:
    doc = "similarity: cosine, -Euclidean (l2) or -mean absolute difference per dimension (l1)"
    return {"metric": Option("cosine", doc, choices=METRICS)}


def shared_options() -> dict[str, Option]:
    """The back end, its options and the model size: the tail of every external method's options."""
    return {
        "backend": Option(
            "none", "none (nearest neighbour on S) or seqslam (sequence search on -S)", choices=BACKENDS
        ),
        **sequence_options(prefix="backend=seqslam: "),
        **SIZE_OPTIONS,
    }


class ExternalMethod(SequenceBackEnd, Method):
    """Shared behaviour: no images read here, nearest neighbour or SeqSLAM on S, the declared size."""

    in_default_compare = False
    seeded = False
    #: the README's method table: the back end is an option, the size is the user's
    temporal = "optional"
    size_note = "`--set params=N`"
    #: with backend=none, matching descriptors streams S past KEEP_SCORES_LIMIT (external-similarity
    #: reads S whole and sets this back)
    streams_scores = True

    def setup(self) -> None:
        self.sequential = self.uses_sequence()  # per instance: the back end filters over queries

    def preprocess(self) -> Preprocess | None:
        return None

    def uses_sequence(self) -> bool:
        return self.opts.backend == "seqslam"

    def model_size(self, n_ref: int) -> dict[str, int]:
        return {k: int(self.config[k]) for k in SIZE_OPTIONS}

    def finish(self, scores: np.ndarray) -> MatchResult:
        """Nearest neighbour on S, or SeqSLAM on the difference -S (lower = more similar)."""
        if self.uses_sequence():
            difference = np.asarray(-scores, dtype=np.float32)
            return self.sequence_match(difference)
        return MatchResult.from_scores(scores)  # best and confidence from the float64 scores

    def check_widths(self, reference_features: np.ndarray, query_features: np.ndarray) -> None:
        """One line when the two descriptor sets differ in width."""
        if reference_features.shape[1] != query_features.shape[1]:
            raise UserError(
                f"descriptor dimensions differ: reference {reference_features.shape[1]}, query "
                f"{query_features.shape[1]}; write both traverses with the same network and settings"
            )

    def match_descriptors(self, reference_features: np.ndarray, query_features: np.ndarray) -> MatchResult:
        """S from two descriptor sets with ``metric`` (timed as ``difference``), then :meth:`finish`."""
        self.check_widths(reference_features, query_features)
        if self.opts.backend == "none":  # nearest neighbour: S streamed past KEEP_SCORES_LIMIT
            from vprbench.api.descriptor_match import match_descriptor_sets

            with self.timer("difference"):
                return match_descriptor_sets(query_features, reference_features, self.config["metric"])
        check_whole_s(len(query_features), len(reference_features), self.label)
        with self.timer("difference"):
            scores = descriptor_similarity(query_features, reference_features, self.config["metric"])
        return self.finish(scores)


def simple_descriptors(traverse: Traverse) -> np.ndarray:
    """A stand-in outside front end: patch-normalised 32x16 thumbnails, flattened (float32)."""
    images = load_traverse(traverse, Preprocess(width=32, height=16), use_cache=False)
    return patch_normalise(images, 8).reshape(len(images), -1).astype(np.float32)


def check_whole_s(n_query: int, n_ref: int, who: str) -> None:
    """Refuse, in one line, a sequence search whose whole S (float64, its float32 difference and a
    float32 copy) does not fit the memory available (the class streams only with backend=none)."""
    from vprbench.core.memory import mem_available

    need, available = n_query * n_ref * 16, mem_available()
    if available is not None and need > available:
        raise UserError(
            f"method {who} with backend=seqslam needs the whole {n_query} x {n_ref} score matrix, about "
            f"{need / 2**30:.1f} GiB, but {available / 2**30:.1f} GiB are available; use backend=none "
            "(the top-K without S) or a shorter pair"
        )
