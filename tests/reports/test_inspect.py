"""``vprbench inspect``: the queries it picks, the pictures it writes, and its one-line errors."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import SWAPPED, assert_user_error, run_cli, run_compare

from vprbench.groundtruth.groundtruth import GroundTruth
from vprbench.groundtruth.truth_file import read_truth
from vprbench.results.cell_index import cell_folder, read_index
from vprbench.results.inspection import load_run, nearest_true, select

FILES = ("inspect_failures.png", "inspect_successes.png", "inspect_scores.png", "inspect.md")


def _matches(folder: Path) -> list[dict]:
    with open(folder / "matches.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _png_size(path: Path) -> tuple[int, int]:
    import cv2

    image = cv2.imread(str(path))
    assert image is not None, f"{path} is not a readable PNG"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return image.shape[1], image.shape[0]


def _md_rows(text: str, section: str) -> list[list[str]]:
    part = text.split(f"## {section}")[1].split("\n## ")[0]
    rows = [line.strip("|").split("|") for line in part.splitlines() if line.startswith("| ")]
    return [[c.strip() for c in r] for r in rows[1:]]  # without the header


def test_config_records_traverse_files(run_dir, colour_pair):
    record = json.loads((run_dir / "config.json").read_text())["traverses"]
    assert record["reference"]["folder"] == str(colour_pair[0])
    assert record["query"]["files"] == [f"{i}.png" for i in range(12)]


@pytest.mark.slow
def test_inspect_writes_pictures_of_the_most_confident_failures(capsys, run_dir):
    code, out, err = run_cli(capsys, "inspect", str(run_dir), "--n", "2")
    assert code == 0, err
    for name in FILES:
        assert (run_dir / name).is_file() and name in out
    rows = _matches(run_dir)
    wrong = [r for r in rows if r["correct"] == "0"]
    assert {int(r["query_index"]) for r in wrong} == set(SWAPPED)  # the pair behaves as designed
    expected = sorted(wrong, key=lambda r: (-float(r["score"]), int(r["query_index"])))[:2]
    md = (run_dir / "inspect.md").read_text()
    shown = _md_rows(md, "Confident failures")
    assert [int(r[1]) for r in shown] == [int(r["query_index"]) for r in expected]
    assert [int(r[3]) for r in shown] == [int(r["ref_index"]) for r in expected]
    right = sorted((r for r in rows if r["correct"] == "1"), key=lambda r: -float(r["score"]))[:2]
    assert [int(r[1]) for r in _md_rows(md, "Most confident successes")] == [
        int(r["query_index"]) for r in right
    ]
    # the nearest true reference is the true one with the highest S (ties: closest to the chosen)
    S = np.load(run_dir / "similarity.npy")
    gt = read_truth(run_dir / "ground_truth.npz")
    for row in shown:
        q, chosen = int(row[1]), int(row[3])
        refs = gt.refs(q)
        top = refs[S[q, refs] == S[q, refs].max()]
        assert int(row[5]) == int(top[np.argmin(np.abs(top - chosen))])
        assert float(row[6]) == pytest.approx(float(S[q, int(row[5])]), rel=1e-3)
    # sizes follow the layout: 740 px wide; a row per query; the matrix at 7.6 x 7.7 in, 110 dpi
    width, height = _png_size(run_dir / "inspect_failures.png")
    aspect = 60 / 96
    assert width == 740 and abs(height - 100 * (2 * (2.3 * aspect + 0.3) + 0.45)) <= 1
    assert _png_size(run_dir / "inspect_successes.png") == (width, height)
    w, h = _png_size(run_dir / "inspect_scores.png")
    assert abs(w - 836) <= 1 and abs(h - 847) <= 1


def test_selection_orders_unmatched_after_confident_failures_and_skips_queries_without_truth(run_dir):
    run = load_run(run_dir)
    run.best[0], run.confidence[0], run.correct[0] = -1, -math.inf, False  # as an unmatched query
    sets = [run.truth.refs(q) for q in range(12)]
    sets[11] = np.array([], dtype=np.int64)  # query 11 has no true reference: left out
    indptr = np.r_[0, np.cumsum([len(s) for s in sets])]
    run.truth = GroundTruth(indptr, np.concatenate(sets), 12, "test")
    sel = select(run, 20)
    failures = [p.query for p in sel.failures]
    assert failures[-1] == 0 and sorted(failures[:-1]) == sorted(SWAPPED)
    assert sel.failures[-1].chosen == -1 and sel.counts["unmatched"] == 1
    assert sel.counts["no_truth"] == 1 and 11 not in [p.query for p in sel.failures + sel.successes]
    assert all(p.correct for p in sel.successes) and len(sel.successes) == 12 - len(SWAPPED) - 2


def test_nearest_true_definition():
    row = np.array([0.0, 0.9, 0.2, 0.9, 0.1, -np.inf])
    assert nearest_true(np.array([1, 2, 3]), 4, row) == 3  # tie at 0.9: the one closest to 4
    assert nearest_true(np.array([1, 2, 3]), 0, row) == 1
    assert nearest_true(np.array([4, 5]), 0, row) == 4  # -inf entries never win
    assert nearest_true(np.array([5]), 0, row) == 5  # only -inf: closest index
    assert nearest_true(np.array([2, 3, 4]), 9, None) == 4  # no S: closest to the chosen one
    assert nearest_true(np.array([2, 3, 4]), -1, None) == 3  # unmatched: the middle of the set
    assert nearest_true(np.array([], dtype=int), 3, row) == -1


@pytest.mark.slow
def test_moved_images_give_one_line_and_the_score_matrix(capsys, run_dir, colour_pair, tmp_path):
    moved = tmp_path / "moved"
    shutil.move(str(colour_pair[0].parent), str(moved))
    code, _, err = run_cli(capsys, "inspect", str(run_dir))
    assert code == 2
    assert_user_error(code, err, "is missing", "--images-root", str(colour_pair[0].parent))
    assert (run_dir / "inspect_scores.png").is_file() and not (run_dir / "inspect_failures.png").exists()
    code, _, err = run_cli(capsys, "inspect", str(run_dir), "--images-root", str(moved), "--force")
    assert code == 0, err
    assert all((run_dir / name).is_file() for name in FILES)


def test_not_a_run_folder(capsys, tmp_path):
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "notes.txt").write_text("hello")
    code, _, err = run_cli(capsys, "inspect", str(tmp_path / "junk"))
    assert_user_error(code, err, "not a vprbench run folder", "junk")
    code, _, err = run_cli(capsys, "inspect", str(tmp_path / "absent"))
    assert_user_error(code, err, "not a vprbench run folder", "no such folder")


@pytest.mark.slow
def test_second_inspect_needs_force_and_foreign_files_are_kept(capsys, run_dir, tmp_path):
    assert run_cli(capsys, "inspect", str(run_dir))[0] == 0
    before = {name: (run_dir / name).read_bytes() for name in FILES}
    stamps = {name: os.stat(run_dir / name).st_ino for name in FILES}
    code, _, err = run_cli(capsys, "inspect", str(run_dir), "--n", "1")
    assert_user_error(code, err, "--force")
    assert {name: (run_dir / name).read_bytes() for name in FILES} == before
    code, _, err = run_cli(capsys, "inspect", str(run_dir), "--n", "1", "--force")
    assert code == 0, err
    assert all(os.stat(run_dir / name).st_ino != stamps[name] for name in FILES)
    assert (run_dir / "inspect_failures.png").read_bytes() != before["inspect_failures.png"]
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "inspect.md").write_text("my own notes\n")
    code, _, err = run_cli(capsys, "inspect", str(run_dir), "--output", str(other), "--force")
    assert_user_error(code, err, "not written by vprbench inspect")
    assert (other / "inspect.md").read_text() == "my own notes\n"
    assert sorted(p.name for p in other.iterdir()) == ["inspect.md"]


@pytest.mark.slow
def test_without_similarity_and_without_image_files(capsys, run_dir, tmp_path):
    (run_dir / "similarity.npy").unlink()
    (run_dir / "unmatched.npy").unlink(missing_ok=True)
    out = tmp_path / "pictures"
    code, _, err = run_cli(capsys, "inspect", str(run_dir), "--output", str(out))
    assert code == 0, err
    md = (out / "inspect.md").read_text()
    assert "similarity.npy is absent" in md and "confidence from matches.csv" in md
    row = _md_rows(md, "Confident failures")[0]
    assert row[6] == "–" and float(row[4]) == float(row[2])  # chosen: the confidence; true: none
    synth = tmp_path / "synth"
    code, _, err = run_cli(
        capsys, "run", "--dataset", "synthetic", "--set", "n=30", "--warmup", "0", "--output", str(synth)
    )
    assert code == 0, err
    assert json.loads((synth / "config.json").read_text())["traverses"]["query"]["files"] is None
    code, _, err = run_cli(capsys, "inspect", str(synth))
    assert code == 0, err
    assert "Placeholders instead of images" in (synth / "inspect.md").read_text()
    assert _png_size(synth / "inspect_failures.png")[0] == 740


@pytest.mark.slow
def test_compare_report_shows_each_method(capsys, colour_pair, tmp_path):
    ref, qry = colour_pair
    out = tmp_path / "cmp"
    code, _, err = run_compare(capsys, out, ref, qry, ("sad", "seqslam"), "--set", "method.ds=4")
    assert code == 0, err
    report = (out / "report.md").read_text()
    assert "## Failures" in report
    cells = read_index(out).cells
    assert [c.method for c in cells] == ["sad", "seqslam"]
    for cell in cells:
        sub = cell_folder(out, cell)
        assert sub is not None and sub.parent.name == "cells"
        assert f"](cells/{sub.name}/inspect_failures.png)" in report
        assert f"](cells/{sub.name}/inspect_scores.png)" in report
        assert all((sub / name).is_file() for name in FILES)
    code, _, err = run_cli(capsys, "inspect", str(out), "--force")
    assert code == 0, err


def test_block_max_reduces_large_matrices_and_keeps_minus_inf_apart():
    from vprbench.reports.inspect_plots import block_max

    rng = np.random.default_rng(0)
    S = rng.normal(size=(3001, 20)).astype(np.float32)
    S[7] = -np.inf  # an unmatched row
    S[2001:2004] = -np.inf  # a whole block (667) of -inf rows
    image, fq, fr = block_max(S, max_cells=1500)
    assert (fq, fr) == (3, 1) and image.shape == (1001, 20)
    assert np.array_equal(image[2], S[6:9][[0, 2]].max(axis=0))  # -inf never wins over a finite one
    assert np.isneginf(image[667]).all() and np.isfinite(image[666]).all()
    assert np.array_equal(image[-1], S[3000])  # the last, partial block
