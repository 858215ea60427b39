"""Multi-Process Fusion's image processes and their fusion (Hausler, Jacobson & Milford, RA-L 2019).

Processes, in the authors' order (:data:`PROCESS_ORDER`, which also breaks ties when choosing the
most consistent process): ``cnn`` (per-channel maxima over a CNN map and its quadrants, z-scored),
``cnnd`` (where each channel peaks), ``hog`` and ``sad`` (min-max patch-normalised thumbnails).
Each gives a distance matrix; per query its row becomes observations (:func:`observations`), the
process whose best match disagrees most is dropped (:func:`find_worst`) and the others' ``log O``
are summed (:func:`fuse`). The choices left open by the paper are listed in ``methods/mpf.py``.
"""

from __future__ import annotations

import numpy as np

from vprbench.algorithms.backbones import feature_maps, pool
from vprbench.algorithms.descriptors import descriptor_similarity
from vprbench.algorithms.sad import sad_matrix
from vprbench.core.errors import UserError
from vprbench.core.options import Option

#: the authors' order, which also breaks ties when choosing the most consistent process
PROCESS_ORDER = ("cnn", "cnnd", "hog", "sad")
#: the processes that need a CNN (and so local weights)
CNN_PROCESSES = ("cnn", "cnnd")
#: the options of the processes and of their fusion, with the authors' values
PROCESS_OPTIONS: dict[str, Option] = {
    "cnn_size": Option(224, "CNN input, pixels squared", low=32, high=4096),
    "normalise": Option(True, "z-score the cnn features (reference stats; running stats for queries)"),
    "sad_width": Option(64, "SAD thumbnail width, pixels", low=1, high=4096),
    "sad_height": Option(32, "SAD thumbnail height, pixels", low=1, high=4096),
    "sad_patch": Option(8, "min-max normalisation patch, pixels", low=1, high=4096),
    "hog_width": Option(640, "decoded frame width (HOG input), pixels", low=1, high=8192),
    "hog_height": Option(320, "decoded frame height (HOG input), pixels", low=1, high=8192),
    "hog_cell": Option(32, "HOG cell, pixels", low=1, high=1024),
    "obs_thresh": Option(0.5, "observations below this are floored to epsilon", low=0.0, high=1.0),
    "epsilon": Option(0.001, "the observation floor", low=1e-12, high=1.0),
}


def select_processes(spec: str, has_weights: bool, owner: str = "mpf") -> tuple[str, ...]:
    """The processes named by ``spec`` ('auto' or a comma list), in the authors' order.

    ``auto`` is all four with weights, else ``hog,sad``; naming a CNN process without weights, or an
    unknown process, is a :class:`UserError`.
    """
    if spec == "auto":
        return PROCESS_ORDER if has_weights else ("hog", "sad")
    given = [p.strip() for p in str(spec).split(",") if p.strip()]
    bad = [p for p in given if p not in PROCESS_ORDER]
    if bad or not given:
        raise UserError(
            f"{owner}: processes must be 'auto' or a comma list of {', '.join(PROCESS_ORDER)}, got {spec!r}"
        )
    if set(CNN_PROCESSES) & set(given) and not has_weights:
        raise UserError(
            f"{owner}: the cnn and cnnd processes need local weights: --set weights=FILE "
            "(a torchvision state_dict), or drop them from processes"
        )
    return tuple(p for p in PROCESS_ORDER if p in given)


def check_process_options(
    owner: str, epsilon: float, obs_thresh: float, hog_width: int, hog_height: int, hog_cell: int, **_: object
) -> None:
    """A :class:`UserError` unless ``0 < epsilon < obs_thresh < 1`` and the HOG frame fits whole cells."""
    if not 0 < epsilon < obs_thresh < 1:
        raise UserError(f"{owner}: need 0 < epsilon < obs_thresh < 1, got {epsilon} and {obs_thresh}")
    if hog_width % hog_cell or hog_height % hog_cell:
        raise UserError(
            f"{owner}: hog_width and hog_height must be multiples of hog_cell, got "
            f"{hog_width} x {hog_height} and {hog_cell}"
        )


# ---- front ends -----------------------------------------------------------------------------------


def sad_process(grey: np.ndarray, width: int, height: int, patch: int) -> np.ndarray:
    """Grey frames resized to ``width`` x ``height`` (area), min-max patch-normalised, flattened,
    as uint8 (the values are whole numbers 0..255), so the SAD runs on the exact byte kernel."""
    import cv2

    small = np.stack([cv2.resize(im, (width, height), interpolation=cv2.INTER_AREA) for im in grey])
    return minmax_patch_normalise(small, patch).reshape(len(small), -1).astype(np.uint8)


def minmax_patch_normalise(images: np.ndarray, patch: int = 8) -> np.ndarray:
    """Each ``patch`` x ``patch`` block stretched to 0..255 (``round(255 (p - min) / (max - min))``);
    a flat block becomes 0. Float32, same shape. Trailing pixels form smaller blocks."""
    images = np.asarray(images, dtype=np.float32)
    out = np.zeros_like(images)
    _, h, w = images.shape
    for y in range(0, h, patch):
        for x in range(0, w, patch):
            block = images[:, y : y + patch, x : x + patch]
            lo = block.min(axis=(1, 2), keepdims=True)
            span = block.max(axis=(1, 2), keepdims=True) - lo
            with np.errstate(divide="ignore", invalid="ignore"):
                z = np.where(span > 0, np.floor(255.0 * (block - lo) / span + 0.5), 0.0)
            out[:, y : y + patch, x : x + patch] = z
    return out


def hog_features(images: np.ndarray, cell: int = 32, bins: int = 9, chunk: int = 16) -> np.ndarray:
    """Dalal-Triggs HOG of grey frames (N, H, W): central-difference gradients, unsigned orientation
    in ``bins`` bins (linear vote between neighbouring bins, hard vote into ``cell`` x ``cell`` cells),
    2 x 2-cell blocks at a one-cell stride, L2-Hys (clip 0.2). Float32 (N, blocks * 4 * bins)."""
    n, h, w = images.shape
    ny, nx = h // cell, w // cell
    out = []
    for start in range(0, n, chunk):
        im = np.asarray(images[start : start + chunk, : ny * cell, : nx * cell], dtype=np.float32)
        pad = np.pad(im, ((0, 0), (1, 1), (1, 1)), mode="edge")
        gx = pad[:, 1:-1, 2:] - pad[:, 1:-1, :-2]
        gy = pad[:, 2:, 1:-1] - pad[:, :-2, 1:-1]
        mag = np.hypot(gx, gy)
        pos = (np.degrees(np.arctan2(gy, gx)) % 180.0) / (180.0 / bins) - 0.5
        lo = np.floor(pos)
        w_hi = pos - lo
        lo = lo.astype(np.int64) % bins
        m = len(im)
        cells = (
            (np.arange(m)[:, None, None] * ny + (np.arange(ny * cell) // cell)[None, :, None]) * nx
            + (np.arange(nx * cell) // cell)[None, None, :]
        ) * bins
        size = m * ny * nx * bins
        hist = np.bincount((cells + lo).ravel(), (mag * (1.0 - w_hi)).ravel(), size) + np.bincount(
            (cells + (lo + 1) % bins).ravel(), (mag * w_hi).ravel(), size
        )
        hist = hist.reshape(m, ny, nx, bins).astype(np.float32)
        blocks = np.concatenate(
            [hist[:, :-1, :-1], hist[:, :-1, 1:], hist[:, 1:, :-1], hist[:, 1:, 1:]], axis=3
        )
        blocks = blocks.reshape(len(im), (ny - 1) * (nx - 1), 4 * bins)
        for _ in range(2):  # L2, clip at 0.2, L2 again
            blocks = blocks / np.sqrt((blocks * blocks).sum(axis=2, keepdims=True) + 1e-6)
            blocks = np.minimum(blocks, 0.2) if _ == 0 else blocks
        out.append(blocks.reshape(len(im), -1))
    return np.concatenate(out).astype(np.float32)


def cnn_processes(model, images: np.ndarray, size: int, batch: int, device: str) -> dict[str, np.ndarray]:
    """``cnn``: per channel the max over the map and its four quadrants (float64, 5C dims, not yet
    z-scored); ``cnnd``: the (row, column) of each channel's maximum (float32, (N, C, 2)). BGR
    frames are resized to ``size`` squared with area filtering."""
    import cv2
    import torch

    rgb_in = np.stack([cv2.resize(im, (size, size), interpolation=cv2.INTER_AREA) for im in images])
    maxima, where = [], []
    for maps in feature_maps(model, rgb_in, batch, device):
        maxima.append(pool(maps, "mpf").cpu())
        flat = maps.flatten(2).argmax(dim=2)
        w = maps.shape[3]
        where.append(torch.stack([flat // w, flat % w], dim=2).cpu())
    return {
        "cnn": torch.cat(maxima).numpy().astype(np.float64),
        "cnnd": torch.cat(where).numpy().astype(np.float32),
    }


def zscore(x: np.ndarray, role: str) -> np.ndarray:
    """Reference: the reference's mean and population std. Query: running mean/std over the
    queries seen so far (std 1 for the first); dimensions with std 0 become 0."""
    if role == "reference":
        mean, std = x.mean(axis=0), x.std(axis=0)
    else:
        count = np.arange(1, len(x) + 1, dtype=np.float64)[:, None]
        mean = np.cumsum(x, axis=0) / count
        var = np.maximum(np.cumsum(x * x, axis=0) / count - mean * mean, 0.0)
        std = np.sqrt(var)
        std[0] = 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(std > 1e-12 * np.maximum(np.abs(mean), 1.0), (x - mean) / std, 0.0)
    return out


# ---- fusion --------------------------------------------------------------------------------------


def process_distance(process: str, query: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Distance matrix (n_query, n_ref), float64, lower = more similar."""
    if process == "sad":
        return sad_matrix(query, reference).astype(np.float64)
    if process == "cnnd":
        out = np.empty((len(query), len(reference)))
        for start in range(0, len(query), 16):
            diff = query[start : start + 16, None, :, :] - reference[None, :, :, :]
            out[start : start + 16] = np.sqrt((diff * diff).sum(axis=3)).mean(axis=2)
        return out
    return 1.0 - descriptor_similarity(query, reference, "cosine")


def observations(distance: np.ndarray, epsilon: float, threshold: float) -> np.ndarray:
    """``(max - d) / (max - min) - epsilon`` per row, floored to epsilon below ``threshold``."""
    hi = distance.max(axis=1, keepdims=True)
    span = hi - distance.min(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        o = np.where(span > 0, (hi - distance) / span, 0.0) - epsilon
    return np.where(o < threshold, epsilon, o)


def find_worst(obs: list[np.ndarray], rwindow: int) -> np.ndarray:
    """Per query, the index of the process to drop, or -1 to keep all.

    Each process scores one point per other process whose best match lies within ``rwindow``; the
    most consistent one (ties: the order of ``obs``, the authors' cnn, cnnd, hog, sad) is the judge,
    and of the others the one with the lowest observation at the judge's match is dropped; nothing
    is dropped when all agree or none do (so with two processes, never).
    """
    n_proc = len(obs)
    n_query = obs[0].shape[0]
    if n_proc < 3:
        return np.full(n_query, -1)  # two processes always agree or disagree together
    argmins = np.stack([o.argmax(axis=1) for o in obs])  # highest observation = lowest distance
    close = np.abs(argmins[:, None, :] - argmins[None, :, :]) <= rwindow
    agree = close.sum(axis=1) - 1  # (n_proc, n_query), minus the process itself
    judge = agree.argmax(axis=0)  # first on ties: the authors' order
    rows = np.arange(n_query)
    at_judge = np.stack([o[rows, argmins[judge, rows]] for o in obs])  # (n_proc, n_query)
    at_judge[judge, rows] = np.inf
    worst = at_judge.argmin(axis=0)
    none = (agree == 0).all(axis=0) | (agree == n_proc - 1).all(axis=0)
    return np.where(none, -1, worst)


def fuse(obs: list[np.ndarray], worst: np.ndarray) -> np.ndarray:
    """The sum of the processes' ``log O``, without the dropped process (``worst``) of each query."""
    fused = np.zeros_like(obs[0])
    for m, o in enumerate(obs):
        fused += np.where((worst == m)[:, None], 0.0, np.log(o))
    return fused


def fused_observations(
    distances: list[np.ndarray], epsilon: float, obs_thresh: float, rwindow: int
) -> np.ndarray:
    """The distance matrices of the processes -> observations -> worst dropped -> summed ``log O``."""
    obs = [observations(d, epsilon, obs_thresh) for d in distances]
    return fuse(obs, find_worst(obs, rwindow))
