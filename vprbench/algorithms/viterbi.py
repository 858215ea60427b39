"""MPF's sequence search: a banded log-domain Viterbi over each query's recent frames.

For each query, a log-domain Viterbi over the last ``max_seq_length`` (20) queries, with reference
states and transitions j -> k of probability 1 for ``min_velocity <= k - j <= max_velocity`` (0..5
references per query: the vehicle stays or moves forward up to 5 places) and ``t_off`` (0.001)
otherwise. The sequence is shortened dynamically (never below ``min_seq_length``, 5): with q(i) the
per-frame quality (best fused observation over the best outside +-Rwindow, smaller is better), it
starts after the most negative step of q if that step is at least ``Qt`` (0.1) in size. The match
is the state at the current query on the best path; the score row of S is the final Viterbi
log-probability; the quality is the mean over the path of its value over the best value outside
+-Rwindow (smaller = more distinctive in the authors' code; MPF's confidence is its negative). The
search runs for all queries at once (vectorised over queries and states, O(K) per step thanks to
the banded transitions instead of the authors' dense K x K max).
"""

from __future__ import annotations

import math

import numpy as np

from vprbench.algorithms.ratio import second_outside, window
from vprbench.core.errors import UserError
from vprbench.core.options import Option

#: the search's options, with the defaults of the authors' code (MPF's ``methods/mpf.py``)
SEQUENCE_OPTIONS: dict[str, Option] = {
    "max_seq_length": Option(20, "longest sequence of recent queries searched", low=1, high=1000),
    "min_seq_length": Option(
        5, "shortest sequence; matching starts once this many queries are seen", low=1, high=1000
    ),
    "min_velocity": Option(0, "fewest references moved per query by a free transition", low=0, high=1000),
    "max_velocity": Option(5, "most references moved per query by a free transition", low=0, high=1000),
    "t_off": Option(0.001, "probability of any other transition", low=1e-12, high=1.0),
    "Qt": Option(0.1, "quality step at least this large shortens the sequence", low=0.0, high=1e6),
    "wait_full_window": Option(False, "match only from query max_seq_length on (the authors' code)"),
}


def check_sequence_options(
    owner: str,
    max_seq_length: int,
    min_seq_length: int,
    min_velocity: int,
    max_velocity: int,
    t_off: float,
    **_: object,
) -> None:
    """A :class:`UserError` unless the lengths and velocities are ordered and ``0 < t_off < 1``."""
    if not 1 <= min_seq_length <= max_seq_length:
        raise UserError(
            f"{owner}: need 1 <= min_seq_length <= max_seq_length, got {min_seq_length} and {max_seq_length}"
        )
    if not 0 <= min_velocity <= max_velocity:
        raise UserError(
            f"{owner}: need 0 <= min_velocity <= max_velocity, got {min_velocity} and {max_velocity}"
        )
    if not 0 < t_off < 1:
        raise UserError(f"{owner}: need 0 < t_off < 1, got {t_off}")


def first_query(min_seq_length: int, max_seq_length: int, wait_full_window: bool) -> int:
    """The first query that is matched (the ones before it stay unmatched)."""
    return max_seq_length if wait_full_window else min_seq_length - 1


def ratio_outside(values: np.ndarray, centre: np.ndarray, rwindow: int) -> np.ndarray:
    """Per row: ``values[centre] / max(values outside centre +- rwindow)`` (1 where nothing is outside).

    Values are log-probabilities (negative), so the ratio is small when the centre stands out.
    Where the outside max is 0 or the ratio is not finite, the ratio is also 1.
    """
    before, after = window(rwindow, "radius")
    second = second_outside(values, centre, before, after, largest=True)
    centre_v = values[np.arange(len(values)), centre]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = centre_v / second
    return np.where(np.isfinite(second) & (second != 0) & np.isfinite(ratio), ratio, 1.0)


def sequence_lengths(
    frame_quality: np.ndarray, queries: np.ndarray, min_seq_length: int, max_seq_length: int, Qt: float
) -> np.ndarray:
    """Per query, its sequence length: the frames before the most negative quality step are dropped
    if that step is at least ``Qt``, keeping at least ``min_seq_length`` frames."""
    lengths = np.empty(len(queries), dtype=np.int64)
    for i, q in enumerate(queries):
        tau = min(q + 1, max_seq_length)
        steps = np.diff(frame_quality[q - tau + 1 : q + 1])[: tau - min_seq_length]
        start = int(steps.argmin()) + 1 if steps.size and abs(steps.min()) >= Qt else 0
        lengths[i] = tau - start
    return lengths


def sequence_search(
    fused: np.ndarray,
    rwindow: int,
    max_seq_length: int = 20,
    min_seq_length: int = 5,
    min_velocity: int = 0,
    max_velocity: int = 5,
    t_off: float = 0.001,
    Qt: float = 0.1,
    wait_full_window: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per query: the Viterbi path over its recent frames of the fused log-observations
    (n_query, n_ref); returns S, best, quality and valid (queries before :func:`first_query` keep
    their fused row, their argmax, quality 1 and valid False)."""
    n_query, n_ref = fused.shape
    frame_q = ratio_outside(fused, fused.argmax(axis=1), rwindow)
    scores = fused.copy()
    best = fused.argmax(axis=1)
    quality = np.ones(n_query)
    queries = np.arange(first_query(min_seq_length, max_seq_length, wait_full_window), n_query)
    lengths = sequence_lengths(frame_q, queries, min_seq_length, max_seq_length, Qt)
    block = max(1, int(2e7 // max(1, n_ref * max_seq_length)))
    for lo in range(0, len(queries), block):
        qs, ls = queries[lo : lo + block], lengths[lo : lo + block]
        s_rows, b, qual = banded_viterbi(fused, qs, ls, rwindow, min_velocity, max_velocity, t_off)
        scores[qs], best[qs], quality[qs] = s_rows, b, qual
    valid = np.zeros(n_query, dtype=bool)
    valid[queries] = True
    return scores, best, quality, valid


def banded_viterbi(
    fused: np.ndarray,
    queries: np.ndarray,
    lengths: np.ndarray,
    rwindow: int,
    min_velocity: int,
    max_velocity: int,
    t_off: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Banded log-domain Viterbi for a block of queries, aligned on their last frame.

    Returns per query the final log-probabilities (n_ref), the best last state and the path
    quality (mean of :func:`ratio_outside` along the path, over frames 2..length).
    """
    n_ref = fused.shape[1]
    steps = int(lengths.max())
    log_off = math.log(t_off)
    shifts = range(min_velocity, max_velocity + 1)
    rows = np.arange(len(queries))
    deltas = np.empty((steps, len(queries), n_ref))
    back = np.zeros((steps, len(queries), n_ref), dtype=np.int32)
    cols = np.arange(n_ref)
    for s in range(steps):
        frames = queries - (steps - 1 - s)
        obs = fused[np.maximum(frames, 0)]
        starting = (steps - lengths) == s
        if s == 0:
            deltas[0] = obs
            continue
        prev = deltas[s - 1]
        band = np.full(prev.shape, -np.inf)
        band_arg = np.zeros(prev.shape, dtype=np.int32)
        for d in shifts:  # from j = k - d
            if d >= n_ref:
                continue
            cand = np.full(prev.shape, -np.inf)
            cand[:, d:] = prev[:, : n_ref - d]
            better = cand > band
            band = np.where(better, cand, band)
            band_arg = np.where(better, cols - d, band_arg)
        jump_arg = prev.argmax(axis=1)
        jump = prev[rows, jump_arg][:, None] + log_off
        take_jump = jump > band
        deltas[s] = np.where(take_jump, jump, band) + obs
        back[s] = np.where(take_jump, jump_arg[:, None], band_arg)
        deltas[s][starting] = obs[starting]  # sequences that start at this step
    last = deltas[-1]
    best = last.argmax(axis=1)
    state, total = best.copy(), np.zeros(len(queries))
    for s in range(steps - 1, 0, -1):
        active = (steps - lengths) < s  # frames 2..tau of each query's sequence
        total += np.where(active, ratio_outside(deltas[s], state, rwindow), 0.0)
        state = back[s][rows, state]
    return last, best, total / lengths
