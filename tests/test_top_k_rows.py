"""top_k on blocks mixing rows with and without ties at the k-th place: the stable argsort order."""

import numpy as np
import pytest

from vprbench.method import top_k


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
        np.testing.assert_array_equal(top_k(scores, k), want, err_msg=f"k={k}")
