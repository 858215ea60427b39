"""Ground truth: tolerances, explicit sets, files, and the safe reader of VPR-Bench pickles."""

import os

import numpy as np
import pytest

from vprbench.core.errors import UserError
from vprbench.groundtruth.groundtruth import GroundTruth, load_ground_truth


def test_frame_tolerance_sets_and_clipping_at_ends():
    gt = GroundTruth.frame_tolerance(5, 5, 1)
    assert [gt.refs(q).tolist() for q in range(5)] == [[0, 1], [0, 1, 2], [1, 2, 3], [2, 3, 4], [3, 4]]
    assert gt.has_positive.all()


def test_frame_tolerance_with_index_map_and_missing_counterpart():
    gt = GroundTruth.frame_tolerance(3, 10, 1, query_to_ref=np.array([0, 9, -1]))
    assert gt.refs(0).tolist() == [0, 1] and gt.refs(1).tolist() == [8, 9] and gt.refs(2).tolist() == []
    assert gt.has_positive.tolist() == [True, True, False]


def test_frame_tolerance_refuses_different_lengths():
    with pytest.raises(UserError, match="equal length"):
        GroundTruth.frame_tolerance(4, 5, 2)


def test_distance_tolerance():
    ref = np.stack([np.arange(10.0) * 10, np.zeros(10)], axis=1)
    qry = np.array([[3.0, 0.0], [44.0, 5.0], [500.0, 0.0]])
    gt = GroundTruth.distance_tolerance(qry, ref, 10.0)
    assert gt.refs(0).tolist() == [0, 1] and gt.refs(1).tolist() == [4, 5] and gt.refs(2).tolist() == []
    with pytest.raises(UserError, match="NaN"):
        GroundTruth.distance_tolerance(np.array([[np.nan, 0.0]]), ref, 10.0)


def test_contains_is_vectorised_and_rejects_minus_one():
    gt = GroundTruth.from_sets([[1, 2], [0], []], 3)
    q = np.array([0, 0, 1, 2, 0])
    r = np.array([2, 0, 0, 0, -1])
    assert gt.contains(q, r).tolist() == [True, False, True, False, False]
    assert gt.to_matrix().tolist() == [[False, True, True], [True, False, False], [False, False, False]]


def test_out_of_range_sets_error_or_drop():
    with pytest.raises(UserError, match="names reference 5"):
        GroundTruth.from_sets([[0, 5]], 3)
    assert GroundTruth.from_sets([[0, 5]], 3, out_of_range="drop").refs(0).tolist() == [0]


def _vprbench_file(path, rows):
    arr = np.empty((len(rows), 2), dtype=object)
    for i, (q, refs) in enumerate(rows):
        arr[i, 0], arr[i, 1] = q, refs
    np.save(path, arr, allow_pickle=True)


def test_vprbench_npy_rows(tmp_path):
    path = tmp_path / "ground_truth_new.npy"
    _vprbench_file(path, [(0, [0, 1]), (1, [0, 1, 2]), (2, [1, 2, 3])])
    gt = load_ground_truth(path, 3, 3, out_of_range="drop")
    assert [gt.refs(q).tolist() for q in range(3)] == [[0, 1], [0, 1, 2], [1, 2]]
    with pytest.raises(UserError, match="names reference 3"):
        load_ground_truth(path, 3, 3)
    with pytest.raises(UserError, match="names query 2"):
        load_ground_truth(path, 2, 4)


def test_real_vprbench_file_loads(gardens):
    path = gardens / "vprbench_format" / "ground_truth_new.npy"
    gt = load_ground_truth(path, 200, 200, out_of_range="drop")
    assert gt.refs(0).tolist() == [0, 1, 2] and gt.refs(100).tolist() == [98, 99, 100, 101, 102]
    assert gt.refs(199).tolist() == [197, 198, 199]


def test_real_vprbench_file_reads_as_numpy_reads_it(gardens):
    """The safe reader gives exactly the rows of numpy's own unpickler (trusted here: a known file)."""
    from vprbench.groundtruth.gtfiles import read_vprbench_rows

    path = gardens / "vprbench_format" / "ground_truth_new.npy"
    rows = read_vprbench_rows(path)
    trusted = np.load(path, allow_pickle=True, encoding="latin1")
    assert len(rows) == len(trusted) == 200
    for (q, refs), (tq, trefs) in zip(rows, trusted):
        assert q == tq and refs.tolist() == list(trefs)
    # Python-2 pickle of protocol 2: 201 lists, no arrays; rows 198 and 199 pad past the end
    assert rows[199][1].tolist() == [197, 198, 199, 200, 201]


@pytest.mark.parametrize("protocol", [0, 1, 2, 3, 4, 5])
def test_every_pickle_protocol_of_numpy_rows(tmp_path, protocol):
    import pickle

    arr = np.empty((3, 2), dtype=object)
    arr[0] = np.int64(0), np.array([0, 1], dtype=">i4")
    arr[1] = 1, [1, 2]
    arr[2] = np.int32(2), np.array([2], dtype=np.uint8)
    path = tmp_path / "gt.npy"
    with open(path, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "|O", "fortran_order": False, "shape": (3, 2)})
        pickle.dump(arr, fh, protocol=protocol)
    gt = load_ground_truth(path, 3, 3)
    assert [gt.refs(q).tolist() for q in range(3)] == [[0, 1], [1, 2], [2]]


def test_fortran_ordered_object_array_of_rows(tmp_path):
    arr = np.empty((3, 2), dtype=object)
    for q in range(3):
        arr[q, 0], arr[q, 1] = q, [q, (q + 1) % 3]
    np.save(tmp_path / "gt.npy", np.asfortranarray(arr), allow_pickle=True)
    gt = load_ground_truth(tmp_path / "gt.npy", 3, 3)
    assert [gt.refs(q).tolist() for q in range(3)] == [[0, 1], [1, 2], [0, 2]]


def test_rows_as_a_one_dimensional_array_of_lists(tmp_path):
    arr = np.empty(2, dtype=object)
    arr[0], arr[1] = [0, [0]], (1, np.array([0, 1]))
    np.save(tmp_path / "gt.npy", arr, allow_pickle=True)
    assert load_ground_truth(tmp_path / "gt.npy", 2, 2).to_matrix().tolist() == [[True, False], [True, True]]


class _Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned > /dev/null",))


def test_pickle_that_runs_code_is_refused(tmp_path):
    path = tmp_path / "evil.npy"
    arr = np.empty((1, 2), dtype=object)
    arr[0, 0], arr[0, 1] = 0, _Evil()
    np.save(path, arr, allow_pickle=True)
    with pytest.raises(UserError, match="refused ground-truth file"):
        load_ground_truth(path, 1, 1)


def test_pickle_with_foreign_object_is_refused(tmp_path):
    path = tmp_path / "odd.npy"
    arr = np.empty((1, 2), dtype=object)
    arr[0, 0], arr[0, 1] = 0, {"a": 1}
    np.save(path, arr, allow_pickle=True)
    with pytest.raises(UserError):
        load_ground_truth(path, 1, 1)


def test_boolean_matrices_both_orientations_and_npz(tmp_path):
    m = np.zeros((4, 3), dtype=bool)  # references x queries (VPR_Tutorial)
    m[0, 0] = m[1, 1] = m[3, 2] = True
    np.save(tmp_path / "m.npy", m)
    gt = load_ground_truth(tmp_path / "m.npy", n_query=3, n_ref=4)
    assert [gt.refs(q).tolist() for q in range(3)] == [[0], [1], [3]]
    np.save(tmp_path / "mt.npy", m.T)
    assert load_ground_truth(tmp_path / "mt.npy", 3, 4).to_matrix().tolist() == gt.to_matrix().tolist()
    soft = m.copy()
    soft[2, 2] = True
    np.savez(tmp_path / "gt.npz", GThard=m, GTsoft=soft)
    assert load_ground_truth(tmp_path / "gt.npz", 3, 4).refs(2).tolist() == [3]
    assert load_ground_truth(tmp_path / "gt.npz", 3, 4, soft=True).refs(2).tolist() == [2, 3]


def test_matrix_of_wrong_shape(tmp_path):
    np.save(tmp_path / "m.npy", np.zeros((5, 5), dtype=bool))
    with pytest.raises(UserError, match="expected \\(4, 3\\)"):
        load_ground_truth(tmp_path / "m.npy", 3, 4)


def test_csv(tmp_path):
    path = tmp_path / "gt.csv"
    path.write_text("query_index,ref_index\n0,0,1\n1,2 3\n")
    gt = load_ground_truth(path, 3, 4)
    assert [gt.refs(q).tolist() for q in range(3)] == [[0, 1], [2, 3], []]
    path.write_text("query_index,ref_index\n0,0\n0,1\n")
    with pytest.raises(UserError, match="query 0 appears again"):
        load_ground_truth(path, 3, 4)
    path.write_text("0,0\nx,y\n")
    with pytest.raises(UserError, match="expected ASCII decimal integers"):
        load_ground_truth(path, 3, 4)
    path.write_text("1,0\n0,0\n")  # a first data row is data, never skipped as a header
    assert load_ground_truth(path, 3, 4).refs(1).tolist() == [0]
    path.write_text("7,0\n")
    with pytest.raises(UserError, match="query 7 out of range"):
        load_ground_truth(path, 3, 4)


def test_missing_and_unknown_files(tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        load_ground_truth(tmp_path / "none.npy", 1, 1)
    (tmp_path / "gt.txt").write_text("0 0")
    with pytest.raises(UserError, match="expected .npy, .npz or .csv"):
        load_ground_truth(tmp_path / "gt.txt", 1, 1)
    (tmp_path / "broken.npy").write_bytes(b"not numpy")
    with pytest.raises(UserError):
        load_ground_truth(tmp_path / "broken.npy", 1, 1)
