"""The FlyNet algorithm (FNA) of Chancán et al. (RA-L 2020): a sparse binary random projection and WTA.

:func:`fna_matrix` draws the binary matrix W of Algorithm 1 from a seed, :func:`fna_encode` turns grey
frames into binary codes with it, and ``FNA_OPTIONS`` are the front-end options of every FlyNet
method (frame size, filter, units, connections, WTA share).
"""

from __future__ import annotations

import numpy as np

from vprbench.algorithms.resize import INTERPOLATIONS
from vprbench.core.errors import UserError
from vprbench.core.options import Option

#: a fixed salt so the FNA matrix and the weight initialisation draw from different streams
FNA_SALT = 0x464E41

#: the FNA front end: frame size and filter, units, connections per unit, WTA share
FNA_OPTIONS: dict[str, Option] = {
    "width": Option(64, "frame width in pixels (FNA inputs = width x height)", low=1, high=4096),
    "height": Option(32, "frame height in pixels", low=1, high=4096),
    "interpolation": Option("area", "resize filter of the grey frames", choices=INTERPOLATIONS),
    "fna_units": Option(64, "FNA output units", low=1, high=16384),
    "fna_fraction": Option(
        0.1, "share of the inputs each FNA unit sums (0.1: 204 of 2048)", low=0.0, high=1.0
    ),
    "wta": Option(0.5, "share of the FNA units the winner-take-all sets to 1", low=1e-12, high=1.0),
}

#: options a saved model must have been trained with (they fix the FNA codes)
FNA_KEYS = tuple(FNA_OPTIONS)


def fna_connections(m: int, fraction: float) -> int:
    """Inputs summed per output, ``int(fraction * m)``; a :class:`UserError` unless 1..m."""
    k = int(fraction * m)
    if not 1 <= k <= m:
        raise UserError(f"flynet: fna_fraction x {m} inputs must give 1..{m} connections, got {k}")
    return k


def fna_matrix(seed: int, m: int = 2048, n: int = 64, fraction: float = 0.1) -> np.ndarray:
    """The binary sparse random matrix W (n x m) of Algorithm 1, as sorted input indices (n, k).

    Output j sums exactly ``k = int(fraction * m)`` inputs (204 of 2048), drawn without
    replacement independently for each output, from ``numpy.random.default_rng([seed, salt])``.
    """
    k = fna_connections(m, fraction)
    rng = np.random.default_rng([int(seed), FNA_SALT])
    return np.sort(np.stack([rng.choice(m, size=k, replace=False) for _ in range(n)]), axis=1)


def fna_dense(index: np.ndarray, m: int) -> np.ndarray:
    """W as a dense float32 (m, n) 0/1 matrix, for ``x @ W``."""
    n = index.shape[0]
    w = np.zeros((m, n), dtype=np.float32)
    w[index, np.arange(n)[:, None]] = 1.0
    return w


def fna_encode(images: np.ndarray, index: np.ndarray, wta: float = 0.5) -> np.ndarray:
    """FNA codes (N, n) uint8: y = Wx, then winner-take-all sets exactly the top ``wta`` share to 1.

    ``images`` are uint8 (N, H, W) grey frames. The paper scales them to [0, 1]; the sums are taken
    on the 0..255 values, which is the same code (a positive scale keeps the order) and exact in
    float32. Ties at the WTA threshold go to the lower unit index, so exactly
    ``int(wta * n)`` units fire (the public code's ``>=`` can fire more).
    """
    x = np.asarray(images).reshape(len(images), -1).astype(np.float32)
    m = x.shape[1]
    if index.size and index.max() >= m:
        raise UserError(f"flynet: the FNA matrix expects {index.max() + 1}+ pixels per frame, got {m}")
    y = x @ fna_dense(index, m)
    n = y.shape[1]
    winners = int(wta * n)
    code = np.zeros(y.shape, dtype=np.uint8)
    if winners > 0:
        top = np.argsort(-y, axis=1, kind="stable")[:, :winners]
        np.put_along_axis(code, top, 1, axis=1)
    return code
