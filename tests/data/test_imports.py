"""Imports: hloc's global-feats .h5 into external-descriptors, VPR-Bench's precomputed_data_corrected.npy
into external-similarity (read by the safe pickle interpreter); round trips and one line per bad file."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
from helpers import assert_user_error, run_cli, set_args

from vprbench.groundtruth.gtpickle import Refused, parse_object_array

SYNTH = ["--dataset", "synthetic", "--set", "n=30", "--warmup", "0"]
N = 30


def _metrics(folder):
    data = json.loads((folder / "metrics.json").read_text())
    return {k: data[k] for k in ("auc_pr", "auc_pr_multi", "recall_at_1", "recall_at_5", "max_f1")}


@pytest.fixture(scope="module")
def synthetic_run(tmp_path_factory) -> tuple[list[str], list[str], np.ndarray]:
    """The synthetic pair's frame names as retrievals.npz records them, and sad's S (one run a module)."""
    out = tmp_path_factory.mktemp("names") / "names"
    code, _, _ = run_cli(None, "run", *SYNTH, "--output", str(out))
    assert code == 0
    with np.load(out / "retrievals.npz") as npz:
        refs, queries = [str(n) for n in npz["reference_names"]], [str(n) for n in npz["query_names"]]
    return refs, queries, np.load(out / "similarity.npy")


# ---- hloc ---------------------------------------------------------------------------------------


@pytest.fixture
def h5py():
    return pytest.importorskip("h5py", reason="h5py is not installed (pip install h5py)")


def _write_h5(path, names, desc, dtype=np.float16):
    """As hloc.extract_features writes it: a group per image name, dataset global_descriptor."""
    import h5py

    with h5py.File(path, "w") as fh:
        for name, row in zip(names, desc):
            fh.create_group(name).create_dataset("global_descriptor", data=row.astype(dtype))


def _run_desc(capsys, out, ref, query, *extra):
    return run_cli(
        capsys,
        "run",
        *SYNTH,
        *["--method", "external-descriptors", "--set", f"ref_descriptors={ref}"],
        *["--set", f"query_descriptors={query}", "--output", str(out), *extra],
    )


@pytest.mark.slow
def test_hloc_global_features_round_trip(tmp_path, capsys, h5py, synthetic_run):
    ref_names, q_names, _ = synthetic_run
    rng = np.random.default_rng(0)
    ref, query = rng.normal(size=(N, 8)), rng.normal(size=(N, 8))
    order = rng.permutation(N)  # the file's order is not the traverse's: names decide
    _write_h5(tmp_path / "ref.h5", [ref_names[i] for i in order], ref[order])
    _write_h5(tmp_path / "q.h5", [q_names[i] for i in order], query[order])
    np.save(tmp_path / "ref.npy", ref.astype(np.float16))
    np.save(tmp_path / "q.npy", query.astype(np.float16))
    code, _, err = _run_desc(capsys, tmp_path / "h5", tmp_path / "ref.h5", tmp_path / "q.h5")
    assert code == 0, err
    code, _, err = _run_desc(capsys, tmp_path / "npy", tmp_path / "ref.npy", tmp_path / "q.npy")
    assert code == 0, err
    assert _metrics(tmp_path / "h5") == _metrics(tmp_path / "npy")
    back = np.load(tmp_path / "h5" / "descriptors" / "reference.npy")
    assert np.array_equal(back, ref.astype(np.float16).astype(np.float32))  # exported as read


@pytest.mark.slow
def test_hloc_file_with_both_traverses_under_folders(tmp_path, capsys, h5py, synthetic_run):
    ref_names, q_names, _ = synthetic_run
    rng = np.random.default_rng(1)
    ref, query = rng.normal(size=(N, 4)), rng.normal(size=(N, 4))
    both = tmp_path / "global-feats-netvlad.h5"
    _write_h5(both, [f"db/{n}" for n in ref_names] + [f"query/{n}" for n in q_names], np.r_[ref, query])
    code, _, err = _run_desc(capsys, tmp_path / "a", f"{both}:db", f"{both}:query")
    assert code == 0, err
    np.save(tmp_path / "ref.npy", ref.astype(np.float16))
    np.save(tmp_path / "q.npy", query.astype(np.float16))
    code, _, err = _run_desc(capsys, tmp_path / "b", tmp_path / "ref.npy", tmp_path / "q.npy")
    assert code == 0, err
    assert _metrics(tmp_path / "a") == _metrics(tmp_path / "b")


def test_bad_hloc_files_are_one_line(tmp_path, capsys, h5py, synthetic_run):
    ref_names, q_names, _ = synthetic_run
    rng = np.random.default_rng(2)
    good = tmp_path / "q.h5"
    _write_h5(good, q_names, rng.normal(size=(N, 4)))
    missing = tmp_path / "missing.h5"
    _write_h5(missing, ref_names[:-1], rng.normal(size=(N - 1, 4)))
    code, _, err = _run_desc(capsys, tmp_path / "x1", missing, good)
    assert_user_error(code, err, repr(ref_names[-1]), "no image")
    extra = tmp_path / "extra.h5"
    _write_h5(extra, [*ref_names, "stray.jpg"], rng.normal(size=(N + 1, 4)))
    code, _, err = _run_desc(capsys, tmp_path / "x2", extra, good)
    assert_user_error(code, err, "'stray.jpg'", "not frames")
    ragged = tmp_path / "ragged.h5"
    with h5py.File(ragged, "w") as fh:
        for i, name in enumerate(ref_names):
            fh.create_group(name).create_dataset("global_descriptor", data=np.zeros(4 + (i == 3)))
    code, _, err = _run_desc(capsys, tmp_path / "x3", ragged, good)
    assert_user_error(code, err, "shapes")
    empty = tmp_path / "empty.h5"
    with h5py.File(empty, "w") as fh:
        fh.create_group(ref_names[0]).create_dataset("keypoints", data=np.zeros((3, 2)))
    code, _, err = _run_desc(capsys, tmp_path / "x4", empty, good)
    assert_user_error(code, err, "global_descriptor")
    strings = tmp_path / "strings.h5"
    with h5py.File(strings, "w") as fh:
        for name in ref_names:
            fh.create_group(name).create_dataset("global_descriptor", data=np.array([b"a", b"b"]))
    code, _, err = _run_desc(capsys, tmp_path / "x6", strings, good)
    assert_user_error(code, err, "expected numbers")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5 at all")
    code, _, err = _run_desc(capsys, tmp_path / "x5", tmp_path / "junk.h5", good)
    assert_user_error(code, err, "HDF5")
    assert not any((tmp_path / f"x{i}").exists() for i in range(1, 7))


# ---- VPR-Bench ------------------------------------------------------------------------------------


def _precomputed(S, order, wrap=np.asarray):
    """VPR-Bench's object array: query indices, matches, scores, all scores, encode and match time."""
    obj = np.empty(6, dtype=object)
    obj[0], obj[1], obj[2] = order, S[order].argmax(axis=1), S[order].max(axis=1)
    obj[3], obj[4], obj[5] = wrap(S[order]), 0.25, 1e-4
    return obj


def _save_protocol2(path, obj):
    """np.save as Python 2 wrote it (VPR-Bench's environment): pickle protocol 2 after the header."""
    with open(path, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, np.lib.format.header_data_from_array_1_0(obj))
        pickle.dump(obj, fh, protocol=2)


def _run_sim(capsys, out, path):
    args = ("--method", "external-similarity", *set_args(similarity=path))
    return run_cli(capsys, "run", *SYNTH, *args, "--output", str(out))


@pytest.mark.parametrize("variant", ["npy", "protocol2", "rows_as_lists"])
def test_vprbench_precomputed_round_trip(tmp_path, capsys, variant, synthetic_run):
    _, _, S = synthetic_run
    order = np.random.default_rng(3).permutation(N)
    plain = tmp_path / "S.npy"
    np.save(plain, S.astype(np.float64))
    path = tmp_path / "precomputed_data_corrected.npy"
    if variant == "rows_as_lists":
        obj = _precomputed(S.astype(np.float64), order, wrap=lambda m: [list(map(float, r)) for r in m])
        obj[0] = [int(i) for i in order]
        _save_protocol2(path, obj)
    elif variant == "protocol2":
        _save_protocol2(path, _precomputed(S.astype(np.float64), order))
    else:
        np.save(path, _precomputed(S.astype(np.float64), order), allow_pickle=True)
    assert np.array_equal(np.load(path, allow_pickle=True)[3], S[order])  # numpy reads it the same way
    code, _, err = _run_sim(capsys, tmp_path / "pc", path)
    assert code == 0, err
    code, _, err = _run_sim(capsys, tmp_path / "plain", plain)
    assert code == 0, err
    assert _metrics(tmp_path / "pc") == _metrics(tmp_path / "plain")
    assert np.array_equal(
        np.load(tmp_path / "pc" / "similarity.npy"), np.load(tmp_path / "plain" / "similarity.npy")
    )


class _Evil:
    def __reduce__(self):
        import os

        return (os.system, ("echo pwned > /dev/null",))


def test_bad_vprbench_files_are_one_line(tmp_path, capsys, synthetic_run):
    _, _, S = synthetic_run
    S = S.astype(np.float64)
    order = np.arange(N)
    cases = {}
    obj = _precomputed(S[:, :-1], order)  # one reference short
    cases["short"] = (obj, "30 x 29")
    obj = _precomputed(S, order)
    obj[0] = np.r_[order[:-1], 0]  # query 0 twice
    cases["dup"] = (obj, "once each")
    obj = _precomputed(S, order)
    obj[3] = _Evil()
    cases["evil"] = (obj, "refused global")
    obj = _precomputed(S, order)
    obj[3] = {"S": 1}
    cases["dict"] = (obj, "refused")
    obj = _precomputed(S, order)
    obj[3] = [["high"] * N] * N
    cases["strings"] = (obj, "not numbers")
    obj = np.empty(2, dtype=object)
    obj[0], obj[1] = order, S
    cases["two"] = (obj, "4 to 6 items")
    for name, (obj, needle) in cases.items():
        path = tmp_path / f"{name}.npy"
        _save_protocol2(path, obj)
        code, _, err = _run_sim(capsys, tmp_path / f"out-{name}", path)
        assert_user_error(code, err, needle)
        assert not (tmp_path / f"out-{name}").exists(), name


def test_floats_stay_refused_in_ground_truth_pickles():
    """The ground-truth reader is unchanged: floats are accepted only where asked for."""
    data = pickle.dumps(np.array([[0, [1.5]]], dtype=object), protocol=2)
    with pytest.raises(Refused, match="float"):
        parse_object_array(data)
    assert parse_object_array(data, floats=True).shape == (1, 2)
    rows = pickle.dumps(np.array([[0, np.array([0.5, 1.0])]], dtype=object), protocol=4)
    with pytest.raises(Refused, match="dtype 'f8'; only plain integer"):
        parse_object_array(rows)
    assert parse_object_array(rows, floats=True).values[1].values.dtype == np.float64
