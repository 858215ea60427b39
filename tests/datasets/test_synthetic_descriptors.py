"""synthetic --set kind=descriptors: descriptors made directly, seeded, with positions that give a
sensible ground truth, run end to end with external-descriptors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import assert_user_error, run_cli

from vprbench.core.errors import UserError
from vprbench.core.registry import get_dataset
from vprbench.datasets.synthetic_descriptors import CHUNK, make_descriptors


def pair(**over):
    return get_dataset(
        "synthetic", kind="descriptors", **{"n": 3000, "queries": 400, "dim": 32, **over}
    ).pair()


def test_seeded_shapes_and_positions():
    a, b, c = pair(), pair(), pair(seed=1)
    ra, qa = a.reference.descriptors(), a.query.descriptors()
    assert ra.shape == (3000, 32) and qa.shape == (400, 32) and ra.dtype == np.float32
    np.testing.assert_array_equal(ra, b.reference.descriptors())
    np.testing.assert_array_equal(qa, b.query.descriptors())
    assert not np.array_equal(ra, c.reference.descriptors())
    q = a.query.positions[:, 0]
    assert (np.diff(q) > 0).all() and 0 <= q.min() and q.max() <= 2999  # spread over the route, in order
    counts = np.diff(a.ground_truth.indptr)
    assert counts.min() >= 3 and counts.max() <= 5  # within 2 m of a place every metre


def test_neighbouring_places_look_alike_far_ones_do_not():
    pos = np.array([100.0, 101.0, 2000.0])
    d = make_descriptors(pos, 256, 0.0, seed=0, role=0)
    cos = (d @ d.T) / np.outer(np.linalg.norm(d, axis=1), np.linalg.norm(d, axis=1))
    assert cos[0, 1] > 0.9 and abs(cos[0, 2]) < 0.3


def test_rows_beyond_one_chunk_are_made_like_the_first():
    pos = np.arange(CHUNK + 10, dtype=np.float64)
    d = make_descriptors(pos, 4, 0.0, seed=2, role=0)  # noiseless: the place code alone
    np.testing.assert_array_equal(d[CHUNK:], make_descriptors(pos[CHUNK:], 4, 0.0, seed=2, role=0))


@pytest.mark.slow
def test_run_end_to_end(capsys, tmp_path):
    code, _, err = run_cli(
        capsys, "run", "--dataset", "synthetic", "--set", "kind=descriptors", "--set", "n=4000",
        "--set", "queries=300", "--set", "dim=64", "--method", "external-descriptors",
        "--output", str(tmp_path / "o"),
    )  # fmt: skip
    assert code == 0, err
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["n_queries"] == 300 and 0.2 < metrics["recall_at_1"] < 1.0


def test_options_that_need_descriptors_are_refused_with_frames(capsys, tmp_path):
    with pytest.raises(UserError, match="needs --set kind=descriptors"):
        get_dataset("synthetic", queries=10)
    with pytest.raises(UserError, match="kind=descriptors for larger"):
        get_dataset("synthetic", n=2_000_000)
    code, _, err = run_cli(
        capsys, "run", "--dataset", "synthetic", "--set", "kind=descriptors", "--set", "n=50",
        "--method", "sad", "--output", str(tmp_path / "p"),
    )  # fmt: skip
    assert_user_error(code, err, "not images", "external-descriptors")
