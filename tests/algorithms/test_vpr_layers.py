"""The pooling layers of the learned baselines against hand computations (numbers small enough to check)."""

from __future__ import annotations

import math

import pytest

torch = pytest.importorskip("torch")

from vprbench.algorithms import vpr_layers as L  # noqa: E402
from vprbench.algorithms import vpr_nets  # noqa: E402


def test_gem_by_hand():
    x = torch.tensor([[[[1.0, 2.0], [3.0, 4.0]]]])  # (1, 1, 2, 2)
    expected = ((1 + 8 + 27 + 64) / 4) ** (1 / 3)
    assert L.gem(x, 3.0).item() == pytest.approx(expected, rel=1e-6)
    assert L.gem(x, 1.0).item() == pytest.approx(2.5, rel=1e-6)  # p = 1: the average
    assert L.gem(torch.tensor([[[[-5.0, 0.0]]]]), 2.0).item() == pytest.approx(1e-6, rel=1e-3)  # clamped
    layer = L.GeM()
    assert layer.p.shape == (1,) and layer.p.item() == 3.0
    assert layer(x).shape == (1, 1, 1, 1) and layer(x).item() == pytest.approx(expected, rel=1e-6)


def test_netvlad_assignment_residuals_and_intra_normalisation_by_hand():
    # D = 2 features, K = 2 clusters, N = 2 locations
    x = torch.tensor([[[1.0, 0.0], [0.0, 1.0]]])  # (1, D, N): location 0 = (1, 0), location 1 = (0, 1)
    score = torch.tensor([[[2.0], [0.0]], [[0.0], [2.0]]])  # (K, D, 1): cluster k scores feature k
    centers = torch.tensor([[0.5, 0.0], [0.0, 0.5]])  # (D, K): centre 0 = (0.5, 0), centre 1 = (0, 0.5)
    a = L.netvlad_assign(x, score)
    hi = math.exp(2) / (math.exp(2) + 1)  # softmax of (2, 0)
    torch.testing.assert_close(a[0], torch.tensor([[hi, 1 - hi], [1 - hi, hi]]), rtol=1e-6, atol=1e-7)
    res = L.netvlad_residuals(x, a, centers)
    # by the definition: sum_n a[k, n] (x_n - c_k)
    naive = torch.zeros(2, 2)
    for k in range(2):
        for n in range(2):
            naive[:, k] += a[0, k, n] * (x[0, :, n] - centers[:, k])
    torch.testing.assert_close(res[0], naive, rtol=1e-6, atol=1e-7)
    # cluster 0: hi * ((1, 0) - (0.5, 0)) + (1 - hi) * ((0, 1) - (0.5, 0)), worked by hand
    assert res[0, :, 0].tolist() == pytest.approx([0.5 * (2 * hi - 1), 1 - hi], rel=1e-6)
    layer = L.NetVLADLayer(dim=2, clusters=2)
    with torch.no_grad():
        layer.score_proj.weight.copy_(score)
        layer.centers.copy_(centers)
    out = layer(x)[0]
    intra = naive / naive.norm(dim=0, keepdim=True)  # each cluster's residual to unit length
    flat = intra.flatten()  # D-major: index d * K + k, as hloc's view(b, -1) of (B, D, K)
    torch.testing.assert_close(out, flat / flat.norm(), rtol=1e-6, atol=1e-7)
    assert out.norm().item() == pytest.approx(1.0, rel=1e-6)


def test_whitening_is_a_linear_map_then_l2():
    torch.manual_seed(0)
    net = vpr_nets.NetVLADNet(clusters=2, whiten_dim=3).eval()
    with torch.no_grad():
        net.whiten.weight.copy_(torch.arange(3 * 1024, dtype=torch.float32).reshape(3, 1024) % 7 - 3)
        net.whiten.bias.copy_(torch.tensor([1.0, -2.0, 0.5]))
        x = torch.rand(1, 3, 32, 32)
        feats = torch.nn.functional.normalize(net.backbone(net.normalise(x)).flatten(2), dim=1)
        raw = net.netvlad(feats)[0]
        w = net.whiten.weight
        hand = torch.tensor([sum(float(w[i, j]) * float(raw[j]) for j in range(1024)) for i in range(3)])
        hand = hand + torch.tensor([1.0, -2.0, 0.5])
        torch.testing.assert_close(net(x)[0], hand / hand.norm(), rtol=1e-4, atol=1e-5)


def test_mixvpr_mixer_and_projections_by_hand():
    mixer = L.FeatureMixer(hw=2)
    with torch.no_grad():
        mixer.mix[0].weight.fill_(1.0), mixer.mix[0].bias.zero_()  # LayerNorm: (x - mean) / std
        mixer.mix[1].weight.copy_(torch.tensor([[1.0, 0.0], [0.0, -1.0]])), mixer.mix[1].bias.zero_()
        mixer.mix[3].weight.copy_(torch.eye(2)), mixer.mix[3].bias.copy_(torch.tensor([0.5, 0.0]))
    x = torch.tensor([[[3.0, 1.0]]])  # (B=1, C=1, hw=2): LayerNorm -> (1, -1) (eps aside)
    # MLP: Linear -> (1, 1); ReLU -> (1, 1); identity + bias -> (1.5, 1); residual -> (4.5, 2)
    torch.testing.assert_close(mixer(x), torch.tensor([[[4.5, 2.0]]]), rtol=1e-4, atol=1e-4)
    agg = L.MixVPRAggregator(channels=2, hw=2, out_channels=1, rows=1, depth=1)
    with torch.no_grad():
        for p in agg.mix.parameters():
            p.zero_()  # the mixer's MLP adds 0: the block is the identity
        agg.channel_proj.weight.copy_(torch.tensor([[1.0, 2.0]])), agg.channel_proj.bias.fill_(1.0)
        agg.row_proj.weight.copy_(torch.tensor([[1.0, -1.0]]))
    maps = torch.tensor([[[[1.0, 2.0]], [[3.0, 5.0]]]])  # (1, C=2, 1, 2)
    # channel projection per location: 1 + 2*3 + 1 = 8, 2 + 2*5 + 1 = 13; row projection: 8 - 13 = -5
    out = agg(maps)
    assert out.shape == (1, 1) and out.item() == pytest.approx(-1.0)  # L2 of (-5,)
    assert agg.row_proj.bias is None


def test_resnet_map_side():
    assert vpr_nets.resnet_map_side(320, 3) == 20  # MixVPR's 20 x 20 at 320 x 320
    assert vpr_nets.resnet_map_side(224, 4) == 7
    assert vpr_nets.resnet_map_side(33, 3) == 3
