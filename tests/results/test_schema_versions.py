"""Readers check the version of what they read: every version written since the first release reads
(committed fixtures in tests/fixtures/schema/), and a newer one is one line saying to upgrade.

Fixtures: ``run-v1`` (a run folder: config.json and metrics.json with schema_version 1, marker
schema 1), ``run-v0`` (the same without schema_version, as run folders were written before the field
was added), ``sweep-v1`` (a sweep folder of one cell: sweep.json and cell.json with schema_version 1).
Marker schema and the sweep's schema_version have been 1 since they were first written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import click
import pytest

from vprbench.cli.main import cli
from vprbench.core.errors import UserError
from vprbench.core.output_checks import check_output
from vprbench.results.inspection import load_run
from vprbench.results.schema import SCHEMA_VERSION

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "schema"
REFUSED = (UserError, click.ClickException)  # the library's error, and the command's one line


def vprbench(*args: str) -> None:
    cli.main(list(args), standalone_mode=False)


def copy(name: str, tmp_path: Path) -> Path:
    return Path(shutil.copytree(FIXTURES / name, tmp_path / name))


def bump(path: Path, field: str, value: int) -> None:
    data = json.loads(path.read_text())
    data[field] = value
    path.write_text(json.dumps(data))


@pytest.mark.parametrize("name", ["run-v0", "run-v1"])
def test_every_older_run_folder_reads(name: str, tmp_path: Path) -> None:
    run = load_run(FIXTURES / name)
    assert run.metrics["auc_pr"] == json.loads((FIXTURES / "run-v1" / "metrics.json").read_text())["auc_pr"]
    vprbench("report", str(FIXTURES / name), "--output", str(tmp_path / "report.md"))
    assert "| sad |" in (tmp_path / "report.md").read_text()


def test_the_sweep_folder_reads_and_resumes(tmp_path: Path) -> None:
    vprbench("report", str(FIXTURES / "sweep-v1"), "--output", str(tmp_path / "report.md"))
    assert (tmp_path / "report.md").is_file()
    from vprbench.sweep.store import Store

    store = Store(copy("sweep-v1", tmp_path))
    store.open()
    try:
        [(_, marker)] = store.markers().values()
    finally:
        store.close()
    assert marker["status"] == "ok" and marker["schema_version"] == 1


@pytest.mark.parametrize("name", ["config.json", "metrics.json"])
def test_a_newer_run_file_is_one_line_to_upgrade(name: str, tmp_path: Path) -> None:
    folder = copy("run-v1", tmp_path)
    bump(folder / name, "schema_version", SCHEMA_VERSION + 1)
    with pytest.raises(REFUSED, match=rf"{name}' was written by a newer vprbench .*upgrade vprbench"):
        load_run(folder)
    if name == "metrics.json":  # report reads metrics.json (and config.json when it is there)
        with pytest.raises(REFUSED, match="newer vprbench"):
            vprbench("report", str(folder), "--output", str(tmp_path / "report.md"))
        assert not (tmp_path / "report.md").exists()


def test_a_newer_marker_is_one_line_to_upgrade(tmp_path: Path) -> None:
    folder = copy("run-v1", tmp_path)
    bump(folder / ".vprbench-result", "schema", 2)
    bump(folder / ".vprbench-result", "version", "9.0.0")
    for read in (
        lambda: load_run(folder),
        lambda: vprbench("report", str(folder), "--output", str(tmp_path / "report.md")),
        lambda: check_output(folder, force=True),  # --force never takes it for a foreign folder
    ):
        with pytest.raises(
            REFUSED, match=r"\.vprbench-result' was written by vprbench 9\.0\.0 \(schema 2; .* upgrade"
        ):
            read()
    assert (folder / "matches.csv").is_file()


@pytest.mark.parametrize("name", ["sweep.json", "cell.json"])
def test_a_newer_sweep_index_is_one_line_to_upgrade(name: str, tmp_path: Path) -> None:
    folder = copy("sweep-v1", tmp_path)
    path = folder / name if name == "sweep.json" else next((folder / "cells").glob(f"*/{name}"))
    bump(path, "schema_version", SCHEMA_VERSION + 1)
    from vprbench.sweep.store import Store

    store = Store(folder)
    with pytest.raises(REFUSED, match=rf"{name}' was written by vprbench .*upgrade vprbench"):
        store.open()
        try:
            store.markers()
        finally:
            store.close()
    before = sorted(p.name for p in folder.rglob("*"))
    lock = [".lock"] if name == "cell.json" else []  # the plan is checked before the lock is taken
    assert before == sorted([p.name for p in (FIXTURES / "sweep-v1").rglob("*")] + lock)  # nothing written


def test_a_damaged_version_is_named(tmp_path: Path) -> None:
    folder = copy("run-v1", tmp_path)
    bump(folder / "config.json", "schema_version", "one")
    with pytest.raises(REFUSED, match="schema_version"):
        load_run(folder)
