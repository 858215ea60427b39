"""SeqSLAM back end and method: against a plain-loop restatement, ends, velocities, ds, errors, SAD.

The comparison with OpenSeqSLAM itself (its own output, on real data) is
tests/methods/test_openseqslam_golden.py; the loops here restate the definitions of seqsearch's docstring.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vprbench.algorithms.sad import sad_matrix
from vprbench.api.seqsearch import (
    SEQSLAM_DEFAULTS,
    DifferenceRows,
    seqslam_match,
    seqslam_min_length,
    seqslam_options,
    seqslam_unmatched,
    trajectories,
    velocities,
)
from vprbench.core.errors import UserError
from vprbench.core.registry import get_method


def loop_seqslam(
    D,
    ds=10,
    vmin=0.8,
    vmax=1.2,
    vstep=0.1,
    R=10,
    Rwindow=10,
    search="centred",
    rounding="floor",
    ratio_window="inclusive",
    enhance_window="inclusive",
    vgrid="moves",
    even_ds=True,
):
    """The back end's definition as plain loops (MATLAB layout: rows = references), 0-based.

    A restatement of seqsearch's docstring written independently of its vectorised code, not
    OpenSeqSLAM's code: the golden tests compare against OpenSeqSLAM's own output."""
    M = np.asarray(D, dtype=np.float64).T
    n_ref, n_q = M.shape
    if even_ds:
        ds += ds % 2
    E = np.zeros_like(M)
    for i in range(n_ref):
        a = max(0, i - R // 2)
        b = min(n_ref - 1, i + R // 2 if enhance_window == "inclusive" else i - R // 2 + R - 1)
        window = M[a : b + 1]
        E[i] = (M[i] - window.mean(axis=0)) / window.std(axis=0, ddof=1)
    E -= E.min()
    if vgrid == "moves":  # MATLAB's vmin*ds : vmax*ds, then / ds
        vs, move = [], vmin * ds
        while move <= vmax * ds + 1e-9:
            vs.append(move / ds)
            move += 1
    elif vgrid == "whole-moves":
        vs = [m / ds for m in range(int(vmin * ds), int(vmax * ds) + 1)]
    else:
        vs = [vmin + vstep * i for i in range(int(math.floor((vmax - vmin) / vstep + 1e-9)) + 1)]
    if rounding == "round":
        step = lambda x: math.floor(x + 0.5 + 1e-9)  # noqa: E731
    elif vgrid == "vstep":
        step = lambda x: math.floor(x + 1e-9)  # noqa: E731
    else:
        step = math.floor  # exactly as MATLAB floors k * v

    def cell(row, col):
        return E[row, col] if 0 <= row < n_ref else math.inf

    best = np.full(n_q, -1)
    rho = np.full(n_q, np.nan)
    queries = range(ds // 2, n_q - (ds - ds // 2)) if search == "centred" else range(ds, n_q)
    for N in queries:
        score = np.full(n_ref, math.inf)
        for c in range(n_ref):  # c = the matched (reported) reference
            for v in vs:
                total = 0.0
                for k in range(ds + 1):
                    if search == "centred":  # OpenSeqSLAM: start s = c - ds/2, rows s + floor(k v)
                        total += cell(c - ds // 2 + step(k * v), N - ds // 2 + k)
                    else:
                        total += cell(c - step((ds - k) * v), N - ds + k)
                score[c] = min(score[c], total)
        m = int(np.argmin(score))
        if ratio_window == "inclusive":
            inside = range(m - Rwindow // 2, m + Rwindow // 2 + 1)
        else:
            inside = range(m - Rwindow // 2, m - Rwindow // 2 + Rwindow)
        outside = [score[j] for j in range(n_ref) if j not in inside]
        second = min(outside) if outside else math.inf
        best[N] = m
        rho[N] = 0.0 if math.isinf(second) else score[m] / second
    return best, rho


def line_difference(n_q, n_r, slope=1.0, seed=0, noise=1.0):
    """Random differences with a cheap diagonal path r = floor(q * slope)."""
    rng = np.random.default_rng(seed)
    D = 2.0 + noise * rng.random((n_q, n_r))
    for q in range(n_q):
        r = int(q * slope)
        if r < n_r:
            D[q, r] -= 1.5
    return D


@pytest.mark.parametrize(
    "opts",
    [
        {},
        {"ds": 7},  # run as 8
        {"ds": 11, "vmax": 1.3},
        {"ds": 7, "even_ds": False, "vgrid": "vstep"},
        {"ds": 4, "R": 6, "Rwindow": 6},
        {"search": "backward"},
        {"ratio_window": "half-open", "enhance_window": "half-open"},
        {"ds": 12, "vgrid": "whole-moves", "ratio_window": "half-open"},  # pySeqSLAM
        {"rounding": "round", "ds": 9, "vmax": 1.3, "vgrid": "vstep", "even_ds": False},
    ],
)
def test_matches_plain_loop_reference(opts):
    D = line_difference(45, 55, slope=1.1, seed=3)
    best, rho = loop_seqslam(D, **opts)
    res = seqslam_match(D, precision="float64", **opts)
    matched = best >= 0
    np.testing.assert_array_equal(res.best, best)
    np.testing.assert_allclose(res.confidence[matched], 1.0 - rho[matched], rtol=0, atol=1e-12)
    assert np.isneginf(res.confidence[~matched]).all()
    # float32 (OpenSeqSLAM's single precision) finds the same matches, confidences to ~1e-6
    res32 = seqslam_match(D, **opts)
    np.testing.assert_array_equal(res32.best, best)
    np.testing.assert_allclose(res32.confidence[matched], 1.0 - rho[matched], atol=1e-5)


def test_scores_topk_and_confidence_are_consistent():
    D = line_difference(60, 50, slope=0.9, seed=1)
    res = seqslam_match(D)
    matched = res.best >= 0
    assert res.scores.shape == (60, 50) and np.isfinite(res.scores).all()
    np.testing.assert_array_equal(res.scores[matched].argmax(axis=1), res.best[matched])
    np.testing.assert_array_equal(res.topk[matched, 0], res.best[matched])
    assert ((res.confidence[matched] >= 0) & (res.confidence[matched] <= 1)).all()
    assert (res.topk[~matched] == -1).all()
    assert (res.scores[~matched] <= res.scores[matched].min()).all()  # the floor


@pytest.mark.parametrize("ds", [10, 11, 2, 3])
def test_traverse_ends_are_unmatched(ds):
    n = 40
    res = seqslam_match(line_difference(n, n), ds=ds, even_ds=False)
    unmatched = np.flatnonzero(res.best < 0)
    expected = list(range(ds // 2)) + list(range(n - (ds - ds // 2), n))
    assert unmatched.tolist() == expected
    assert seqslam_unmatched(n, ds, even_ds=False) == len(expected) == ds
    backward = seqslam_match(line_difference(n, n), ds=ds, search="backward", even_ds=False)
    assert np.flatnonzero(backward.best < 0).tolist() == list(range(ds))
    even = ds + ds % 2  # the default, OpenSeqSLAM's: ds/2 unmatched at each end
    default = np.flatnonzero(seqslam_match(line_difference(n, n), ds=ds).best < 0)
    assert default.tolist() == list(range(even // 2)) + list(range(n - even // 2, n))


def test_reference_ends_have_no_match_outside_the_traverse():
    # centred search: references before ds//2 have no trajectory; the end leaves the matrix
    res = seqslam_match(line_difference(50, 50), ds=10)
    matched = res.best >= 0
    assert res.best[matched].min() >= 5 and res.best[matched].max() <= 49
    floor = res.scores.min()
    assert (res.scores[matched][:, :5] == floor).all()
    # the exact diagonal is found at both ends of the matched range
    np.testing.assert_array_equal(res.best[matched], np.flatnonzero(matched))


def test_velocity_bounds():
    np.testing.assert_allclose(velocities(seqslam_options()), [0.8, 0.9, 1.0, 1.1, 1.2])
    np.testing.assert_allclose(velocities(seqslam_options(vgrid="vstep")), [0.8, 0.9, 1.0, 1.1, 1.2])
    np.testing.assert_allclose(velocities(seqslam_options(ds=20)), np.arange(16, 25) / 20)
    # OpenSeqSLAM's grid at ds = 11 (run as 12): moves 9.6, 10.6, ..., 13.6; pySeqSLAM's 9 .. 14
    np.testing.assert_allclose(velocities(seqslam_options(ds=11)), (9.6 + np.arange(5)) / 12)
    np.testing.assert_allclose(velocities(seqslam_options(ds=11, vgrid="whole-moves")), np.arange(9, 15) / 12)
    np.testing.assert_allclose(velocities(seqslam_options(ds=20, vgrid="vstep")), [0.8, 0.9, 1.0, 1.1, 1.2])
    # offsets are floor(k v) as MATLAB computes it: at ds = 36 two fall below the "intended" integer
    _, dr = trajectories(ds=36)
    v = (0.8 * 36 + np.arange(15)) / 36
    np.testing.assert_array_equal(np.unique(np.floor(np.arange(37) * v[:, None]) - 18, axis=0), dr)
    _, dr = trajectories(ds=10)
    assert dr.shape == (5, 11) and dr[:, 0].tolist() == [-5] * 5
    assert sorted(dr[:, -1].tolist()) == [3, 4, 5, 6, 7]  # floor(10 v) - 5
    # a cheap path of slope 1.2 costs 0 when 1.2 is searched, more when vmax stops at 1.1
    D = np.ones((60, 80))
    path = [(q, int(q * 1.2 + 1e-9)) for q in range(60)]
    for q, r in path:
        D[q, r] = 0.0
    inside = seqslam_match(D, R=0, vmax=1.2)
    outside = seqslam_match(D, R=0, vmax=1.1)
    # sequences starting at a multiple of 5 queries lie exactly on the path
    rows = np.array([q for q in range(5, 55) if (q - 5) % 5 == 0])
    assert (inside.best[rows] >= 0).all()
    assert (inside.scores[rows, inside.best[rows]] == 0).all()
    assert (outside.scores[rows, outside.best[rows]] < 0).all()
    # the match is the centre of the v = 1 trajectory (OpenSeqSLAM's start + ds/2)
    np.testing.assert_array_equal(inside.best[rows], [int((q - 5) * 1.2 + 1e-9) + 5 for q in rows])


def test_odd_and_even_ds():
    D = line_difference(40, 40, seed=5)
    odd = seqslam_match(D, ds=11, even_ds=False)
    assert (odd.best >= 0).sum() == 40 - 11
    dq, _ = trajectories(ds=11, even_ds=False)
    assert dq.tolist() == list(range(-5, 7))  # 5 frames before the query, 6 after
    forced = seqslam_match(D, ds=11)  # OpenSeqSLAM's rule, the default: run as 12
    even = seqslam_match(D, ds=12)
    np.testing.assert_array_equal(forced.best, even.best)
    np.testing.assert_array_equal(forced.confidence, even.confidence)
    assert seqslam_unmatched(40, 11) == 12


def test_too_short_traverse_is_a_clear_error():
    assert seqslam_min_length(10) == 11
    with pytest.raises(UserError, match="ds=10") as info:
        seqslam_match(np.ones((10, 30)))
    assert "\n" not in str(info.value)
    with pytest.raises(UserError, match="reference"):
        seqslam_match(np.ones((30, 10)))
    method = get_method("seqslam", ds=20)
    with pytest.raises(UserError, match="at least 21"):
        method.check_pair_lengths(100, 20)


def test_bad_options_are_user_errors():
    with pytest.raises(UserError, match="no option 'dss'"):
        seqslam_match(np.ones((20, 20)), dss=3)
    with pytest.raises(UserError, match="search"):
        seqslam_match(np.ones((20, 20)), search="forward")
    with pytest.raises(UserError, match="NaN"):
        seqslam_match(np.full((20, 20), np.nan))
    assert set(SEQSLAM_DEFAULTS) <= set(get_method("seqslam").config)


def test_blocks_and_lazy_rows_give_identical_results():
    D = line_difference(90, 70, slope=1.05, seed=2).astype(np.float32)
    full = seqslam_match(D)
    calls = []

    def rows(a, b):
        calls.append((a, b))
        return D[a:b]

    lazy = seqslam_match(DifferenceRows(D.shape, rows), block=7, keep_scores=False)
    np.testing.assert_array_equal(lazy.best, full.best)
    np.testing.assert_array_equal(lazy.confidence, full.confidence)
    np.testing.assert_array_equal(lazy.topk, full.topk)
    assert lazy.scores is None
    assert sum(b - a for a, b in calls) == 90  # every row computed once
    for threads in (1, 3):
        other = seqslam_match(D, block=11, threads=threads)
        np.testing.assert_array_equal(other.scores, full.scores)
        np.testing.assert_array_equal(other.confidence, full.confidence)


def test_flat_difference_does_not_break():
    res = seqslam_match(np.ones((30, 30)))
    assert np.isfinite(res.scores).all()
    assert not np.isnan(res.confidence).any()


@pytest.mark.parametrize("shape", [(9, 3, 5), (12, 32, 64), (6, 4, 4, 3)])
def test_sad_kernel_is_exact(shape):
    rng = np.random.default_rng(0)
    q = rng.integers(0, 256, (shape[0] + 4,) + shape[1:], dtype=np.uint8)
    r = rng.integers(0, 256, shape, dtype=np.uint8)
    q[:3] = r[:3]  # ties and zero distances
    q[3] = 0
    naive = (
        np.abs(q.reshape(len(q), -1)[:, None].astype(np.int64) - r.reshape(len(r), -1)[None].astype(np.int64))
        .mean(axis=2)
        .astype(np.float32)
    )
    out = sad_matrix(q, r, block=5)
    np.testing.assert_array_equal(sad_matrix(q, r, threads=1), sad_matrix(q, r, threads=3))
    assert out.dtype == np.float32 and out.shape == (len(q), len(r))
    np.testing.assert_array_equal(out, naive)
    np.testing.assert_array_equal(sad_matrix(q.astype(np.float32), r.astype(np.float32)), naive)


def test_method_on_synthetic_pair_runs_and_matches_sequence():
    from vprbench.core.registry import get_dataset
    from vprbench.run.runner import run_method

    dataset = get_dataset("synthetic", n=80, change=0.3)
    pair = dataset.pair("reference", "query", 2.0)
    run = run_method("seqslam", {"ds": 6}, pair, repeats=1, warmup=0, use_cache=False)
    assert run.metrics["n_unmatched"] == 6
    assert run.metrics["recall_at_1"] > 0.5
    stages = run.timing["stages"]
    assert {"match/difference", "match/enhance", "match/search"} <= set(stages)


@pytest.mark.parametrize("m", [10, 11, 200, 2011])
def test_topk_selection_is_exact(m):
    from vprbench.api.seqsearch import _smallest

    rng = np.random.default_rng(m)
    for raw in (rng.random((20, m)), np.round(rng.random((20, m)) * 4)):  # distinct, then many ties
        raw = raw.astype(np.float32)
        raw[:, ::7] = np.inf
        got = _smallest(raw, 10)
        np.testing.assert_array_equal(np.take_along_axis(raw, got, axis=1), np.sort(raw, axis=1)[:, :10])
        assert all(len(set(row)) == 10 for row in got)
