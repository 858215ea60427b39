"""The FlyNet family's methods: flynet, flynet+seqslam, flynet+rnn, flynet+cann.

The algorithms they share have their own tests: tests/algorithms/test_fna.py, test_cann.py and
test_torchtrain.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from vprbench.algorithms.fna import fna_matrix
from vprbench.core.errors import UserError
from vprbench.core.registry import get_dataset, get_method, method_class
from vprbench.data.images import load_traverse
from vprbench.methods.flynet import FlyNet

FAMILY = ("flynet", "flynet+seqslam", "flynet+rnn", "flynet+cann")


@pytest.fixture(scope="module")
def summer():
    traverse = get_dataset("nordland-100").traverse("summer")
    return traverse, load_traverse(traverse, FlyNet().preprocess())


def run(method, ref_images, query_images, traverse=None):
    ref = method.extract(ref_images, traverse, "reference")
    method.fit(ref)
    return method.match(ref, method.extract(query_images, traverse, "query"))


# ---- determinism, saving -----------------------------------------------------------------------------


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
@pytest.mark.parametrize("name,seed", [("flynet+cann", 0), ("flynet+rnn", 0), ("flynet+seqslam", 6)])
def test_sequence_methods_recall_every_place(name, seed, summer):
    """flynet+seqslam at seed 6, whose 100 codes are distinct: through seed 0's colliding frames
    (32-34 and 37, 47-48) OpenSeqSLAM's velocity grid (v step 0.05 at ds = 20) scores query 43's
    sequence one place later a little higher (the former 0.1 grid did not)."""
    traverse, images = summer
    method = get_method(name, seed=seed)
    res = run(method, images, images)
    matched = res.best >= 0
    np.testing.assert_array_equal(res.best[matched], np.flatnonzero(matched))
    assert (~matched).sum() == method.max_unmatched(100)
    if name == "flynet+seqslam":
        assert method.max_unmatched(100) == 20 and method.config["ds"] == 20


# ---- model size and options --------------------------------------------------------------------------


def test_model_sizes_match_table_one_for_1000_places():
    sizes = {name: get_method(name).model_size(1000) for name in FAMILY}
    assert sizes["flynet"] == {
        "params": 64_000,
        "layers": 2,
        "neurons": 1064,
        "trainable_params": 64_000,
        "fixed_params": 0,
    }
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


@pytest.mark.parametrize(
    "name,option",
    [
        ("flynet", {"device": "tpu"}),
        ("flynet", {"wta": 0}),
        ("flynet", {"lr": 0}),
        ("flynet", {"epochs": -1}),
        ("flynet", {"fna_fraction": 0.0004}),
        ("flynet", {"interpolation": "bicubic"}),
        ("flynet+cann", {"inhibition": 1.0}),
        ("flynet+cann", {"confidence": "area"}),
        ("flynet+cann", {"velocity": float("inf")}),
        ("flynet+cann", {"radius": -1}),
        ("flynet+rnn", {"window": 0}),
        ("flynet+rnn", {"fc_units": -1}),
        ("flynet+rnn", {"precision": "fp16"}),
        ("flynet+seqslam", {"difference": "l2"}),
        ("flynet+seqslam", {"vmin": 1.5}),
    ],
)
def test_bad_options_are_user_errors(name, option):
    with pytest.raises(UserError):
        get_method(name, **option)


def test_rnn_bf16_is_refused_before_any_frame_where_the_cpu_has_no_native_bf16(monkeypatch):
    from vprbench.api import torchtrain

    monkeypatch.setattr(torchtrain, "native_bf16", lambda: False)
    with pytest.raises(UserError, match="needs a CPU with native bf16"):
        get_method("flynet+rnn", precision="bf16")
    assert get_method("flynet+rnn").opts.precision == "fp32"  # the default never asks for bf16


@pytest.mark.parametrize("name", FAMILY)
def test_options_are_declared_with_docs_and_ranges(name):
    cls = method_class(name)
    assert cls.seeded, "the FNA and the weights are drawn from the seed"
    free_text = {"device", "save_model", "load_model"}
    for key, option in cls.options.items():
        assert option.doc, key
        if isinstance(option.default, str) and key not in free_text:
            assert option.choices and option.default in option.choices, key
        if isinstance(option.default, (int, float)) and not isinstance(option.default, bool):
            assert option.low is not None and option.high is not None, key
            assert option.low <= option.default <= option.high, key


def test_flynet_seqslam_runs_the_back_end_at_ds_20():
    from vprbench.api.seqsearch import SEQSLAM_DEFAULTS

    method = get_method("flynet+seqslam")
    assert method.config["ds"] == 20
    assert {k: v for k, v in method.config.items() if k in SEQSLAM_DEFAULTS and k != "ds"} == {
        k: v for k, v in SEQSLAM_DEFAULTS.items() if k != "ds"
    }


@pytest.mark.slow
def test_cann_ratio_confidence_is_the_peak_over_the_second(summer):
    from vprbench.algorithms.cann import peak_ratio

    traverse, images = summer
    method = get_method("flynet+cann", seed=0, epochs=30, confidence="ratio", rwindow=6)
    res = run(method, images[:40], images[:40])
    np.testing.assert_array_equal(res.best, res.scores.argmax(axis=1))
    np.testing.assert_array_equal(res.confidence, peak_ratio(res.scores, 6))
    assert (res.confidence >= 1).all()


@pytest.mark.cuda
@pytest.mark.skipif(not __import__("torch").cuda.is_available(), reason="no CUDA GPU here")
@pytest.mark.parametrize("name", ["flynet", "flynet+rnn", "flynet+cann"])
def test_cuda_gives_the_cpu_result(name, summer):
    traverse, images = summer
    cpu = run(get_method(name, seed=1, epochs=50), images, images)
    gpu = run(get_method(name, seed=1, epochs=50, device="cuda"), images, images)
    np.testing.assert_allclose(gpu.scores, cpu.scores, atol=1e-4)
    assert (gpu.best == cpu.best).mean() > 0.95
