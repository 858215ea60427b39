"""MPF's processes and fusion against direct re-statements."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vprbench.algorithms.mpf_processes import (
    PROCESS_ORDER,
    check_process_options,
    find_worst,
    fuse,
    fused_observations,
    hog_features,
    minmax_patch_normalise,
    observations,
    process_distance,
    sad_process,
    select_processes,
    zscore,
)
from vprbench.core.errors import UserError


def test_minmax_patch_normalisation():
    image = np.zeros((1, 8, 16), dtype=np.uint8)
    image[0, :, :8] = np.arange(64).reshape(8, 8)  # a ramp 0..63
    image[0, :, 8:] = 200  # a flat patch
    out = minmax_patch_normalise(image, 8)
    assert out.dtype == np.float32
    assert out[0, 0, 0] == 0 and out[0, 7, 7] == 255
    assert out[0, 0, 1] == math.floor(255 / 63 + 0.5)
    assert (out[0, :, 8:] == 0).all()


def test_sad_process_resizes_then_normalises():
    rng = np.random.default_rng(1)
    grey = rng.integers(0, 256, (3, 64, 128), dtype=np.uint8)
    out = sad_process(grey, 32, 16, 8)
    assert out.shape == (3, 32 * 16) and out.min() == 0 and out.max() == 255


def test_observations():
    d = np.array([[0.0, 1.0, 0.2, 0.8], [3.0, 3.0, 3.0, 3.0]])
    o = observations(d, 0.001, 0.5)
    np.testing.assert_allclose(o[0], [0.999, 0.001, 0.799, 0.001])  # 0.2 - 0.001 < 0.5 is floored
    assert (o[1] == 0.001).all()  # a flat row carries no information


def _obs(*argmaxes, n_ref=60):
    """One query per process: a bump of ``height`` at its best match, falling 0.1 per place."""
    return [np.maximum(0.001, height - 0.1 * np.abs(np.arange(n_ref) - a))[None] for a, height in argmaxes]


def test_the_most_disagreeing_process_is_dropped():
    # cnn, cnnd, hog agree on ~10, sad says 50: sad goes
    assert find_worst(_obs((10, 0.9), (12, 0.9), (9, 0.9), (50, 0.9)), 10).tolist() == [3]
    # all agree, or none does: keep all
    assert find_worst(_obs((10, 0.9), (11, 0.9), (12, 0.9), (13, 0.9)), 10).tolist() == [-1]
    assert find_worst(_obs((0, 0.9), (20, 0.9), (40, 0.9), (59, 0.9)), 10).tolist() == [-1]
    # the judge is the most consistent (cnn); of the others, the lowest observation at its match
    # goes: hog's bump is far lower there than cnnd's, although both agree within Rwindow
    assert find_worst(_obs((10, 0.9), (11, 0.9), (14, 0.9), (50, 0.9)), 10).tolist() == [3]
    assert find_worst(_obs((10, 0.9), (11, 0.9), (18, 0.9), (13, 0.9)), 5).tolist() == [2]
    # two pairs: the first process of the authors' order judges (cnn, with hog); of cnnd and sad,
    # both at 0.001 at place 10, the first in order goes
    assert find_worst(_obs((10, 0.9), (50, 0.9), (12, 0.9), (52, 0.9)), 10).tolist() == [1]
    # two processes never drop one
    assert find_worst(_obs((10, 0.9), (50, 0.9)), 10).tolist() == [-1]


def test_fusion_sums_the_kept_log_observations():
    rng = np.random.default_rng(2)
    obs = [rng.uniform(0.001, 1.0, (4, 6)) for _ in range(3)]
    worst = np.array([-1, 0, 2, 1])
    fused = fuse(obs, worst)
    for q, w in enumerate(worst):
        want = sum(np.log(o[q]) for m, o in enumerate(obs) if m != w)
        np.testing.assert_allclose(fused[q], want)
    distances = [rng.uniform(0, 1, (5, 30)) for _ in range(4)]
    obs = [observations(d, 0.001, 0.5) for d in distances]
    np.testing.assert_array_equal(fused_observations(distances, 0.001, 0.5, 3), fuse(obs, find_worst(obs, 3)))


def test_process_distances():
    rng = np.random.default_rng(3)
    q, r = rng.normal(size=(3, 8)), rng.normal(size=(4, 8))
    qn, rn = (x / np.linalg.norm(x, axis=1, keepdims=True) for x in (q, r))
    cosine = 1 - qn @ rn.T
    np.testing.assert_allclose(process_distance("hog", q, r), cosine, atol=1e-12)
    np.testing.assert_allclose(process_distance("cnn", q, r), cosine, atol=1e-12)
    qi, ri = rng.integers(0, 256, (3, 16)).astype(np.uint8), rng.integers(0, 256, (4, 16)).astype(np.uint8)
    sad = np.abs(qi[:, None].astype(float) - ri[None].astype(float)).mean(axis=2)
    np.testing.assert_allclose(process_distance("sad", qi, ri), sad, rtol=1e-6)
    qd = rng.integers(0, 7, (20, 5, 2)).astype(np.float32)  # more than one block of 16 queries
    rd = rng.integers(0, 7, (4, 5, 2)).astype(np.float32)
    want = np.array([[np.mean([math.dist(a[c], b[c]) for c in range(5)]) for b in rd] for a in qd])
    np.testing.assert_allclose(process_distance("cnnd", qd, rd), want, rtol=1e-6)


def test_hog_layout_and_a_direct_computation():
    rng = np.random.default_rng(0)
    assert hog_features(rng.integers(0, 256, (2, 320, 640), dtype=np.uint8)).shape == (2, 19 * 9 * 36)
    image = rng.integers(0, 256, (1, 48, 64), dtype=np.uint8)
    got = hog_features(image, cell=16)[0]
    x = np.pad(image[0].astype(np.float64), 1, mode="edge")
    gx, gy = x[1:-1, 2:] - x[1:-1, :-2], x[2:, 1:-1] - x[:-2, 1:-1]
    hist = np.zeros((3, 4, 9))
    for y in range(48):
        for c in range(64):
            mag = math.hypot(gx[y, c], gy[y, c])
            pos = (math.degrees(math.atan2(gy[y, c], gx[y, c])) % 180) / 20 - 0.5
            lo = math.floor(pos)
            hist[y // 16, c // 16, lo % 9] += mag * (1 - (pos - lo))
            hist[y // 16, c // 16, (lo + 1) % 9] += mag * (pos - lo)
    want = []
    for by in range(2):
        for bx in range(3):
            v = np.concatenate([hist[by, bx], hist[by, bx + 1], hist[by + 1, bx], hist[by + 1, bx + 1]])
            v = np.minimum(v / math.sqrt((v * v).sum() + 1e-6), 0.2)
            want.append(v / math.sqrt((v * v).sum() + 1e-6))
    np.testing.assert_allclose(got, np.concatenate(want), atol=1e-5)


def test_running_query_normalisation():
    rng = np.random.default_rng(4)
    x = rng.normal(size=(6, 3))
    out = zscore(x, "query")
    assert (out[0] == 0).all()  # first query: x - mean(x) = 0
    for t in (1, 4):
        seen = x[: t + 1]
        np.testing.assert_allclose(out[t], (x[t] - seen.mean(0)) / seen.std(0), rtol=1e-9)
    ref = zscore(x, "reference")
    np.testing.assert_allclose(ref, (x - x.mean(0)) / x.std(0), rtol=1e-9)
    flat = zscore(np.ones((4, 2)), "reference")
    assert (flat == 0).all()  # a dimension with std 0 becomes 0


def test_process_selection_and_option_checks():
    assert select_processes("auto", True) == PROCESS_ORDER
    assert select_processes("auto", False) == ("hog", "sad")
    assert select_processes(" sad, hog ", False) == ("hog", "sad")  # the authors' order
    with pytest.raises(UserError, match="need local weights"):
        select_processes("hog,cnn", False)
    with pytest.raises(UserError, match="comma list"):
        select_processes("sad,orb", True)
    with pytest.raises(UserError, match="comma list"):
        select_processes(",", True)
    check_process_options("mpf", epsilon=0.001, obs_thresh=0.5, hog_width=640, hog_height=320, hog_cell=32)
    with pytest.raises(UserError, match="epsilon < obs_thresh"):
        check_process_options("mpf", epsilon=0.5, obs_thresh=0.5, hog_width=640, hog_height=320, hog_cell=32)
    with pytest.raises(UserError, match="multiples of hog_cell"):
        check_process_options(
            "mpf", epsilon=0.001, obs_thresh=0.5, hog_width=600, hog_height=320, hog_cell=32
        )
