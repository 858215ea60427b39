"""SeqSLAM's temporal back end (Milford & Wyeth, ICRA 2012; OpenSeqSLAM by Suenderhauf, 2013).

:func:`seqslam_match` takes any difference matrix ``D`` (n_query, n_ref), LOWER = more similar
(front ends with similarities pass ``-S`` or ``1 - S``), and runs OpenSeqSLAM's two steps. The
defaults (:data:`SEQSLAM_DEFAULTS`, in :mod:`.seqtraj` with the velocity grids) are OpenSeqSLAM's
at every ds.

1. **Local contrast enhancement** (``R``): for reference ``i`` and query ``j``,
   ``E[j, i] = (D[j, i] - mean_W D[j, .]) / std_W D[j, .]``, mean and sample std over the window
   ``W`` of reference rows around ``i`` (truncated at the ends). ``enhance_window="inclusive"``
   (default) takes ``i - R//2 .. i + R//2``, 11 rows for R = 10; ``"half-open"`` takes
   ``i - R//2 .. i - R//2 + R - 1``. A window with no spread (variance below 1e-12 of the query's
   overall variance) gives 0. ``R = 0`` switches it off. Then ``E -= min(E)`` over the whole
   matrix; every finite trajectory has ds + 1 terms, so this is applied at the end as a constant,
   which lets the matrix stream.
2. **Sequence search** (``ds``, ``vmin``, ``vmax``, ``vgrid``): with ``even_ds`` (default) an odd
   ds is rounded up to even, as OpenSeqSLAM does. A trajectory of velocity ``v`` covers ds + 1
   query frames; ``score(q, c) = min_v sum_k E[q + dq_k, c + dr_k(v)]``, +inf where it leaves the
   reference traverse. ``search="centred"`` (default) uses queries ``q - ds//2 .. q - ds//2 + ds``
   and ``dr_k = floor(k v) - ds//2``: the match is OpenSeqSLAM's "start + ds/2". ``"backward"``
   (causal, as the paper describes) uses queries ``q - ds .. q`` and ``dr_k = -floor((ds - k) v)``.
   Identical trajectories are searched once. For odd ds (``even_ds=false``) the centred sequence
   has ds//2 frames before the query and ds//2 + 1 after it. Queries without a full sequence
   (ds//2 at the start and ds - ds//2 at the end, or the first ds when backward) are unmatched:
   best -1, confidence -inf, topk -1 (metric spec v1 counts them as wrong).

Best match and confidence: ``best = argmin_c score(q, c)`` (first on ties); ``second`` = the lowest
score outside the ratio window around it: ``ratio_window="inclusive"`` (default) excludes
``|c' - best| <= Rwindow//2``, ``"half-open"`` excludes ``best - Rwindow//2 <= c' < best -
Rwindow//2 + Rwindow``. The ratio ``rho = score_best / second`` is OpenSeqSLAM's (lower = more
distinctive); the confidence is ``1 - rho``, so its PR curve is OpenSeqSLAM's. ``second = inf``
gives rho = 0; ``score_best = second = 0`` gives rho = 1. ``S[q, c] = -score(q, c)``; entries with
no finite trajectory and the unmatched rows hold ``min(finite S) - 1``; topk are the ten lowest
sequence scores. Scaling D changes neither matches nor confidences.

Which settings reproduce which implementation (other options at their defaults):

================== ========================================= ==========================================
implementation     settings                                  checked
================== ========================================= ==========================================
OpenSeqSLAM        the defaults: ``even_ds=true              golden tests against its own output
(2013 MATLAB)      vgrid=moves rounding=floor                (Octave) at ds 10, 11 (run as 12), 20 on
                   search=centred enhance_window=inclusive   three real pairs: every ref_index, ratio
                   ratio_window=inclusive``                  to 1e-5 (test_openseqslam_golden.py)
pySeqSLAM          ``vgrid=whole-moves``                     not run here; grid and window unit
(tmadl, 56dee08)   ``ratio_window=half-open``                tested; same matches as OpenSeqSLAM at
                   (its uint8 wrap-around in D is a bug,     ds 10 and 20 (the fixtures' README)
                   not copied)
OpenSeqSLAM2 (qcr) approximated only: ``rounding=round       no: it searches ds frames, not ds + 1,
                   vgrid=vstep``                             snaps velocities, uses localcontrast
paper (ICRA 2012)  ``search=backward`` (causal; add          unit tests against a plain loop
                   ``even_ds=false`` to keep an odd ds)
================== ========================================= ==========================================

Memory: query rows are processed in blocks (with ds rows of overlap carried over), so the
peak grows with n_ref x block; ``D`` may be a :class:`DifferenceRows` that computes its rows on
demand, and the full S is kept only with ``keep_scores``. ``block`` (queries per block) and
``threads`` (0 = automatic) change neither results nor their bits. Arithmetic is in ``precision``
(float32, OpenSeqSLAM's MATLAB single; or float64); window statistics are taken in float64.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from vprbench.algorithms.ratio import second_outside, window
from vprbench.algorithms.seqtraj import (  # noqa: F401
    CHOICES,
    SEQSLAM_DEFAULTS,
    effective_ds,
    seqslam_min_length,
    seqslam_option_specs,
    seqslam_options,
    seqslam_unmatched,
    trajectories,
    velocities,
)
from vprbench.api.method import MatchResult, rank_width
from vprbench.core.errors import UserError

try:  # the compiled enhancement (setup.py builds it; absent, the NumPy code runs)
    from vprbench.algorithms import _enhance as _enhance_kernel
except ImportError:  # pragma: no cover - depends on the build
    _enhance_kernel = None

#: working memory aimed at per block when ``block=0`` (bytes)
BLOCK_BUDGET = 192 * 2**20


@dataclass
class DifferenceRows:
    """A difference matrix computed on demand: ``rows(start, stop)`` gives rows start..stop-1."""

    shape: tuple[int, int]
    rows: Callable[[int, int], np.ndarray]

    def __getitem__(self, index: slice) -> np.ndarray:
        start, stop, _ = index.indices(self.shape[0])
        return np.asarray(self.rows(start, stop))


def seqslam_match(
    difference: np.ndarray | DifferenceRows, *, timer: Any = None, keep_scores: bool = True, **options: Any
) -> MatchResult:
    """SeqSLAM on ``difference`` (n_query, n_ref, lower = more similar); see the module doc."""
    opts = seqslam_options(**options)
    n_query, n_ref = (int(x) for x in difference.shape)
    need = seqslam_min_length(**opts)
    for role, n in (("query", n_query), ("reference", n_ref)):
        if n < need:
            raise UserError(
                f"seqslam: the {role} traverse has {n} frames, fewer than the {need} a sequence of "
                f"ds={opts['ds']} needs; use a longer traverse or a smaller ds (--set ds=...)"
            )
    dq, dr = trajectories(**opts)
    before, after = -int(dq.min()), int(dq.max())
    pad_lo, pad_hi = max(0, -int(dr.min())), max(0, int(dr.max()))
    dtype = np.dtype(opts["precision"])
    width = pad_lo + n_ref + pad_hi
    first, last = before, n_query - 1 - after  # matched queries: first..last
    block = opts["block"] or max(8, BLOCK_BUDGET // (width * dtype.itemsize * (len(dr) + 8)))
    block = min(block, last - first + 1)
    threads = opts["threads"] or min(os.cpu_count() or 1, 8)
    lazy = not isinstance(difference, np.ndarray)
    stage = timer if timer is not None else (lambda name: nullcontext())

    best = np.full(n_query, -1, dtype=np.int64)
    best_raw = np.full(n_query, np.inf)
    second_raw = np.full(n_query, np.inf)
    topk = np.full((n_query, rank_width()), -1, dtype=np.int64)
    topk_raw = np.full(topk.shape, np.inf, dtype=np.float32)  # -S of each topk entry, before the shift
    scores = np.zeros((n_query, n_ref), dtype=np.float32) if keep_scores else None
    gmin = np.inf
    trie = _trie(dr)
    # two enhanced-row buffers used in turn (their inf padding is written once) and one for scores
    bufs = [np.full((block + before + after, width), np.inf, dtype=dtype) for _ in range(2)]
    raw_buf = np.empty((block, n_ref), dtype=dtype)
    cur, cur_lo, cur_hi = bufs[1], 0, 0  # rows cur_lo..cur_hi-1 of the enhanced matrix

    with ThreadPoolExecutor(threads) as pool:
        for i, qa in enumerate(range(first, last + 1, block)):
            qb = min(qa + block, last + 1)
            lo, hi = qa - before, qb + after  # enhanced rows needed: lo..hi-1
            nxt = bufs[i % 2]
            keep = max(0, cur_hi - lo)
            nxt[:keep] = cur[lo - cur_lo : cur_hi - cur_lo]
            if lo + keep < hi:
                if lazy:
                    with stage("difference"):
                        rows = difference[lo + keep : hi]
                else:
                    rows = difference[lo + keep : hi]
                with stage("enhance"):
                    target = nxt[keep : hi - lo, pad_lo : pad_lo + n_ref]
                    _parallel(
                        pool,
                        threads,
                        len(rows),
                        lambda a, b, rows=rows, target=target: enhance(
                            rows[a:b], opts["R"], opts["enhance_window"], out=target[a:b]
                        ),
                    )
                    gmin = min(gmin, float(target.min()))
            cur, cur_lo, cur_hi = nxt, lo, hi
            with stage("search"):
                raw = raw_buf[: qb - qa]
                _search(cur, trie, dq + before, raw, pad_lo, pool, threads, dr)
                _select(raw, qa, opts, best, best_raw, second_raw, topk, topk_raw)
                if scores is not None:
                    np.negative(raw, out=scores[qa:qb])

    with stage("search"):
        return _finish(best, best_raw, second_raw, topk, topk_raw, scores, gmin, len(dq), first, last)


def _parallel(pool: ThreadPoolExecutor, threads: int, n: int, work: Callable[[int, int], Any]) -> None:
    """``work(a, b)`` over contiguous parts of range(n), one per thread (numpy releases the GIL)."""
    if threads <= 1 or n < 2 * threads:
        work(0, n)
        return
    edges = np.linspace(0, n, threads + 1).astype(int)
    list(pool.map(work, edges[:-1], edges[1:]))


def enhance(rows: np.ndarray, R: int, window: str = "inclusive", out: np.ndarray | None = None) -> np.ndarray:
    """Local contrast enhancement of difference rows (queries x references) along references.

    float32 rows into float32 ``out`` go through the compiled one-pass kernel
    (``_enhance.c``, the same float64 operations in the same order: bit-identical) when it is
    built; anything else through the NumPy code below."""
    rows = np.asarray(rows)
    out = np.empty(rows.shape, dtype=np.float32) if out is None else out
    n = rows.shape[1]
    a = R // 2
    b = a if window == "inclusive" else R - a - 1
    if R != 0 and _enhance_kernel is not None and rows.dtype == out.dtype == np.float32 and n > 0:
        if rows.strides[1] != 4:
            rows = np.ascontiguousarray(rows)
        if out.strides[1] == 4:
            if not _enhance_kernel.enhance_f32(rows, out, a, b):
                raise UserError("seqslam: the difference matrix holds NaN or inf; pass finite values")
            return out
    if not np.isfinite(rows).all():
        raise UserError("seqslam: the difference matrix holds NaN or inf; pass finite values")
    if R == 0:
        out[...] = rows
        return out
    w = a + b + 1
    idx = np.arange(n)
    count = (np.minimum(idx + b + 1, n) - np.maximum(idx - a, 0)).astype(np.float64)
    inv_count, inv_dof = 1.0 / count, 1.0 / np.maximum(count - 1, 1)
    chunk = max(1, 2**20 // (8 * (n + w)))  # about 1 MB per float64 array: stays in cache
    for s in range(0, rows.shape[0], chunk):
        x = rows[s : s + chunk].astype(np.float64)
        x -= x[:, :1]  # a constant row becomes exactly 0
        # c[:, t] = sum of x[:, :clip(t - a, 0, n)], so window sums are c[:, i + w] - c[:, i]
        c1 = np.zeros((len(x), n + w))
        np.cumsum(x, axis=1, out=c1[:, a + 1 : a + 1 + n])
        c1[:, a + 1 + n :] = c1[:, a + n : a + n + 1]
        c2 = np.zeros_like(c1)
        np.cumsum(x * x, axis=1, out=c2[:, a + 1 : a + 1 + n])
        c2[:, a + 1 + n :] = c2[:, a + n : a + n + 1]
        s1 = c1[:, w : w + n] - c1[:, :n]
        mean = s1 * inv_count
        var = c2[:, w : w + n] - c2[:, :n]
        var -= s1 * mean
        var *= inv_dof
        # windows without spread (relative to the whole row) give 0, as if std were infinite
        spread = c2[:, -1:] / n - (c1[:, -1:] / n) ** 2
        var = np.where(var > 1e-12 * spread, var, np.inf)
        x -= mean
        x /= np.sqrt(var)
        out[s : s + chunk] = x
    return out


def _trie(dr: np.ndarray, k: int = 0) -> list:
    """Reference-offset sequences as a prefix tree: [(offset, children), ...] at level k."""
    if k == dr.shape[1]:
        return []
    return [(int(off), _trie(dr[dr[:, k] == off], k + 1)) for off in np.unique(dr[:, k])]


def _search(
    buf: np.ndarray,
    trie: list,
    rows: np.ndarray,
    out: np.ndarray,
    pad_lo: int,
    pool: ThreadPoolExecutor,
    threads: int,
    dr: np.ndarray | None = None,
) -> None:
    """``out`` = min over trajectories of the sums along them.

    float32 goes through the compiled kernel (``_enhance.search_f32``: each trajectory's terms
    added in order in registers, the query rows split over threads); otherwise NumPy adds shared
    prefixes once, in tiles of about 256 KB per array so that every pass stays in cache. Both add
    the terms of a trajectory in the same order, so the sums are the same."""
    n_out, n_ref = out.shape
    if _enhance_kernel is not None and dr is not None and buf.dtype == out.dtype == np.float32:
        dr64 = np.ascontiguousarray(dr, dtype=np.int64)
        rows64 = np.asarray(rows, dtype=np.int64)

        def rows_part(r0: int, r1: int) -> None:
            _enhance_kernel.search_f32(buf, rows64 + r0, dr64, out[r0:r1], pad_lo)

        _parallel(pool, threads, n_out, rows_part)
        return
    out[...] = np.inf
    tile_rows = min(n_out, 32)
    tile_cols = max(256, (2**18 // out.itemsize) // tile_rows)

    def band(t0: int, t1: int) -> None:
        for r0 in range(t0 * tile_rows, min(t1 * tile_rows, n_out), tile_rows):
            r1 = min(r0 + tile_rows, n_out)
            for c0 in range(0, n_ref, tile_cols):
                c1 = min(c0 + tile_cols, n_ref)
                _walk(trie, 0, None, buf, rows + r0, r1 - r0, c0 + pad_lo, c1 - c0, out[r0:r1, c0:c1])

    _parallel(pool, threads, -(-n_out // tile_rows), band)


def _walk(
    nodes: list,
    k: int,
    acc: np.ndarray | None,
    buf: np.ndarray,
    rows: np.ndarray,
    n_rows: int,
    col0: int,
    n_cols: int,
    best: np.ndarray,
) -> None:
    """Depth-first over the prefix tree (a plain function: a recursive closure would form a
    reference cycle that keeps each block's arrays alive until the garbage collector runs)."""
    for i, (off, children) in enumerate(nodes):
        piece = buf[rows[k] : rows[k] + n_rows, col0 + off : col0 + off + n_cols]
        if acc is None:
            nxt = piece.copy()
        elif i == len(nodes) - 1:
            nxt = np.add(acc, piece, out=acc)  # the last child may reuse the parent's buffer
        else:
            nxt = acc + piece
        if children:
            _walk(children, k + 1, nxt, buf, rows, n_rows, col0, n_cols, best)
        else:
            np.minimum(best, nxt, out=best)


def _select(
    raw: np.ndarray,
    qa: int,
    opts: dict,
    best: np.ndarray,
    best_raw: np.ndarray,
    second_raw: np.ndarray,
    topk: np.ndarray,
    topk_raw: np.ndarray,
) -> None:
    """Best, second-best outside the ratio window, and top-k of one block of sequence scores."""
    n, n_ref = raw.shape
    rows = np.arange(n)
    arg = raw.argmin(axis=1)
    val = raw[rows, arg].astype(np.float64)
    before, after = window(opts["Rwindow"], opts["ratio_window"])
    sec = second_outside(raw, arg, before, after, largest=False)
    found = np.isfinite(val)
    q = slice(qa, qa + n)
    best[q] = np.where(found, arg, -1)
    best_raw[q] = val
    second_raw[q] = sec
    k = min(topk.shape[1], n_ref)
    idx = _smallest(raw, k)
    values = np.take_along_axis(raw, idx, axis=1)
    idx[~np.isfinite(values)] = -1
    topk[q, :k] = idx
    topk[q][~found] = -1
    topk_raw[q, :k] = values


def _smallest(raw: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k smallest entries per row, ordered by (value, index).

    Rows are cut into chunks of about sqrt(n_ref); the k chunks with the lowest minima (plus the
    ragged tail) hold k smallest entries, so only those are partitioned."""
    n, m = raw.shape
    size = max(k, int(math.isqrt(m)))
    n_chunks = m // size
    if n_chunks <= k + 1:
        cand = np.argpartition(raw, k - 1, axis=1)[:, :k] if k < m else np.tile(np.arange(m), (n, 1))
    else:
        mins = raw[:, : n_chunks * size].reshape(n, n_chunks, size).min(axis=2)
        chunks = np.argpartition(mins, k - 1, axis=1)[:, :k]
        cand = (chunks[:, :, None] * size + np.arange(size)).reshape(n, -1)
        tail = np.arange(n_chunks * size, m)
        cand = np.concatenate([cand, np.broadcast_to(tail, (n, tail.size))], axis=1)
        pick = np.argpartition(np.take_along_axis(raw, cand, axis=1), k - 1, axis=1)[:, :k]
        cand = np.take_along_axis(cand, pick, axis=1)
    vals = np.take_along_axis(raw, cand, axis=1)
    order = np.lexsort((cand, vals), axis=1)
    return np.take_along_axis(cand, order, axis=1)


def _finish(best, best_raw, second_raw, topk, topk_raw, scores, gmin, n_terms, first, last) -> MatchResult:
    """Apply the global shift ``-min(E)`` and turn the ratio into a confidence."""
    shift = n_terms * gmin
    matched = best >= 0
    b = np.maximum(best_raw - shift, 0.0)
    s = second_raw - shift
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(np.isinf(s), 0.0, np.where(s > 0, b / s, 1.0))
    confidence = np.where(matched, 1.0 - np.clip(rho, 0.0, 1.0), -np.inf)
    topk[~matched] = -1
    topk_scores = np.negative(topk_raw)
    topk_scores += np.float32(shift)  # the same float32 arithmetic as S below
    topk_scores[topk < 0] = -np.inf
    if scores is not None:
        scores += np.float32(shift)  # S = -(raw - shift)
        finite = np.isfinite(scores)
        finite[:first] = False
        finite[last + 1 :] = False
        low = float(np.min(scores, where=finite, initial=np.inf))
        floor = low - 1.0 if np.isfinite(low) else -1.0
        np.copyto(scores, np.float32(floor), where=~finite)
    return MatchResult(best=best, confidence=confidence, topk=topk, scores=scores, topk_scores=topk_scores)
