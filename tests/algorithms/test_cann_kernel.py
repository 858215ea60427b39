"""The compiled CANN filter (``_cann.c``) against the NumPy steps: bit-identical outputs."""

import numpy as np
import pytest

from vprbench.algorithms import cann as cann_module
from vprbench.algorithms.cann import CANN, local_weights

needs_kernel = pytest.mark.skipif(cann_module._cann_kernel is None, reason="the _cann extension is not built")


def softmax_rows(rng, n_query: int, n: int, dtype) -> np.ndarray:
    logits = rng.normal(scale=rng.uniform(0.5, 20.0), size=(n_query, n))
    x = np.exp(logits - logits.max(axis=1, keepdims=True))
    return (x / x.sum(axis=1, keepdims=True)).astype(dtype)


@needs_kernel
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("n", [5, 6, 7, 8, 9, 16, 17, 127, 128, 129, 257, 1000])
def test_kernel_equals_numpy_steps_on_random_scores(n, dtype):
    rng = np.random.default_rng(n)
    x = softmax_rows(rng, 40, n, dtype)
    x[[3, 4, 20]] = 0.0  # frames without evidence
    x[10] = rng.random(n)  # rows that do not sum to 1
    for velocity in (1.0, 0.0, -1.0, 0.5, -2.25, 3.7, float(n + 3), 1e6):
        c = CANN(velocity=velocity)
        fast, slow = c.run(x, kernel="c"), c.run(x, kernel="numpy")
        assert fast.dtype == slow.dtype == np.float32
        np.testing.assert_array_equal(fast, slow, err_msg=f"n={n} velocity={velocity}")


@needs_kernel
@pytest.mark.parametrize(
    "options",
    [
        {"radius": 0},
        {"radius": 1, "inhibition": 0.0},
        {"radius": 4, "excite_sigma": 2.0, "inhibit_sigma": 3.0},
        {"global_inhibition": 0.0},
        {"global_inhibition": 5.0, "inject": 3.0},
        {"inject": 1e-9},
    ],
)
def test_kernel_equals_numpy_steps_for_other_options(options):
    rng = np.random.default_rng(7)
    x = softmax_rows(rng, 60, 200, np.float32)
    c = CANN(**options)
    np.testing.assert_array_equal(c.run(x, kernel="c"), c.run(x, kernel="numpy"))


@needs_kernel
def test_kernel_edge_sizes():
    c = CANN(radius=2)
    rng = np.random.default_rng(3)
    for shape in [(0, 10), (1, 5), (1, 1000), (3, 5)]:
        x = softmax_rows(rng, *shape, np.float32)
        np.testing.assert_array_equal(c.run(x, kernel="c"), c.run(x, kernel="numpy"))
    # a network wider than the places goes through the NumPy steps either way
    narrow = softmax_rows(rng, 2, 3, np.float32)
    with pytest.raises(ValueError):
        c.run(narrow, kernel="c")
    assert c.run(np.zeros((4, 12), np.float32), kernel="c").sum() == 0
    nan = softmax_rows(rng, 5, 20, np.float32)
    nan[2, 4] = np.nan
    np.testing.assert_array_equal(c.run(nan, kernel="c"), c.run(nan, kernel="numpy"))


def test_local_weights_are_the_convolution():
    rng = np.random.default_rng(1)
    for n in (5, 9, 300):
        a, k = rng.random(n), rng.normal(size=5)
        np.testing.assert_allclose(
            local_weights(a, k), np.convolve(a, k, mode="same"), rtol=1e-12, atol=1e-15
        )
