"""The README's method and dataset tables are `vprbench list --markdown`'s output: written from the
plugins' classes, so a README row that differs from its plugin fails here."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from vprbench.cli._plugin_tables import KINDS, markdown_table, readme_table
from vprbench.cli.main import cli
from vprbench.core.registry import dataset_class, list_datasets, list_methods, method_class

README = Path(__file__).resolve().parents[2] / "README.md"


@pytest.mark.parametrize("kind", KINDS)
def test_readme_table_is_the_registry_table(kind):
    """Only the built-in plugins: other tests register probe methods in this process."""
    held = readme_table(README.read_text(encoding="utf-8"), kind)
    assert held is not None, f"README has no generated {kind} table (markers missing)"
    assert held == markdown_table(kind, builtin=True), (
        f"README's {kind} table differs from the plugins: paste `vprbench list {kind} --markdown` "
        "between its markers"
    )


def test_every_builtin_has_its_own_row():
    methods, datasets = markdown_table("methods"), markdown_table("datasets")
    for name in list_methods():
        assert f"| `{name}` | {method_class(name).about or method_class(name).summary} |" in methods
    for name in list_datasets():
        assert f"| `{name}` |" in datasets and dataset_class(name).layout, name


def test_a_changed_plugin_no_longer_matches_the_readme(monkeypatch):
    readme = README.read_text(encoding="utf-8")
    monkeypatch.setattr(method_class("sad"), "about", "something else")
    assert readme_table(readme, "methods") != markdown_table("methods")
    monkeypatch.setattr(dataset_class("folders"), "list_order", 1)  # a row moved
    assert markdown_table("datasets").splitlines()[2].startswith("| `folders` |")
    assert readme_table(readme, "datasets") != markdown_table("datasets")


def test_derived_cells():
    sad, seq = markdown_table("methods").splitlines()[2:4]
    assert sad.endswith("| no | – |") and seq.startswith("| `seqslam` |")  # sequential False; no size
    gardens = next(r for r in markdown_table("datasets").splitlines() if r.startswith("| `gardens-point` |"))
    assert gardens.endswith("| day_right → night_right | ±2 frames |")  # pair and tolerance from the class


def test_cli_prints_the_tables():
    runner = CliRunner()
    both = runner.invoke(cli, ["list", "--markdown"])
    assert both.exit_code == 0, both.output
    assert both.output == markdown_table("methods") + "\n\n" + markdown_table("datasets") + "\n"
    one = runner.invoke(cli, ["list", "datasets", "--markdown"])
    assert one.exit_code == 0 and one.output == markdown_table("datasets") + "\n"


def test_json_and_markdown_together_is_one_clear_error():
    result = CliRunner().invoke(cli, ["list", "--json", "--markdown"])
    assert result.exit_code != 0
    assert "--json and --markdown" in result.output and "Traceback" not in result.output
