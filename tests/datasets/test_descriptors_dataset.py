"""--dataset descriptors: a pair of descriptor files and ground truth alone, run end to end, dense and
streamed, and refused in one line when a file is wrong."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_user_error, run_cli

import vprbench.api.method as method_module
from vprbench.api.descriptor_match import match_descriptor_sets
from vprbench.datasets.descriptors import Descriptors
from vprbench.groundtruth.groundtruth import GroundTruth
from vprbench.results.evaluate import evaluate


@pytest.fixture
def root(tmp_path: Path) -> Path:
    """60 references 1 m apart, 30 noisy queries of every second place (0.4 m off)."""
    rng = np.random.default_rng(3)
    root = tmp_path / "d"
    root.mkdir()
    places = rng.standard_normal((60, 24)).astype(np.float32)
    np.save(root / "reference.npy", places)
    np.save(root / "query.npy", places[::2] + 1.5 * rng.standard_normal((30, 24)).astype(np.float32))
    np.save(root / "reference_positions.npy", np.stack([np.arange(60.0), np.zeros(60)], axis=1))
    np.save(root / "query_positions.npy", np.stack([np.arange(0.0, 60, 2) + 0.4, np.zeros(30)], axis=1))
    return root


def run(capsys, root: Path, out: Path, *extra: str) -> tuple[int, str, str]:
    return run_cli(
        capsys,
        "run",
        "--dataset",
        "descriptors",
        "--root",
        str(root),
        "--method",
        "external-descriptors",
        "--tolerance",
        "1.5",
        "--output",
        str(out),
        *extra,
    )


def test_run_equals_direct_evaluation_dense_and_streamed(capsys, root, tmp_path, monkeypatch):
    code, _, err = run(capsys, root, tmp_path / "dense")
    assert code == 0, err
    dense = json.loads((tmp_path / "dense" / "metrics.json").read_text())
    assert (tmp_path / "dense" / "similarity.npy").is_file()
    ref, query = np.load(root / "reference.npy"), np.load(root / "query.npy")
    gt = GroundTruth.distance_tolerance(
        np.load(root / "query_positions.npy"), np.load(root / "reference_positions.npy"), 1.5
    )
    want, _, _ = evaluate(match_descriptor_sets(query, ref), gt, recall_at=(1, 5, 10))
    assert 0 < want["recall_at_1"] < 1
    for key in ("auc_pr", "recall_at_1", "recall_at_5", "recall_at_10", "max_f1", "auc_pr_multi"):
        assert dense[key] == pytest.approx(want[key], abs=1e-12), key

    monkeypatch.setattr(method_module, "KEEP_SCORES_LIMIT", 0)  # S never kept: the streamed path
    code, _, err = run(capsys, root, tmp_path / "streamed")
    assert code == 0, err
    streamed = json.loads((tmp_path / "streamed" / "metrics.json").read_text())
    assert not (tmp_path / "streamed" / "similarity.npy").exists()
    for key in ("auc_pr", "average_precision", "recall_at_1", "recall_at_5", "recall_at_10", "max_f1"):
        assert streamed[key] == pytest.approx(dense[key], abs=1e-12), key
    with (
        np.load(tmp_path / "dense" / "retrievals.npz") as a,
        np.load(tmp_path / "streamed" / "retrievals.npz") as b,
    ):
        np.testing.assert_array_equal(a["indices"], b["indices"])
        np.testing.assert_allclose(a["scores"], b["scores"], rtol=0, atol=2e-6)


def test_ground_truth_file_instead_of_positions(capsys, root, tmp_path):
    (root / "reference_positions.npy").unlink()
    (root / "query_positions.npy").unlink()
    (root / "ground_truth.csv").write_text("".join(f"{q},{2 * q}\n" for q in range(30)))
    code, _, err = run(capsys, root, tmp_path / "o")
    assert code == 0, err
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    ds = Descriptors(root=root)
    pair = ds.pair()
    assert pair.ground_truth.refs(7).tolist() == [14] and metrics["n_queries"] == 30
    assert pair.config["tolerance_unit"] == "file" and pair.config["ground_truth_file"].endswith(".csv")


def test_positions_as_csv_with_header(root):
    (root / "query_positions.npy").unlink()
    q = np.stack([np.arange(0.0, 60, 2) + 0.4, np.zeros(30)], axis=1)
    (root / "q.csv").write_text("x,y\n" + "".join(f"{a},{b}\n" for a, b in q))
    pair = Descriptors(root=root, query_positions="q.csv").pair(tolerance=1.5)
    np.testing.assert_array_equal(pair.query.positions, q)
    assert pair.ground_truth.refs(3).tolist() == [5, 6, 7]


@pytest.mark.parametrize(
    "damage, needles",
    [
        (lambda r: (r / "query.npy").unlink(), ["query descriptors", "do not exist"]),
        (lambda r: np.save(r / "query.npy", np.zeros(30)), ["have shape (30,)", "expected (N, D)"]),
        (lambda r: np.save(r / "query.npy", np.zeros((30, 24), complex)), ["complex128", "real"]),
        (lambda r: np.save(r / "query.npy", np.zeros((30, 7), np.float32)), ["24 wide", "query ones 7"]),
        (lambda r: (r / "query.npy").write_text("not an array"), ["not a numeric .npy"]),
        (lambda r: np.save(r / "query_positions.npy", np.zeros((29, 2))), ["(29, 2)", "expected (30, 2)"]),
        (lambda r: (r / "query_positions.npy").unlink(), ["no ground truth", "query_positions.npy"]),
    ],
)
def test_bad_files_are_one_line(capsys, root, tmp_path, damage, needles):
    damage(root)
    code, _, err = run(capsys, root, tmp_path / "o")
    assert_user_error(code, err, *needles)
    assert not (tmp_path / "o").exists()


def test_nan_descriptor_and_image_method_refused(capsys, root, tmp_path):
    q = np.load(root / "query.npy")
    q[4, 2] = np.nan
    np.save(root / "query.npy", q)
    code, _, err = run(capsys, root, tmp_path / "o")
    assert_user_error(code, err, "NaN or inf", "rows 4")
    code, _, err = run_cli(
        capsys, "run", "--dataset", "descriptors", "--root", str(root), "--output", str(tmp_path / "p")
    )
    assert_user_error(code, err, "descriptors, not images", "external-descriptors")
