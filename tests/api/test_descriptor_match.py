"""Descriptor methods past KEEP_SCORES_LIMIT: no S, and the same matches and metrics as the dense path."""

import numpy as np
import pytest

import vprbench.api.method as method_module
from vprbench.api.descriptor_match import match_descriptor_sets
from vprbench.core.registry import method_class
from vprbench.groundtruth.groundtruth import GroundTruth
from vprbench.results.evaluate import evaluate


def exact_rows(rng, n: int) -> np.ndarray:
    """Four entries +-1 among eight (norm 2): every metric's score is exact, so ties are exact."""
    out = np.zeros((n, 8), dtype=np.float32)
    for row in out:
        row[rng.choice(8, 4, replace=False)] = rng.choice([-1.0, 1.0], 4)
    return out


def both(monkeypatch, match):
    """(dense result, streamed result) of ``match()``: the second with the limit at 0."""
    dense = match()
    monkeypatch.setattr(method_module, "KEEP_SCORES_LIMIT", 0)
    streamed = match()
    monkeypatch.undo()
    return dense, streamed


def assert_same(dense, streamed, exact: bool):
    assert dense.scores is not None and streamed.scores is None
    np.testing.assert_array_equal(streamed.best, dense.best)
    np.testing.assert_array_equal(streamed.topk, dense.topk)
    want = np.take_along_axis(dense.scores, dense.topk, axis=1)
    if exact:
        np.testing.assert_array_equal(streamed.topk_scores, want)
        # past the limit the confidence is the float32 score (as S keeps it)
        np.testing.assert_array_equal(streamed.confidence, dense.confidence.astype(np.float32))
    else:  # float32 products against float64: equal to float32 rounding
        np.testing.assert_allclose(streamed.topk_scores, want, rtol=0, atol=2e-6)
        np.testing.assert_allclose(streamed.confidence, dense.confidence, rtol=0, atol=2e-6)


@pytest.mark.parametrize("metric", ["cosine", "l2", "l1"])
def test_tied_descriptors_match_exactly_as_dense(monkeypatch, metric):
    rng = np.random.default_rng(0)
    ref, query = exact_rows(rng, 120), exact_rows(rng, 30)
    ref[40:55] = ref[3]
    query[2] = ref[3]
    dense, streamed = both(monkeypatch, lambda: match_descriptor_sets(query, ref, metric))
    assert_same(dense, streamed, exact=True)
    assert streamed.topk[2, :3].tolist() == [3, 40, 41]


@pytest.mark.parametrize("metric", ["cosine", "l2"])
def test_random_descriptors_same_matches_and_metrics(monkeypatch, metric):
    rng = np.random.default_rng(1)
    places = rng.standard_normal((300, 64)).astype(np.float32)
    ref = places + 0.3 * rng.standard_normal(places.shape).astype(np.float32)
    query = places[::3] + 2.5 * rng.standard_normal((100, 64)).astype(np.float32)
    dense, streamed = both(monkeypatch, lambda: match_descriptor_sets(query, ref, metric))
    assert_same(dense, streamed, exact=False)
    gt = GroundTruth.frame_tolerance(100, 300, 2, query_to_ref=np.arange(0, 300, 3))
    m_dense, _, correct_dense = evaluate(dense, gt, recall_at=(1, 5, 10))
    m_streamed, _, correct_streamed = evaluate(streamed, gt, recall_at=(1, 5, 10))
    np.testing.assert_array_equal(correct_streamed, correct_dense)
    for key, value in m_streamed.items():
        if value is not None and key != "auc_pr_multi":
            assert value == pytest.approx(m_dense[key], abs=1e-12), key
    assert 0 < m_dense["recall_at_1"] < 1  # the pair is neither trivial nor hopeless


@pytest.mark.parametrize("name", ["external-descriptors", "cnn", "netvlad", "cosplace"])
def test_every_descriptor_method_streams(monkeypatch, name):
    cls = method_class(name)
    assert cls.streams_scores
    rng = np.random.default_rng(2)
    ref, query = exact_rows(rng, 60), exact_rows(rng, 20)
    method = cls()
    dense, streamed = both(monkeypatch, lambda: method.match(ref, query))
    assert_same(dense, streamed, exact=True)


def test_seqslam_backend_and_precomputed_s_do_not_claim_to_stream():
    assert not method_class("external-similarity").streams_scores
    method = method_class("external-descriptors")(backend="seqslam", ds=4)
    rng = np.random.default_rng(3)
    result = method.match(exact_rows(rng, 30), exact_rows(rng, 30))
    assert result.scores is not None  # the sequence search works on the whole -S


def test_seqslam_backend_past_memory_is_one_line(monkeypatch):
    import vprbench.core.memory as memory
    from vprbench.core.errors import UserError

    monkeypatch.setattr(memory, "mem_available", lambda: 1000)
    method = method_class("external-descriptors")(backend="seqslam", ds=4)
    rng = np.random.default_rng(3)
    with pytest.raises(UserError, match="backend=seqslam needs the whole 30 x 30 score matrix"):
        method.match(exact_rows(rng, 30), exact_rows(rng, 30))
