"""Streaming evaluation: S computed in blocks (queries x references), each query's top-K kept.

A method with ``streams = True`` gives any block of S alone (:meth:`Method.score_block`);
:func:`match_streamed` scores one block of queries against the references block by block, merges
each block's top-K exactly into the queries' running top-K (:mod:`vprbench.algorithms.topk_stream`,
the spec's tie rule: score first, ties to the lower reference index) and hands the top-K to
:meth:`Method.finish_streamed`. Memory is O(n_query x K + one block) instead of n_query x n_ref.

A method that ranks a whole query block itself (:meth:`Method.topk_block`: the descriptor methods,
backed by :mod:`vprbench.algorithms.knn`) is asked for that instead of blocks of S.

Query blocks are independent: ``map_blocks(fn, query_slices)`` runs ``fn`` over them (serially here
by default; an executor may run them elsewhere and return them in any order). ``fn`` is a
:func:`functools.partial` of a module-level function, so it pickles.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vprbench.algorithms.topk_stream import TopKAccumulator, block_slices
from vprbench.api.method import KEEP_SCORES_LIMIT, TOP_K, MatchResult, Method, top_k
from vprbench.core.errors import UserError

#: bytes one block of S may take (the float32 block and the method's working copies of it)
STREAM_BLOCK_BYTES = 256 * 2**20
#: working bytes per entry of a block: the float32 block, one float32 temporary, the ranking's reads
BLOCK_ENTRY_BYTES = 12
#: references per block at most (a query block then spans few reference blocks)
MAX_BLOCK_REF = 65_536
#: a Python process with numpy, torch and OpenCV loaded, before any data
BASE_BYTES = 400 * 2**20

BlockResult = tuple[slice, np.ndarray, np.ndarray]
MapBlocks = Callable[[Callable[[slice], BlockResult], Sequence[slice]], Iterable[BlockResult]]


def block_shape(n_query: int, n_ref: int, budget: int | None = None) -> tuple[int, int]:
    """(queries, references) per block so that one block's working memory stays within ``budget``
    (default :data:`STREAM_BLOCK_BYTES`), at most :data:`MAX_BLOCK_REF` references wide."""
    budget = STREAM_BLOCK_BYTES if budget is None else budget
    block_ref = max(1, min(n_ref, MAX_BLOCK_REF))
    block_query = max(1, min(n_query, budget // (block_ref * BLOCK_ENTRY_BYTES)))
    return block_query, block_ref


def serial_map(fn: Callable[[slice], BlockResult], slices: Sequence[slice]) -> Iterable[BlockResult]:
    """The default executor: every query block in this process, in order."""
    return (fn(qs) for qs in slices)


def ticking_map(tick: Callable[[int], None]) -> MapBlocks:
    """:func:`serial_map` that calls ``tick(1)`` after every query block (a progress bar)."""

    def run(fn: Callable[[slice], BlockResult], slices: Sequence[slice]) -> Iterable[BlockResult]:
        for qs in slices:
            out = fn(qs)
            tick(1)
            yield out

    return run


def query_block_count(
    method: Method, reference_features: Any, query_features: Any, block_query: int | None = None
) -> int:
    """How many query blocks :func:`match_streamed` makes (``block_query`` queries each, default
    :func:`block_shape`'s)."""
    n_query = method.feature_count(query_features)
    if block_query is None:
        block_query, _ = block_shape(n_query, method.feature_count(reference_features))
    return -(-n_query // max(1, int(block_query)))


def query_block_topk(
    method: Method,
    reference_features: Any,
    query_features: Any,
    n_ref: int,
    k: int,
    block_ref: int,
    rows: slice,
) -> BlockResult:
    """The exact top-``k`` of queries ``rows`` over every reference, S scored ``block_ref``
    references at a time: (rows, indices, scores), each (len(rows), k)."""
    n_rows = rows.stop - rows.start
    if has_topk_block(method):  # the method ranks a query block over every reference itself
        idx, sc = method.topk_block(reference_features, query_features, rows, k)
        if getattr(idx, "shape", None) != (n_rows, k) or getattr(sc, "shape", None) != (n_rows, k):
            raise RuntimeError(
                f"method {method.label} returned an invalid top-K block: expected ({n_rows}, {k}) indices "
                f"and scores, got {getattr(idx, 'shape', None)} and {getattr(sc, 'shape', None)}"
            )
        return rows, np.asarray(idx, dtype=np.int64), np.asarray(sc, dtype=np.float32)
    acc = TopKAccumulator(n_rows, k, rank=top_k)
    for cols in block_slices(n_ref, block_ref):
        block = method.score_block(reference_features, query_features, rows, cols)
        want = (n_rows, cols.stop - cols.start)
        if not isinstance(block, np.ndarray) or block.shape != want or block.dtype != np.float32:
            got = f"{getattr(block, 'shape', None)} {getattr(block, 'dtype', type(block).__name__)}"
            raise RuntimeError(
                f"method {method.label} returned an invalid block of S: expected float32 {want}, got {got}"
            )
        acc.add(0, cols.start, block)
    return rows, acc.indices, acc.scores


def has_topk_block(method: Method | type[Method]) -> bool:
    """Whether ``method`` (or its class) overrides :meth:`Method.topk_block` (its own exact top-K
    of a query block)."""
    cls = method if isinstance(method, type) else type(method)
    return cls.topk_block is not Method.topk_block


def check_can_split(cls: type[Method]) -> None:
    """One line when ``cls`` can neither score blocks of S nor rank a query block itself."""
    if not (cls.streams or has_topk_block(cls)):
        raise UserError(
            f"method {cls.name} cannot split its queries into blocks (vprbench info {cls.name}: "
            "streams: no): drop --blocks/--workers/--scheduler, or use a method that streams (e.g. sad)"
        )


def match_streamed(
    method: Method,
    reference_features: Any,
    query_features: Any,
    k: int = TOP_K,
    block_query: int | None = None,
    block_ref: int | None = None,
    map_blocks: MapBlocks | None = None,
) -> MatchResult:
    """The method's result from S streamed in blocks: the exact top-``k`` of every query, then
    :meth:`Method.finish_streamed`. Block sizes default to :func:`block_shape`'s;
    ``map_blocks(fn, query_slices)`` is the executor (default :func:`serial_map`)."""
    if not (method.streams or has_topk_block(method)):
        raise UserError(f"method {method.label} does not stream its scores (vprbench info {method.name})")
    n_ref = method.feature_count(reference_features)
    n_query = method.feature_count(query_features)
    auto_q, auto_r = block_shape(n_query, n_ref)
    block_query = auto_q if block_query is None else max(1, int(block_query))
    block_ref = auto_r if block_ref is None else max(1, int(block_ref))
    fn = functools.partial(
        query_block_topk, method, reference_features, query_features, n_ref, int(k), block_ref
    )
    indices = np.full((n_query, k), -1, dtype=np.int64)
    scores = np.full((n_query, k), -np.inf, dtype=np.float32)
    done = np.zeros(n_query, dtype=bool)
    for rows, idx, sc in (map_blocks or serial_map)(fn, list(block_slices(n_query, block_query))):
        indices[rows], scores[rows] = idx, sc
        done[rows] = True
    if not done.all():
        raise RuntimeError(f"streaming {method.label}: {int((~done).sum())} queries came back from no block")
    return method.finish_streamed(reference_features, query_features, indices, scores)


def best_outside(
    method: Method,
    reference_features: Any,
    query_features: Any,
    indices: np.ndarray,
    scores: np.ndarray,
    before: int,
    after: int,
) -> np.ndarray:
    """Per query, the highest score of S outside ``best - before .. best + after`` (best =
    ``indices[:, 0]``), -inf where no reference lies outside: what a ratio test needs, exact. It is
    the first top-K entry outside the window where there is one (every higher score is listed
    before it); queries whose whole top-K lies inside are scored again, block by block."""
    n_query, k = indices.shape
    centre = indices[:, 0]
    outside = (indices >= 0) & ((indices < centre[:, None] - before) | (indices > centre[:, None] + after))
    found = outside.any(axis=1)
    out = np.full(n_query, -np.inf, dtype=np.float64)
    first = outside.argmax(axis=1)
    out[found] = scores[found, first[found]]
    # a list shorter than K holds every reference: nothing lies outside
    again = ~found & (indices[:, -1] >= 0) & (centre >= 0)
    if not again.any():
        return out
    n_ref = method.feature_count(reference_features)
    block_query, block_ref = block_shape(n_query, n_ref)
    for rows in block_slices(n_query, block_query):
        need = np.flatnonzero(again[rows])
        if not need.size:
            continue
        lo = centre[rows][need] - before
        hi = centre[rows][need] + after
        for cols in block_slices(n_ref, block_ref):
            block = method.score_block(reference_features, query_features, rows, cols)[need]
            ref = np.arange(cols.start, cols.stop)[None, :]
            block = np.where((ref >= lo[:, None]) & (ref <= hi[:, None]), -np.inf, block)
            out[rows.start + need] = np.maximum(out[rows.start + need], block.max(axis=1))
    return out


# ---- when to stream, and the memory it takes ----------------------------------------------------


def can_stream(cls: type[Method]) -> bool:
    """True for a method whose S never needs to be held whole (blocks, or its own blocked match)."""
    return bool(cls.streams or cls.streams_scores)


def use_streaming(cls: type[Method], n_query: int, n_ref: int, asked: bool | None = None) -> bool:
    """Whether a run scores S in blocks (:func:`match_streamed`): when ``asked`` (``--stream``), or
    by default when S would exceed KEEP_SCORES_LIMIT entries (it is then not kept anyway).
    ``--stream`` with a method that cannot is a :class:`UserError`. By default a method that
    bounds its own match's memory (``streams_scores``: seqslam, prior) keeps its own match; only
    ``--stream`` routes one that also has :meth:`Method.score_block` (prior) through the blocks."""
    if asked and not can_stream(cls):
        raise UserError(
            f"--stream: method {cls.name} does not stream its scores (vprbench info {cls.name}: "
            "streams: no); drop --stream or use a method that streams (e.g. sad, seqslam)"
        )
    if not cls.streams:
        return False
    if asked is not None:
        return bool(asked)
    return not cls.streams_scores and n_query * n_ref > KEEP_SCORES_LIMIT


@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes a run needs, and how S is held (``"dense"``, ``"streamed"`` or ``"own blocks"``)."""

    bytes: int
    scores: str

    def describe(self) -> str:
        held = {
            "dense": "S held whole",
            "streamed": "S streamed in blocks, top-K kept",
            "own blocks": "S in the method's own query blocks",
        }[self.scores]
        return f"{self.bytes / 2**30:.1f} GiB of memory ({held})"


def estimate_memory(
    cls: type[Method], n_query: int, n_ref: int, frame_bytes: int, stream: bool | None = None
) -> MemoryEstimate:
    """The one memory estimate of a run of ``cls`` (run, compare and sweep use it): the process,
    the decoded frames and their float copies, the top-K lists, and S: whole (float32 + a float64
    working copy) for dense methods, one block for streamed ones, at most KEEP_SCORES_LIMIT
    entries for methods that block their own match."""
    frames = (n_ref + n_query) * frame_bytes * 5
    topk = n_query * TOP_K * 24
    entries = n_query * n_ref
    if use_streaming(cls, n_query, n_ref, stream):
        bq, br = block_shape(n_query, n_ref)
        return MemoryEstimate(BASE_BYTES + frames + topk * 2 + bq * br * BLOCK_ENTRY_BYTES, "streamed")
    if cls.streams_scores:
        return MemoryEstimate(BASE_BYTES + frames + topk + min(entries, KEEP_SCORES_LIMIT) * 12, "own blocks")
    return MemoryEstimate(BASE_BYTES + frames + topk + entries * 12, "dense")
