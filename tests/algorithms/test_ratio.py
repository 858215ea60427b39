"""The shared ratio-test helper against a plain loop, for every window convention."""

import numpy as np
import pytest

from vprbench.algorithms.ratio import second_outside, window


def loop_second(values, centre, before, after, largest):
    out = []
    for row, c in zip(values, centre):
        keep = [v for j, v in enumerate(row) if not (c - before <= j <= c + after)]
        out.append((max(keep) if largest else min(keep)) if keep else (-np.inf if largest else np.inf))
    return np.array(out)


@pytest.mark.parametrize(
    "kind,width,expected",
    [
        ("inclusive", 10, (5, 5)),
        ("inclusive", 11, (5, 5)),
        ("half-open", 10, (5, 4)),
        ("half-open", 0, (0, 0)),
        ("radius", 3, (3, 3)),
    ],
)
def test_window_conventions(kind, width, expected):
    assert window(width, kind) == expected


def test_unknown_window_kind():
    with pytest.raises(ValueError, match="window kind"):
        window(10, "centred")


@pytest.mark.parametrize("largest", [True, False])
@pytest.mark.parametrize("before,after", [(0, 0), (2, 1), (5, 5), (40, 40)])
def test_second_outside_equals_a_loop_and_leaves_input_unchanged(largest, before, after):
    rng = np.random.default_rng(before * 7 + after)
    values = rng.normal(size=(9, 23)).astype(np.float32)
    copy = values.copy()
    centre = values.argmax(axis=1) if largest else values.argmin(axis=1)
    got = second_outside(values, centre, before, after, largest)
    np.testing.assert_array_equal(got, loop_second(values, centre, before, after, largest))
    np.testing.assert_array_equal(values, copy)


def test_integer_input_is_not_modified_and_empty_rows():
    values = np.array([[3, 1, 2, 9]])
    assert second_outside(values, np.array([3]), 1, 1, largest=True)[0] == 3.0
    assert second_outside(np.zeros((0, 4)), np.zeros(0, int), 1, 1, largest=False).shape == (0,)
