"""Best versus second best outside a window: the ratio tests of SeqSLAM, SAD, the CANN and MPF.

Every ratio test in vprbench takes, per query row, the best value at ``centre`` and the best value
among the columns *outside* a window around it, ``centre - before .. centre + after`` (inclusive,
clipped at the edges). :func:`window` turns the published window conventions into
``(before, after)``; :func:`second_outside` finds the second best.
"""

from __future__ import annotations

import numpy as np

#: window conventions: OpenSeqSLAM's inclusive +-w//2 (w + 1 wide for even w), pySeqSLAM's
#: half-open w-wide window, and MPF's radius w (2w + 1 wide)
WINDOWS = ("inclusive", "half-open", "radius")


def window(width: int, kind: str = "inclusive") -> tuple[int, int]:
    """``(before, after)`` columns excluded around the centre for a window of ``width``."""
    if kind == "inclusive":
        return width // 2, width // 2
    if kind == "half-open":
        return width // 2, max(width, 1) - width // 2 - 1
    if kind == "radius":
        return width, width
    raise ValueError(f"window kind must be one of {WINDOWS}, got {kind!r}")


def second_outside(
    values: np.ndarray, centre: np.ndarray, before: int, after: int, largest: bool
) -> np.ndarray:
    """Per row, the max (``largest``) or min of ``values`` outside ``centre - before .. centre + after``.

    Rows with no column outside the window give -inf (max) or +inf (min). Runs in O(rows x
    (columns + window)) without a full-size mask: the window is blanked in place and restored,
    so ``values`` is unchanged on return (do not share it with another thread meanwhile).
    """
    values = np.asarray(values)
    n_rows, n_cols = values.shape
    if n_rows == 0:
        return np.empty(0, dtype=np.float64)
    rows = np.arange(n_rows)[:, None]
    offsets = np.arange(-before, after + 1)
    cols = np.clip(np.asarray(centre)[:, None] + offsets[None, :], 0, n_cols - 1)
    blank = -np.inf if largest else np.inf
    if not np.issubdtype(values.dtype, np.floating):
        values = values.astype(np.float64)
    saved = values[rows, cols]
    values[rows, cols] = blank
    try:
        second = values.max(axis=1) if largest else values.min(axis=1)
    finally:
        values[rows, cols] = saved
    return second.astype(np.float64)
