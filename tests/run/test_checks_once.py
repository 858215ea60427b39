"""One command checks each output once and writes each marker once: the calls into the real
functions are counted (by their code objects, so every alias an import made is counted too)."""

from __future__ import annotations

import collections
import sys
from pathlib import Path
from typing import Iterator

import pytest

from vprbench.api.method import Method, check_seed
from vprbench.cli.main import cli
from vprbench.core import output, output_checks, result_marker
from vprbench.results.cell_index import read_index
from vprbench.run import runner
from vprbench.run.plan import ORIGINAL

COUNTED = {
    output_checks.check_output: "check_output",
    output_checks.check_location: "check_location",
    result_marker.write_marker: "write_marker",
    output.clear_pending: "clear_pending",
    Method.__init__: "instance",
    check_seed: "check_seed",
    runner.run_method: "run_method",
}


def count_calls(args: list[str]) -> collections.Counter:
    """Run ``vprbench ARGS`` in this process and count the calls of every function of COUNTED."""
    codes = {func.__code__: name for func, name in COUNTED.items()}
    counts: collections.Counter = collections.Counter()

    def profile(frame, event, arg) -> None:
        if event == "call" and frame.f_code in codes:
            counts[codes[frame.f_code]] += 1

    previous = sys.getprofile()
    sys.setprofile(profile)
    try:
        cli.main(args, standalone_mode=False)
    finally:
        sys.setprofile(previous)
    return counts


SMALL = ["--dataset", "synthetic", "--set", "n=40", "--repeats", "1"]


@pytest.fixture
def here(tmp_path: Path, monkeypatch) -> Iterator[Path]:
    monkeypatch.chdir(tmp_path)
    yield tmp_path


def test_run_checks_its_output_once_and_writes_one_marker(here: Path) -> None:
    counts = count_calls(["run", *SMALL, "--warmup", "0", "--output", "out"])
    assert (here / "out" / ".vprbench-result").is_file()
    assert counts["check_output"] == 1 and counts["check_location"] == 1
    assert counts["write_marker"] == 1
    assert counts["clear_pending"] == 1  # the marker rewritten once the figure is drawn
    assert counts["instance"] == 1  # the instance made for the checks runs the only pass
    assert counts["check_seed"] == 2  # --seed, then the one instance's own seed


def test_run_is_a_plan_of_one_cell_on_the_in_process_executor(here: Path, plans: list) -> None:
    counts = count_calls(["run", *SMALL, "--warmup", "0", "--seed", "3", "--threads", "1", "--output", "out"])
    assert len(plans) == 1  # the executor is called once, with a plan of one cell
    (cell,) = plans[0].cells
    assert (cell.method.name, cell.seed, cell.condition) == ("sad", None, ORIGINAL)
    assert cell.pair.resolved["options"]["n"] == 40 and cell.pair.resolved["options"]["seed"] == 3
    settings = plans[0].settings
    assert (settings.seed, settings.repeats, settings.warmup, settings.threads) == (3, 1, 0, 1)
    assert counts["run_method"] == 1 and counts["write_marker"] == 1 and counts["check_output"] == 1
    assert (here / "out" / "metrics.json").is_file()


def test_run_makes_one_instance_per_pass(here: Path) -> None:
    counts = count_calls(["run", *SMALL, "--warmup", "1", "--repeats", "2", "--output", "out"])
    assert counts["instance"] == 3  # warm-up + 2 timed passes, each a fresh instance; none for checks
    assert counts["check_output"] == 1 and counts["write_marker"] == 1


@pytest.mark.slow
def test_compare_checks_once_and_writes_a_marker_per_folder(here: Path) -> None:
    args = ["compare", "--method", "sad", "--method", "prior", *SMALL, "--warmup", "0", "--output", "cmp"]
    counts = count_calls(args)
    assert sorted(c.folder for c in read_index(here / "cmp").cells) == ["prior", "sad"]
    assert sorted(p.name for p in (here / "cmp" / "cells").iterdir() if p.is_dir()) == ["prior", "sad"]
    assert counts["check_output"] == 1 and counts["check_location"] == 1
    assert counts["write_marker"] == 3  # one per run folder and one for the compare folder
    assert counts["instance"] == 2


@pytest.mark.slow
def test_robustness_checks_its_output_once(here: Path) -> None:
    args = ["compare", "--robustness", "--method", "prior", *SMALL, "--warmup", "0", "--output", "rob"]
    counts = count_calls(args)
    runs = [p for p in (here / "rob" / "cells").rglob(".vprbench-result")]
    assert len(runs) == len(read_index(here / "rob").cells)  # one marker in each cell's folder
    assert counts["check_output"] == 1 and counts["check_location"] == 1
    assert counts["write_marker"] == len(runs) + 1  # each run folder and the robustness folder


@pytest.mark.slow
def test_robustness_makes_no_instance_for_its_checks_alone(here: Path) -> None:
    args = ["compare", "--robustness", "--method", "prior", "--method", "flynet", "--dataset", "synthetic"]
    args += ["--set", "n=12", "--set", "epochs=1", "--seeds", "0-1", "--warmup", "0", "--output", "rob"]
    counts = count_calls(args)
    runs = list((here / "rob" / "cells").rglob("metrics.json"))
    assert len(runs) == 7 * 3  # prior once, flynet once per seed, in every condition
    assert counts["check_output"] == 1 and counts["check_location"] == 1
    assert counts["write_marker"] == len(runs) + 1
    assert counts["instance"] == len(runs)  # the instances made for the checks run the first passes
