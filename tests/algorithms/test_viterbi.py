"""MPF's banded Viterbi sequence search against a dense, per-query statement of it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vprbench.algorithms.viterbi import (
    SEQUENCE_OPTIONS,
    check_sequence_options,
    first_query,
    ratio_outside,
    sequence_lengths,
    sequence_search,
)
from vprbench.core.errors import UserError


def naive_sequence(fused, min_len, max_len, qt, rw, vmin, vmax, t_off):
    """The MPF sequence search written out per query with a dense K x K transition matrix."""
    n_query, k = fused.shape
    jump = np.subtract.outer(np.arange(k), np.arange(k))  # [j, k] -> j - k
    log_t = np.where((-jump >= vmin) & (-jump <= vmax), 0.0, math.log(t_off))

    def ratio(v, c):
        outside = np.abs(np.arange(k) - c) > rw
        return v[c] / v[outside].max() if outside.any() else 1.0

    frame_q = [ratio(fused[i], fused[i].argmax()) for i in range(n_query)]
    best, quality = {}, {}
    for q in range(min_len - 1, n_query):
        tau = min(q + 1, max_len)
        frames = list(range(q - tau + 1, q + 1))
        roc = [frame_q[frames[i]] - frame_q[frames[i - 1]] for i in range(1, tau - min_len + 1)]
        start = int(np.argmin(roc)) + 1 if roc and abs(min(roc)) >= qt else 0
        frames = frames[start:]
        delta, deltas, back = fused[frames[0]], [fused[frames[0]]], []
        for f in frames[1:]:
            m = delta[:, None] + log_t
            back.append(m.argmax(axis=0))
            delta = m.max(axis=0) + fused[f]
            deltas.append(delta)
        state = int(delta.argmax())
        best[q], total = state, 0.0
        for i in range(len(frames) - 1, 0, -1):
            total += ratio(deltas[i], state)
            state = int(back[i - 1][state])
        quality[q] = total / len(frames)
    return best, quality


def route(seed, n_query=30, n_ref=25):
    """A route with velocity ~1 plus noise, in log-observation form (negative)."""
    rng = np.random.default_rng(seed)
    base = -rng.uniform(1.0, 8.0, size=(n_query, n_ref))
    for q in range(n_query):
        base[q, min(n_ref - 1, q * 3 // 4)] = -rng.uniform(0.0, 0.5)
    return base


@pytest.mark.parametrize("seed, qt", [(0, 0.1), (1, 0.0), (2, 10.0)])
def test_vectorised_viterbi_equals_the_dense_statement(seed, qt):
    base = route(seed)
    scores, best, quality, valid = sequence_search(
        base, 3, max_seq_length=8, min_seq_length=3, max_velocity=2, Qt=qt
    )
    ref_best, ref_quality = naive_sequence(base, 3, 8, qt, 3, 0, 2, 0.001)
    assert valid.tolist() == [q >= 2 for q in range(len(base))]
    assert {q: int(best[q]) for q in ref_best} == ref_best
    np.testing.assert_allclose([quality[q] for q in ref_quality], list(ref_quality.values()), rtol=1e-12)
    assert np.isfinite(scores).all() and (scores[valid].argmax(axis=1) == best[valid]).all()
    np.testing.assert_array_equal(scores[~valid], base[~valid])  # unmatched rows keep the fused row
    assert (quality[~valid] == 1.0).all()


def test_waiting_for_the_full_window():
    base = route(3)
    _, _, _, valid = sequence_search(base, 3, max_seq_length=8, min_seq_length=3, wait_full_window=True)
    assert valid.tolist() == [q >= 8 for q in range(len(base))]
    assert first_query(5, 20, True) == 20 and first_query(5, 20, False) == 4


def old_ratio_outside(values, centre, rwindow):
    """The masked statement MPF used before the shared ratio helper."""
    outside = np.abs(np.arange(values.shape[1])[None, :] - centre[:, None]) > rwindow
    second = np.where(outside, values, -np.inf).max(axis=1)
    centre_v = values[np.arange(len(values)), centre]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = centre_v / second
    return np.where(np.isfinite(second) & (second != 0) & np.isfinite(ratio), ratio, 1.0)


def test_ratio_outside():
    v = np.array([[-1.0, -2.0, -4.0, -8.0]])
    assert ratio_outside(v, np.array([0]), 1).tolist() == [1.0 / 4.0]
    assert ratio_outside(v, np.array([0]), 5).tolist() == [1.0]  # nothing outside the window
    zero = np.array([[-1.0, -2.0, 0.0]])
    assert ratio_outside(zero, np.array([0]), 1).tolist() == [1.0]  # the outside max is 0
    rng = np.random.default_rng(5)
    for rw in (0, 1, 3, 12):
        values = -rng.uniform(0, 5, (40, 15))
        values[::7, ::3] = -np.inf
        values[3] = 0.0
        centre = rng.integers(0, 15, 40)
        before = values.copy()
        want = old_ratio_outside(values, centre, rw)
        np.testing.assert_array_equal(ratio_outside(values, centre, rw), want)
        np.testing.assert_array_equal(values, before)  # the input is left as it was


def test_sequence_lengths_shorten_at_a_large_quality_drop():
    quality = np.array([0.9, 0.9, 0.9, 0.2, 0.2, 0.2, 0.2])
    # the drop between frames 2 and 3 (-0.7) starts the sequence at frame 3 for the last query
    assert sequence_lengths(quality, np.array([6]), 2, 7, 0.5).tolist() == [4]
    assert sequence_lengths(quality, np.array([6]), 2, 7, 0.8).tolist() == [7]  # too small a step
    assert sequence_lengths(quality, np.array([6]), 5, 7, 0.5).tolist() == [7]  # would leave < 5
    assert sequence_lengths(quality, np.array([1]), 2, 7, 0.0).tolist() == [2]


def test_option_checks():
    defaults = {key: spec.default for key, spec in SEQUENCE_OPTIONS.items()}
    check_sequence_options("mpf", **defaults)
    with pytest.raises(UserError, match="min_seq_length <= max_seq_length"):
        check_sequence_options("mpf", **{**defaults, "min_seq_length": 21})
    with pytest.raises(UserError, match="min_velocity <= max_velocity"):
        check_sequence_options("mpf", **{**defaults, "min_velocity": 6})
    with pytest.raises(UserError, match="0 < t_off < 1"):
        check_sequence_options("mpf", **{**defaults, "t_off": 1.0})
