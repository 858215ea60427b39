"""One output rule for every command: ``sweep``, ``compare --seeds`` and ``inspect --output`` are refused
where ``run`` is (inside or around an input, into another result, into a folder of someone else's
files), before any work, and nothing there is changed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import (
    SYNTH,
    assert_user_error,
    one_line_error,
    run_cli,
    snapshot_bytes,
    write_images,
    write_spec,
)


@pytest.fixture
def images(tmp_path: Path) -> tuple[Path, Path]:
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (12, 16), dtype=np.uint8) for _ in range(6)]
    write_images(tmp_path / "data" / "ref", frames)
    write_images(tmp_path / "data" / "qry", frames)
    return tmp_path / "data" / "ref", tmp_path / "data" / "qry"


def test_sweep_output_inside_or_around_an_input_is_refused(tmp_path: Path, capsys, images) -> None:
    ref, qry = images
    spec = write_spec(
        tmp_path,
        f"""
        [sweep]
        seeds = [0]
        [[method]]
        name = "sad"
        [[pair]]
        reference = "{ref}"
        query = "{qry}"
        tolerance = 1
        """,
    )
    before = snapshot_bytes(tmp_path / "data")
    for target, needle in ((ref / "out", "lies inside"), (tmp_path / "data", "contains"), (qry, "is the")):
        code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(target))
        one_line_error(code, err, "the input")
        assert needle in err
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(tmp_path))  # holds the spec file
    one_line_error(code, err, "contains the input spec file")
    assert snapshot_bytes(tmp_path / "data") == before


def test_sweep_into_a_run_or_a_foreign_folder_is_refused(tmp_path: Path, capsys, run_folder) -> None:
    spec = write_spec(tmp_path, SYNTH)
    before = snapshot_bytes(run_folder)
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(run_folder))
    one_line_error(code, err, "is a vprbench run folder, not a sweep folder")
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(run_folder / "inner"))
    one_line_error(code, err, "lies inside the vprbench result folder")
    assert snapshot_bytes(run_folder) == before
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "sweep.json").write_text('{"my": "own plan"}')
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(theirs))
    one_line_error(code, err, "did not write", "not a sweep folder")
    assert snapshot_bytes(theirs) == {"sweep.json": b'{"my": "own plan"}'}


@pytest.mark.slow
def test_resume_refuses_a_sweep_folder_with_a_users_file(tmp_path: Path, capsys, sweep_folder) -> None:
    (sweep_folder / "notes.txt").write_text("mine")
    before = snapshot_bytes(sweep_folder)
    code, _, err = run_cli(capsys, "sweep", str(write_spec(tmp_path, SYNTH)), "--output", str(sweep_folder))
    one_line_error(code, err, "also holds 1 file(s) vprbench did not write", "notes.txt")
    assert snapshot_bytes(sweep_folder) == before
    (sweep_folder / "notes.txt").unlink()
    code, _, err = run_cli(capsys, "sweep", str(write_spec(tmp_path, SYNTH)), "--output", str(sweep_folder))
    assert code == 0 and "1 complete, 0 to run" in err


def test_compare_seeds_force_never_replaces_a_run_folder(tmp_path: Path, capsys, run_folder) -> None:
    before = snapshot_bytes(run_folder)
    args = ("compare", "--method", "sad", "--dataset", "synthetic", "--set", "n=12", "--seeds", "0")
    code, _, err = run_cli(capsys, *args, "--output", str(run_folder), "--force")
    one_line_error(code, err, "not a sweep folder")
    assert snapshot_bytes(run_folder) == before


@pytest.mark.slow
def test_run_and_inspect_output_inside_a_sweep_or_another_result(
    tmp_path: Path, capsys, run_folder, sweep_folder
) -> None:
    before = snapshot_bytes(sweep_folder)
    code, _, err = run_cli(
        capsys, "run", "--dataset", "synthetic", "--set", "n=12", "--output", str(sweep_folder / "x")
    )
    assert_user_error(code, err, "lies inside the vprbench result folder")
    other = tmp_path / "other-run"
    code, _, err = run_cli(capsys, "run", "--dataset", "synthetic", "--set", "n=12", "--output", str(other))
    assert code == 0, err
    other_before = snapshot_bytes(other)
    for target, needle in (
        (other, "another vprbench result folder"),
        (other / "pics", "lies inside the vprbench result folder"),
        (sweep_folder, "another vprbench result folder"),
    ):
        code, _, err = run_cli(capsys, "inspect", str(run_folder), "--output", str(target))
        assert_user_error(code, err, needle)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "holiday.jpg").write_bytes(b"not yours")
    code, _, err = run_cli(capsys, "inspect", str(run_folder), "--output", str(mine))
    assert_user_error(code, err, "holds 1 file(s) vprbench did not write", "holiday.jpg")
    assert snapshot_bytes(other) == other_before and snapshot_bytes(sweep_folder) == before
    assert sorted(p.name for p in mine.iterdir()) == ["holiday.jpg"]
    code, _, err = run_cli(capsys, "inspect", str(run_folder), "--output", str(tmp_path / "pics"))
    assert code == 0, err
    assert json.loads((run_folder / "config.json").read_text())  # the run itself untouched
