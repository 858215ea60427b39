"""``report`` reads the metric spec each run was scored under (config.json's ``metric_spec``): a
newer spec than this vprbench's is one line saying to upgrade, runs of different specs in one
report get one warning, and the table keeps its columns."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from helpers import assert_user_error, run_cli

from vprbench.results.evaluate import SPEC_VERSION


def with_spec(run: Path, where: Path, spec: object) -> Path:
    out = Path(shutil.copytree(run, where))
    config = json.loads((out / "config.json").read_text())
    config["metric_spec"] = spec
    (out / "config.json").write_text(json.dumps(config))
    return out


def test_one_spec_no_warning_and_the_same_columns(capsys, run_folder: Path, tmp_path: Path) -> None:
    code, out, err = run_cli(capsys, "report", str(run_folder), "--format", "csv")
    assert code == 0 and "warning" not in err
    assert "metric_spec" not in out.splitlines()[0]


def test_runs_of_two_specs_get_one_warning(capsys, run_folder: Path, tmp_path: Path) -> None:
    older = with_spec(run_folder, tmp_path / "older", "1.1")
    code, out, err = run_cli(capsys, "report", str(run_folder), str(older), "--format", "csv")
    assert code == 0, err
    warned = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warned) == 1 and f"1.1, {SPEC_VERSION}" in warned[0] and "re-run" in warned[0]
    assert len({line.split(",")[2] for line in out.splitlines()[1:]}) == 2  # both runs reported


def test_a_run_without_the_field_reads_quietly(capsys, run_folder: Path, tmp_path: Path) -> None:
    old = Path(shutil.copytree(run_folder, tmp_path / "old"))
    config = json.loads((old / "config.json").read_text())
    del config["metric_spec"]
    (old / "config.json").write_text(json.dumps(config))
    code, _, err = run_cli(capsys, "report", str(run_folder), str(old), "--format", "csv")
    assert code == 0 and "warning" not in err


def test_a_newer_spec_is_one_line_saying_to_upgrade(capsys, run_folder: Path, tmp_path: Path) -> None:
    newer = with_spec(run_folder, tmp_path / "newer", "9.0")
    code, _, err = run_cli(capsys, "report", str(newer))
    assert_user_error(code, err, "metric spec 9.0", "upgrade vprbench")
    assert code == 2


@pytest.mark.parametrize("spec", [12, "one", "1..2", ["1.2"], "1." + "9" * 30])
def test_a_damaged_spec_is_one_line(capsys, run_folder: Path, tmp_path: Path, spec: object) -> None:
    damaged = with_spec(run_folder, tmp_path / "damaged", spec)
    code, _, err = run_cli(capsys, "report", str(damaged))
    assert_user_error(code, err, "metric_spec", "config.json")
