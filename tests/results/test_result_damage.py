"""Result folders damaged by kind (or written by someone else): every JSON and CSV that ``report``,
``inspect`` and a resumed sweep read back is schema-checked, and a damaged one is one line naming the
file and the field, never a traceback or a number shown as a result."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import SYNTH, assert_user_error, one_line_error, run_cli, write_spec

NAN = float("nan")


def _set(path: Path, field: str, value) -> None:
    data = json.loads(path.read_text())
    *parents, last = field.split(".")
    here = data
    for key in parents:
        here = here[key]
    here[last] = value
    path.write_text(json.dumps(data))  # NaN is written as NaN, as a careless tool would


@pytest.mark.parametrize(
    "field, value",
    [
        ("auc_pr", NAN),
        ("auc_pr", 1.5),
        ("recall_at_1", "0.9"),
        ("recall_at_5", [1]),
        ("max_f1", True),
        ("n_queries", -3),
        ("n_queries", 2.5),
        ("method", 7),
        ("timing.extract_s", "fast"),
        ("timing.match_s", -1.0),
        ("model.params", 1e400),
    ],
)
def test_damaged_metrics_json_is_one_line_in_report_and_inspect(capsys, run_folder, field, value):  # noqa: F811
    _set(run_folder / "metrics.json", field, value)
    for command in ("report", "inspect"):
        code, out, err = run_cli(capsys, command, str(run_folder))
        assert_user_error(code, err, "metrics.json", repr(field))
        assert "nan" not in out.lower()


@pytest.mark.parametrize(
    "damage",
    ["truncated", "list", "status", "seed", "workers", "not_counted"],
)
def test_damaged_cell_marker_is_one_line_in_report_dry_run_and_resume(
    tmp_path: Path, capsys, sweep_folder, damage
):
    sweep = sweep_folder
    marker = next((sweep / "cells").glob("*/.vprbench-result"))
    text = marker.read_text()
    whole = json.loads(text)
    data = whole["cell"]
    edits = {"status": 5, "seed": "zero", "parallel": {"workers": -4}, "not_counted": ["a"]}
    changes = {
        "truncated": text[: len(text) // 2],
        "list": "[1, 2]",
        **{
            k: json.dumps({**whole, "cell": {**data, key: edits[key]}})
            for k, key in (
                ("status", "status"),
                ("seed", "seed"),
                ("workers", "parallel"),
                ("not_counted", "not_counted"),
            )
        },
    }
    marker.write_text(changes[damage])
    assert marker.read_text() != text
    spec = write_spec(tmp_path, SYNTH)
    for args in (
        ("report", str(sweep)),
        ("sweep", str(spec), "--output", str(sweep), "--dry-run"),
        ("sweep", str(spec), "--output", str(sweep)),
    ):
        code, _, err = run_cli(capsys, *args)
        one_line_error(code, err, ".vprbench-result", "field")


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda t: t.split("\n", 1)[0] + "\nsad,p,auc_pr,1,abc\n", "mean (row 1)"),
        (lambda t: t.replace(",1,", ",0,", 1), "n (row 1)"),
        (lambda t: "method_label,pair\nsad,p\n", "metric"),
        (lambda t: t.replace(",1,", ",1,inf,", 1).replace("timing_parallel", "x,timing_parallel", 1), "mean"),
    ],
    ids=["string-mean", "zero-n", "columns-missing", "infinite-mean"],
)
def test_damaged_summary_csv_is_one_line(tmp_path: Path, capsys, sweep_folder, edit, field):
    sweep = sweep_folder
    path = sweep / "summary.csv"
    path.write_text(edit(path.read_text()))
    for fmt in ("markdown", "csv", "json"):
        code, out, err = run_cli(capsys, "report", str(sweep), "--format", fmt)
        one_line_error(code, err, "summary.csv", field)
        assert out == ""


@pytest.mark.slow
def test_damaged_cell_metrics_and_matches_on_resume(tmp_path: Path, capsys, sweep_folder):
    sweep = sweep_folder
    cell = next(p for p in (sweep / "cells").iterdir() if not p.name.startswith("."))
    spec = write_spec(tmp_path, SYNTH)
    good = (cell / "metrics.json").read_text()
    _set(cell / "metrics.json", "recall_at_1", "all of them")
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(sweep))
    one_line_error(code, err, "metrics.json", "'recall_at_1'")
    (cell / "metrics.json").write_text(good)
    matches = cell / "matches.csv"
    matches.write_text(matches.read_text().replace(",1\n", ",yes\n", 1).replace(",0\n", ",yes\n", 1))
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(sweep), "--bootstrap", "5")
    one_line_error(code, err, "matches.csv", "correct")
