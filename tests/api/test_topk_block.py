"""Descriptor methods split into query blocks (``Method.topk_block``) give their own search's result.

Past KEEP_SCORES_LIMIT a descriptor method ranks every query with one blocked search
(:mod:`vprbench.algorithms.knn`); ``--blocks`` (and the Dask executor, which runs the same blocks
elsewhere) ranks each query block alone. Both must give the same top-K, scores and metrics.
"""

from __future__ import annotations

import numpy as np
import pytest

from vprbench.api import method as method_module
from vprbench.api.streaming import has_topk_block
from vprbench.core.registry import method_class
from vprbench.run.runner import run_method


@pytest.mark.parametrize(
    "name,options",
    [
        ("external-descriptors", {}),
        ("external-descriptors", {"metric": "l1"}),
        ("external-descriptors", {"metric": "l2"}),
        pytest.param("cnn", {}, marks=pytest.mark.slow),  # a random-weight CNN: seconds on a CPU
    ],
)
def test_query_blocks_give_the_methods_own_search(name, options, monkeypatch, tmp_path):
    from vprbench.run.testing import hard_pair

    pair = hard_pair()
    monkeypatch.setattr(method_module, "KEEP_SCORES_LIMIT", 10)  # the pair is "large": no S kept
    config = {**method_class(name).conformance_config(tmp_path, pair), **options}
    own = run_method(name, config, pair, warmup=0)
    split = run_method(name, config, pair, warmup=0, blocks=7)
    assert own.settings["scores"] == "own blocks" and split.settings["scores"] == "streamed"
    assert split.settings["query_blocks"] == 7
    assert own.metrics == split.metrics
    np.testing.assert_array_equal(own.result.topk, split.result.topk)
    np.testing.assert_array_equal(own.result.topk_scores, split.result.topk_scores)
    np.testing.assert_array_equal(own.result.confidence, split.result.confidence)


def test_which_methods_rank_query_blocks():
    assert has_topk_block(method_class("external-descriptors")) and has_topk_block(method_class("cnn"))
    assert has_topk_block(method_class("netvlad")) and has_topk_block(method_class("cosplace"))
    assert not has_topk_block(method_class("sad")) and not has_topk_block(method_class("flynet"))
