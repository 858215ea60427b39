"""Interchange: retrievals.npz, pairs.txt and descriptors/ read back with plain numpy and text, the
exact top-K of methods that do not keep S, and --json on stdout."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import run_cli, set_args

from vprbench.api.method import MatchResult, ranking_width, top_k
from vprbench.results.cell_index import read_index
from vprbench.results.retrievals import retrievals

SYNTH = ["--dataset", "synthetic", "--set", "n=30", "--warmup", "0"]


def _run(capsys, out, *extra):
    code, stdout, err = run_cli(capsys, "run", *SYNTH, "--output", str(out), *extra)
    assert code == 0, err
    return stdout, err


def test_retrievals_and_pairs_read_back_with_numpy_and_text(tmp_path, capsys):
    out = tmp_path / "r"
    _run(capsys, out, "--recall-at", "1,3,7")
    S = np.load(out / "similarity.npy")
    with np.load(out / "retrievals.npz") as npz:
        got = {key: npz[key] for key in npz.files}
    assert int(got["k"]) == 7 and got["indices"].shape == (30, 7) and got["indices"].dtype == np.int64
    assert got["scores"].dtype == np.float32
    want = np.argsort(-S, axis=1, kind="stable")[:, :7]  # the spec's tie rule
    assert np.array_equal(got["indices"], want)
    assert np.array_equal(got["scores"], np.take_along_axis(S, want, axis=1))
    config = json.loads((out / "config.json").read_text())
    assert config["top_k"] == 7
    lines = (out / "pairs.txt").read_text().splitlines()
    q_names, r_names = list(got["query_names"]), list(got["reference_names"])
    assert len(lines) == 30 * 7
    assert lines[:7] == [f"{q_names[0]} {r_names[r]}" for r in want[0]]
    assert [line.split() for line in lines[-7:]] == [[q_names[29], r_names[r]] for r in want[29]]


def test_top_k_option_sets_the_width_of_both_files(tmp_path, capsys):
    out = tmp_path / "r"
    _run(capsys, out, "--top-k", "3")
    with np.load(out / "retrievals.npz") as npz:
        assert npz["indices"].shape == (30, 3)
    assert len((out / "pairs.txt").read_text().splitlines()) == 90
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["recall_at_10"] is not None  # the recall@K are computed as before
    code, _, err = run_cli(capsys, "run", *SYNTH, "--top-k", "0", "--output", str(tmp_path / "x"))
    assert code == 2 and "--top-k" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_pairs_names_are_relative_to_the_traverse_folders(tmp_path, capsys, tiny_folders):
    ref, query = tiny_folders
    out = tmp_path / "r"
    code, _, err = run_cli(
        capsys,
        *["run", "--reference", str(ref), "--query", str(query), "--tolerance", "1", "--warmup", "0"]
        + ["--top-k", "2", "--output", str(out)],
    )
    assert code == 0, err
    pairs = [line.split(" ") for line in (out / "pairs.txt").read_text().splitlines()]
    assert len(pairs) == 24 and all(len(p) == 2 for p in pairs)
    assert {q for q, _ in pairs} == {f"{i}.png" for i in range(12)}
    assert all((ref / r).is_file() and (query / q).is_file() for q, r in pairs)  # hloc: names under a root


@pytest.mark.parametrize("seed", range(4))
def test_top_k_without_scores_is_exact_and_carries_its_scores(seed):
    """A result that does not keep S ranks ranking_width() references itself; retrievals from it
    equal those from the full S, ties included."""
    rng = np.random.default_rng(seed)
    S = rng.integers(0, 5, size=(23, 41)).astype(np.float32)  # many ties
    with ranking_width(30):
        lean = MatchResult.from_scores(S, keep_scores=False)
    full = MatchResult.from_scores(S)
    a, b = retrievals(lean, 30), retrievals(full, 30)
    assert lean.scores is None and lean.topk.shape == (23, 30)
    assert np.array_equal(a.indices, b.indices) and np.array_equal(a.scores, b.scores)
    assert np.array_equal(a.indices, top_k(S, 30))
    with ranking_width(3):  # never fewer than TOP_K
        assert MatchResult.from_scores(S, keep_scores=False).topk.shape[1] == 10


def test_seqslam_top_k_without_scores_equals_the_kept_scores():
    from vprbench.api.seqsearch import seqslam_match

    rng = np.random.default_rng(1)
    n = 60
    D = rng.random((n, n)).astype(np.float32)
    D[np.arange(n), np.arange(n)] -= 0.5  # a diagonal to follow
    with ranking_width(25):
        kept = seqslam_match(D, ds=6, keep_scores=True)
        lean = seqslam_match(D, ds=6, keep_scores=False)
    assert lean.scores is None
    a, b = retrievals(lean, 25), retrievals(kept, 25)
    matched = kept.best >= 0
    assert np.array_equal(a.indices, b.indices)
    assert np.array_equal(a.scores[matched], b.scores[matched])
    assert (a.indices[~matched] == -1).all() and (a.scores[~matched] == -np.inf).all()


@pytest.mark.slow
def test_descriptors_round_trip_from_external_descriptors(tmp_path, capsys):
    rng = np.random.default_rng(0)
    ref, query = rng.normal(size=(30, 16)), rng.normal(size=(30, 16))
    np.save(tmp_path / "ref.npy", ref)
    np.save(tmp_path / "query.npy", query)
    out = tmp_path / "r"
    _run(
        capsys,
        out,
        *["--method", "external-descriptors", "--set", f"ref_descriptors={tmp_path / 'ref.npy'}"]
        + ["--set", f"query_descriptors={tmp_path / 'query.npy'}"],
    )
    back_ref, back_query = (
        np.load(out / "descriptors" / "reference.npy"),
        np.load(out / "descriptors" / "query.npy"),
    )
    assert back_ref.dtype == np.float32 and back_query.dtype == np.float32
    assert np.array_equal(back_ref, ref.astype(np.float32)) and np.array_equal(
        back_query, query.astype(np.float32)
    )
    assert json.loads((out / "config.json").read_text())["descriptors"] is True
    out2 = tmp_path / "r2"
    _run(
        capsys,
        out2,
        *["--method", "external-descriptors", "--set", f"ref_descriptors={tmp_path / 'ref.npy'}"]
        + ["--set", f"query_descriptors={tmp_path / 'query.npy'}", "--no-descriptors"],
    )
    assert not (out2 / "descriptors").exists()
    assert json.loads((out2 / "config.json").read_text())["descriptors"] is False


def test_flynet_writes_its_fna_codes_and_sad_writes_none(tmp_path, capsys):
    out = tmp_path / "f"
    _run(capsys, out, "--method", "flynet", "--set", "epochs=5")
    codes = np.load(out / "descriptors" / "reference.npy")
    assert codes.shape == (30, 64) and codes.dtype == np.float32
    assert set(np.unique(codes)) <= {0.0, 1.0} and (codes.sum(axis=1) == 32).all()  # WTA keeps 50%
    out = tmp_path / "s"
    _run(capsys, out, "--method", "sad")
    assert not (out / "descriptors").exists()


# ---- --json ---------------------------------------------------------------------------------------


def test_run_json_is_one_document_with_the_report_rows(tmp_path, capsys):
    out = tmp_path / "r"
    stdout, err = _run(capsys, out, "--json")
    doc = json.loads(stdout)
    assert doc["schema"] == "vprbench-cli" and doc["schema_version"] == 1 and doc["command"] == "run"
    assert doc["output"] == str(out)
    assert str(out / "retrievals.npz") in doc["written"] and str(out / "metrics.json") in doc["written"]
    metrics = json.loads((out / "metrics.json").read_text())
    (row,) = doc["rows"]
    assert row["auc_pr"] == pytest.approx(metrics["auc_pr"]) and row["method"] == "sad"
    code, report, _ = run_cli(capsys, "report", str(out), "--format", "json")
    assert code == 0 and json.loads(report) == doc["rows"]  # the same shapes as report --format json
    assert "AUC-PR" in err  # the table went to stderr


def test_check_json(capsys):
    code, stdout, _ = run_cli(capsys, "check", "prior", "--json")
    doc = json.loads(stdout)
    assert doc["command"] == "check" and doc["failed"] == 0 and doc["passed"] == len(doc["rows"]) > 0
    assert {"kind", "name", "check", "passed", "error"} <= set(doc["rows"][0])
    assert code == 0


@pytest.mark.slow
def test_compare_json_rows_are_the_report_rows(tmp_path, capsys):
    out = tmp_path / "c"
    code, stdout, err = run_cli(
        capsys, "compare", "--method", "sad", "--method", "prior", *SYNTH, "--output", str(out), "--json"
    )
    assert code == 0, err
    doc = json.loads(stdout)
    assert doc["command"] == "compare" and doc["output"] == str(out)
    assert {r["method"] for r in doc["rows"]} == {"sad", "prior"}
    (sad,) = [c for c in read_index(out).cells if c.method == "sad"]
    assert str(out / "report.md") in doc["written"]
    assert str(out / "cells" / sad.folder / "pairs.txt") in doc["written"]
    code, report, _ = run_cli(capsys, "report", str(out), "--format", "json")
    assert json.loads(report) == doc["rows"]
    assert "AUC-PR" in err and "wrote" in err


def test_descriptors_count_in_the_free_space_check(tmp_path, capsys, monkeypatch):
    """descriptors/ is checked against the free space once its size is known, before anything of
    the run folder is written: one line, and no folder left."""
    import vprbench.results.exports

    monkeypatch.setattr(vprbench.results.exports, "descriptor_bytes", lambda run: 1 << 60)
    rng = np.random.default_rng(0)
    np.save(tmp_path / "ref.npy", rng.normal(size=(30, 4)))
    np.save(tmp_path / "query.npy", rng.normal(size=(30, 4)))
    out = tmp_path / "r"
    files = set_args(ref_descriptors=tmp_path / "ref.npy", query_descriptors=tmp_path / "query.npy")
    args = ("run", *SYNTH, "--method", "external-descriptors", *files, "--output", str(out))
    code, _, err = run_cli(capsys, *args)
    assert code == 2 and "space" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    code, _, err = run_cli(capsys, *args, "--no-descriptors")
    assert code == 0, err  # without descriptors/ the run fits


@pytest.mark.slow
def test_cnn_descriptors_reproduce_its_scores(tmp_path, tiny_folders, monkeypatch):
    from vprbench.algorithms.backbones import save_random_weights
    from vprbench.algorithms.descriptors import descriptor_similarity
    from vprbench.data.dataset import folder_pair
    from vprbench.run.runner import run_method

    monkeypatch.setenv("VPRBENCH_CACHE", str(tmp_path / "cache"))
    weights = save_random_weights("resnet18", tmp_path / "resnet18.pth")
    config = {"arch": "resnet18", "weights": str(weights), "width": 64, "height": 64}
    run = run_method("cnn", config, folder_pair(*tiny_folders, tolerance=0), warmup=0)
    ref, query = run.descriptors
    assert ref.shape == (12, 512) and query.shape == (12, 512) and ref.dtype == np.float32
    S = descriptor_similarity(query, ref, "cosine").astype(np.float32)
    assert np.allclose(S, run.result.scores, atol=1e-6)  # the descriptors are the ones it matched
