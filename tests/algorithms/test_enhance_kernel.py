"""SeqSLAM's compiled contrast enhancement: bit-identical to the NumPy code it replaces."""

from __future__ import annotations

import numpy as np
import pytest

from vprbench.api import seqsearch
from vprbench.core.errors import UserError

KERNEL = seqsearch._enhance_kernel
needs_kernel = pytest.mark.skipif(KERNEL is None, reason="the compiled enhancement is not built")


def numpy_enhance(rows, R, window, monkeypatch, out=None):
    with monkeypatch.context() as m:
        m.setattr(seqsearch, "_enhance_kernel", None)
        return seqsearch.enhance(rows, R, window, out=out)


@needs_kernel
@pytest.mark.parametrize("window", ["inclusive", "half-open"])
@pytest.mark.parametrize(
    "R, n", [(10, 300), (10, 7), (9, 50), (10, 1), (2, 400), (1, 100), (10, 2), (20, 21)]
)
def test_compiled_enhancement_is_bit_identical(window, R, n, monkeypatch):
    rng = np.random.default_rng(R * 1000 + n)
    rows = (rng.random((6, n), dtype=np.float32) * 3).astype(np.float32)
    rows[1] = 2.0  # a flat row: all zeros
    rows[2, 10:40] = 1.0  # flat windows inside a row
    rows[3] = np.round(rows[3] * 4) / 4  # ties and repeated values
    want = numpy_enhance(rows, R, window, monkeypatch)
    got = seqsearch.enhance(rows, R, window)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))


@needs_kernel
def test_strided_rows_and_out_are_written_in_place(monkeypatch):
    rng = np.random.default_rng(5)
    rows = rng.random((9, 130), dtype=np.float32)
    buf = np.full((9, 140), np.inf, dtype=np.float32)
    target = buf[:, 4:134]  # rows of the padded search buffer
    seqsearch.enhance(rows[:, :], 10, out=target)
    np.testing.assert_array_equal(target, numpy_enhance(rows, 10, "inclusive", monkeypatch))
    assert np.isinf(buf[:, :4]).all() and np.isinf(buf[:, 134:]).all()
    view = rng.random((9, 260), dtype=np.float32)[:, ::2]  # non-contiguous columns
    np.testing.assert_array_equal(
        seqsearch.enhance(view, 10), numpy_enhance(np.ascontiguousarray(view), 10, "inclusive", monkeypatch)
    )


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_differences_are_a_user_error(bad, monkeypatch):
    rows = np.ones((3, 50), dtype=np.float32)
    rows[2, 7] = bad
    with pytest.raises(UserError, match="NaN or inf"):
        seqsearch.enhance(rows, 10)
    with pytest.raises(UserError, match="NaN or inf"):
        numpy_enhance(rows, 10, "inclusive", monkeypatch)


@needs_kernel
@pytest.mark.parametrize(
    "options",
    [
        {},
        {"ds": 11, "even_ds": False},
        {"search": "backward"},
        {"ds": 20, "vgrid": "whole-moves"},
        {"block": 7},
    ],
)
def test_compiled_search_gives_the_numpy_result_bit_for_bit(options, monkeypatch):
    rng = np.random.default_rng(len(options))
    difference = rng.random((230, 190), dtype=np.float32)
    difference[40:60] = 0.5  # flat rows: zeros after the enhancement
    with monkeypatch.context() as m:
        m.setattr(seqsearch, "_enhance_kernel", None)
        want = seqsearch.seqslam_match(difference, **options)
    got = seqsearch.seqslam_match(difference, **options)
    for field in ("best", "confidence", "topk", "scores"):
        np.testing.assert_array_equal(getattr(got, field), getattr(want, field), err_msg=field)
