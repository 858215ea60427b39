"""The load average at a run's start and end goes into config.json; a loaded start is said in one line."""

from __future__ import annotations

import json
import os

from click.testing import CliRunner

from vprbench.cli.main import cli
from vprbench.core.timing import loaded_note


def test_loaded_note_only_above_the_core_count():
    assert loaded_note([1.9, 1.0, 1.0], cores=2) is None
    assert loaded_note(None, cores=2) is None
    note = loaded_note([4.25, 1.0, 1.0], cores=2)
    assert note is not None and "4.2 on 2 cores" in note and "\n" not in note


def test_a_run_records_its_load_and_says_when_it_started_loaded(tmp_path, monkeypatch):
    loads = iter([(9.0, 5.0, 2.0), (3.0, 4.0, 2.0)])
    monkeypatch.setattr(os, "getloadavg", lambda: next(loads, (3.0, 4.0, 2.0)))
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    result = CliRunner().invoke(
        cli, ["run", "--method", "sad", "--warmup", "0", "--output", str(tmp_path / "r")]
    )
    assert result.exit_code == 0, result.output
    config = json.loads((tmp_path / "r" / "config.json").read_text())
    assert config["provenance"]["load_average"] == {"start": [9.0, 5.0, 2.0], "end": [3.0, 4.0, 2.0]}
    lines = [line for line in result.output.splitlines() if "loaded machine" in line]
    assert len(lines) == 1 and "load average 9.0 on 2 cores" in lines[0]
