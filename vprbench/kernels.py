"""Fast, exact distance kernels shared by methods (SAD between patch-normalised images)."""

from __future__ import annotations

import numpy as np


def sad_matrix(query: np.ndarray, reference: np.ndarray, block: int = 256) -> np.ndarray:
    """Mean absolute difference per pixel, (n_query, n_ref) float32, computed in query blocks.

    Inputs are (N, ...) arrays of equal pixel count; memory grows with ``block x n_ref``.
    """
    import torch

    q = torch.from_numpy(np.ascontiguousarray(query.reshape(len(query), -1), dtype=np.float32))
    r = torch.from_numpy(np.ascontiguousarray(reference.reshape(len(reference), -1), dtype=np.float32))
    n_pixels = max(q.shape[1], 1)
    out = np.empty((q.shape[0], r.shape[0]), dtype=np.float32)
    with torch.no_grad():
        for start in range(0, q.shape[0], block):
            d = torch.cdist(q[start:start + block], r, p=1)
            out[start:start + block] = (d / n_pixels).numpy()
    return out
