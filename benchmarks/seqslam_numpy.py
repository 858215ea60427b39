"""A straightforward NumPy SeqSLAM script: the yardstick for ``vprbench run --method seqslam``.

Reads two folders of images (sorted by name), and runs OpenSeqSLAM's pipeline with vprbench's
``seqslam`` defaults: grey, 64 x 32 (OpenCV Lanczos), 8 x 8 patch normalisation as uint8, the SAD
difference matrix (mean absolute difference per pixel), contrast enhancement over R = 10 reference
rows, centred sequence search over ds = 10 frames at v = 0.8 .. 1.2 (moves 8 .. 12 of 10), the
best match with the ratio test outside Rwindow = 10 (inclusive window). Nothing from vprbench is
imported. Writes the matches (-1 where a query has no full sequence) and confidences as one .npz.

    python benchmarks/seqslam_numpy.py REFERENCE_DIR QUERY_DIR OUT.npz
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

WIDTH, HEIGHT, PATCH = 64, 32, 8
R_WINDOW, DS, VMIN, VMAX, RATIO_WINDOW = 10, 10, 0.8, 1.2, 10


def load(folder: str) -> np.ndarray:
    """Grey 64 x 32 frames of a folder, one row of bytes per frame."""
    files = sorted(p for p in Path(folder).iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
    frames = [
        cv2.resize(
            cv2.imread(str(f), cv2.IMREAD_GRAYSCALE), (WIDTH, HEIGHT), interpolation=cv2.INTER_LANCZOS4
        )
        for f in files
    ]
    return np.stack(frames)


def patch_normalise(frames: np.ndarray) -> np.ndarray:
    """127 + round((p - mean) / std) per 8 x 8 patch (sample std), uint8; a flat patch gives 0."""
    n = len(frames)
    x = frames.astype(np.float64).reshape(n, HEIGHT // PATCH, PATCH, WIDTH // PATCH, PATCH)
    mean = x.mean(axis=(2, 4), keepdims=True)
    std = x.std(axis=(2, 4), ddof=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.where(std > 0, 127.0 + np.round((x - mean) / std), 0.0)
    return np.clip(z, 0, 255).astype(np.uint8).reshape(n, -1)


def difference(ref: np.ndarray, qry: np.ndarray, block: int = 64) -> np.ndarray:
    """D[i, j] = mean |ref_i - qry_j| per pixel (reference rows, query columns)."""
    r = ref.astype(np.int16)
    d = np.empty((len(ref), len(qry)), dtype=np.float32)
    for j in range(0, len(qry), block):
        q = qry[j : j + block].astype(np.int16)
        d[:, j : j + block] = np.abs(r[:, None, :] - q[None, :, :]).sum(axis=2).astype(np.float32)
    return d / ref.shape[1]


def enhance(d: np.ndarray) -> np.ndarray:
    """Local contrast enhancement over R_WINDOW reference rows (sample std), shifted to min 0."""
    n = len(d)
    out = np.empty_like(d)
    half = R_WINDOW // 2
    for i in range(n):
        win = d[max(0, i - half) : min(n, i + half + 1)]
        out[i] = (d[i] - win.mean(axis=0)) / win.std(axis=0, ddof=1)
    return out - out.min()


def search(dd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centred sequence search: best reference per query and confidence 1 - best / second."""
    n, m = dd.shape
    moves = np.arange(int(np.floor(VMIN * DS)), int(np.floor(VMAX * DS)) + 1)
    cols = m - DS  # queries DS/2 .. m - DS/2 - 1 have a full sequence
    padded = np.vstack([dd, np.full((int(moves.max()) + 1, m), np.inf, dtype=dd.dtype)])
    best_score = np.full((n, cols), np.inf, dtype=np.float64)
    for move in moves:
        acc = np.zeros((n, cols), dtype=np.float64)
        for k in range(DS + 1):
            off = int(np.floor(k * move / DS))
            acc += padded[off : off + n, k : k + cols]
        np.minimum(best_score, acc, out=best_score)
    best = best_score.argmin(axis=0)
    lowest = best_score[best, np.arange(cols)]
    rows = np.arange(n)[:, None]
    outside = np.abs(rows - best[None, :]) > RATIO_WINDOW // 2
    second = np.where(outside, best_score, np.inf).min(axis=0)
    match = np.full(m, -1, dtype=np.int64)
    conf = np.zeros(m, dtype=np.float64)
    match[DS // 2 : DS // 2 + cols] = best + DS // 2
    conf[DS // 2 : DS // 2 + cols] = 1.0 - lowest / second
    return match, conf


def main() -> None:
    ref_dir, qry_dir, out = sys.argv[1:4]
    ref, qry = patch_normalise(load(ref_dir)), patch_normalise(load(qry_dir))
    match, conf = search(enhance(difference(ref, qry)))
    np.savez(out, match=match, confidence=conf)


if __name__ == "__main__":
    main()
