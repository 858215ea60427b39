"""mpf: Multi-Process Fusion's pieces against direct re-statements, and on real embedded data."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vprbench.dataset import folder_pair
from vprbench.errors import UserError
from vprbench.registry import get_dataset, get_method
from vprbench.runner import run_method
from vprbench.methods.mpf import (find_worst, hog_features, minmax_patch_normalise, observations,
                                  ratio_outside)


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("VPRBENCH_CACHE", str(tmp_path / "cache"))


def test_minmax_patch_normalisation():
    image = np.zeros((1, 8, 16), dtype=np.uint8)
    image[0, :, :8] = np.arange(64).reshape(8, 8)  # a ramp 0..63
    image[0, :, 8:] = 200  # a flat patch
    out = minmax_patch_normalise(image, 8)
    assert out[0, 0, 0] == 0 and out[0, 7, 7] == 255
    assert out[0, 0, 1] == math.floor(255 / 63 + 0.5)
    assert (out[0, :, 8:] == 0).all()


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
    assert find_worst(_obs((10, .9), (12, .9), (9, .9), (50, .9)), 10).tolist() == [3]
    # all agree, or none does: keep all
    assert find_worst(_obs((10, .9), (11, .9), (12, .9), (13, .9)), 10).tolist() == [-1]
    assert find_worst(_obs((0, .9), (20, .9), (40, .9), (59, .9)), 10).tolist() == [-1]
    # the judge is the most consistent (cnn); of the others, the lowest observation at its match
    # goes: hog's bump is far lower there than cnnd's, although both agree within Rwindow
    assert find_worst(_obs((10, .9), (11, .9), (14, .9), (50, .9)), 10).tolist() == [3]
    assert find_worst(_obs((10, .9), (11, .9), (18, .9), (13, .9)), 5).tolist() == [2]
    # two pairs: the first process of the authors' order judges (cnn, with hog); of cnnd and sad,
    # both at 0.001 at place 10, the first in order goes
    assert find_worst(_obs((10, .9), (50, .9), (12, .9), (52, .9)), 10).tolist() == [1]
    # two processes never drop one
    assert find_worst(_obs((10, .9), (50, .9)), 10).tolist() == [-1]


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


@pytest.mark.parametrize("seed, qt", [(0, 0.1), (1, 0.0), (2, 10.0)])
def test_vectorised_viterbi_equals_the_dense_statement(seed, qt):
    rng = np.random.default_rng(seed)
    n_query, n_ref = 30, 25
    # a route with velocity ~1 plus noise, in log-observation form (negative)
    base = -rng.uniform(1.0, 8.0, size=(n_query, n_ref))
    for q in range(n_query):
        base[q, min(n_ref - 1, q * 3 // 4)] = -rng.uniform(0.0, 0.5)
    method = get_method("mpf", Qt=qt, Rwindow=3, max_seq_length=8, min_seq_length=3, max_velocity=2)
    scores, best, quality, valid = method.sequence_search(base)
    ref_best, ref_quality = naive_sequence(base, 3, 8, qt, 3, 0, 2, 0.001)
    assert valid.tolist() == [q >= 2 for q in range(n_query)]
    assert {q: int(best[q]) for q in ref_best} == ref_best
    np.testing.assert_allclose([quality[q] for q in ref_quality], list(ref_quality.values()), rtol=1e-12)
    assert np.isfinite(scores).all() and (scores[valid].argmax(axis=1) == best[valid]).all()


def test_ratio_outside():
    v = np.array([[-1.0, -2.0, -4.0, -8.0]])
    assert ratio_outside(v, np.array([0]), 1).tolist() == [1.0 / 4.0]
    assert ratio_outside(v, np.array([0]), 5).tolist() == [1.0]  # nothing outside the window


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
    method = get_method("mpf")
    out = method.zscore(x, "query")
    assert (out[0] == 0).all()  # first query: x - mean(x) = 0
    for t in (1, 4):
        seen = x[:t + 1]
        np.testing.assert_allclose(out[t], (x[t] - seen.mean(0)) / seen.std(0), rtol=1e-9)


def test_fusion_and_sequence_beat_single_frame_sad_on_summer_to_winter():
    pair = get_dataset("nordland-100").pair("summer", "winter")
    mpf = run_method("mpf", {}, pair, warmup=0)
    sad = run_method("sad", {}, pair, warmup=0)
    assert (mpf.result.best == -1).sum() == mpf.method.max_unmatched(100) == 4
    assert mpf.metrics["recall_at_1"] > sad.metrics["recall_at_1"] + 0.1
    assert {"extract/hog", "extract/sad", "match/fusion", "match/sequence"} <= set(mpf.timing["stages"])


def test_with_cnn_processes_and_random_weights(tiny_folders, tmp_path):
    """RANDOMLY INITIALISED resnet18 weights: exercises the four-process path, not its accuracy."""
    from vprbench.methods.cnn import save_random_weights

    weights = save_random_weights("resnet18", tmp_path / "r18.pth")
    pair = folder_pair(tiny_folders[0], tiny_folders[0], tolerance=0)
    config = {"weights": str(weights), "arch": "resnet18", "cnn_size": 64, "hog_width": 64,
              "hog_height": 32, "hog_cell": 16, "Rwindow": 1}
    run = run_method("mpf", config, pair, warmup=0)
    assert run.method.processes == ("cnn", "cnnd", "hog", "sad")
    matched = run.result.best >= 0
    assert matched.sum() == 12 - 4 and (run.result.best[matched] == np.flatnonzero(matched)).all()
    assert run.model["params"] > 10_000_000 and run.model["layers"] == 20


def test_options_are_checked_and_the_full_window_wait():
    with pytest.raises(UserError, match="need local weights"):
        get_method("mpf", processes="hog,cnn")
    with pytest.raises(UserError, match="comma list"):
        get_method("mpf", processes="sad,orb")
    assert get_method("mpf", processes="sad").processes == ("sad",)
    assert get_method("mpf", wait_full_window=True).max_unmatched(100) == 20
    assert get_method("mpf").model_size(100) == {"params": 0, "layers": 0, "neurons": 0}
