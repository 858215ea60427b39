"""Query resampling, the prior control and the robustness report."""

import numpy as np
import pytest

from vprbench.core.errors import UserError
from vprbench.core.registry import get_dataset
from vprbench.data.resample import query_indices, resample_pair, select_queries
from vprbench.data.traverse import DatasetPair, Traverse
from vprbench.groundtruth.groundtruth import GroundTruth
from vprbench.run.runner import run_method


def toy_pair(n=20, tolerance=1):
    frames = [f"f{i}" for i in range(n)]
    loader = lambda i: np.full((4, 8), i, dtype=np.uint8)  # noqa: E731
    ref = Traverse("ref", frames, loader=loader, source_key="toy-ref")
    qry = Traverse("qry", frames, loader=loader, source_key="toy-qry")
    return DatasetPair("toy", ref, qry, GroundTruth.frame_tolerance(n, n, tolerance))


@pytest.mark.parametrize(
    "options, expected",
    [
        ({"speed": 2.0}, [0, 2, 4, 6, 8]),
        ({"speed": 0.5}, [0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9]),
        ({"speed": 1.5}, [0, 1, 3, 4, 6, 7, 9]),
        ({"offset": 7}, [7, 8, 9]),
        ({"offset": 2, "speed": 3.0}, [2, 5, 8]),
        ({"reverse": True}, [9, 8, 7, 6, 5, 4, 3, 2, 1, 0]),
    ],
)
def test_indices(options, expected):
    assert query_indices(10, options).tolist() == expected


def test_pauses_repeat_frames_and_drop_removes_them_seeded():
    idx = query_indices(30, {"pauses": 2, "pause_length": 4, "resample_seed": 5})
    assert idx.size == 38 and (np.diff(idx) >= 0).all() and (np.diff(idx) == 0).sum() == 8
    again = query_indices(30, {"pauses": 2, "pause_length": 4, "resample_seed": 5})
    assert idx.tolist() == again.tolist()
    other = query_indices(30, {"pauses": 2, "pause_length": 4, "resample_seed": 6})
    assert idx.tolist() != other.tolist()
    dropped = query_indices(200, {"drop": 0.25, "resample_seed": 1})
    assert 120 < dropped.size < 180 and len(set(dropped.tolist())) == dropped.size
    assert dropped.tolist() == query_indices(200, {"drop": 0.25, "resample_seed": 1}).tolist()


def test_bad_resampling_options():
    with pytest.raises(UserError, match=r"'speed' must be in \[0.01, 1000\]"):
        query_indices(10, {"speed": 0})
    with pytest.raises(UserError, match="offset must be within"):
        query_indices(10, {"offset": 10})
    with pytest.raises(UserError, match=r"'drop' must be in \[0, 0.99\]"):
        query_indices(10, {"drop": 1.0})
    with pytest.raises(UserError, match="would have 10,000,100 frames"):
        query_indices(100, {"pauses": 100_000, "pause_length": 100_000})


def test_ground_truth_follows_the_original_frames():
    pair = toy_pair(10, tolerance=1)
    for options in ({"speed": 2.0}, {"reverse": True}, {"offset": 3}, {"pauses": 1, "pause_length": 2}):
        new = resample_pair(pair, options)
        idx = new.query.original_index
        assert len(new.query) == idx.size == new.ground_truth.n_query
        for k, orig in enumerate(idx):
            assert new.ground_truth.refs(k).tolist() == [r for r in range(10) if abs(r - orig) <= 1]
            assert new.query.load(k)[0, 0] == orig  # the frame shown is the original frame
    assert resample_pair(pair, {}) is pair


def test_select_queries_on_explicit_and_distance_ground_truth():
    gt = GroundTruth.from_sets([[0], [1, 2], [], [3]], 4)
    sel = select_queries(gt, np.array([3, 1, 1, 2]))
    assert [sel.refs(q).tolist() for q in range(4)] == [[3], [1, 2], [1, 2], []]
    syn = get_dataset("synthetic", n=40).pair()
    new = resample_pair(syn, {"speed": 2.0})
    recomputed = GroundTruth.distance_tolerance(new.query.positions, new.reference.positions, 2.0)
    assert new.ground_truth.to_matrix().tolist() == recomputed.to_matrix().tolist()


@pytest.fixture(scope="module")
def nordland():
    return get_dataset("nordland-100").pair("summer", "fall")


def test_prior_is_high_on_an_aligned_pair_and_near_chance_reversed(nordland):
    aligned = run_method("prior", {}, nordland, warmup=0)
    assert aligned.metrics["recall_at_1"] > 0.95 and aligned.metrics["auc_pr"] > 0.95
    reverse = run_method("prior", {}, resample_pair(nordland, {"reverse": True}), warmup=0)
    # chance for tolerance 2 on 100 places is about 5/100
    assert reverse.metrics["recall_at_1"] < 0.1 and reverse.metrics["auc_pr"] < 0.1
    assert (np.diff(aligned.result.confidence) < 0).all()  # trust decays from the start


def test_prior_finds_an_offset_start(nordland):
    run = run_method("prior", {"k": 10}, resample_pair(nordland, {"offset": 30}), warmup=0)
    assert run.result.best[0] == pytest.approx(30, abs=2)
    assert run.metrics["recall_at_1"] > 0.9


@pytest.mark.slow
def test_robustness_report(tmp_path, nordland):
    from vprbench.run.robustness import derived, markdown, method_set, plot, run_robustness

    names = method_set(["sad"])
    assert names == ["sad", "prior"]
    small = DatasetPair(nordland.dataset, nordland.reference, nordland.query, nordland.ground_truth)
    result = run_robustness(names, {}, small, seed=0, repeats=1, warmup=0, use_cache=True)
    table = result.table
    assert set(table["condition"]) == {
        "original",
        "speed 0.5",
        "speed 1.5",
        "speed 2",
        "offset 25",
        "pauses",
        "reverse",
    }
    auc = table[table.metric == "auc_pr"].set_index(["condition", "name"])["value"]
    assert auc[("original", "prior")] > 0.95 and auc[("reverse", "prior")] < 0.1
    assert auc[("reverse", "sad")] == pytest.approx(auc[("original", "sad")])  # order does not matter
    extra = derived(table)
    drop = extra[(extra.metric == "auc_pr_drop") & (extra.name == "prior") & (extra.condition == "reverse")]
    assert drop["value"].iloc[0] > 0.85
    text = markdown(table, "nordland")
    assert "## auc_pr" in text and "| prior |" in text
    plot(table, tmp_path / "r.png", "nordland")
    assert (tmp_path / "r.png").stat().st_size > 1000
