"""Descriptors of the synthetic route made directly, at any size, without rendering a frame.

A place's descriptor is a smooth function of its position along the route: seeded random knot
vectors every ``PERIOD`` metres, linearly interpolated, so that references a few metres apart look
alike and places far apart are unrelated. References sit 1 m apart and see their place with a
little noise (a tenth of ``descriptor_noise``); queries are spread evenly over the route, each
moved by up to half its spacing, and see their place through ``descriptor_noise`` (Gaussian, per
dimension, relative to the knots' unit variance). Everything is made in chunks of rows, each from
its own seeded generator: the same seed gives the same arrays, and n = 10^6 takes seconds in
bounded working memory.
"""

from __future__ import annotations

import numpy as np

#: metres between the knots of the place code
PERIOD = 10.0
#: knots per seeded block, and rows per generated chunk
KNOT_BLOCK = 1024
CHUNK = 65536


def query_positions(n_ref: int, n_query: int, seed: int) -> np.ndarray:
    """Positions (metres along the route) of ``n_query`` queries spread over ``n_ref`` places."""
    spacing = (n_ref - 1) / max(n_query, 1)
    centre = (np.arange(n_query) + 0.5) * spacing
    jitter = np.random.default_rng([seed, 11]).uniform(-0.5, 0.5, n_query) * min(spacing, 1.0)
    return np.clip(centre + jitter, 0.0, n_ref - 1.0)


def _knots(lo: int, hi: int, dim: int, seed: int) -> np.ndarray:
    """Knot vectors ``lo..hi-1`` (float32), each block of KNOT_BLOCK from its own generator."""
    out = []
    for block in range(lo // KNOT_BLOCK, (hi - 1) // KNOT_BLOCK + 1):
        rng = np.random.default_rng([seed, 12, block])
        out.append(rng.standard_normal((KNOT_BLOCK, dim), dtype=np.float32))
    first = (lo // KNOT_BLOCK) * KNOT_BLOCK
    return np.concatenate(out)[lo - first : hi - first]


def place_code(positions: np.ndarray, dim: int, seed: int) -> np.ndarray:
    """The noiseless descriptor of each position (float32, rows of about unit variance)."""
    t = positions / PERIOD
    k0 = np.floor(t).astype(np.int64)
    lo, hi = int(k0.min()), int(k0.max()) + 2
    knots = _knots(lo, hi, dim, seed)
    w = (t - k0).astype(np.float32)[:, None]
    a, b = knots[k0 - lo], knots[k0 - lo + 1]
    # linear interpolation, rescaled so that the variance stays 1 between knots
    return ((1 - w) * a + w * b) / np.sqrt((1 - w) ** 2 + w**2)


def make_descriptors(positions: np.ndarray, dim: int, noise: float, seed: int, role: int) -> np.ndarray:
    """(len(positions), dim) float32: the place code plus seeded noise, chunk by chunk."""
    out = np.empty((len(positions), dim), dtype=np.float32)
    for c, lo in enumerate(range(0, len(positions), CHUNK)):
        part = positions[lo : lo + CHUNK]
        rng = np.random.default_rng([seed, 13, role, c])
        out[lo : lo + len(part)] = place_code(part, dim, seed)
        if noise:
            out[lo : lo + len(part)] += noise * rng.standard_normal((len(part), dim), dtype=np.float32)
    return out
