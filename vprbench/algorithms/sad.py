"""Fast, exact distance kernels shared by methods (SAD between patch-normalised images).

:func:`sad_matrix` returns the mean absolute difference per pixel. For uint8 images (what
patch normalisation produces, as OpenSeqSLAM stores them: 127 + round(z)) the sums are exact
integers from OpenCV's SIMD L1 kernel (``cv2.batchDistance``, int32 output): each call takes a
block of queries against 16 references, asks for all 16 "nearest" (so every distance comes back,
sorted, with its index) and puts them back in place. OpenCV spreads the query rows over its own
threads and Python threads share out the references: the two cores here are worth about 1.4 of
one on this kernel. The division by the pixel count is then one correctly rounded float32 division,
identical to computing the mean in float64 and casting. Other dtypes go through ``torch.cdist``
in float64.

Kernels measured at 1 000 x 1 000 frames of 2 048 pixels on the 2-core Xeon (load 2, medians;
``reports/seqslam_benchmark.md``): this one 0.084 s; one reference per call over two Python
threads (the kernel before) 0.097 s; ``cv2.absdiff`` + ``cv2.reduce`` 0.32 s; ``torch.cdist(p=1)``
0.60 s; an exact bit-plane GEMM (torch, float32) 0.86 s; NumPy int16 blocks 2.6 s. All are exact.
The limit is OpenCV's L1 loop itself (SSE ``psadbw``, 16 bytes a step: about 85 ns per pair on
one core here, 48 on both): a GEMM needs one bit plane per grey level (17 after patch
normalisation), NumPy and torch have no fused |a - b| reduction, and an AVX2 SAD loop would need
a compiled extension.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

#: largest pixel count whose uint8 SAD fits in int32
_INT32_PIXELS = (2**31 - 1) // 255
#: references per ``cv2.batchDistance`` call (they stay in L1 while each query row passes)
_REF_BLOCK = 16


def sad_matrix(
    query: np.ndarray, reference: np.ndarray, block: int = 512, threads: int | None = None
) -> np.ndarray:
    """Mean absolute difference per pixel, (n_query, n_ref) float32, computed in query blocks.

    Inputs are (N, ...) arrays of equal pixel count; memory grows with ``block x n_ref``.
    ``threads`` Python threads (default: one per core, at most 8) split the references of the uint8
    kernel, on top of OpenCV's own threads; the result does not depend on them.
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
    for start in range(0, q.shape[0], block):
        rows = q[start : start + block]
        if small:
            sums = _sad_sums_u8(rows, r, threads or min(os.cpu_count() or 1, 8))
            np.divide(sums, np.float32(n_pixels), out=out[start : start + block], dtype=np.float32)
        else:
            out[start : start + block] = _sad_mean_torch(rows, r)
    return out


def _sad_sums_u8(query: np.ndarray, reference: np.ndarray, threads: int = 1) -> np.ndarray:
    """Exact integer sums of |q - r| for uint8 rows, (n_query, n_ref) int32.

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
