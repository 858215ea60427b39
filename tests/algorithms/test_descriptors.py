"""Descriptor files (no pickle), row checks, and the similarity of two descriptor sets."""

from __future__ import annotations

import numpy as np
import pytest

from vprbench.algorithms.descriptors import check_rows, descriptor_similarity, load_array
from vprbench.algorithms.sad import sad_matrix
from vprbench.api.external_base import simple_descriptors
from vprbench.core.errors import UserError
from vprbench.core.registry import get_dataset


def test_every_format_reads_the_same_array(tmp_path):
    x = np.arange(12, dtype=np.float64).reshape(4, 3) / 7
    np.save(tmp_path / "a.npy", x)
    np.savez(tmp_path / "one.npz", x)
    np.savez(tmp_path / "keys.npz", ref=x, query=2 * x)
    np.savez(tmp_path / "named.npz", descriptors=x, other=2 * x)
    np.savetxt(tmp_path / "a.csv", x, delimiter=",")
    np.savetxt(tmp_path / "a.txt", x)
    for spec in ("a.npy", "one.npz", "keys.npz:ref", "named.npz", "a.csv", "a.txt"):
        np.testing.assert_allclose(load_array(str(tmp_path / spec), "f"), x, err_msg=spec)
    np.testing.assert_allclose(load_array(str(tmp_path / "keys.npz:query"), "f"), 2 * x)


@pytest.mark.parametrize(
    "spec, message",
    [
        ("", "option 'f' is required"),
        ("missing.npy", "does not exist"),
        ("keys.npz", "holds arrays"),
        ("keys.npz:nope", "holds arrays"),
        ("pickled.npy", "could not read"),
        ("garbage.npy", "not a .npy/.npz/.csv file|could not read"),
    ],
)
def test_bad_files_are_one_line_errors(tmp_path, spec, message):
    np.savez(tmp_path / "keys.npz", ref=np.ones((2, 2)), query=np.ones((2, 2)))
    np.save(tmp_path / "pickled.npy", np.array([{"code": 1}], dtype=object), allow_pickle=True)
    (tmp_path / "garbage.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(UserError, match=message) as err:
        load_array(str(tmp_path / spec) if spec else "", "f")
    assert "\n" not in str(err.value)


def test_check_rows_gives_contiguous_float32_or_a_user_error():
    ok = check_rows(np.ones((3, 2), dtype=np.float64)[:, ::-1], 3, "traverse", "file")
    assert ok.dtype == np.float32 and ok.flags.c_contiguous
    for bad, message in [
        (np.ones((2, 2)), "has 2 rows"),
        (np.ones(3), "expected \\(3, D\\)"),
        (np.array([[1, np.inf], [0, 0], [0, 0]]), "rows 0"),
        (np.ones((3, 2), dtype=complex), "expected real numbers"),
        (np.array([["a"], ["b"], ["c"]]), "expected real numbers"),
    ]:
        with pytest.raises(UserError, match=message):
            check_rows(bad, 3, "traverse", "file")


def test_similarity_metrics():
    rng = np.random.default_rng(0)
    q, r = rng.normal(size=(6, 5)).astype(np.float32), rng.normal(size=(8, 5)).astype(np.float32)
    qn = q / np.linalg.norm(q, axis=1, keepdims=True)
    rn = r / np.linalg.norm(r, axis=1, keepdims=True)
    np.testing.assert_allclose(descriptor_similarity(q, r), qn @ rn.T, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(
        descriptor_similarity(q, r, "l2"), -np.linalg.norm(q[:, None] - r[None], axis=2), rtol=1e-5
    )
    np.testing.assert_allclose(descriptor_similarity(q, r, "l1"), -sad_matrix(q, r), rtol=1e-6)
    assert descriptor_similarity(q, r).shape == (6, 8)


def test_a_zero_descriptor_has_cosine_zero_and_self_matches_are_exact():
    x = np.random.default_rng(3).normal(size=(50, 64)).astype(np.float32)
    for metric in ("cosine", "l2", "l1"):
        assert (descriptor_similarity(x, x, metric).argmax(axis=1) == np.arange(50)).all()
    zero = np.zeros((1, 64), dtype=np.float32)
    assert (descriptor_similarity(zero, x) == 0).all()


def test_simple_descriptors_are_flat_patch_normalised_thumbnails():
    traverse = get_dataset("nordland-100").pair("summer", "winter").reference.subset(range(3))
    d = simple_descriptors(traverse)
    assert d.shape == (3, 32 * 16) and d.dtype == np.float32 and np.isfinite(d).all()
