"""Conformance checks: those of the methods that train or run a network take seconds each (marked slow),
those of ``external-command`` run a command (marked subprocess)."""

from __future__ import annotations

import pytest

from vprbench.run import execute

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


@pytest.fixture
def plans(monkeypatch) -> list:
    """Every plan the in-process executor (:func:`vprbench.run.execute.in_process`) is given, in
    order, while it runs them as usual."""
    seen: list = []
    original = execute.in_process

    def spy(plan, *args, **kwargs):
        seen.append(plan)
        yield from original(plan, *args, **kwargs)

    monkeypatch.setattr(execute, "in_process", spy)
    return seen
