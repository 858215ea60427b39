"""The FlyNet family: FNA, flynet, flynet+seqslam, flynet+rnn, flynet+cann."""

from __future__ import annotations

import numpy as np
import pytest

from vprbench.errors import UserError
from vprbench.images import load_traverse
from vprbench.methods.flynet import FlyNet, fna_dense, fna_encode, fna_matrix
from vprbench.methods.flynet_cann import CANN, cann_kernel, shift_activity
from vprbench.registry import get_dataset, get_method

FAMILY = ("flynet", "flynet+seqslam", "flynet+rnn", "flynet+cann")


@pytest.fixture(scope="module")
def summer():
    traverse = get_dataset("nordland-100").traverse("summer")
    return traverse, load_traverse(traverse, FlyNet().preprocess())


def run(method, ref_images, query_images, traverse=None):
    ref = method.extract(ref_images, traverse, "reference")
    method.fit(ref)
    return method.match(ref, method.extract(query_images, traverse, "query"))


# ---- FNA -------------------------------------------------------------------------------------------

def test_fna_matrix_is_sparse_binary_and_drawn_without_replacement():
    index = fna_matrix(seed=5)
    assert index.shape == (64, 204)  # int(0.1 * 2048) inputs per output
    assert all(len(np.unique(row)) == 204 for row in index)
    assert index.min() >= 0 and index.max() < 2048
    w = fna_dense(index, 2048)
    assert set(np.unique(w)) == {0.0, 1.0}
    np.testing.assert_array_equal(w.sum(axis=0), 204)
    assert w.mean() == pytest.approx(204 / 2048)
    assert len({tuple(r) for r in index}) == 64, "outputs draw their inputs independently"


def test_fna_is_seeded():
    np.testing.assert_array_equal(fna_matrix(3), fna_matrix(3))
    assert not np.array_equal(fna_matrix(3), fna_matrix(4))


def test_wta_keeps_exactly_the_top_half_even_with_ties():
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (20, 32, 64), dtype=np.uint8)
    images[0] = 128  # a flat frame: all 64 sums tie
    index = fna_matrix(1)
    code = fna_encode(images, index)
    assert code.dtype == np.uint8 and set(np.unique(code)) <= {0, 1}
    np.testing.assert_array_equal(code.sum(axis=1), 32)
    y = images.reshape(20, -1).astype(np.int64) @ fna_dense(index, 2048).astype(np.int64)
    for row, sums in zip(code[1:], y[1:]):  # every winner sums at least as much as every loser
        assert sums[row == 1].min() >= sums[row == 0].max()
    np.testing.assert_array_equal(code[0], np.r_[np.ones(32), np.zeros(32)])  # ties: lower index
    assert fna_encode(images, index, wta=0.25).sum(axis=1).tolist() == [16] * 20


# ---- determinism, saving -----------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["flynet", "flynet+rnn"])
def test_same_seed_same_scores_other_seed_other_model(name, summer):
    traverse, images = summer
    ref, qry = images[:30], images[5:35]
    small = {"epochs": 20}
    a = run(get_method(name, seed=2, **small), ref, qry)
    b = run(get_method(name, seed=2, **small), ref, qry)
    c = run(get_method(name, seed=3, **small), ref, qry)
    np.testing.assert_array_equal(a.scores, b.scores)
    assert not np.allclose(a.scores, c.scores)


def test_model_file_holds_the_fna_matrix_and_weights(summer, tmp_path):
    traverse, images = summer
    path = tmp_path / "m.npz"
    trained = get_method("flynet", seed=4, epochs=30, save_model=str(path))
    first = run(trained, images, images)
    with np.load(path) as saved:
        np.testing.assert_array_equal(saved["fna_index"], fna_matrix(4))
    loaded = get_method("flynet", seed=99, load_model=str(path))  # seed ignored: all from the file
    again = run(loaded, images, images)
    np.testing.assert_array_equal(first.scores, again.scores)
    with pytest.raises(UserError, match="knows 100 places"):
        run(get_method("flynet", load_model=str(path)), images[:50], images[:50])
    cann = get_method("flynet+cann", load_model=str(path))  # reads a flynet model too
    run(cann, images, images)
    np.testing.assert_array_equal(cann._fc, trained._fc)
    with pytest.raises(UserError, match="trained with other wta"):
        run(get_method("flynet", load_model=str(path), wta=0.25), images, images)
    with pytest.raises(UserError, match="flynet.*model"):
        run(get_method("flynet+rnn", load_model=str(path)), images, images)


# ---- query = reference: every place recalled ---------------------------------------------------------

def test_flynet_recalls_every_place_whose_code_is_unique(summer):
    traverse, images = summer
    # seed 6 gives 100 distinct codes on this traverse: every place is recalled exactly
    exact = run(get_method("flynet", seed=6), images, images)
    np.testing.assert_array_equal(exact.best, np.arange(100))
    # seed 0 maps near-duplicate frames to one code; trained to convergence, those and only
    # those are missed (at the paper's 200 epochs one more place is still undertrained)
    method = get_method("flynet", seed=0, epochs=1000)
    res = run(method, images, images)
    codes = method.extract(images, traverse, "query")
    wrong = np.flatnonzero(res.best != np.arange(100))
    assert len(wrong) > 0
    for q in wrong:
        assert np.array_equal(codes[q], codes[res.best[q]])
    np.testing.assert_allclose(res.scores.sum(axis=1), 1.0, rtol=1e-5)  # rows are softmaxes
    np.testing.assert_allclose(res.confidence, res.scores.max(axis=1), rtol=1e-6)


@pytest.mark.parametrize("name", ["flynet+cann", "flynet+rnn", "flynet+seqslam"])
def test_sequence_methods_recall_every_place(name, summer):
    traverse, images = summer
    method = get_method(name, seed=0)
    res = run(method, images, images)
    matched = res.best >= 0
    np.testing.assert_array_equal(res.best[matched], np.flatnonzero(matched))
    assert (~matched).sum() == method.max_unmatched(100)
    if name == "flynet+seqslam":
        assert method.max_unmatched(100) == 20 and method.config["ds"] == 20


# ---- the CANN ----------------------------------------------------------------------------------------

def one_hot(n_frames: int, n: int, places) -> np.ndarray:
    x = np.zeros((n_frames, n))
    for t, p in enumerate(places):
        if p is not None:
            x[t, p] = 1.0
    return x


@pytest.mark.parametrize("velocity", [1, 2, 0, -1, -3])
def test_cann_moves_its_peak_by_the_shift(velocity):
    n = 200
    places = [100] + [None] * 9  # one frame of evidence, then nothing: movement alone
    activity = CANN(velocity=velocity).run(one_hot(10, n, places))
    np.testing.assert_array_equal(activity.argmax(axis=1), 100 + velocity * np.arange(10))


def test_cann_fractional_shift_moves_half_a_place_per_frame():
    activity = CANN(velocity=0.5).run(one_hot(21, 200, [50] + [None] * 20))
    centre = (activity * np.arange(200)).sum(axis=1)
    np.testing.assert_allclose(centre, 50 + 0.5 * np.arange(21), atol=1e-9)


def test_cann_holds_the_peak_through_missing_and_wrong_frames():
    n, rng = 300, np.random.default_rng(0)
    truth = 20 + np.arange(60)
    places: list = list(truth)
    for t in (20, 21, 22):  # three frames with no evidence at all
        places[t] = None
    for t in (35, 36, 37):  # three confidently wrong frames
        places[t] = int(rng.integers(150, 280))
    x = one_hot(60, n, places) * 0.7 + 0.3 / n  # softmax-like rows: a peak over a floor
    x[[20, 21, 22]] = 0.0
    activity = CANN().run(x)
    np.testing.assert_array_equal(activity[5:].argmax(axis=1), truth[5:])
    # a wrong frame leaves a small side bump that moves on with the shift and fades
    side = [activity[t, places[35] + t - 35] for t in range(35, 45)]
    assert max(side) < 0.5 * activity[35].max()
    assert all(a > b for a, b in zip(side[2:], side[3:])) and side[-1] < 0.2 * side[0]


def test_cann_local_weights_excite_neighbours_and_inhibit_the_next():
    k = cann_kernel()
    assert k.shape == (5,) and np.allclose(k, k[::-1])
    assert k[2] > k[1] > 0 > k[0]
    assert shift_activity(np.array([1.0, 2.0, 3.0]), 5).sum() == 0  # moved off the map


def test_cann_parameter_count_grows_linearly():
    cann = CANN()
    counts = [cann.fixed_weights(n) for n in (1000, 2000, 4000)]
    assert counts[0] == 1000 * 5 - 6 + 3 * 1000
    assert counts[2] - counts[1] == 2 * (counts[1] - counts[0])


# ---- model size and options --------------------------------------------------------------------------

def test_model_sizes_match_table_one_for_1000_places():
    sizes = {name: get_method(name).model_size(1000) for name in FAMILY}
    assert sizes["flynet"] == {"params": 64_000, "layers": 2, "neurons": 1064,
                               "trainable_params": 64_000, "fixed_params": 0}
    assert sizes["flynet+seqslam"]["params"] == 64_000
    rnn = sizes["flynet+rnn"]
    assert (rnn["layers"], rnn["neurons"]) == (4, 2576)
    assert rnn["params"] == 64_000 + (1000 * 512 + 512 * 512 + 2 * 512) + (512 * 1000 + 1000)
    assert round(rnn["params"] / 1e6, 1) in (1.3, 1.4)  # Table I: 1.3M
    cann = sizes["flynet+cann"]
    assert (cann["layers"], cann["neurons"], round(cann["params"] / 1e3)) == (3, 2066, 72)
    # any N: the per-place parts scale with it
    assert get_method("flynet+rnn").model_size(100)["neurons"] == 64 + 100 + 512 + 100
    assert get_method("flynet+rnn", fc_units=1000).model_size(100)["neurons"] == 64 + 1000 + 512 + 100


def test_rnn_windows_end_at_the_query_and_pad_with_the_first_frame():
    method = get_method("flynet+rnn", window=4)
    codes = np.arange(6, dtype=np.uint8)[:, None] * np.ones((1, 64), dtype=np.uint8)
    windows = method.windows(codes).numpy()[:, :, 0]
    np.testing.assert_array_equal(windows[0], [0, 0, 0, 0])
    np.testing.assert_array_equal(windows[2], [0, 0, 1, 2])
    np.testing.assert_array_equal(windows[5], [2, 3, 4, 5])


@pytest.mark.parametrize("name,option", [("flynet", {"device": "tpu"}), ("flynet", {"wta": 0}),
                                         ("flynet+cann", {"inhibition": 1.0}),
                                         ("flynet+cann", {"confidence": "area"}),
                                         ("flynet+rnn", {"window": 0}),
                                         ("flynet+seqslam", {"difference": "l2"})])
def test_bad_options_are_user_errors(name, option):
    with pytest.raises(UserError):
        get_method(name, **option)


@pytest.mark.skipif(not __import__("torch").cuda.is_available(), reason="no CUDA GPU here")
@pytest.mark.parametrize("name", ["flynet", "flynet+rnn", "flynet+cann"])
def test_cuda_gives_the_cpu_result(name, summer):
    traverse, images = summer
    cpu = run(get_method(name, seed=1, epochs=50), images, images)
    gpu = run(get_method(name, seed=1, epochs=50, device="cuda"), images, images)
    np.testing.assert_allclose(gpu.scores, cpu.scores, atol=1e-4)
    assert (gpu.best == cpu.best).mean() > 0.95
