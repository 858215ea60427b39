"""Streaming evaluation: S in blocks, each query's top-K kept, metrics identical to the dense run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vprbench.algorithms.ranking import top_k
from vprbench.api import streaming
from vprbench.api.streaming import estimate_memory, match_streamed, use_streaming
from vprbench.core.errors import UserError
from vprbench.core.registry import list_methods, method_class
from vprbench.results.retrievals import retrievals
from vprbench.run.runner import run_method

#: metrics the streamed run cannot have (they need every score of S)
NEEDS_S = ("auc_pr_multi",)


def _sad_features(n_ref: int, n_query: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Patch-normalised-like uint8 rows with near-duplicates, so ties and close scores occur."""
    rng = np.random.default_rng(seed)
    ref = rng.integers(120, 135, (n_ref, 64), dtype=np.uint8)
    ref[5] = ref[3]  # a tie between two references for every query
    query = ref[rng.integers(0, n_ref, n_query)].copy()
    query[::2] += rng.integers(0, 3, query[::2].shape, dtype=np.uint8)
    return ref, query


def _method(name: str, **config):
    method = method_class(name)(seed=0, **config)
    method.setup()
    return method


@pytest.mark.parametrize("confidence", ["distance", "ratio"])
@pytest.mark.parametrize("blocks", [(7, 13), (1, 1), (50, 500)])
def test_sad_streamed_equals_dense(confidence, blocks):
    ref, query = _sad_features(61, 37)
    method = _method("sad", confidence=confidence, rwindow=4)
    dense = method.match(ref, query)
    streamed = match_streamed(method, ref, query, k=10, block_query=blocks[0], block_ref=blocks[1])
    assert streamed.scores is None
    np.testing.assert_array_equal(streamed.best, dense.best)
    np.testing.assert_array_equal(streamed.confidence, dense.confidence)
    np.testing.assert_array_equal(streamed.topk, top_k(dense.scores, 10))
    rows = np.arange(len(query))[:, None]
    np.testing.assert_array_equal(streamed.topk_scores, dense.scores[rows, streamed.topk])


def test_sad_ratio_second_pass_when_the_window_holds_the_whole_top_k():
    """With K = 2 and a wide window the second best outside it is never in the top-K."""
    ref, query = _sad_features(40, 20, seed=3)
    method = _method("sad", confidence="ratio", rwindow=12)
    dense = method.match(ref, query)
    streamed = match_streamed(method, ref, query, k=2, block_query=6, block_ref=9)
    np.testing.assert_array_equal(streamed.confidence, dense.confidence)


def test_score_block_is_the_dense_block():
    ref, query = _sad_features(30, 20)
    method = _method("sad")
    dense = method.match(ref, query).scores
    np.testing.assert_array_equal(
        method.score_block(ref, query, slice(3, 11), slice(17, 30)), dense[3:11, 17:30]
    )


def test_executor_may_return_blocks_in_any_order():
    ref, query = _sad_features(45, 33)
    method = _method("sad")

    def backwards(fn, slices):
        return [fn(qs) for qs in reversed(slices)]

    one = match_streamed(method, ref, query, k=5, block_query=4, block_ref=6)
    other = match_streamed(method, ref, query, k=5, block_query=4, block_ref=6, map_blocks=backwards)
    np.testing.assert_array_equal(one.topk, other.topk)


def test_a_lost_block_is_an_error():
    ref, query = _sad_features(20, 20)
    with pytest.raises(RuntimeError, match="came back from no block"):
        match_streamed(_method("sad"), ref, query, block_query=5, map_blocks=lambda fn, s: [fn(s[0])])


def _assert_same_run(dense, streamed, k: int) -> None:
    assert dense.settings["scores"] == "dense" and streamed.settings["scores"] == "streamed"
    for key, value in dense.metrics.items():
        if key in NEEDS_S:
            assert streamed.metrics[key] is None
        else:
            assert streamed.metrics[key] == value, key
    np.testing.assert_array_equal(streamed.result.best, dense.result.best)
    np.testing.assert_array_equal(streamed.result.confidence, dense.result.confidence)
    np.testing.assert_array_equal(streamed.correct, dense.correct)
    a, b = retrievals(dense.result, k), retrievals(streamed.result, k)
    np.testing.assert_array_equal(a.indices, b.indices)
    np.testing.assert_array_equal(a.scores, b.scores)


@pytest.fixture
def small_blocks(monkeypatch):
    """Blocks of a few queries x 16 references, so every run below is many blocks."""
    monkeypatch.setattr(streaming, "MAX_BLOCK_REF", 16)
    monkeypatch.setattr(streaming, "STREAM_BLOCK_BYTES", 16 * 5 * streaming.BLOCK_ENTRY_BYTES)


STREAMING = [n for n in list_methods() if method_class(n).streams]
#: options that change how a streaming method finishes (confidence from more than the top-1)
VARIANTS = {"sad": [{}, {"confidence": "ratio"}]}


def test_the_built_in_streaming_methods():
    assert {"sad", "prior"} <= set(STREAMING)
    assert not {"seqslam", "mpf", "flynet", "flynet+cann", "flynet+rnn", "flynet+seqslam"} & set(STREAMING)


def _dense_and_streamed(name: str, options: dict, pair, tmp_path, recall_at=(1, 5, 10)):
    config = {**method_class(name).conformance_config(tmp_path, pair), **options}
    dense = run_method(name, config, pair, warmup=0, stream=False, recall_at=recall_at)
    streamed = run_method(name, config, pair, warmup=0, stream=True, recall_at=recall_at)
    return dense, streamed


@pytest.mark.parametrize(
    "name,options", [(n, o) for n in STREAMING for o in VARIANTS.get(n, [{}])], ids=lambda v: str(v)
)
def test_every_streaming_method_streams_the_dense_metrics(name, options, small_blocks, tmp_path):
    """A small real pair (100 Nordland summer references, 60 winter queries), many blocks."""
    from vprbench.run.testing import hard_pair

    dense, streamed = _dense_and_streamed(name, options, hard_pair(), tmp_path, (1, 5, 10, 20))
    _assert_same_run(dense, streamed, 20)


@pytest.mark.slow
@pytest.mark.parametrize("name", STREAMING)
def test_every_streaming_method_on_a_gardens_point_slice(name, small_blocks, gardens, tmp_path):
    from vprbench.data.pairing import resolve_pair

    pair = resolve_pair("gardens-point", str(gardens), "day_right", "night_right", None, None, False, {})
    dense, streamed = _dense_and_streamed(name, {}, pair, tmp_path)
    _assert_same_run(dense, streamed, 10)


def test_seqslam_past_the_limit_keeps_its_own_blocks_and_the_metrics(monkeypatch):
    import sys

    from vprbench.run.testing import hard_pair

    seqslam_module = sys.modules[method_class("seqslam").__module__]
    pair = hard_pair()
    dense = run_method("seqslam", {"ds": 6}, pair, warmup=0)
    monkeypatch.setattr(seqslam_module, "KEEP_SCORES_LIMIT", 100)
    lean = run_method("seqslam", {"ds": 6}, pair, warmup=0)
    assert dense.settings["scores"] == "dense" and lean.settings["scores"] == "own blocks"
    assert lean.result.scores is None
    for key, value in dense.metrics.items():
        assert lean.metrics[key] == (None if key in NEEDS_S else value), key


def test_streaming_is_chosen_past_the_limit_only():
    sad = method_class("sad")
    assert not use_streaming(sad, 5000, 5000)
    assert use_streaming(sad, 5001, 5000)
    assert not use_streaming(sad, 10**5, 10**5, asked=False)
    assert use_streaming(sad, 10, 10, asked=True)


def test_stream_asked_of_a_method_that_cannot_is_one_line():
    with pytest.raises(UserError, match="does not stream") as info:
        use_streaming(method_class("flynet+cann"), 10, 10, asked=True)
    assert "\n" not in str(info.value)


def test_memory_estimate_says_streaming():
    sad = method_class("sad")
    big = estimate_memory(sad, 10**5, 10**5, 2048)
    assert big.scores == "streamed" and big.bytes < 4 * 2**30
    assert "streamed" in big.describe()
    dense = estimate_memory(sad, 10**5, 10**5, 2048, stream=False)
    assert dense.scores == "dense" and dense.bytes > 10**10 * 12
    small = estimate_memory(sad, 100, 100, 2048)
    assert small.scores == "dense"  # below the limit S is held whole, as before
    assert estimate_memory(method_class("seqslam"), 10**5, 10**5, 2048).scores == "own blocks"
    assert estimate_memory(method_class("prior"), 10**5, 10**5, 2048).scores == "own blocks"
    assert estimate_memory(method_class("prior"), 10**5, 10**5, 2048, stream=True).scores == "streamed"
    assert estimate_memory(method_class("flynet+cann"), 10**5, 10**5, 2048).scores == "dense"


def test_the_sweep_uses_the_same_estimate():
    from vprbench.sweep.engine import estimate_bytes

    assert (
        estimate_bytes(10**5, 10**5, 2048, "sad")
        == estimate_memory(method_class("sad"), 10**5, 10**5, 2048).bytes
    )
    assert estimate_bytes(10**5, 10**5, 2048, "sad") < estimate_bytes(10**5, 10**5, 2048, "flynet+cann") / 10


# ---- the command line -----------------------------------------------------------------------------


def _cli(capsys, *args: str) -> tuple[int, str, str]:
    from helpers import run_cli

    return run_cli(capsys, *args)


def _one_line(code: int, err: str, *needles: str) -> None:
    from helpers import assert_user_error

    assert_user_error(code, err, *needles)


def test_stream_flag_of_a_method_that_cannot_is_refused_in_one_line(capsys, tmp_path):
    out = tmp_path / "r"
    code, _, err = _cli(
        capsys, "run", "--method", "flynet+cann", "--dataset", "synthetic", "--set", "n=30", "--stream",
        "--output", str(out),
    )  # fmt: skip
    _one_line(code, err, "does not stream", "streams: no")
    assert not out.exists()


def test_a_non_streaming_method_past_memory_is_refused_saying_so(capsys, tmp_path, monkeypatch):
    from vprbench.sweep import engine

    monkeypatch.setattr(engine, "mem_available", lambda: 2 * 2**30)
    out = tmp_path / "r"
    code, _, err = _cli(
        capsys, "run", "--method", "flynet+cann", "--dataset", "synthetic", "--set", "n=20000",
        "--output", str(out),
    )  # fmt: skip
    _one_line(code, err, "GiB of memory", "streams: no", "S held whole")
    assert not out.exists()


def test_a_streaming_method_states_its_streamed_estimate(capsys, tmp_path, monkeypatch):
    from vprbench.sweep import engine

    monkeypatch.setattr(engine, "mem_available", lambda: 2**29)  # less than the bare process
    out = tmp_path / "r"
    code, _, err = _cli(
        capsys, "run", "--method", "sad", "--dataset", "synthetic", "--set", "n=20000", "--output", str(out)
    )
    _one_line(code, err, "GiB of memory", "S streamed in blocks, top-K kept")
    assert not out.exists()


@pytest.mark.slow
def test_run_stream_writes_no_similarity_and_the_dense_metrics(capsys, tmp_path):
    args = ["run", "--method", "sad", "--dataset", "synthetic", "--set", "n=40", "--warmup", "0"]
    code, _, err = _cli(capsys, *args, "--output", str(tmp_path / "dense"))
    assert code == 0, err
    code, _, err = _cli(capsys, *args, "--stream", "--output", str(tmp_path / "streamed"))
    assert code == 0, err
    dense = json.loads((tmp_path / "dense" / "metrics.json").read_text())
    streamed = json.loads((tmp_path / "streamed" / "metrics.json").read_text())
    assert (tmp_path / "dense" / "similarity.npy").exists()
    assert not (tmp_path / "streamed" / "similarity.npy").exists()
    for key in ("auc_pr", "recall_at_1", "recall_at_5", "recall_at_10", "extended_precision", "max_f1"):
        assert streamed[key] == dense[key], key
    assert streamed["auc_pr_multi"] is None and "auc_pr_multi absent" in streamed["similarity_note"]
    config = json.loads((tmp_path / "streamed" / "config.json").read_text())
    assert config["scores"] == "streamed"
    with (
        np.load(tmp_path / "dense" / "retrievals.npz") as a,
        np.load(tmp_path / "streamed" / "retrievals.npz") as b,
    ):
        np.testing.assert_array_equal(a["indices"], b["indices"])
        np.testing.assert_array_equal(a["scores"], b["scores"])


def test_info_says_whether_a_method_streams(capsys):
    code, out, _ = _cli(capsys, "info", "sad")
    assert code == 0 and "streams: yes" in out
    code, out, _ = _cli(capsys, "info", "flynet+cann")
    assert code == 0 and "streams: no" in out


def test_compare_stream_with_robustness_is_refused_in_one_line(capsys, tmp_path):
    out = tmp_path / "c"
    code, _, err = _cli(
        capsys, "compare", "--method", "sad", "--dataset", "synthetic", "--set", "n=30", "--robustness",
        "--stream", "--output", str(out),
    )  # fmt: skip
    _one_line(code, err, "--stream applies to a plain compare")
    assert not out.exists()


@pytest.mark.slow
def test_compare_streams_when_asked(capsys, tmp_path):
    out = tmp_path / "c"
    code, _, err = _cli(
        capsys, "compare", "--method", "sad", "--method", "prior", "--dataset", "synthetic", "--set", "n=30",
        "--warmup", "0", "--stream", "--output", str(out),
    )  # fmt: skip
    assert code == 0, err
    for name in ("sad", "prior"):
        config = json.loads((out / "cells" / name / "config.json").read_text())
        assert config["scores"] == "streamed"
        assert not (out / "cells" / name / "similarity.npy").exists()


def test_a_streamed_run_shows_its_blocks_in_the_progress(small_blocks):
    from vprbench.run.testing import hard_pair

    bars: dict[str, list[int]] = {}

    def factory(description: str, total: int):
        bars[description] = [total, 0]

        def tick(n: int = 1) -> None:
            bars[description][1] += n

        return tick

    run_method("sad", {}, hard_pair(), warmup=0, stream=True, progress=factory)
    blocks = [v for k, v in bars.items() if k.startswith("scoring sad in blocks")]
    assert blocks and blocks[0][0] == 12 and blocks[0][1] == 12  # 60 queries in blocks of 5
