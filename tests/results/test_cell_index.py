"""Every multi-run result is ``index.json`` beside ``cells/``: compare, robustness and sweep folders
list their cells the same way, ``report`` and ``inspect`` read them through the index, the layouts
written before the index (committed fixtures) give the same rows, and a crafted index can make
neither command read outside ``cells/``."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from helpers import assert_user_error, run_cli, sweep_spec, write_spec

from vprbench.core.errors import UserError
from vprbench.results.cell_index import (
    CELLS,
    INDEX,
    IndexedCell,
    cell_folder,
    cell_name,
    index_text,
    read_index,
    write_index,
)

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "schema"
#: the commands that wrote the fixtures of the layouts before the index (tests/fixtures/schema/README.md)
OLD_COMMANDS = {
    "compare-v1": ("compare", "--method", "prior", "--method", "sad", "--set", "n=6"),
    "robustness-v1": ("compare", "--robustness", "--method", "prior", "--set", "n=8"),
    "robustness-seeds-v1": (
        "compare",
        "--robustness",
        "--method",
        "flynet",
        "--seeds",
        "0,1",
        "--set",
        "n=8",
    ),
}
#: the report columns that differ between two runs of one command: where, and how long
RUN_DEPENDENT = ("run", "extract_s", "match_s", "per_query_s", "decode_s", "peak_rss_mb", "vprbench_version")


def made(capsys, out: Path, name: str) -> Path:
    command, *rest = OLD_COMMANDS[name]
    code, _, err = run_cli(
        capsys, command, *rest, "--dataset", "synthetic", "--warmup", "0", "--output", str(out)
    )
    assert code == 0, err
    return out


def report_rows(capsys, folder: Path) -> list[dict]:
    code, out, err = run_cli(capsys, "report", str(folder), "--format", "json")
    assert code == 0, err
    rows = json.loads(out)
    return [
        {k: v for k, v in r.items() if k not in RUN_DEPENDENT and not k.endswith("_spread")} for r in rows
    ]


# ---- the index itself ------------------------------------------------------------------------------


def test_index_round_trip_one_line_per_cell(tmp_path: Path) -> None:
    cells = [
        IndexedCell("original__prior", "prior", "prior", "p", "original", None),
        IndexedCell("speed_2__flynet__seed-3", "flynet", "flynet[k=1]", "p", "speed 2", 3),
    ]
    write_index(tmp_path, "robustness", cells)
    text = (tmp_path / INDEX).read_text()
    assert len(text.splitlines()) == 4  # head, a line per cell, the end
    index = read_index(tmp_path)
    assert index.kind == "robustness" and list(index.cells) == cells


def test_cell_names_are_one_plain_component() -> None:
    assert cell_name("sad") == "sad"
    assert cell_name("flynet[k=1]", "speed 0.5", 4) == "speed_0.5__flynet_k=1__seed-4"
    assert "/" not in cell_name("a/b", "../up")


def test_two_cells_in_one_folder_are_refused_when_written(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="share the folder"):
        index_text("compare", [IndexedCell("x", "sad", "sad"), IndexedCell("x", "prior", "prior")])


@pytest.mark.parametrize(
    "entry, needle",
    [
        ({"folder": ".."}, "not one plain name"),
        ({"folder": "../../etc"}, "not one plain name"),
        ({"folder": "/etc"}, "not one plain name"),
        ({"folder": ".hidden"}, "not one plain name"),
        ({"folder": ""}, "not one plain name"),
        ({"folder": 3}, "not one plain name"),
        ({"folder": "ok", "seed": -1}, "seed"),
        ({"folder": "ok", "seed": 1.5}, "seed"),
        ({"folder": "ok", "seed": True}, "seed"),
        ({"folder": "ok", "method": ""}, "'method'"),
        ({"folder": "ok", "label": ["x"]}, "'label'"),
    ],
)
def test_a_damaged_cell_entry_is_one_line(tmp_path: Path, entry: dict, needle: str) -> None:
    cell = {"method": "sad", "label": "sad", "pair": None, "seed": None} | entry
    data = {"written_by": "vprbench", "schema_version": 1, "kind": "compare", "cells": [cell]}
    (tmp_path / INDEX).write_text(json.dumps(data))
    with pytest.raises(UserError, match=needle) as caught:
        read_index(tmp_path)
    assert "\n" not in str(caught.value) and INDEX in str(caught.value)


@pytest.mark.parametrize(
    "change, needle",
    [
        ({"kind": "run"}, "not the index"),
        ({"written_by": "someone"}, "not the index"),
        ({"cells": {}}, "not the index"),
        ({"schema_version": 99}, "upgrade vprbench"),
    ],
)
def test_a_damaged_or_newer_index_is_one_line(tmp_path: Path, change: dict, needle: str) -> None:
    write_index(tmp_path, "compare", [IndexedCell("sad", "sad", "sad")])
    data = json.loads((tmp_path / INDEX).read_text()) | change
    (tmp_path / INDEX).write_text(json.dumps(data))
    with pytest.raises(UserError, match=needle):
        read_index(tmp_path)


def test_a_cell_folder_that_is_a_link_is_not_followed(tmp_path: Path) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    (tmp_path / "res" / CELLS).mkdir(parents=True)
    os.symlink(outside, tmp_path / "res" / CELLS / "sad")
    assert cell_folder(tmp_path / "res", IndexedCell("sad", "sad", "sad")) is None
    shutil.rmtree(tmp_path / "res" / CELLS)
    (tmp_path / "real" / "sad").mkdir(parents=True)
    os.symlink(tmp_path / "real", tmp_path / "res" / CELLS)  # cells/ itself a link
    assert cell_folder(tmp_path / "res", IndexedCell("sad", "sad", "sad")) is None


# ---- what the commands write -------------------------------------------------------------------------


@pytest.mark.slow
def test_compare_robustness_and_sweep_are_index_plus_cells(capsys, tmp_path: Path) -> None:
    compare = made(capsys, tmp_path / "c", "compare-v1")
    robust = made(capsys, tmp_path / "r", "robustness-seeds-v1")
    spec = write_spec(tmp_path, sweep_spec(n=6, seeds="0-1", epochs=2))  # sad once, flynet per seed
    sweep = tmp_path / "s"
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(sweep))
    assert code == 0, err
    for folder, kind, n in ((compare, "compare", 2), (robust, "robustness", 21), (sweep, "sweep", 3)):
        index = read_index(folder)
        assert index.kind == kind and len(index.cells) == n
        listed = sorted(c.folder for c in index.cells)
        assert sorted(p.name for p in (folder / CELLS).iterdir() if not p.name.startswith(".")) == listed
        for cell in index.cells:
            marker = json.loads((folder / CELLS / cell.folder / ".vprbench-result").read_text())
            assert marker["kind"] == "run"
            metrics = json.loads((folder / CELLS / cell.folder / "metrics.json").read_text())
            assert metrics["method"] == cell.label
        assert not (folder / "runs").exists()
    seeds = {(c.condition, c.method, c.seed) for c in read_index(robust).cells}
    assert ("speed 0.5", "flynet", 1) in seeds and ("reverse", "prior", None) in seeds
    assert {(c.method, c.seed) for c in read_index(sweep).cells} == {
        ("sad", None),
        ("flynet", 0),
        ("flynet", 1),
    }
    summary = (compare / "summary.csv").read_text()
    assert ",cells/prior," in summary and ",cells/sad," in summary


@pytest.mark.slow
@pytest.mark.parametrize("name", list(OLD_COMMANDS))
def test_the_old_layout_and_the_new_give_the_same_report(capsys, tmp_path: Path, name: str) -> None:
    new = report_rows(capsys, made(capsys, tmp_path / "new", name))
    old = report_rows(capsys, FIXTURES / name)
    assert len(new) == len(old) > 0
    assert new == old


@pytest.mark.slow
def test_inspect_reads_every_multi_run_layout(capsys, tmp_path: Path) -> None:
    robust = made(capsys, tmp_path / "r", "robustness-v1")
    code, out, err = run_cli(capsys, "inspect", str(robust))
    assert code == 0, err
    for cell in read_index(robust).cells:
        assert (robust / CELLS / cell.folder / "inspect_failures.png").is_file()
    shown = tmp_path / "shown"
    code, out, err = run_cli(capsys, "inspect", str(FIXTURES / "robustness-seeds-v1"), "--output", str(shown))
    assert code == 0, err
    names = sorted(p.name for p in shown.iterdir())
    assert "original__flynet__seed-0" in names and "reverse__prior" in names and len(names) == 21
    before = sorted(str(p) for p in FIXTURES.rglob("*"))
    code, _, err = run_cli(capsys, "inspect", str(FIXTURES / "compare-v1"), "--output", str(tmp_path / "c"))
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == ["prior", "sad"]
    assert sorted(str(p) for p in FIXTURES.rglob("*")) == before  # the fixtures are never written


@pytest.mark.slow
@pytest.mark.parametrize("command", ["report", "inspect"])
def test_a_crafted_index_reads_nothing_outside_cells(capsys, tmp_path: Path, command: str) -> None:
    folder = made(capsys, tmp_path / "c", "compare-v1")
    secret = tmp_path / "secret"
    # a run folder elsewhere, that must not be read
    shutil.copytree(folder / CELLS / "sad", secret, ignore=shutil.ignore_patterns("inspect*"))
    data = json.loads((folder / INDEX).read_text())
    data["cells"][0]["folder"] = "../../secret"
    (folder / INDEX).write_text(json.dumps(data))
    args = ("report", str(folder), "--format", "csv") if command == "report" else ("inspect", str(folder))
    code, out, err = run_cli(capsys, *args)
    assert_user_error(code, err, INDEX, "not one plain name")
    assert "secret" not in out
    assert not (secret / "inspect_failures.png").exists()


@pytest.mark.parametrize("command", ["report", "inspect"])
def test_the_cells_folder_itself_says_what_to_give(
    capsys, tmp_path: Path, run_folder: Path, command: str
) -> None:
    result = tmp_path / "res"
    (result / CELLS).mkdir(parents=True)
    shutil.copytree(run_folder, result / CELLS / "sad")
    write_index(result, "compare", [IndexedCell("sad", "sad", "sad")])
    code, _, err = run_cli(capsys, command, str(result / CELLS))
    assert_user_error(
        code, err, "cells/ folder of the result", repr(str(result)), repr(str(result / CELLS / "sad"))
    )


def test_an_index_of_another_kind_is_one_line(capsys, tmp_path: Path, run_folder: Path) -> None:
    from vprbench.core.result_marker import write_marker

    result = tmp_path / "res"
    (result / CELLS).mkdir(parents=True)
    shutil.copytree(run_folder, result / CELLS / "sad")
    write_index(result, "robustness", [IndexedCell("sad", "sad", "sad")])
    write_marker(result, "compare")
    code, _, err = run_cli(capsys, "report", str(result))
    assert_user_error(code, err, "describes a robustness folder", "compare folder", INDEX)
    write_index(result, "compare", [IndexedCell("sad", "sad", "sad")])  # the right kind reads
    code, out, err = run_cli(capsys, "report", str(result), "--format", "csv")
    assert code == 0 and ",compare," in out.splitlines()[1], err
