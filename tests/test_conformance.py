"""Conformance tests generated from the registry: every method and dataset, the day it registers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vprbench.config import config_name
from vprbench.dataset import Dataset
from vprbench.groundtruth import GroundTruth
from vprbench.images import Preprocess, load_traverse
from vprbench.method import Method
from vprbench.registry import dataset_class, get_dataset, list_datasets, list_methods, method_class
from vprbench.runner import run_method
from vprbench.traverse import DatasetPair

METHODS = list_methods()
DATASETS = list_datasets()


@pytest.fixture(scope="module")
def embedded():
    return get_dataset("nordland-100")


@pytest.fixture(scope="module")
def easy_pair(embedded) -> DatasetPair:
    """Query = reference (real frames): every matched query must be exactly right."""
    ref = embedded.traverse("summer")
    return DatasetPair("nordland-100", ref, ref, GroundTruth.frame_tolerance(len(ref), len(ref), 0))


@pytest.fixture(scope="module")
def hard_pair(embedded) -> DatasetPair:
    """Summer references against 60 winter queries: n_query != n_ref catches a transposed S."""
    ref = embedded.traverse("summer")
    qry = embedded.traverse("winter").subset(range(20, 80))
    gt = GroundTruth.frame_tolerance(len(qry), len(ref), 2, query_to_ref=qry.original_index)
    return DatasetPair("nordland-100", ref, qry, gt)


def test_registry_is_populated():
    assert "sad" in METHODS and {"synthetic", "nordland-100", "gardens-point"} <= set(DATASETS)


@pytest.mark.parametrize("name", METHODS)
def test_method_declares_itself(name):
    cls = method_class(name)
    assert issubclass(cls, Method) and cls.name == name
    info = cls.describe()
    assert info["summary"] and info["doc"], "a method documents itself"
    assert {"extract", "match"} <= set(info["stages"])
    json.dumps(info["defaults"])  # flat, JSON-serialisable configuration
    assert all(not isinstance(v, dict) for v in info["defaults"].values())
    size = cls().model_size(1000)
    assert set(size) >= {"params", "layers", "neurons"} and all(isinstance(v, int) for v in size.values())


@pytest.mark.parametrize("name", METHODS)
def test_method_config_round_trip(name):
    cls = method_class(name)
    method = cls(seed=3)
    again = cls(seed=3, **json.loads(json.dumps(method.config)))
    assert again.config == method.config and again.label == method.label == name
    key = sorted(cls.default_config)[0] if cls.default_config else None
    if key is not None and isinstance(cls.default_config[key], bool):
        changed = cls(**{key: not cls.default_config[key]})
        assert changed.label == config_name(name, changed.config, cls.default_config) != name


@pytest.mark.parametrize("name", METHODS)
def test_method_result_shape_and_determinism(name, hard_pair, tmp_path):
    cls = method_class(name)
    config = cls.conformance_config(tmp_path, hard_pair)
    first = run_method(name, config, hard_pair, seed=7, warmup=0)
    second = run_method(name, config, hard_pair, seed=7, warmup=0)
    n_query, n_ref = len(hard_pair.query), len(hard_pair.reference)
    res = first.result
    assert res.best.shape == (n_query,) and res.confidence.shape == (n_query,)
    if res.scores is not None:
        assert res.scores.shape == (n_query, n_ref) and np.isfinite(res.scores).all()
    np.testing.assert_array_equal(res.best, second.result.best)
    np.testing.assert_array_equal(res.confidence, second.result.confidence)
    assert np.isfinite(res.confidence[res.best >= 0]).all()
    assert (res.confidence[res.best < 0] == -np.inf).all()
    for key in ("auc_pr", "recall_at_1", "max_f1"):
        assert 0.0 <= first.metrics[key] <= 1.0
    assert first.timing["extract_s"] > 0 and first.timing["match_s"] > 0


@pytest.mark.parametrize("name", METHODS)
def test_method_recalls_every_place_when_query_is_reference(name, easy_pair, tmp_path):
    cls = method_class(name)
    config = cls.conformance_config(tmp_path, easy_pair)
    run = run_method(name, config, easy_pair, seed=0, warmup=0)
    res, n = run.result, len(easy_pair.query)
    matched = res.best >= 0
    assert (res.best[matched] == np.flatnonzero(matched)).all(), "query = reference: exact matches"
    assert (~matched).sum() <= run.method.max_unmatched(n)
    assert run.metrics["recall_at_1"] == pytest.approx(matched.mean())


# ---- datasets ------------------------------------------------------------------------------------

def _instance(name: str, tmp_path) -> Dataset:
    cls = dataset_class(name)
    kwargs = cls.example(tmp_path)
    return cls(**(kwargs or {}))


@pytest.mark.parametrize("name", DATASETS)
def test_dataset_declares_itself(name):
    cls = dataset_class(name)
    info = cls.describe()
    assert info["summary"] and info["needs"] and info["looks_in"]
    assert cls.default_reference in cls.traverses and cls.default_query in cls.traverses
    assert cls.tolerance_unit in ("frames", "metres", "file")


@pytest.mark.parametrize("name", DATASETS)
def test_dataset_default_pair_loads(name, tmp_path):
    dataset = _instance(name, tmp_path)
    pair = dataset.pair()
    assert len(pair.reference) > 0 and len(pair.query) > 0
    gt = pair.ground_truth
    assert gt.n_query == len(pair.query) and gt.n_ref == len(pair.reference)
    assert gt.has_positive.any()
    images = load_traverse(pair.query, Preprocess(width=16, height=8))
    assert images.shape == (len(pair.query), 8, 16) and images.dtype == np.uint8
    json.dumps(pair.config, default=str)


@pytest.mark.parametrize("name", DATASETS)
def test_dataset_unknown_traverse_is_a_user_error(name, tmp_path):
    from vprbench.errors import UserError

    with pytest.raises(UserError, match="no traverse"):
        _instance(name, tmp_path).pair(reference="no-such-traverse")


@pytest.mark.parametrize("name", METHODS)
def test_method_takes_resampled_queries(name, hard_pair, tmp_path):
    """Reverse (negative velocity), pauses (zero velocity) and speed 1.5 at once: no crash and a
    valid result (sequence methods that cannot follow score low, which is the honest outcome)."""
    from vprbench.resample import resample_pair

    pair = resample_pair(hard_pair, {"speed": 1.5, "reverse": True, "pauses": 2, "pause_length": 4})
    config = method_class(name).conformance_config(tmp_path, pair)
    run = run_method(name, config, pair, seed=0, warmup=0)
    assert run.result.best.shape == (len(pair.query),)
    assert 0.0 <= run.metrics["auc_pr"] <= 1.0
