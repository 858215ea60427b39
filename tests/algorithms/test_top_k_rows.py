"""top_k on blocks mixing rows with and without ties at the k-th place: the stable argsort order."""

import numpy as np
import pytest

from vprbench.algorithms import ranking as method_module
from vprbench.algorithms.ranking import top_k


@pytest.mark.parametrize("seed", range(4))
def test_top_k_mixed_rows_equal_the_stable_argsort(seed):
    rng = np.random.default_rng(seed)
    n_ref = 300
    scores = rng.random((50, n_ref)).astype(np.float32)  # distinct scores: no tie
    scores[5] = 0.0  # a whole row tied
    scores[9, rng.choice(n_ref, 250, replace=False)] = 0.0  # ties below the k-th
    scores[12, :20] = 0.5  # more ties at the k-th place than places left
    scores[17, ::2] = -0.0  # signed zeros tie with zeros
    scores[17, 1::2] = 0.0
    scores[21, :7] = 2.0  # ties above the k-th place only
    scores[30] = np.round(scores[30] * 8) / 8  # heavy ties
    for k in (1, 3, 10, 25):
        want = np.argsort(-scores, axis=1, kind="stable")[:, :k]
        np.testing.assert_array_equal(top_k(scores, k, compiled=False), want, err_msg=f"k={k}")
        np.testing.assert_array_equal(top_k(scores, k), want, err_msg=f"k={k}")


@pytest.mark.skipif(method_module._rank_kernel is None, reason="the _rank extension is not built")
@pytest.mark.parametrize("seed", range(3))
def test_compiled_top_k_equals_the_numpy_code(seed):
    rng = np.random.default_rng(seed)
    for n_query, n_ref in ((40, 300), (7, 1), (5, 9), (3, 10), (6, 64)):
        scores = rng.random((n_query, n_ref)).astype(np.float32)
        scores[0] = 0.0
        scores[1, ::3] = -np.inf
        if n_ref > 1:
            scores[2, ::2] = -0.0
        scores[-1] = np.round(scores[-1] * 4) / 4
        rising = np.arange(n_ref, dtype=np.float32)  # every score enters: the worst case
        scores[3 % n_query] = rising
        for k in (1, 3, 10, 64, 65):
            want = top_k(scores, k, compiled=False)
            np.testing.assert_array_equal(top_k(scores, k), want, err_msg=f"{n_query}x{n_ref} k={k}")
            np.testing.assert_array_equal(
                want[:, : min(k, n_ref)], np.argsort(-scores, axis=1, kind="stable")[:, :k]
            )
    with_nan = rng.random((4, 20)).astype(np.float32)
    with_nan[1, 5] = np.nan  # the compiled kernel declines; the NumPy code answers
    np.testing.assert_array_equal(top_k(with_nan, 5), top_k(with_nan, 5, compiled=False))
