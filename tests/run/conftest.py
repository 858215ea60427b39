"""Conformance checks: those of the methods that train or run a network take seconds each (marked slow),
those of ``external-command`` run a command (marked subprocess)."""

from __future__ import annotations

import pytest

#: measured above 0.5 s a check (``--durations``): the networks and the trained methods
SLOW_METHODS = ("cnn", "cosplace", "eigenplaces", "netvlad", "mixvpr", "mpf", "flynet")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.originalname != "test_conformance" or not hasattr(item, "callspec"):
            continue
        method = item.callspec.id.split(":")[1] if item.callspec.id.startswith("method:") else ""
        if method.split("+")[0] in SLOW_METHODS:
            item.add_marker(pytest.mark.slow)
        if method == "external-command":
            item.add_marker(pytest.mark.subprocess)
