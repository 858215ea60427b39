"""The FlyNet algorithm: the sparse binary matrix, its seeding and the winner-take-all code."""

import numpy as np
import pytest

from vprbench.algorithms.fna import FNA_KEYS, FNA_OPTIONS, fna_connections, fna_dense, fna_encode, fna_matrix
from vprbench.core.errors import UserError


def test_fna_matrix_is_sparse_binary_and_drawn_without_replacement():
    index = fna_matrix(seed=5)
    assert index.shape == (64, 204)  # int(0.1 * 2048) inputs per output
    assert all(len(np.unique(row)) == 204 for row in index)
    assert index.min() >= 0 and index.max() < 2048
    assert (np.diff(index, axis=1) > 0).all(), "indices sorted per output"
    w = fna_dense(index, 2048)
    assert w.dtype == np.float32 and set(np.unique(w)) == {0.0, 1.0}
    np.testing.assert_array_equal(w.sum(axis=0), 204)
    assert w.mean() == pytest.approx(204 / 2048)
    assert len({tuple(r) for r in index}) == 64, "outputs draw their inputs independently"


def test_fna_is_seeded():
    np.testing.assert_array_equal(fna_matrix(3), fna_matrix(3))
    assert not np.array_equal(fna_matrix(3), fna_matrix(4))


def test_fna_matrix_sizes_follow_inputs_units_and_fraction():
    assert fna_matrix(0, m=32, n=7, fraction=0.25).shape == (7, 8)
    assert fna_matrix(0, m=10, n=3, fraction=1.0).tolist() == [list(range(10))] * 3


@pytest.mark.parametrize("m,fraction", [(2048, 0.0), (2048, 0.0004), (9, 0.1)])
def test_too_few_connections_are_user_errors(m, fraction):
    with pytest.raises(UserError, match="connections"):
        fna_connections(m, fraction)
    with pytest.raises(UserError, match="connections"):
        fna_matrix(0, m=m, fraction=fraction)


def test_wta_keeps_exactly_the_top_half_even_with_ties():
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (20, 32, 64), dtype=np.uint8)
    images[0] = 128  # a flat frame: all 64 sums tie
    index = fna_matrix(1)
    code = fna_encode(images, index)
    assert code.dtype == np.uint8 and set(np.unique(code)) <= {0, 1}
    np.testing.assert_array_equal(code.sum(axis=1), 32)
    y = images.reshape(20, -1).astype(np.int64) @ fna_dense(index, 2048).astype(np.int64)
    for row, sums in zip(code[1:], y[1:]):  # every winner sums at least as much as every loser
        assert sums[row == 1].min() >= sums[row == 0].max()
    np.testing.assert_array_equal(code[0], np.r_[np.ones(32), np.zeros(32)])  # ties: lower index
    assert fna_encode(images, index, wta=0.25).sum(axis=1).tolist() == [16] * 20


def test_the_code_is_that_of_frames_scaled_to_one():
    rng = np.random.default_rng(1)
    images = rng.integers(0, 256, (5, 4, 8), dtype=np.uint8)
    index = fna_matrix(2, m=32, n=16, fraction=0.25)
    y = (images.reshape(5, -1) / 255.0) @ fna_dense(index, 32)  # the paper's [0, 1] pixels
    code = fna_encode(images, index)
    for row, sums in zip(code, y):
        assert sums[row == 1].min() >= sums[row == 0].max()


def test_a_frame_smaller_than_the_matrix_is_a_user_error():
    with pytest.raises(UserError, match="pixels per frame"):
        fna_encode(np.zeros((2, 4, 4), dtype=np.uint8), fna_matrix(0))


def test_the_keys_a_model_must_match_are_the_front_end_options():
    assert FNA_KEYS == ("width", "height", "interpolation", "fna_units", "fna_fraction", "wta")
    assert {k: o.default for k, o in FNA_OPTIONS.items()} == {
        "width": 64,
        "height": 32,
        "interpolation": "area",
        "fna_units": 64,
        "fna_fraction": 0.1,
        "wta": 0.5,
    }
    for key, option in FNA_OPTIONS.items():
        assert option.doc and (option.choices or option.high is not None), key
