"""The command line as a user meets it: outputs, the run contract, and one-line errors."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_user_error, pair_args, run_cli, run_compare

from vprbench.results.evaluate import auc_pr, average_precision, max_f1, pr_curve, recall_at_100_precision


def test_list_and_info(capsys):
    code, out, _ = run_cli(capsys, "list", "--json")
    data = json.loads(out)
    assert code == 0 and "sad" in [m["name"] for m in data["methods"]]
    assert {"nordland-100", "synthetic", "gardens-point"} <= {d["name"] for d in data["datasets"]}
    code, out, _ = run_cli(capsys, "info", "sad", "--json")
    info = json.loads(out)
    assert info["defaults"]["width"] == 64 and info["stages"] == ["extract", "match"]
    assert set(info["model"]) >= {"params", "layers", "neurons"}
    code, out, _ = run_cli(capsys, "info", "nordland-100")
    assert code == 0 and "summer" in out


def test_run_without_options_uses_embedded_pair(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli(capsys, "run", "--warmup", "0")
    assert code == 0, err
    assert "nordland-100:summer->winter" in out and "AUC-PR" in out
    runs = list((tmp_path / "runs").iterdir())
    assert len(runs) == 1
    assert {p.name for p in runs[0].iterdir()} == {
        "config.json",
        "metrics.json",
        "matches.csv",
        "ground_truth.npz",
        "unmatched.npy",
        "similarity.npy",
        "pr_curve.csv",
        "pr_curve.png",
        "pr_curve_multi.csv",
        "retrievals.npz",
        "pairs.txt",
        ".vprbench-result",
    }


def _check_metrics_follow_from_matches(folder: Path, tolerance: int, n_ref: int) -> dict:
    metrics = json.loads((folder / "metrics.json").read_text())
    rows = list(csv.DictReader(open(folder / "matches.csv")))
    q = np.array([int(r["query_index"]) for r in rows])
    b = np.array([int(r["ref_index"]) for r in rows])
    s = np.array([float(r["score"]) for r in rows])
    c = np.array([r["correct"] == "1" for r in rows])
    assert (q == np.arange(len(rows))).all()
    # correctness recomputed from the ground truth, then every metric from the spec
    assert ((np.abs(b - q) <= tolerance) & (b >= 0) == c).all()
    curve = pr_curve(c, s, len(rows))
    assert metrics["recall_at_1"] == pytest.approx(c.mean())
    assert metrics["auc_pr"] == pytest.approx(auc_pr(curve))
    assert metrics["average_precision"] == pytest.approx(average_precision(curve))
    assert metrics["max_f1"] == pytest.approx(max_f1(curve))
    assert metrics["recall_at_100_precision"] == pytest.approx(recall_at_100_precision(curve))
    S = np.load(folder / "similarity.npy")
    assert S.shape == (len(rows), n_ref) and S.dtype == np.float32
    assert (S.argmax(axis=1) == b).all()
    top5 = np.argsort(-S, axis=1)[:, :5]
    assert metrics["recall_at_5"] == pytest.approx(
        (np.abs(top5 - q[:, None]) <= tolerance).any(axis=1).mean()
    )
    pr = list(csv.DictReader(open(folder / "pr_curve.csv")))
    assert pr[0]["threshold"] == "inf" and float(pr[0]["precision"]) == 1.0 and float(pr[0]["recall"]) == 0.0
    config = json.loads((folder / "config.json").read_text())
    assert config["method"]["name"] == "sad" and config["seed"] == 0
    assert {"vprbench", "python", "numpy", "torch", "cpu", "date"} <= set(config["provenance"])
    t = metrics["timing"]
    assert t["per_query_s"] == pytest.approx((t["extract_s"] + t["match_s"]) / len(rows))
    assert {"params", "layers", "neurons"} <= set(metrics["model"])
    return metrics


@pytest.mark.slow
def test_run_on_gardens_point_writes_consistent_files(capsys, tmp_path, gardens):
    out = tmp_path / "gp"
    code, stdout, err = run_cli(
        capsys,
        "run",
        "--method",
        "sad",
        *pair_args(gardens / "day_right", gardens / "night_right", 2),
        "--output",
        str(out),
        "--repeats",
        "2",
    )
    assert code == 0, err
    metrics = _check_metrics_follow_from_matches(out, 2, 200)
    assert metrics["n_queries"] == 200 and metrics["timing"]["repeats"] == 2
    assert 0.0 < metrics["recall_at_1"] < 1.0


def test_output_is_never_silently_overwritten(capsys, tiny_folders, tmp_path):
    ref, qry = tiny_folders
    out = tmp_path / "out"
    args = ["run", "--reference", str(ref), "--query", str(qry), "--tolerance", "0", "--output", str(out)]
    assert run_cli(capsys, *args)[0] == 0
    before = (out / "metrics.json").read_text()
    code, _, err = run_cli(capsys, *args)
    assert_user_error(code, err, "already holds results", "--force")
    assert (out / "metrics.json").read_text() == before
    code, _, err = run_cli(capsys, *args, "--force", "--set", "confidence=ratio")
    assert code == 0, err
    assert json.loads((out / "config.json").read_text())["method"]["config"]["confidence"] == "ratio"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")]  # no temporary leftovers


@pytest.mark.slow
def test_compare_and_report(capsys, tiny_folders, tmp_path):
    ref, qry = tiny_folders
    out = tmp_path / "cmp"
    code, stdout, err = run_compare(capsys, out, ref, qry, ("sad",))
    assert code == 0, err
    assert [p.name for p in out.iterdir() if p.is_dir()] == ["cells"]
    assert [p.name for p in (out / "cells").iterdir()] == ["sad"]
    assert (
        (out / "report.md").is_file() and (out / "summary.csv").is_file() and (out / "index.json").is_file()
    )
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert {"dataset", "method", "metric", "value"} <= set(rows[0])
    assert any(r["metric"] == "auc_pr" and r["method"] == "sad" for r in rows)
    code, md, err = run_cli(capsys, "report", str(out))
    assert code == 0 and "| sad |" in md.replace("|  sad", "| sad")
    code, js, _ = run_cli(capsys, "report", str(out / "cells" / "sad"), "--format", "json")
    assert json.loads(js)[0]["method"] == "sad"
    target = tmp_path / "r.csv"
    assert run_cli(capsys, "report", str(out), "--format", "csv", "--output", str(target))[0] == 0
    code, _, err = run_cli(capsys, "report", str(out), "--format", "csv", "--output", str(target))
    assert_user_error(code, err, "exists")


# ---- bad input: one line, non-zero exit, no traceback, nothing written ---------------------------


def _bad(capsys, tmp_path, *args):
    out = tmp_path / "never"
    code, _, err = run_cli(capsys, "run", *args, "--output", str(out))
    assert not out.exists()
    return code, err


def test_missing_and_empty_folders(capsys, tmp_path, tiny_folders):
    ref, _ = tiny_folders
    code, err = _bad(
        capsys, tmp_path, "--reference", str(tmp_path / "nope"), "--query", str(ref), "--tolerance", "1"
    )
    assert_user_error(code, err, "does not exist")
    (tmp_path / "empty").mkdir()
    code, err = _bad(
        capsys, tmp_path, "--reference", str(ref), "--query", str(tmp_path / "empty"), "--tolerance", "1"
    )
    assert_user_error(code, err, "holds no images")


def test_corrupt_image(capsys, tmp_path, tiny_folders):
    ref, qry = tiny_folders
    (qry / "5.png").write_bytes(b"this is not a png")
    code, err = _bad(
        capsys, tmp_path, "--reference", str(ref), "--query", str(qry), "--tolerance", "1", "--no-cache"
    )
    assert_user_error(code, err, "could not decode image", "5.png")


def test_non_image_files_are_skipped_with_a_warning(capsys, tmp_path, tiny_folders):
    ref, qry = tiny_folders
    (qry / "notes.txt").write_text("hello")
    code, _, err = run_cli(
        capsys,
        "run",
        *pair_args(ref, qry),
        "--output",
        str(tmp_path / "ok"),
        "--warmup",
        "0",
    )
    assert code == 0 and "warning:" in err and "notes.txt" in err


def test_different_lengths_under_frame_tolerance(capsys, tmp_path, tiny_folders):
    ref, qry = tiny_folders
    (qry / "11.png").unlink()
    code, err = _bad(capsys, tmp_path, "--reference", str(ref), "--query", str(qry), "--tolerance", "1")
    assert_user_error(code, err, "12", "11", "--ground-truth")


def test_ground_truth_wrong_shape_out_of_range_and_evil(capsys, tmp_path, tiny_folders):
    ref, qry = tiny_folders
    np.save(tmp_path / "shape.npy", np.eye(5, dtype=bool))
    code, err = _bad(capsys, tmp_path, *pair_args(ref, qry, ground_truth=tmp_path / "shape.npy"))
    assert_user_error(code, err, "shape (5, 5)")
    (tmp_path / "range.csv").write_text("0,0\n1,40\n")
    code, err = _bad(capsys, tmp_path, *pair_args(ref, qry, ground_truth=tmp_path / "range.csv"))
    assert_user_error(code, err, "reference 40")

    class Evil:
        def __reduce__(self):
            return (os.system, ("touch " + str(tmp_path / "pwned"),))

    arr = np.empty((1, 2), dtype=object)
    arr[0, 0], arr[0, 1] = 0, Evil()
    np.save(tmp_path / "evil.npy", arr, allow_pickle=True)
    code, err = _bad(capsys, tmp_path, *pair_args(ref, qry, ground_truth=tmp_path / "evil.npy"))
    assert_user_error(code, err, "refused")
    assert not (tmp_path / "pwned").exists()


def test_unknown_method_dataset_and_set_keys(capsys, tmp_path):
    code, err = _bad(capsys, tmp_path, "--method", "nosuch")
    assert_user_error(code, err, "unknown method 'nosuch'", "sad")
    code, err = _bad(capsys, tmp_path, "--dataset", "nosuch")
    assert_user_error(code, err, "unknown dataset 'nosuch'", "nordland-100")
    code, err = _bad(capsys, tmp_path, "--set", "frobnicate=3")
    assert_user_error(code, err, "no such option", "method.width")
    code, err = _bad(capsys, tmp_path, "--set", "width")
    assert_user_error(code, err, "key=value")
    code, err = _bad(capsys, tmp_path, "--set", "width=wide")
    assert_user_error(code, err, "expects an integer")
    code, err = _bad(capsys, tmp_path, "--set", "model.width=3")
    assert_user_error(code, err, "prefix")
    code, err = _bad(capsys, tmp_path, "--dataset", "gardens-point")
    assert_user_error(code, err, "--root")


def test_folders_need_ground_truth(capsys, tmp_path, tiny_folders):
    ref, qry = tiny_folders
    code, err = _bad(capsys, tmp_path, "--reference", str(ref), "--query", str(qry))
    assert_user_error(code, err, "--tolerance")
    code, err = _bad(capsys, tmp_path, "--reference", str(ref))
    assert_user_error(code, err, "--query")


@pytest.mark.slow
def test_seed_reaches_the_dataset_and_the_resampling_unless_set_apart(capsys, tmp_path):
    def dataset_options(*extra: str) -> dict:
        out = tmp_path / f"s{len(list(tmp_path.iterdir()))}"
        code, _, err = run_cli(
            capsys,
            "run",
            "--dataset",
            "synthetic",
            "--set",
            "n=40",
            "--set",
            "drop=0.1",
            "--warmup",
            "0",
            "--output",
            str(out),
            *extra,
        )
        assert code == 0, err
        config = json.loads((out / "config.json").read_text())
        return config["dataset"]

    seeded = dataset_options("--seed", "5")
    assert seeded["options"]["seed"] == 5 and seeded["resample"]["resample_seed"] == 5
    apart = dataset_options("--seed", "5", "--set", "dataset.seed=2", "--set", "resample_seed=3")
    assert apart["options"]["seed"] == 2 and apart["resample"]["resample_seed"] == 3


@pytest.mark.slow
def test_a_run_that_cannot_fit_in_memory_is_refused_before_any_work(capsys, tmp_path):
    out = tmp_path / "huge"
    code, _, err = run_cli(
        capsys, "run", "--dataset", "synthetic", "--set", "n=1000000", "--no-stream", "--output", str(out)
    )
    assert_user_error(code, err, "GiB of memory", "1000000 queries", "S held whole")
    assert code == 2 and not out.exists()
