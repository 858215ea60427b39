"""Conformance tests generated from the registry: every method and dataset, the day it registers.

The checks themselves live in :mod:`vprbench.run.testing`, so third-party plugins run the same ones.
"""

from __future__ import annotations

from vprbench.core.registry import list_datasets, list_methods
from vprbench.run.testing import conformance_test


def test_registry_is_populated():
    assert "sad" in list_methods() and {"synthetic", "nordland-100", "gardens-point"} <= set(list_datasets())


# the registry's methods, less those test modules register for themselves ("test-..."): which of
# those exist here depends on the order the test files are collected in
OWN_METHODS = [name for name in list_methods() if not name.startswith("test-")]
test_conformance = conformance_test(methods=OWN_METHODS, datasets=list_datasets())
