"""Documentation coverage: every built-in method and dataset, and every CLI command, is in the README.

Plugins installed from other packages are theirs to document, so only vprbench's own are checked.
"""

import re

import pytest
from helpers import REPO

from vprbench.cli.main import cli
from vprbench.core.registry import dataset_class, list_datasets, list_methods, method_class

README = (REPO / "README.md").read_text()


def builtin(names, lookup):
    return [n for n in names if lookup(n).__module__.startswith("vprbench.")]


@pytest.mark.parametrize("name", builtin(list_methods(), method_class))
def test_method_in_readme_tables(name):
    assert re.search(rf"^\| `{re.escape(name)}` \|", README, re.M), (
        f"README has no table row for method {name}"
    )
    assert method_class(name).__doc__, f"method {name} has no docstring"


@pytest.mark.parametrize("name", builtin(list_datasets(), dataset_class))
def test_dataset_in_readme_tables(name):
    assert re.search(rf"^\| `{re.escape(name)}` \|", README, re.M), (
        f"README has no table row for dataset {name}"
    )
    assert dataset_class(name).__doc__


@pytest.mark.parametrize("command", sorted(cli.commands))
def test_command_in_readme_usage(command):
    assert f"vprbench {command}" in README
