"""Symbolic links planted in a sweep folder: a resumed sweep, ``--dry-run`` and ``report`` refuse them in
one line and never read, write or delete anything they point at."""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Callable

import pytest
from helpers import SYNTH, one_line_error, run_cli, snapshot_bytes, write_spec


def _cell(sweep: Path) -> Path:
    return next(p for p in (sweep / "cells").iterdir() if not p.name.startswith("."))


def _swap_for_link(path: Path, target: Path) -> None:
    shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()
    os.symlink(target, path)


def _outside_folder(outside: Path, sweep: Path) -> Path:
    (outside / "keep.txt").write_text("mine")
    (outside / ".x.tmp").write_text("a hidden file of mine, named like a stale temporary file")
    return outside


PLANTS: dict[str, Callable[[Path, Path], None]] = {
    "figures": lambda sweep, outside: _swap_for_link(sweep / "figures", _outside_folder(outside, sweep)),
    "cells": lambda sweep, outside: _swap_for_link(sweep / "cells", _outside_folder(outside, sweep)),
    "cell-folder": lambda sweep, outside: (
        shutil.copytree(_cell(sweep), outside / "copy"),
        _swap_for_link(_cell(sweep), outside / "copy"),
    ),
    "metrics-in-cell": lambda sweep, outside: _swap_for_link(
        _cell(sweep) / "metrics.json", _outside_folder(outside, sweep) / "keep.txt"
    ),
    "lock": lambda sweep, outside: _swap_for_link(sweep / ".lock", outside / "created-by-no-one"),
    "report": lambda sweep, outside: _swap_for_link(
        sweep / "report.md", _outside_folder(outside, sweep) / "keep.txt"
    ),
}


@pytest.mark.parametrize("where", sorted(PLANTS))
def test_planted_link_is_refused_and_its_target_untouched(
    tmp_path: Path, capsys, sweep_folder, where
) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    PLANTS[where](sweep_folder, outside)
    before = snapshot_bytes(outside)
    spec = write_spec(tmp_path, SYNTH)
    code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(sweep_folder))
    one_line_error(code, err, "symbolic link", "never follows")
    for args in (
        ("sweep", str(spec), "--output", str(sweep_folder), "--dry-run"),
        ("report", str(sweep_folder)),
    ):
        code, _, err = run_cli(capsys, *args)
        one_line_error(code, err, "symbolic link")
    assert snapshot_bytes(outside) == before
    assert not (outside / "created-by-no-one").exists()


def test_sweep_json_as_a_link_is_not_a_sweep_folder(tmp_path: Path, capsys, sweep_folder) -> None:
    outside = tmp_path / "plan.json"
    shutil.move(sweep_folder / "sweep.json", outside)
    os.symlink(outside, sweep_folder / "sweep.json")
    before = outside.read_bytes()
    code, _, err = run_cli(capsys, "sweep", str(write_spec(tmp_path, SYNTH)), "--output", str(sweep_folder))
    one_line_error(code, err, "not a sweep folder")
    assert outside.read_bytes() == before
