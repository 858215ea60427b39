"""Conformance tests generated from the registry: every method and dataset, the day it registers.

The checks themselves live in :mod:`vprbench.run.testing`, so third-party plugins run the same ones.
"""

from __future__ import annotations

from vprbench.core.registry import list_datasets, list_methods
from vprbench.run.testing import conformance_test


def test_registry_is_populated():
    assert "sad" in list_methods() and {"synthetic", "nordland-100", "gardens-point"} <= set(list_datasets())


test_conformance = conformance_test(methods=list_methods(), datasets=list_datasets())
