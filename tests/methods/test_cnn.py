"""cnn: pooled features of a backbone loaded from a local state_dict (the backbones themselves:
tests/algorithms/test_backbones.py).

All weights here are RANDOMLY INITIALISED (seeded) and saved to a temporary state_dict: the tests
check the options, the loading and the plumbing, not recognition quality.
"""

from __future__ import annotations

import numpy as np
import pytest

from vprbench.algorithms.backbones import backbone_size, build_backbone, save_random_weights
from vprbench.core.errors import UserError
from vprbench.core.registry import get_method
from vprbench.data.dataset import folder_pair
from vprbench.run.runner import run_method

pytestmark = pytest.mark.usefixtures("own_cache")


@pytest.fixture(scope="module")
def resnet18_file(tmp_path_factory):
    return save_random_weights("resnet18", tmp_path_factory.mktemp("w") / "resnet18.pth")


def test_weights_option_errors(tiny_folders, tmp_path):
    with pytest.raises(UserError, match="option 'weights'.*does not exist"):
        get_method("cnn", weights=str(tmp_path / "missing.pth"))
    pair = folder_pair(*tiny_folders, tolerance=0)
    with pytest.raises(UserError, match="--set weights=FILE"):
        run_method("cnn", {}, pair, warmup=0)
    with pytest.raises(UserError, match="option 'arch' must be one of vgg16, resnet18"):
        get_method("cnn", arch="alexnet")
    with pytest.raises(UserError, match="cnn: layer for vgg16"):
        get_method("cnn", layer="layer4")
    with pytest.raises(UserError, match="option 'pool' must be one of gem, max, avg, mpf"):
        get_method("cnn", pool="sum")
    with pytest.raises(UserError, match="option 'width' must be in"):
        get_method("cnn", width=16)
    with pytest.raises(UserError, match="option 'gem_p' must be in"):
        get_method("cnn", gem_p=0.0)


def test_options_are_declared_and_the_network_is_lazy(resnet18_file):
    cls = get_method("cnn").__class__
    assert not cls.seeded and set(cls.options) == set(cls.default_config)
    assert all(spec.doc for spec in cls.options.values())
    method = get_method("cnn", arch="resnet18", weights=str(resnet18_file))
    assert "network" not in vars(method)  # nothing is loaded while the options are checked
    method.setup()
    assert not method.network.training and "network" in vars(method)


@pytest.mark.slow
def test_cnn_run_uses_the_loaded_weights(tiny_folders, resnet18_file, tmp_path):
    pair = folder_pair(*tiny_folders, tolerance=0)
    config = {"arch": "resnet18", "weights": str(resnet18_file), "width": 64, "height": 64}
    run = run_method("cnn", config, pair, warmup=0)
    assert run.model == backbone_size(build_backbone("resnet18"))
    method = get_method("cnn", **config)
    images = np.stack([pair.reference.load(i) for i in range(3)])
    import cv2

    small = np.stack(
        [
            cv2.resize(cv2.cvtColor(im, cv2.COLOR_GRAY2BGR), (64, 64), interpolation=cv2.INTER_AREA)
            for im in images
        ]
    )
    feats = method.extract(small, pair.reference, "reference")
    assert feats.shape == (3, 512)
    np.testing.assert_allclose(np.linalg.norm(feats, axis=1), 1.0, rtol=1e-5)
    other = save_random_weights("resnet18", tmp_path / "other.pth", seed=1)
    method2 = get_method("cnn", **{**config, "weights": str(other)})
    feats2 = method2.extract(small, pair.reference, "reference")
    assert not np.allclose(feats, feats2)  # the file's weights, not a fixed initialisation
    for kind, dim in (("max", 512), ("mpf", 2560)):
        got = get_method("cnn", **{**config, "pool": kind}).extract(small, pair.reference, "reference")
        assert got.shape == (3, dim)
