"""Every built-in method's metrics on Nordland-100 and Gardens Point equal the committed ones (==).

The fixture ``tests/fixtures/builtin_metrics.json`` is written by ``scripts/freeze_metrics.py``
(its header says the command, commit and pairs); this test reruns the same through the public
command line and compares every key of each run's ``metrics.json`` (``timing`` aside) exactly.
A change that moves a metric on purpose regenerates the fixture and says so.
"""

from __future__ import annotations

import importlib.util
import json

import pytest
from helpers import REPO

FIXTURE = json.loads((REPO / "tests" / "fixtures" / "builtin_metrics.json").read_text())


def _freeze_script():
    spec = importlib.util.spec_from_file_location("freeze_metrics", REPO / "scripts" / "freeze_metrics.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


freeze = _freeze_script()


def test_every_registered_method_is_frozen_or_skipped_with_a_reason():
    frozen = {pair: set(runs) | set(FIXTURE["skipped"]) for pair, runs in FIXTURE["runs"].items()}
    listed = set(freeze.builtin_methods())
    assert set(FIXTURE["runs"]) == set(freeze.PAIRS), "the fixture freezes the script's pairs"
    for pair, names in frozen.items():
        assert names == listed, (
            f"{pair}: methods listed but not frozen {sorted(listed - names)}, frozen but gone "
            f"{sorted(names - listed)}; regenerate with: {FIXTURE['command']}"
        )
    assert all(FIXTURE["skipped"].values()), "every skipped method says why"


def _differences(expected: dict, actual: dict) -> list[str]:
    """One line per method whose options or metrics differ (compared as JSON text: exact, NaN-safe)."""
    lines = []
    for method, want in expected.items():
        got = actual[method]
        for part in ("options", "metrics"):
            keys = set(want[part]) | set(got[part])
            bad = sorted(k for k in keys if json.dumps(want[part].get(k)) != json.dumps(got[part].get(k)))
            lines += [
                f"{method} {part}.{k}: frozen {want[part].get(k)!r}, now {got[part].get(k)!r}" for k in bad
            ]
    return lines


@pytest.mark.slow
@pytest.mark.data
@pytest.mark.parametrize("pair", sorted(FIXTURE["runs"]))
def test_metrics_identical_to_the_committed_numbers(pair):
    missing = freeze.data_missing(pair)
    if missing:
        pytest.skip(missing)
    expected = FIXTURE["runs"][pair]
    actual = freeze.collect(pair, sorted(expected))
    differences = _differences(expected, actual)
    where = f"frozen on {FIXTURE.get('machine', 'an unrecorded machine')} at {FIXTURE['vprbench_commit']}"
    assert not differences, f"{pair}, {where}:\n" + "\n".join(differences)
