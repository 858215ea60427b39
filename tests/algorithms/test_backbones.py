"""Backbones: torchvision-named VGG-16/ResNet, strict loading of local state_dicts, pooling, sizes.

All weights here are RANDOMLY INITIALISED (seeded) and saved to a temporary state_dict: the tests
check the architecture, the loading and the plumbing, not recognition quality.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vprbench.algorithms.backbones import (
    BACKBONE_OPTIONS,
    backbone_size,
    build_backbone,
    check_layer,
    feature_maps,
    load_backbone,
    load_weights,
    pool,
    save_random_weights,
)
from vprbench.core.errors import UserError


@pytest.fixture(scope="module")
def resnet18_file(tmp_path_factory):
    return save_random_weights("resnet18", tmp_path_factory.mktemp("w") / "resnet18.pth")


# torchvision's parameter counts (torchvision.models.*().parameters()), without the classifier head
@pytest.mark.parametrize(
    "arch, params, n_keys, sample",
    [
        ("resnet18", 11_689_512 - 513_000, 122 - 2, "layer4.1.bn2.running_var"),
        ("resnet50", 25_557_032 - 2_049_000, 320 - 2, "layer3.5.conv3.weight"),
        ("vgg16", 138_357_544 - 123_642_856, 32 - 6, "features.28.bias"),
    ],
)
def test_architectures_have_torchvisions_names_and_sizes(arch, params, n_keys, sample):
    model = build_backbone(arch)
    state = model.state_dict()
    assert sum(p.numel() for p in model.parameters()) == params
    assert len(state) == n_keys and sample in state
    if arch.startswith("resnet"):  # a projection shortcut where torchvision has one
        assert "layer2.0.downsample.1.running_mean" in state
        assert ("layer1.0.downsample.0.weight" in state) == (arch == "resnet50")


@pytest.mark.slow
def test_vgg16_conv5_is_thirteen_layers_and_its_maps():
    model = build_backbone("vgg16")
    assert backbone_size(model)["layers"] == 13  # the count the FlyNet paper gives for MPF's VGG-16
    assert backbone_size(build_backbone("vgg16", "conv4"))["layers"] == 10
    maps = model.eval()(torch.zeros(1, 3, 64, 64))
    assert maps.shape == (1, 512, 4, 4)  # conv5_3 after ReLU, before the last max-pool


@pytest.mark.slow
def test_resnet_cuts_and_their_size():
    assert build_backbone("resnet18", "layer3").eval()(torch.zeros(1, 3, 64, 64)).shape == (1, 256, 4, 4)
    full, cut = backbone_size(build_backbone("resnet18")), backbone_size(build_backbone("resnet18", "layer2"))
    assert full["params"] > cut["params"] and full["layers"] == 20 and cut["layers"] == 10


def test_layer_names_are_checked_per_architecture():
    assert check_layer("vgg16") == "conv5" and check_layer("resnet50") == "layer4"
    assert check_layer("resnet18", "layer2") == "layer2"
    with pytest.raises(UserError, match="mpf: layer for vgg16 must be one of conv3, conv4, conv5"):
        check_layer("vgg16", "layer4", "mpf")
    with pytest.raises(UserError, match="cnn: layer for resnet18 must be one of layer2"):
        build_backbone("resnet18", "conv5")
    with pytest.raises(UserError, match="arch must be one of vgg16, resnet18"):
        check_layer("alexnet")
    layers = {"", "conv3", "conv4", "conv5", "layer2", "layer3", "layer4"}
    assert set(BACKBONE_OPTIONS["layer"].choices) == layers


def test_pooling():
    maps = torch.arange(2 * 3 * 5 * 4, dtype=torch.float32).reshape(2, 3, 5, 4)
    assert torch.equal(pool(maps, "max"), maps.amax(dim=(2, 3)))
    assert torch.equal(pool(maps, "avg"), maps.mean(dim=(2, 3)))
    assert torch.allclose(pool(maps + 1, "gem", 1.0), (maps + 1).mean(dim=(2, 3)))
    assert torch.allclose(pool(maps + 1, "gem", 300.0), (maps + 1).amax(dim=(2, 3)), rtol=0.02)
    mpf = pool(maps, "mpf").reshape(2, 5, 3)
    assert torch.equal(mpf[:, 0], maps.amax(dim=(2, 3)))
    assert torch.equal(mpf[:, 1], maps[:, :, :3, :2].amax(dim=(2, 3)))  # top-left quadrant, ceil(5/2) rows
    assert torch.equal(mpf[:, 4], maps[:, :, 2:, 1:].amax(dim=(2, 3)))  # bottom-right shares the middle


@pytest.mark.slow
def test_strict_loading(resnet18_file, tmp_path):
    state = torch.load(resnet18_file, weights_only=True)
    model = build_backbone("resnet18")
    load_weights(model, "resnet18", str(resnet18_file))  # the fc head in the file is ignored
    assert torch.equal(model.state_dict()["layer3.1.conv2.weight"], state["layer3.1.conv2.weight"])
    wrapped = tmp_path / "wrapped.pth"
    torch.save({"state_dict": {f"module.{k}": v for k, v in state.items()}, "epoch": 3}, wrapped)
    load_weights(build_backbone("resnet18"), "resnet18", str(wrapped))
    broken = dict(state)
    del broken["layer1.0.bn1.running_mean"]
    broken["projection.weight"] = torch.zeros(3)
    torch.save(broken, tmp_path / "broken.pth")
    with pytest.raises(UserError, match="missing: layer1.0.bn1.running_mean.*unexpected: projection.weight"):
        load_weights(build_backbone("resnet18"), "resnet18", str(tmp_path / "broken.pth"))
    with pytest.raises(UserError, match="not a torchvision resnet34 state_dict"):
        load_weights(build_backbone("resnet34"), "resnet34", str(resnet18_file))
    (tmp_path / "junk.pth").write_bytes(b"not a checkpoint")
    with pytest.raises(UserError, match="could not read"):
        load_weights(build_backbone("resnet18"), "resnet18", str(tmp_path / "junk.pth"))
    with pytest.raises(UserError, match="--set weights=FILE"):
        load_weights(build_backbone("resnet18"), "resnet18", "")
    with pytest.raises(UserError, match="does not exist"):
        load_weights(build_backbone("resnet18"), "resnet18", str(tmp_path / "missing.pth"))


@pytest.mark.slow
def test_random_weights_are_seeded_and_load_in_eval_mode(resnet18_file, tmp_path):
    again = save_random_weights("resnet18", tmp_path / "again.pth")
    other = save_random_weights("resnet18", tmp_path / "other.pth", seed=1)
    a, b, c = (torch.load(p, weights_only=True) for p in (resnet18_file, again, other))
    assert all(torch.equal(a[k], b[k]) for k in a) and not torch.equal(a["conv1.weight"], c["conv1.weight"])
    model = load_backbone("resnet18", "", str(resnet18_file))
    assert not model.training
    assert torch.equal(model.state_dict()["conv1.weight"], a["conv1.weight"])


@pytest.mark.slow
def test_feature_maps_take_bgr_frames_in_batches(resnet18_file):
    model = load_backbone("resnet18", "layer2", str(resnet18_file))
    frames = np.random.default_rng(0).integers(0, 256, (5, 64, 64, 3), dtype=np.uint8)
    batches = list(feature_maps(model, frames, batch=2, device="cpu"))
    assert [len(b) for b in batches] == [2, 2, 1] and batches[0].shape[1:] == (128, 8, 8)
    mean, std = torch.tensor((0.485, 0.456, 0.406)), torch.tensor((0.229, 0.224, 0.225))
    rgb = torch.from_numpy(frames[:1, :, :, ::-1].copy()).permute(0, 3, 1, 2).float() / 255.0
    with torch.inference_mode():
        want = model((rgb - mean.view(1, 3, 1, 1)) / std.view(1, 3, 1, 1))
    torch.testing.assert_close(batches[0][:1], want)
