"""ground_truth.npz: what a run folder saves of its ground truth reads back the same, and a
damaged file gives one line."""

from __future__ import annotations

import numpy as np
import pytest

from vprbench.core.errors import UserError
from vprbench.groundtruth.groundtruth import GroundTruth
from vprbench.groundtruth.truth_file import read_truth, write_truth


def test_round_trip_with_ignore_set(tmp_path):
    gt = GroundTruth.from_sets([[0, 1], [], [3]], n_ref=5)
    gt.ignore = GroundTruth.from_sets([[2], [4], []], n_ref=5)
    write_truth(gt, tmp_path / "gt.npz")
    back = read_truth(tmp_path / "gt.npz")
    assert back.n_ref == 5 and back.n_query == 3
    assert (back.to_matrix() == gt.to_matrix()).all()
    assert (back.ignore.to_matrix() == gt.ignore.to_matrix()).all()


def test_damaged_files_are_one_line(tmp_path):
    path = tmp_path / "gt.npz"
    np.savez(path, indptr=np.array([0, 2, 1]), indices=np.array([0, 1]), n_ref=np.int64(3))
    with pytest.raises(UserError, match="bad CSR"):
        read_truth(path)
    np.savez(path, indptr=np.array([0, 1]), indices=np.array([7]), n_ref=np.int64(3))
    with pytest.raises(UserError, match="bad CSR"):
        read_truth(path)
    path.write_bytes(b"not a zip")
    with pytest.raises(UserError, match="cannot read"):
        read_truth(path)
    with pytest.raises(UserError, match="does not exist"):
        read_truth(tmp_path / "missing.npz")
