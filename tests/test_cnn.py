"""cnn: torchvision-named VGG-16/ResNet backbones loaded strictly from local state_dicts.

All weights here are RANDOMLY INITIALISED (seeded) and saved to a temporary state_dict: the tests
check the architecture, the loading and the plumbing, not recognition quality.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vprbench.dataset import folder_pair
from vprbench.errors import UserError
from vprbench.registry import get_method
from vprbench.runner import run_method
from vprbench.methods.cnn import backbone_size, build_backbone, load_weights, pool, save_random_weights


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("VPRBENCH_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def resnet18_file(tmp_path_factory):
    return save_random_weights("resnet18", tmp_path_factory.mktemp("w") / "resnet18.pth")


# torchvision's parameter counts (torchvision.models.*().parameters()), without the classifier head
@pytest.mark.parametrize("arch, params, n_keys, sample", [
    ("resnet18", 11_689_512 - 513_000, 122 - 2, "layer4.1.bn2.running_var"),
    ("resnet50", 25_557_032 - 2_049_000, 320 - 2, "layer3.5.conv3.weight"),
    ("vgg16", 138_357_544 - 123_642_856, 32 - 6, "features.28.bias"),
])
def test_architectures_have_torchvisions_names_and_sizes(arch, params, n_keys, sample):
    model = build_backbone(arch)
    state = model.state_dict()
    assert sum(p.numel() for p in model.parameters()) == params
    assert len(state) == n_keys and sample in state
    if arch.startswith("resnet"):  # a projection shortcut where torchvision has one
        assert "layer2.0.downsample.1.running_mean" in state
        assert ("layer1.0.downsample.0.weight" in state) == (arch == "resnet50")


def test_vgg16_conv5_is_thirteen_layers_and_its_maps():
    model = build_backbone("vgg16")
    assert backbone_size(model)["layers"] == 13  # the count the FlyNet paper gives for MPF's VGG-16
    assert backbone_size(build_backbone("vgg16", "conv4"))["layers"] == 10
    maps = model.eval()(torch.zeros(1, 3, 64, 64))
    assert maps.shape == (1, 512, 4, 4)  # conv5_3 after ReLU, before the last max-pool


def test_pooling():
    maps = torch.arange(2 * 3 * 5 * 4, dtype=torch.float32).reshape(2, 3, 5, 4)
    assert torch.equal(pool(maps, "max"), maps.amax(dim=(2, 3)))
    assert torch.allclose(pool(maps + 1, "gem", 1.0), (maps + 1).mean(dim=(2, 3)))
    assert torch.allclose(pool(maps + 1, "gem", 300.0), (maps + 1).amax(dim=(2, 3)), rtol=0.02)
    mpf = pool(maps, "mpf").reshape(2, 5, 3)
    assert torch.equal(mpf[:, 0], maps.amax(dim=(2, 3)))
    assert torch.equal(mpf[:, 1], maps[:, :, :3, :2].amax(dim=(2, 3)))  # top-left quadrant, ceil(5/2) rows
    assert torch.equal(mpf[:, 4], maps[:, :, 2:, 1:].amax(dim=(2, 3)))  # bottom-right shares the middle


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


def test_weights_option_errors(tiny_folders, tmp_path):
    with pytest.raises(UserError, match="option 'weights'.*does not exist"):
        get_method("cnn", weights=str(tmp_path / "missing.pth"))
    pair = folder_pair(*tiny_folders, tolerance=0)
    with pytest.raises(UserError, match="--set weights=FILE"):
        run_method("cnn", {}, pair, warmup=0)
    with pytest.raises(UserError, match="arch must be one of"):
        get_method("cnn", arch="alexnet")
    with pytest.raises(UserError, match="layer for vgg16"):
        get_method("cnn", layer="layer4")


def test_cnn_run_uses_the_loaded_weights(tiny_folders, resnet18_file, tmp_path):
    pair = folder_pair(*tiny_folders, tolerance=0)
    config = {"arch": "resnet18", "weights": str(resnet18_file), "width": 64, "height": 64}
    run = run_method("cnn", config, pair, warmup=0)
    assert run.model == backbone_size(build_backbone("resnet18"))
    method = get_method("cnn", **config)
    images = np.stack([pair.reference.load(i) for i in range(3)])
    import cv2

    small = np.stack([cv2.resize(cv2.cvtColor(im, cv2.COLOR_GRAY2BGR), (64, 64), interpolation=cv2.INTER_AREA)
                      for im in images])
    feats = method.extract(small, pair.reference, "reference")
    assert feats.shape == (3, 512)
    np.testing.assert_allclose(np.linalg.norm(feats, axis=1), 1.0, rtol=1e-5)
    other = save_random_weights("resnet18", tmp_path / "other.pth", seed=1)
    feats2 = get_method("cnn", **{**config, "weights": str(other)}).extract(small, pair.reference, "reference")
    assert not np.allclose(feats, feats2)  # the file's weights, not a fixed initialisation
    for kind, dim in (("max", 512), ("mpf", 2560)):
        got = get_method("cnn", **{**config, "pool": kind}).extract(small, pair.reference, "reference")
        assert got.shape == (3, dim)
