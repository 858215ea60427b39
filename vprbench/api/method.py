"""The method interface: a front end turns frames into features, a matcher turns features into S.

A method is a small class in ``methods/`` registered with ``@register_method``. The harness calls,
per repeat, ``extract(reference)``, ``fit(reference features)``, ``extract(query)`` (the *extract*
stage, training included) and ``match(...)`` (the *match* stage), and evaluates the
:class:`MatchResult`.
"""

from __future__ import annotations

import contextvars
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Iterator

import numpy as np

from vprbench.algorithms.ranking import TOP_K, top_k
from vprbench.algorithms.resize import Preprocess
from vprbench.core.config import config_name
from vprbench.core.errors import UserError
from vprbench.core.options import (
    Option,
    describe_options,
    describe_plugin,
    options_type,
    parse_options,
    settle_options,
)
from vprbench.core.timing import StageTimer
from vprbench.data.traverse import Traverse

#: above this many entries (n_query x n_ref) methods do not keep S by default (recall@5/10 then
#: come from the top ``TOP_K``)
KEEP_SCORES_LIMIT = 25_000_000

_RANK_WIDTH: contextvars.ContextVar[int] = contextvars.ContextVar("vprbench_rank_width", default=TOP_K)


def rank_width() -> int:
    """How many references per query a method ranks (its ``topk``): ``TOP_K``, or more inside
    :func:`ranking_width` (the harness widens it to the run's largest K, so that the top-K of
    retrievals.npz and recall@K are exact for methods that do not keep S)."""
    return _RANK_WIDTH.get()


@contextmanager
def ranking_width(k: int) -> Iterator[int]:
    """Inside the block methods rank at least ``k`` references per query (never fewer than TOP_K)."""
    token = _RANK_WIDTH.set(max(TOP_K, int(k)))
    try:
        yield _RANK_WIDTH.get()
    finally:
        _RANK_WIDTH.reset(token)


@dataclass
class MatchResult:
    """Per query: best reference (-1 = no match), confidence (-inf = no match, higher = surer),
    the :func:`rank_width` best references in order (-1 padded) with their scores (``topk_scores``,
    -inf padded; optional), and optionally S (n_query, n_ref).

    S is finite except in the rows of unmatched queries, which the harness sets to -inf
    (:meth:`mark_unmatched`) so that no outside tool reads them as matches.
    """

    best: np.ndarray
    confidence: np.ndarray
    topk: np.ndarray | None = None
    scores: np.ndarray | None = None
    #: True when ``topk`` is :func:`top_k` of ``scores`` as kept (the evaluator then reuses it)
    topk_of_scores: bool = False
    #: the score of each ``topk`` entry (as S would hold it), for results that do not keep S
    topk_scores: np.ndarray | None = None

    @classmethod
    def from_scores(
        cls,
        scores: np.ndarray,
        confidence: np.ndarray | None = None,
        valid: np.ndarray | None = None,
        keep_scores: bool = True,
        k: int | None = None,
    ) -> "MatchResult":
        """Best match = row argmax of S; confidence = row max unless given; ``valid`` masks queries."""
        scores = np.asarray(scores)
        n_query, n_ref = scores.shape
        best = scores.argmax(axis=1) if n_ref else np.full(n_query, -1)
        conf = (
            scores[np.arange(n_query), best].astype(np.float64)
            if confidence is None
            else np.asarray(confidence, dtype=np.float64).copy()
        )
        kept = scores.astype(np.float32, copy=False) if keep_scores else None
        ranked = scores if kept is None else kept
        topk = top_k(ranked, rank_width() if k is None else k)  # ranked as the kept S ranks
        topk_scores = None
        if kept is None:  # S is not kept: the top-k scores travel with the result
            topk_scores = np.take_along_axis(ranked, np.maximum(topk, 0), axis=1).astype(np.float32)
            topk_scores[topk < 0] = -np.inf
        if valid is not None:
            valid = np.asarray(valid, dtype=bool)
            best = np.where(valid, best, -1)
            conf[~valid] = -np.inf
            topk[~valid] = -1
            if topk_scores is not None:
                topk_scores[~valid] = -np.inf
        return cls(
            best=best.astype(np.int64),
            confidence=conf,
            topk=topk,
            scores=kept,
            topk_of_scores=kept is not None,
            topk_scores=topk_scores,
        )

    def validate(self, n_query: int, n_ref: int, who: str) -> None:
        """Raise if the result breaks the contract (shapes, ranges, finite scores)."""
        problems = []
        if self.best.shape != (n_query,):
            problems.append(f"best has shape {self.best.shape}, expected ({n_query},)")
        elif ((self.best < -1) | (self.best >= n_ref)).any():
            problems.append("best holds indices outside -1..n_ref-1")
        if self.confidence.shape != (n_query,):
            problems.append(f"confidence has shape {self.confidence.shape}, expected ({n_query},)")
        elif np.isnan(self.confidence).any() or np.isposinf(self.confidence).any():
            problems.append("confidence holds NaN or +inf")
        if self.scores is not None:
            if self.scores.shape != (n_query, n_ref):
                problems.append(f"S has shape {self.scores.shape}, expected ({n_query}, {n_ref})")
            elif not np.isfinite(self.scores[self.best >= 0]).all():
                problems.append("S holds non-finite values in the rows of matched queries")
            elif np.isnan(self.scores).any() or np.isposinf(self.scores).any():
                problems.append("S holds NaN or +inf")
        if self.topk is not None and (self.topk.ndim != 2 or self.topk.shape[0] != n_query):
            problems.append(f"topk has shape {self.topk.shape}, expected ({n_query}, k)")
        elif self.topk_scores is not None and (
            self.topk is None or self.topk_scores.shape != self.topk.shape
        ):
            problems.append("topk_scores does not have the shape of topk")
        if problems:
            raise RuntimeError(f"method {who} returned an invalid result: " + "; ".join(problems))

    def mark_unmatched(self) -> None:
        """Rows of unmatched queries: S = -inf and no top-k references (called by the harness)."""
        unmatched = self.best < 0
        if not unmatched.any():
            return
        if self.topk is not None:
            if not self.topk.flags.writeable:
                self.topk = self.topk.copy()
            self.topk[unmatched] = -1
        if self.topk_scores is not None:
            if not self.topk_scores.flags.writeable:
                self.topk_scores = self.topk_scores.copy()
            self.topk_scores[unmatched] = -np.inf
        if self.scores is not None:
            if not self.scores.flags.writeable:
                self.scores = self.scores.copy()
            self.scores[unmatched] = -np.inf


class Method:
    """Base class of every VPR method.

    Subclasses set ``name``, ``summary`` and ``options`` (name -> :class:`~vprbench.core.options.Option`:
    default, doc, range; every key settable with ``--set``) and implement :meth:`extract` and
    :meth:`match`. The values arrive checked, as the dict ``self.config`` and as the typed,
    frozen ``self.opts``. ``seed`` makes runs repeatable; ``timer`` (a :class:`StageTimer`,
    handed in by the harness) times named sub-stages. Lifecycle: ``__init__`` (options parsed
    once) -> :meth:`check_config` (cross-option checks only) -> :meth:`setup` (prepare state,
    untimed) -> per traverse :meth:`extract`, then :meth:`fit`, then :meth:`match`.
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    options: ClassVar[dict[str, Option]] = {}
    #: derived from ``options`` (a plugin may instead set only this plain dict)
    default_config: ClassVar[dict[str, Any]] = {}
    stages: ClassVar[tuple[str, ...]] = ("extract", "match")
    #: True for methods that filter over the sequence of queries (for robustness reports)
    sequential: ClassVar[bool] = False
    #: False for methods that use no randomness: their result does not depend on the seed
    seeded: ClassVar[bool] = True
    #: for a sequence method, the registered single-frame method it builds on (e.g. seqslam: sad)
    front_end: ClassVar[str | None] = None
    #: False for methods that need user files (descriptors, weights): not run by a bare `compare`
    in_default_compare: ClassVar[bool] = True
    #: True for methods that compute S in blocks and keep it only up to KEEP_SCORES_LIMIT entries
    streams_scores: ClassVar[bool] = False
    #: True for methods that implement :meth:`score_block` (any block of S alone, bit-identical to
    #: the dense S): the harness then streams S in blocks and keeps each query's top-K only
    streams: ClassVar[bool] = False
    #: the row of the README's method table (``vprbench list --markdown``): what the method is
    #: (default: ``summary``), how it is temporal (default: yes or no from ``sequential``), its size
    #: as the paper's Table I counts it, and where the row stands (then by name)
    about: ClassVar[str] = ""
    temporal: ClassVar[str] = ""
    size_note: ClassVar[str] = "–"
    list_order: ClassVar[int] = 1000

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        settle_options(cls)
        cls.Options = options_type(f"{cls.__name__}Options", cls.options)

    def __init__(self, seed: int = 0, timer: StageTimer | None = None, **config: Any) -> None:
        self.config = parse_options(f"method {self.name!r}", self.options, config)
        self.opts = self.Options(**self.config)
        self.seed = check_seed(seed)
        self.timer = timer if timer is not None else StageTimer()
        self.check_config()

    # ---- to override --------------------------------------------------------------------------

    def check_config(self) -> None:
        """Raise :class:`UserError` for invalid combinations of options; set no state here."""

    def setup(self) -> None:
        """Prepare state before the first traverse (untimed; called once per instance)."""

    def preprocess(self) -> Preprocess | None:
        """How frames are decoded for this method; None if it reads no images."""
        return Preprocess()

    def extract(self, images: np.ndarray | None, traverse: Traverse, role: str) -> Any:
        """Features of one traverse (``role`` is 'reference' or 'query')."""
        raise NotImplementedError

    def fit(self, reference_features: Any) -> None:
        """Train on the reference features (timed as part of extraction). Default: nothing."""

    def match(self, reference_features: Any, query_features: Any) -> MatchResult:
        """Match every query against the reference."""
        raise NotImplementedError

    def score_block(
        self, reference_features: Any, query_features: Any, rows: slice, cols: slice
    ) -> np.ndarray:
        """S[rows, cols] (queries ``rows`` x references ``cols``) computed alone, float32 and
        bit-identical to the same entries of the dense S of :meth:`match` (methods with
        ``streams = True``). Called after :meth:`fit`, possibly for blocks in any order."""
        raise NotImplementedError(f"method {self.name!r} does not compute S in blocks")

    def topk_block(
        self, reference_features: Any, query_features: Any, rows: slice, k: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Optional, for methods with ``streams = True``: the exact top-``k`` of queries ``rows``
        over every reference, (indices int64, scores float32), each (len(rows), k), best first,
        -1/-inf padded. :func:`vprbench.api.streaming.match_streamed` prefers it to
        :meth:`score_block` (e.g. a nearest-neighbour search that never forms S)."""
        raise NotImplementedError(f"method {self.name!r} does not rank query blocks itself")

    def finish_streamed(
        self, reference_features: Any, query_features: Any, indices: np.ndarray, scores: np.ndarray
    ) -> MatchResult:
        """The result from the exact top-K of S (``indices``/``scores``, (n_query, K), best first,
        -1/-inf padded): best = the top-1, confidence = its score. A method whose confidence is not
        the top-1 score overrides this."""
        best = indices[:, 0].astype(np.int64) if indices.shape[1] else np.full(len(indices), -1, np.int64)
        confidence = scores[:, 0].astype(np.float64) if scores.shape[1] else np.full(len(indices), -np.inf)
        return MatchResult(best, confidence, topk=indices, topk_scores=scores, scores=None)

    def feature_count(self, features: Any) -> int:
        """How many frames ``features`` (of :meth:`extract`) describe: ``len`` by default."""
        return len(features)

    def descriptors(
        self, reference_features: Any, query_features: Any
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """One descriptor row per frame, (reference, query), for methods that have them (FlyNet's
        FNA codes, CNN features, external descriptors): written to ``descriptors/`` for other
        tools. Called once after the last :meth:`match` with the features it got. Default: none."""
        return None

    def model_size(self, n_ref: int) -> dict[str, int]:
        """Trainable parameters, layers and neurons as in the FlyNet paper's Table I (0 = none)."""
        return {"params": 0, "layers": 0, "neurons": 0}

    def record(self) -> dict[str, Any]:
        """Facts about the run's inputs for ``config.json`` (e.g. a weights file and its SHA-256)."""
        return {}

    def min_length(self) -> int:
        """The shortest traverse the method can work on."""
        return 1

    def max_unmatched(self, n_query: int) -> int:
        """How many queries the method may leave unmatched by design (e.g. sequence ends)."""
        return 0

    @classmethod
    def conformance_config(cls, workdir: Path, pair: Any) -> dict[str, Any]:
        """Options for the shared conformance test on the small ``pair`` (a DatasetPair): e.g. files
        the method needs, written under ``workdir``, or fewer epochs. Default: none."""
        return {}

    # ---- shared -------------------------------------------------------------------------------

    @property
    def label(self) -> str:
        """``name[key=value,...]`` over options that differ from the defaults: the report key."""
        return config_name(self.name, self.config, self.default_config)

    def check_pair_lengths(self, n_ref: int, n_query: int) -> None:
        need = self.min_length()
        for role, n in (("reference", n_ref), ("query", n_query)):
            if n < need:
                raise UserError(
                    f"method {self.label} needs traverses of at least {need} frames, but the {role} "
                    f"has {n}; use a longer traverse or a shorter sequence length"
                )

    @classmethod
    def stream_mode(cls) -> str:
        """``vprbench info``'s "streams": how the method's S is held past KEEP_SCORES_LIMIT."""
        if cls.streams:
            return "yes (S in blocks, each query's top-K kept)"
        if cls.streams_scores:
            return "yes (its own match works in query blocks)"
        return "no (S is held whole)"

    @classmethod
    def describe(cls) -> dict[str, Any]:
        """What ``vprbench info`` shows."""
        return describe_plugin(
            cls,
            **describe_options(cls),
            stages=list(cls.stages),
            seeded=cls.seeded,
            sequential=cls.sequential,
            front_end=cls.front_end,
            streams=cls.stream_mode(),
        )


def check_seed(seed: Any, what: str = "seed", example: str = "0") -> int:
    """A seed as an int in [0, 2**32); anything else is a :class:`UserError` naming ``what`` (the
    option or key the seed came from) with an ``example`` of a good one. The one seed check of the
    API, the command line (``--seed``) and sweep specs (``seeds``)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2**32:
        raise UserError(
            f"{what} must be an integer in [0, 2**32) (0 to {2**32 - 1}), got {seed!r}; give e.g. {example}"
        )
    return int(seed)
