"""The 1-D CANN: local weights, shift-and-copy, the dynamics, its size and the peak-ratio confidence."""

import numpy as np
import pytest

from vprbench.algorithms.cann import CANN, CANN_OPTIONS, cann_kernel, peak_ratio, shift_activity
from vprbench.core.errors import UserError


def one_hot(n_frames: int, n: int, places) -> np.ndarray:
    x = np.zeros((n_frames, n))
    for t, p in enumerate(places):
        if p is not None:
            x[t, p] = 1.0
    return x


@pytest.mark.parametrize("velocity", [1, 2, 0, -1, -3])
def test_cann_moves_its_peak_by_the_shift(velocity):
    n = 200
    places = [100] + [None] * 9  # one frame of evidence, then nothing: movement alone
    activity = CANN(velocity=velocity).run(one_hot(10, n, places))
    np.testing.assert_array_equal(activity.argmax(axis=1), 100 + velocity * np.arange(10))


def test_cann_fractional_shift_moves_half_a_place_per_frame():
    activity = CANN(velocity=0.5).run(one_hot(21, 200, [50] + [None] * 20))
    centre = (activity * np.arange(200)).sum(axis=1)
    np.testing.assert_allclose(centre, 50 + 0.5 * np.arange(21), atol=1e-9)


def test_cann_holds_the_peak_through_missing_and_wrong_frames():
    n, rng = 300, np.random.default_rng(0)
    truth = 20 + np.arange(60)
    places: list = list(truth)
    for t in (20, 21, 22):  # three frames with no evidence at all
        places[t] = None
    for t in (35, 36, 37):  # three confidently wrong frames
        places[t] = int(rng.integers(150, 280))
    x = one_hot(60, n, places) * 0.7 + 0.3 / n  # softmax-like rows: a peak over a floor
    x[[20, 21, 22]] = 0.0
    activity = CANN().run(x)
    np.testing.assert_array_equal(activity[5:].argmax(axis=1), truth[5:])
    # a wrong frame leaves a small side bump that moves on with the shift and fades
    side = [activity[t, places[35] + t - 35] for t in range(35, 45)]
    assert max(side) < 0.5 * activity[35].max()
    assert all(a > b for a, b in zip(side[2:], side[3:])) and side[-1] < 0.2 * side[0]


def test_activity_rows_are_distributions_from_an_empty_network():
    x = np.random.default_rng(2).dirichlet(np.ones(50), size=30)
    activity = CANN().run(x)
    assert activity.dtype == np.float32 and activity.shape == (30, 50)
    assert (activity >= 0).all()
    np.testing.assert_allclose(activity.sum(axis=1), 1.0, rtol=1e-5)
    assert CANN().run(np.zeros((3, 50))).sum() == 0  # no evidence, no activity


def test_cann_local_weights_excite_neighbours_and_inhibit_the_next():
    k = cann_kernel()
    assert k.shape == (5,) and np.allclose(k, k[::-1])
    assert k[2] > k[1] > 0 > k[0]
    np.testing.assert_allclose(k, [-0.022, 0.133, 0.277, 0.133, -0.022], atol=5e-4)  # the documented taps
    assert k.sum() == pytest.approx(0.5)  # 1 - inhibition
    assert cann_kernel(radius=0).tolist() == [0.5]


def test_shift_and_copy_loses_what_leaves_the_map():
    a = np.array([1.0, 2.0, 3.0])
    assert shift_activity(a, 5).sum() == 0  # moved off the map
    np.testing.assert_array_equal(shift_activity(a, 1), [0, 1, 2])
    np.testing.assert_array_equal(shift_activity(a, -1), [2, 3, 0])
    np.testing.assert_allclose(shift_activity(a, 0.25), [0.75, 1.75, 2.75])
    np.testing.assert_array_equal(shift_activity(a, 0), a)


def test_the_edges_do_not_pull_the_peak_inwards():
    activity = CANN(velocity=0).run(one_hot(5, 40, [0] * 5))
    assert (activity.argmax(axis=1) == 0).all()
    gain = CANN().edge_gain(40)
    assert gain[2:-2].tolist() == pytest.approx([1.0] * 36) and gain[0] != 1.0


def test_local_weights_that_sum_to_nothing_are_a_user_error():
    with pytest.raises(UserError, match="local weights"):
        CANN(inhibition=1.0).run(np.ones((2, 10)) / 10)


def test_cann_parameter_count_grows_linearly():
    cann = CANN()
    counts = [cann.fixed_weights(n) for n in (1000, 2000, 4000)]
    assert counts[0] == 1000 * 5 - 6 + 3 * 1000
    assert counts[2] - counts[1] == 2 * (counts[1] - counts[0])


def test_the_options_are_the_networks_arguments():
    defaults = {key: option.default for key, option in CANN_OPTIONS.items()}
    cann = CANN(**defaults)
    np.testing.assert_array_equal(cann.kernel, CANN().kernel)
    assert (cann.velocity, cann.inject, cann.global_inhibition) == (1.0, 0.2, 1.0)


# ---- the peak ratio ------------------------------------------------------------------------------


def where_ratio(activity, rwindow):
    """The former implementation: a full-size mask, the second best floored at 0."""
    n_query, n_ref = activity.shape
    best = activity.argmax(axis=1)
    outside = np.abs(np.arange(n_ref)[None, :] - best[:, None]) > rwindow // 2
    second = np.where(outside, activity, 0.0).max(axis=1).astype(np.float64)
    peak = activity[np.arange(n_query), best].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(second > 0, peak / second, np.where(peak > 0, 1e6, 0.0))
    return np.minimum(ratio, 1e6)


@pytest.mark.parametrize("rwindow", [0, 1, 2, 10, 11, 60, 200])
def test_peak_ratio_equals_the_masked_maximum(rwindow):
    rng = np.random.default_rng(rwindow)
    activity = CANN().run(rng.dirichlet(np.ones(60) * 0.3, size=40)).astype(np.float32)
    activity[3] = 0.0  # an empty row
    activity[5] = 0.0
    activity[5, 30] = 1.0  # one place only: nothing outside
    before = activity.copy()
    np.testing.assert_array_equal(peak_ratio(activity, rwindow), where_ratio(activity, rwindow))
    np.testing.assert_array_equal(activity, before)  # left as it came


def test_peak_ratio_limits():
    activity = np.array([[0.0, 0.5, 0.0, 0.25, 0.25], [0.0, 0.0, 1.0, 0.0, 0.0], [0.0] * 5])
    np.testing.assert_array_equal(peak_ratio(activity, 2), [2.0, 1e6, 0.0])
    assert peak_ratio(activity, 10).tolist() == [1e6, 1e6, 0.0]  # nothing outside: second = 0
