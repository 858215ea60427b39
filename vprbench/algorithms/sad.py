"""Fast, exact distance kernels shared by methods (SAD between patch-normalised images).

:func:`sad_matrix` returns the mean absolute difference per pixel. For uint8 images (what
patch normalisation produces, as OpenSeqSLAM stores them: 127 + round(z)) the sums are exact
integers from a compiled kernel (``vprbench/algorithms/_sad_simd.c``, built by ``pip install``):
AVX2 ``vpsadbw`` over four query rows against two reference rows in registers, references in
blocks of a quarter of the L2 cache (the next one prefetched), query rows split over Python threads
(the kernel releases the GIL; a block of few query rows splits its references instead, so every
core works), and on AVX-512BW (64 bytes a step, four query rows against four reference rows) where
the CPU has it, chosen at run time (``VPRBENCH_SAD_KERNEL=avx2|avx512bw|opencv`` overrides).
Without the extension or without AVX2 the sums come from OpenCV's SIMD L1 kernel
(``cv2.batchDistance``, int32 output; each call takes a block of queries against 16 references and
asks for all 16 "nearest", then puts them back in place); the sums are the same integers either
way (tested bit for bit). :func:`sad_kernel` says which runs. The division by the pixel count is
one correctly rounded float32 division of the sum converted to float32 (NumPy's float32 divide of
the int32 sums; the compiled kernel does it as it stores each sum), identical to computing the
mean in float64 and casting while sums stay below 2**24. Other dtypes go through ``torch.cdist``
in float64.

Measured speeds are in ``reports/sad_benchmark.md`` (``benchmarks/bench_sad.py``).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext

import numpy as np

from vprbench.core.errors import UserError

#: largest pixel count whose uint8 SAD fits in int32
_INT32_PIXELS = (2**31 - 1) // 255
#: references per ``cv2.batchDistance`` call (they stay in L1 while each query row passes)
_REF_BLOCK = 16
#: kernels :func:`sad_kernel` can name, and what VPRBENCH_SAD_KERNEL may ask for
SAD_KERNELS = ("avx2", "avx512bw", "opencv")
#: fewest query rows per thread of the compiled kernel when threads split the rows
_MIN_ROWS_PER_THREAD = 64
#: byte boundary the compiled kernel's rows start on (a cache line)
_ALIGN = 64
#: fewest query rows for which sad_matrix copies unaligned references onto cache lines
_ALIGN_ROWS = 256
#: fewest references per thread when threads split the references (blocks of few query rows)
_MIN_REFS_PER_THREAD = 256


def _extension():
    """The compiled module, or None when it was not built."""
    try:
        from vprbench.algorithms import _sad_simd
    except ImportError:
        return None
    return _sad_simd


def compiled_kernels() -> list[str]:
    """Kernels of the compiled extension this CPU can run ([] when it was not built)."""
    ext = _extension()
    return [] if ext is None else list(ext.features())


def sad_kernel() -> str:
    """The kernel that computes exact uint8 sums here: ``avx2``, ``avx512bw`` or ``opencv``.

    ``auto`` (or an unset ``VPRBENCH_SAD_KERNEL``) takes the fastest compiled kernel this CPU runs
    (AVX-512BW, then AVX2), else OpenCV; a kernel named in the variable that cannot run is a
    :class:`UserError`."""
    wanted = os.environ.get("VPRBENCH_SAD_KERNEL", "auto").strip().lower() or "auto"
    available = compiled_kernels()
    if wanted == "auto":
        return available[0] if available else "opencv"
    if wanted not in SAD_KERNELS:
        raise UserError(
            f"VPRBENCH_SAD_KERNEL={wanted!r}: expected auto or one of {', '.join(SAD_KERNELS)}; "
            "unset it to let vprbench choose"
        )
    if wanted != "opencv" and wanted not in available:
        why = "this CPU lacks it" if _extension() is not None else "the extension is not built"
        raise UserError(
            f"VPRBENCH_SAD_KERNEL={wanted}: {why}; set it to auto or opencv, "
            "or rebuild with `pip install -e .`"
        )
    return wanted


def sad_matrix(
    query: np.ndarray, reference: np.ndarray, block: int = 512, threads: int | None = None
) -> np.ndarray:
    """Mean absolute difference per pixel, (n_query, n_ref) float32, computed in query blocks.

    Inputs are (N, ...) arrays of equal pixel count. The compiled kernel writes the float32 means
    straight into the result; the other paths need ``block x n_ref`` more memory. ``threads``
    Python threads (default: one per core, at most 8) split the query rows of the compiled kernel,
    or its references when a block has too few rows for every thread (the references of OpenCV's,
    on top of its own threads); the result does not depend on them.
    """
    q = query.reshape(len(query), -1)
    r = reference.reshape(len(reference), -1)
    if q.shape[1] != r.shape[1]:
        raise ValueError(f"sad_matrix: {q.shape[1]} query pixels against {r.shape[1]} reference pixels")
    n_pixels = q.shape[1]
    out = np.empty((q.shape[0], r.shape[0]), dtype=np.float32)
    if out.size == 0:
        return out
    if n_pixels == 0:
        out[...] = 0.0
        return out
    small = q.dtype == np.uint8 and r.dtype == np.uint8 and n_pixels <= _INT32_PIXELS
    kernel = sad_kernel() if small else "torch"
    threads = threads or min(os.cpu_count() or 1, 8)
    if kernel in ("avx2", "avx512bw"):
        # aligning costs a copy of the references: worth it for many query rows
        r = aligned_rows(r) if len(q) >= _ALIGN_ROWS else np.ascontiguousarray(r)
        split = len(_parts(min(block, len(q)), len(r), threads)) > 1  # else no pool to start
        with ThreadPoolExecutor(threads) if split else nullcontext() as pool:
            for start in range(0, q.shape[0], block):
                _sad_compiled(q[start : start + block], r, out[start : start + block], kernel, pool, threads)
        return out
    for start in range(0, q.shape[0], block):
        rows = q[start : start + block]
        if small:
            sums = _sad_sums_opencv(rows, r, threads)
            np.divide(sums, np.float32(n_pixels), out=out[start : start + block], dtype=np.float32)
        else:
            out[start : start + block] = _sad_mean_torch(rows, r)
    return out


def aligned_rows(x: np.ndarray) -> np.ndarray:
    """``x`` as a C-contiguous array starting on a 64-byte boundary (itself when it is one, else a copy).

    The compiled kernel loads 32 or 64 bytes at a time; rows of a multiple of 64 bytes that start on
    a cache line never split a load over two lines (about 20 % faster on AVX-512 than NumPy's
    16-byte alignment). Callers that pass the same references many times align them once."""
    if x.flags.c_contiguous and x.ctypes.data % _ALIGN == 0:
        return x
    buf = np.empty(x.nbytes + _ALIGN, dtype=np.uint8)
    skip = -buf.ctypes.data % _ALIGN
    out = buf[skip : skip + x.nbytes].view(x.dtype).reshape(x.shape)
    out[...] = x
    return out


def _sad_sums_u8(
    query: np.ndarray, reference: np.ndarray, threads: int = 1, kernel: str = "opencv"
) -> np.ndarray:
    """Exact integer sums of |q - r| for uint8 rows, (n_query, n_ref) int32, by ``kernel``."""
    if kernel == "opencv":
        return _sad_sums_opencv(query, reference, threads)
    sums = np.empty((len(query), len(reference)), dtype=np.int32)
    split = len(_parts(len(query), len(reference), threads)) > 1
    with ThreadPoolExecutor(threads) if split else nullcontext() as pool:
        _sad_compiled(query, aligned_rows(reference), sums, kernel, pool, threads)
    return sums


def _parts(n_query: int, n_ref: int, threads: int) -> list[tuple[int, int, int, int]]:
    """Work of the compiled kernel as (i0, i1, j0, j1) query-row and reference ranges, one per thread.

    Query rows in whole fours when every thread gets at least ``_MIN_ROWS_PER_THREAD``, else ranges
    of references (whole pairs, at least ``_MIN_REFS_PER_THREAD`` each) against every row, so that
    a block of few rows (SeqSLAM's at large N) still uses every core."""
    if threads <= 1 or n_query * n_ref < 200_000:
        return [(0, n_query, 0, n_ref)]
    if n_query >= threads * _MIN_ROWS_PER_THREAD:
        edges = np.linspace(0, n_query, threads + 1).astype(int) // 4 * 4
        edges[-1] = n_query
        return [(int(a), int(b), 0, n_ref) for a, b in zip(edges[:-1], edges[1:])]
    parts = max(1, min(threads, n_ref // _MIN_REFS_PER_THREAD))
    edges = np.linspace(0, n_ref, parts + 1).astype(int) // 2 * 2
    edges[-1] = n_ref
    return [(0, n_query, int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def _sad_compiled(
    query: np.ndarray,
    reference: np.ndarray,
    out: np.ndarray,
    kernel: str,
    pool: ThreadPoolExecutor | None,
    threads: int,
) -> None:
    """The compiled kernel into ``out`` (C-contiguous, n_query x n_ref): int32 sums, or float32 means
    written by the kernel itself; ``reference`` is C-contiguous. The parts of :func:`_parts` run
    on ``pool``."""
    _sad_simd = _extension()
    query = aligned_rows(query)
    n_query, n_ref = out.shape
    n_pixels = query.shape[1]
    mean = out.dtype == np.float32

    def work(part: tuple[int, int, int, int]) -> None:
        i0, i1, j0, j1 = part
        _sad_simd.sad_u8(query[i0:i1], reference, out[i0:i1], i1 - i0, n_ref, n_pixels, kernel, j0, j1, mean)

    parts = _parts(n_query, n_ref, threads if pool is not None else 1)
    if len(parts) == 1:
        work(parts[0])
    else:
        list(pool.map(work, parts))


def _sad_sums_opencv(query: np.ndarray, reference: np.ndarray, threads: int = 1) -> np.ndarray:
    """OpenCV's exact integer sums of |q - r| for uint8 rows, (n_query, n_ref) int32.

    Each ``cv2.batchDistance`` call takes the query rows against ``_REF_BLOCK`` references (OpenCV
    spreads the query rows over its threads); asked for all ``K = _REF_BLOCK`` nearest, it returns
    every distance, sorted, with its index, and the indices put them back in place. ``threads``
    Python threads each take a contiguous share of the references."""
    import cv2

    query = np.ascontiguousarray(query)
    reference = np.ascontiguousarray(reference)
    n_query, n_ref = len(query), len(reference)
    sums = np.empty((n_query, n_ref), dtype=np.int32)
    flat = sums.reshape(-1)
    row_start = (np.arange(n_query, dtype=np.int64) * n_ref)[:, None]

    def work(j0: int, j1: int) -> None:
        for j in range(j0, j1, _REF_BLOCK):
            refs = reference[j : min(j + _REF_BLOCK, j1)]
            dist, index = cv2.batchDistance(query, refs, cv2.CV_32S, normType=cv2.NORM_L1, K=len(refs))
            flat[row_start + j + index] = dist

    if threads <= 1 or n_query * n_ref < 200_000:
        work(0, n_ref)
    else:
        edges = np.linspace(0, n_ref, threads + 1).astype(int)
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(work, edges[:-1], edges[1:]))
    return sums


def _sad_mean_torch(query: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Mean |q - r| per pixel for any numeric dtype (float64 arithmetic)."""
    import torch

    qt = torch.from_numpy(np.ascontiguousarray(query, dtype=np.float64))
    rt = torch.from_numpy(np.ascontiguousarray(reference, dtype=np.float64))
    with torch.no_grad():
        return (torch.cdist(qt, rt, p=1) / qt.shape[1]).numpy().astype(np.float32)
