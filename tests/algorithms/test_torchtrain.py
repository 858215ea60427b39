"""Torch plumbing of the FlyNet family: full-batch Adam, the FC softmax, the RNN, the base class."""

from pathlib import Path

import numpy as np
import pytest
import torch

from vprbench.algorithms.fna import fna_matrix
from vprbench.algorithms.rnn_windows import first_path_forward, reference_training, window_rnn
from vprbench.api import torchtrain
from vprbench.api.torchtrain import (
    TRAIN_OPTIONS,
    FlyNetSoftmax,
    adam_full_batch,
    causal_windows,
    check_device,
    check_precision,
    fc_softmax,
    native_bf16,
    rnn_classifier,
    train_fc,
    train_rnn,
)
from vprbench.core.errors import UserError


class TinyFlyNet(FlyNetSoftmax):
    """A FlyNet on 8 x 4 frames (not registered)."""

    name = "tiny-flynet"


TINY = {"width": 8, "height": 4, "fna_units": 16, "fna_fraction": 0.25}


def frames(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, 4, 8), dtype=np.uint8)


def fit_match(method, ref, qry):
    ref_codes = method.extract(ref, None, "reference")
    method.fit(ref_codes)
    return method.match(ref_codes, method.extract(qry, None, "query"))


@pytest.mark.slow
def test_adam_full_batch_minimises_the_loss():
    x = torch.zeros(3, requires_grad=True)
    target = torch.tensor([1.0, -2.0, 0.5])
    adam_full_batch([x], lambda: ((x - target) ** 2).sum(), epochs=300, lr=0.05)
    np.testing.assert_allclose(x.detach().numpy(), target.numpy(), atol=1e-3)
    y = torch.ones(2, requires_grad=True)
    adam_full_batch([y], lambda: (y**2).sum(), epochs=0, lr=0.1)
    assert y.tolist() == [1.0, 1.0]  # no steps, no change


@pytest.mark.slow
def test_train_fc_is_seeded_and_separates_distinct_codes():
    codes = np.eye(12, 16, dtype=np.uint8) + np.eye(12, 16, k=3, dtype=np.uint8)
    a = train_fc(codes, seed=1, epochs=100, lr=0.05, device="cpu")
    assert a.shape == (12, 16) and a.dtype == np.float32
    np.testing.assert_array_equal(a, train_fc(codes, 1, 100, 0.05, "cpu"))
    assert not np.array_equal(a, train_fc(codes, 2, 100, 0.05, "cpu"))
    p = fc_softmax(codes, a, "cpu")
    np.testing.assert_array_equal(p.argmax(axis=1), np.arange(12))
    np.testing.assert_allclose(p.sum(axis=1), 1.0, rtol=1e-6)
    start = train_fc(codes, 1, 0, 0.05, "cpu")  # uniform(+-1/sqrt(16)) before training
    assert np.abs(start).max() <= 0.25


def test_causal_windows_end_at_the_frame_and_pad_with_the_first():
    codes = np.arange(6, dtype=np.uint8)[:, None] * np.ones((1, 3), dtype=np.uint8)
    windows = causal_windows(codes, 4, "cpu").numpy()
    assert windows.shape == (6, 4, 3) and windows.dtype == np.float32
    np.testing.assert_array_equal(
        windows[:, :, 0], [[0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 2], [0, 1, 2, 3], [1, 2, 3, 4], [2, 3, 4, 5]]
    )


def test_rnn_classifier_is_seeded_and_leaves_the_global_rng_alone():
    torch.manual_seed(123)
    state = torch.get_rng_state()
    a = rnn_classifier(16, 10, 8, 5, seed=3, device="cpu")
    assert torch.equal(torch.get_rng_state(), state)
    b = rnn_classifier(16, 10, 8, 5, seed=3, device="cpu")
    c = rnn_classifier(16, 10, 8, 5, seed=4, device="cpu")
    x = torch.rand(7, 4, 16)
    assert torch.equal(a(x), b(x)) and not torch.equal(a(x), c(x))
    assert a(x).shape == (7, 5)
    assert sorted(a.state_dict()) == [
        "fc.weight",
        "out.bias",
        "out.weight",
        "rnn.bias_hh_l0",
        "rnn.bias_ih_l0",
        "rnn.weight_hh_l0",
        "rnn.weight_ih_l0",
    ]


@pytest.mark.slow
def test_rnn_forward_is_the_plain_fc_then_rnn():
    net = rnn_classifier(16, 10, 8, 5, seed=0, device="cpu")
    x = torch.rand(3, 6, 16)
    with torch.no_grad():
        _, h = net.rnn(net.fc(x))
        torch.testing.assert_close(net(x), net.out(h[0]), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("device", ["tpu", "gpu", ""])
def test_unknown_devices_are_user_errors(device):
    with pytest.raises(UserError, match="device"):
        check_device("flynet", device)


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present")
def test_cuda_without_a_gpu_is_a_user_error():
    with pytest.raises(UserError, match="sees no GPU"):
        check_device("flynet", "cuda")


def test_base_class_draws_the_fna_from_the_seed_and_checks_the_fraction():
    method = TinyFlyNet(seed=5, **TINY)
    method.setup()
    np.testing.assert_array_equal(method.fna_index, fna_matrix(5, 32, 16, 0.25))
    assert set(TRAIN_OPTIONS) <= set(method.config)
    with pytest.raises(UserError, match="connections"):
        TinyFlyNet(**{**TINY, "fna_fraction": 0.01})  # 0.32 of one input per unit


@pytest.mark.slow
def test_model_file_round_trip_and_checks(tmp_path):
    ref, qry = frames(20), frames(20, seed=1)
    path = tmp_path / "sub" / "tiny.npz"
    trained = TinyFlyNet(seed=2, epochs=20, save_model=str(path), **TINY)
    first = fit_match(trained, ref, qry)
    assert path.exists() and not list(path.parent.glob("*.tmp.npz"))
    loaded = TinyFlyNet(seed=9, load_model=str(path), **TINY)
    loaded.setup()
    np.testing.assert_array_equal(loaded.fna_index, trained.fna_index)
    np.testing.assert_array_equal(fit_match(loaded, ref, qry).scores, first.scores)
    with pytest.raises(UserError, match="knows 20 places"):
        fit_match(TinyFlyNet(load_model=str(path), **TINY), ref[:10], qry)
    with pytest.raises(UserError, match="trained with other fna_units"):
        TinyFlyNet(load_model=str(path), **{**TINY, "fna_units": 8}).setup()
    with pytest.raises(UserError, match="could not read model file"):
        TinyFlyNet(load_model=str(tmp_path / "missing.npz"), **TINY).setup()


def test_size_is_the_fc():
    assert TinyFlyNet(**TINY).model_size(100) == {
        "params": 1600,
        "layers": 2,
        "neurons": 116,
        "trainable_params": 1600,
        "fixed_params": 0,
    }


RNN_PINNED = Path(__file__).parent / "data" / "rnn_trained_seed7.npz"


def pinned_rnn_setup():
    """The small synthetic pair and network of ``data/rnn_trained_seed7.npz`` (48 places, seed 7)."""
    rng = np.random.default_rng(19)
    ref = (rng.random((48, 16)) < 0.3).astype(np.float32)
    qry = np.where(rng.random((48, 16)) < 0.1, 1 - ref, ref).astype(np.float32)
    return ref, qry, rnn_classifier(16, 24, 32, 48, seed=7, device="cpu")


def train_pinned(net, ref, first=False):
    """Train ``net`` on ``ref`` (window 6, 40 epochs, lr 0.01) as flynet+rnn's fit does, or as first
    written (``first``)."""
    if first:
        reference_training(net, causal_windows(ref, 6, "cpu"), 40, 0.01, first=True)
    else:
        train_rnn(net, ref, 6, 40, 0.01)
    return {k: v.detach().numpy() for k, v in net.state_dict().items()}


@pytest.mark.parametrize("window", [1, 2, 6])
def test_window_rnn_gradients_are_autograds_through_the_windows(window):
    """In float64 (rounding out of the way) the written-out backward is the first path's autograd."""
    net = rnn_classifier(16, 24, 32, 20, seed=1, device="cpu").double()
    codes = torch.from_numpy((np.random.default_rng(3).random((20, 16)) < 0.4).astype(np.float64))
    grads = []
    for forward in (
        lambda: first_path_forward(net, causal_windows(codes.numpy(), window, "cpu").double()),
        lambda: net.forward_windows(codes, window),
    ):
        net.zero_grad()
        out = forward()
        (out * torch.linspace(-1, 1, out.numel(), dtype=out.dtype).reshape(out.shape)).sum().backward()
        grads.append(
            {k: torch.zeros_like(p) if p.grad is None else p.grad.clone() for k, p in net.named_parameters()}
        )
    for k, want in grads[0].items():
        torch.testing.assert_close(grads[1][k], want, rtol=1e-10, atol=1e-12, msg=k)
    assert grads[1]["rnn.weight_hh_l0"].abs().max() > 0 or window == 1


def test_window_rnn_forward_is_the_network_on_causal_windows():
    net = rnn_classifier(16, 24, 32, 30, seed=2, device="cpu")
    codes = (np.random.default_rng(4).random((30, 16)) < 0.4).astype(np.float32)
    with torch.no_grad():
        want = net(causal_windows(codes, 5, "cpu"))
        torch.testing.assert_close(
            net.forward_windows(torch.from_numpy(codes), 5), want, rtol=1e-5, atol=1e-6
        )
    with pytest.raises(ValueError, match="window_rnn"):
        window_rnn(torch.zeros(3, 4), torch.zeros(4, 4), 5)


def test_window_rnn_under_bf16_autocast_keeps_fp32_state_near_fp32():
    torch.manual_seed(0)
    p, w = torch.randn(40, 32), (torch.randn(32, 32) / 8).requires_grad_()
    exact = window_rnn(p, w, 8)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        low = window_rnn(p, w, 8)
    assert low.dtype == torch.float32
    assert 0 < float((low - exact).detach().abs().max()) < 0.05  # bf16 products: close, not equal
    low.sum().backward()
    assert w.grad.dtype == torch.float32 and torch.isfinite(w.grad).all()


def test_rnn_training_is_the_first_path_up_to_rounding():
    """The written-out training against the first path (sliced steps, per-tensor Adam): the same
    gradients in float64 (above); in fp32 after 40 epochs the weights differ in their last bits only."""
    ref, _, fast = pinned_rnn_setup()
    _, _, slow = pinned_rnn_setup()
    got, want = train_pinned(fast, ref), train_pinned(slow, ref, first=True)
    assert sorted(got) == sorted(want)
    for k in want:
        np.testing.assert_allclose(got[k], want[k], rtol=1e-4, atol=1e-5, err_msg=k)


def test_bf16_is_refused_without_native_bf16_or_off_the_cpu(monkeypatch):
    check_precision("flynet+rnn", "fp32", "cuda")  # fp32: nothing to check
    with pytest.raises(UserError, match="bf16' is for --device cpu"):
        check_precision("flynet+rnn", "bf16", "cuda")
    monkeypatch.setattr(torchtrain, "native_bf16", lambda: False)
    with pytest.raises(UserError, match="needs a CPU with native bf16"):
        check_precision("flynet+rnn", "bf16", "cpu")
    monkeypatch.setattr(torchtrain, "native_bf16", lambda: True)
    check_precision("flynet+rnn", "bf16", "cpu")


@pytest.mark.skipif(not native_bf16(), reason="this CPU has no native bf16")
def test_bf16_training_learns_the_places():
    ref, _, net = pinned_rnn_setup()
    train_rnn(net, ref, 6, 40, 0.01, precision="bf16")
    with torch.no_grad():
        logits = net(causal_windows(ref, 6, "cpu"))
    assert (logits.argmax(dim=1) == torch.arange(48)).float().mean() > 0.9


def test_rnn_training_matches_the_pinned_weights_and_scores():
    ref, qry, net = pinned_rnn_setup()
    got = train_pinned(net, ref)
    with np.load(RNN_PINNED) as pinned:
        # the file holds the autograd path's weights (bit for bit on the machine that wrote it); the
        # written-out training is within 5% of this tolerance there, and BLAS kernels differ elsewhere
        for k in got:
            np.testing.assert_allclose(got[k], pinned[k], rtol=1e-4, atol=1e-5, err_msg=k)
        with torch.no_grad():
            scores = torch.softmax(net(causal_windows(qry, 6, "cpu")), dim=1).numpy()
        np.testing.assert_allclose(scores, pinned["scores"], rtol=1e-4, atol=1e-5)
        np.testing.assert_array_equal(scores.argmax(axis=1), pinned["scores"].argmax(axis=1))
