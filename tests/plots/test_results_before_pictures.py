"""Results before pictures: no plotting import until a figure is drawn, and a run's result is
written and reported before its figure."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from click.testing import CliRunner

from vprbench.cli.main import cli
from vprbench.core import output_checks
from vprbench.core.result_marker import read_marker
from vprbench.run import writer


@pytest.mark.subprocess
def test_importing_vprbench_the_cli_and_a_method_imports_no_plotting():
    code = (
        "import sys, vprbench, vprbench.cli.main, vprbench.run.runner\n"
        "import vprbench.core.output, vprbench.run.writer\n"
        "from vprbench.core.registry import method_class\n"
        "for name in ('sad', 'seqslam'):\n"
        "    method_class(name)()\n"
        "print([m for m in sys.modules if m.split('.')[0] == 'matplotlib' or m == 'vprbench.plots'])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_a_run_is_finished_and_reported_before_its_figure(tmp_path, monkeypatch):
    seen = {}

    def failing_figure(run, target):
        folder = tmp_path / "r"
        seen["marker"] = read_marker(folder)
        seen["files"] = sorted(p.name for p in folder.iterdir() if ".tmp-" not in p.name)
        seen["metrics"] = json.loads((folder / "metrics.json").read_text())
        raise RuntimeError("the figure failed")

    monkeypatch.setattr(writer, "draw_run_figure", failing_figure)
    result = CliRunner().invoke(
        cli, ["run", "--method", "sad", "--warmup", "0", "--output", str(tmp_path / "r")]
    )
    assert isinstance(result.exception, RuntimeError)
    assert "AUC-PR" in result.output and "wrote" in result.output  # reported before the figure
    assert seen["marker"] is not None and seen["marker"]["kind"] == "run"
    assert seen["marker"]["pending"] == ["pr_curve.png"]  # finished, and it says what is still to come
    assert read_marker(tmp_path / "r")["pending"] == ["pr_curve.png"]
    assert "pr_curve.png" not in seen["files"] and "matches.csv" in seen["files"]
    assert "auc_pr" in seen["metrics"]
    # the finished result stands without its picture, and no temporary file is left
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == seen["files"]


def test_the_figure_is_drawn_into_the_finished_folder(tmp_path):
    result = CliRunner().invoke(
        cli, ["run", "--method", "sad", "--warmup", "0", "--output", str(tmp_path / "r")]
    )
    assert result.exit_code == 0, result.output
    png = tmp_path / "r" / "pr_curve.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    marker = read_marker(tmp_path / "r")
    assert marker["kind"] == "run" and "pending" not in marker
    newest = max(p.stat().st_mtime_ns for p in (tmp_path / "r").iterdir())
    assert (tmp_path / "r" / ".vprbench-result").stat().st_mtime_ns == newest  # still the last file


def test_the_marker_keeps_its_id_when_the_figure_is_done(tmp_path, monkeypatch):
    seen = {}
    draw = writer.draw_run_figure

    def recording(run, target):
        seen["marker"] = read_marker(tmp_path / "r")
        draw(run, target)

    monkeypatch.setattr(writer, "draw_run_figure", recording)
    result = CliRunner().invoke(
        cli, ["run", "--method", "sad", "--warmup", "0", "--output", str(tmp_path / "r")]
    )
    assert result.exit_code == 0, result.output
    after = read_marker(tmp_path / "r")
    assert seen["marker"]["pending"] == ["pr_curve.png"] and "pending" not in after
    assert after == {k: v for k, v in seen["marker"].items() if k != "pending"}
    assert output_checks.result_id(tmp_path / "r") == seen["marker"]["id"]
