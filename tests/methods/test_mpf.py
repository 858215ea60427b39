"""mpf: the method's options and its runs on real embedded data (its pieces against direct
re-statements: tests/algorithms/test_mpf_processes.py and test_viterbi.py)."""

from __future__ import annotations

import numpy as np
import pytest

from vprbench.algorithms.backbones import save_random_weights
from vprbench.core.errors import UserError
from vprbench.core.registry import get_dataset, get_method
from vprbench.data.dataset import folder_pair
from vprbench.run.runner import run_method

pytestmark = pytest.mark.usefixtures("own_cache")


@pytest.mark.slow
def test_fusion_and_sequence_beat_single_frame_sad_on_summer_to_winter():
    pair = get_dataset("nordland-100").pair("summer", "winter")
    mpf = run_method("mpf", {}, pair, warmup=0)
    sad = run_method("sad", {}, pair, warmup=0)
    assert (mpf.result.best == -1).sum() == mpf.method.max_unmatched(100) == 4
    assert mpf.metrics["recall_at_1"] > sad.metrics["recall_at_1"] + 0.1
    assert {"extract/hog", "extract/sad", "match/fusion", "match/sequence"} <= set(mpf.timing["stages"])


@pytest.mark.slow
def test_with_cnn_processes_and_random_weights(tiny_folders, tmp_path):
    """RANDOMLY INITIALISED resnet18 weights: exercises the four-process path, not its accuracy."""
    weights = save_random_weights("resnet18", tmp_path / "r18.pth")
    pair = folder_pair(tiny_folders[0], tiny_folders[0], tolerance=0)
    config = {
        "weights": str(weights),
        "arch": "resnet18",
        "cnn_size": 64,
        "hog_width": 64,
        "hog_height": 32,
        "hog_cell": 16,
        "Rwindow": 1,
    }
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
    with pytest.raises(UserError, match="min_seq_length <= max_seq_length"):
        get_method("mpf", min_seq_length=30)
    with pytest.raises(UserError, match="epsilon < obs_thresh"):
        get_method("mpf", epsilon=0.6)
    with pytest.raises(UserError, match="multiples of hog_cell"):
        get_method("mpf", hog_width=100)
    with pytest.raises(UserError, match="option 'arch' must be one of"):
        get_method("mpf", arch="alexnet")
    with pytest.raises(UserError, match="mpf: layer for resnet18"):
        get_method("mpf", weights="w.pth", arch="resnet18", layer="conv5")


def test_options_are_declared_and_checking_sets_no_state():
    cls = get_method("mpf").__class__
    assert not cls.seeded and cls.sequential and set(cls.options) == set(cls.default_config)
    assert all(spec.doc for spec in cls.options.values())
    method = get_method("mpf")
    assert "processes" not in vars(method) and "network" not in vars(method)
    method.setup()  # no cnn process: nothing to load
    assert method.processes == ("hog", "sad") and "network" not in vars(method)
