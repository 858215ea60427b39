"""Every file vprbench writes says which schema it follows; report JSONs share one shape."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from click.testing import CliRunner
from helpers import REPO

from vprbench.cli.main import cli
from vprbench.results.cell_index import cell_folder, read_index
from vprbench.results.schema import SCHEMA_VERSION

REPORTS = REPO / "reports"


@pytest.mark.slow
def test_run_and_compare_files_carry_the_schema_version(tmp_path):
    out = tmp_path / "cmp"
    result = CliRunner().invoke(
        cli, ["compare", "--method", "sad", "--method", "prior", "--warmup", "0", "--output", str(out)]
    )
    assert result.exit_code == 0, result.output
    cells = read_index(out).cells
    assert sorted(c.method for c in cells) == ["prior", "sad"]
    for cell in cells:
        folder = cell_folder(out, cell)
        assert folder is not None
        for name in ("config.json", "metrics.json"):
            assert json.loads((folder / name).read_text())["schema_version"] == SCHEMA_VERSION
    summary = pd.read_csv(out / "summary.csv")
    assert (summary["schema_version"] == SCHEMA_VERSION).all()


@pytest.mark.parametrize("path", sorted(REPORTS.glob("*.json")), ids=lambda p: p.name)
def test_report_jsons_have_one_shape(path):
    data = json.loads(path.read_text())
    assert set(data) == {"schema_version", "report", "command", "machine", "results", "notes"}, path.name
    assert data["schema_version"] == SCHEMA_VERSION and isinstance(data["notes"], list)
