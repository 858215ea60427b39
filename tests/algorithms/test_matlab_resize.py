"""MATLAB rgb2gray and imresize lanczos3 (vprbench.algorithms.resize) on small synthetic images.

Real-image checks against the OpenSeqSLAM fixtures are in tests/methods/test_openseqslam_golden.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vprbench.algorithms.resize import (
    INTERPOLATIONS,
    Preprocess,
    lanczos3,
    matlab_imresize,
    matlab_rgb2gray,
    resize_weights,
)
from vprbench.core.errors import UserError


def loop_imresize_axis(x: np.ndarray, n_out: int) -> np.ndarray:
    """imresize's definition along axis 0, one output sample at a time (1-based as in MATLAB)."""
    n_in = x.shape[0]
    s = n_out / n_in
    width = 6 / s if s < 1 else 6
    out = np.zeros((n_out,) + x.shape[1:])
    for j in range(1, n_out + 1):
        u = j / s + 0.5 * (1 - 1 / s)
        taps = range(math.floor(u - width / 2), math.floor(u - width / 2) + math.ceil(width) + 2)
        w = np.array([(s * lanczos3(s * (u - t)) if s < 1 else lanczos3(u - t)) for t in taps])
        w = w / w.sum()
        for weight, t in zip(w, taps):
            i = t - 1
            while not 0 <= i < n_in:  # mirror: ... 1 0 | 0 1 ... n-1 | n-1 n-2 ...
                i = -i - 1 if i < 0 else 2 * n_in - i - 1
            out[j - 1] += weight * x[i]
    return out


@pytest.mark.parametrize("shape,size", [((37, 23), (7, 10)), ((4, 5), (11, 9)), ((30, 60), (32, 16))])
def test_resize_follows_the_definition(shape, size):
    rng = np.random.default_rng(sum(shape))
    image = rng.integers(0, 256, shape, dtype=np.uint8)
    width, height = size
    exact = loop_imresize_axis(loop_imresize_axis(image.astype(float), height).T, width).T
    got = matlab_imresize(image, width, height)
    near_tie = np.abs(exact - np.floor(exact) - 0.5) < 1e-9
    expected = np.clip(np.floor(exact + 0.5), 0, 255)
    np.testing.assert_array_equal(got[~near_tie], expected[~near_tie])
    assert got.shape == (height, width) and got.dtype == np.uint8


def test_resize_weights_and_flat_images():
    w = resize_weights(540, 32)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    assert (np.count_nonzero(w, axis=1) > 6).all()  # widened kernel: antialiased
    np.testing.assert_array_equal(matlab_imresize(np.full((90, 70), 77, np.uint8), 64, 32), 77)
    colour = np.dstack([np.full((50, 40), v, np.uint8) for v in (10, 20, 30)])
    assert matlab_imresize(colour, 8, 4).tolist() == [[[10, 20, 30]] * 8] * 4


def test_rgb2gray_weights_and_rounding():
    bgr = np.array([[[0, 0, 255], [0, 255, 0], [255, 0, 0], [255, 255, 255], [7, 3, 5]]], np.uint8)
    # round(0.2989 R + 0.5870 G + 0.1140 B): 76.2, 149.7, 29.1, 254.97, 4.4
    assert matlab_rgb2gray(bgr).tolist() == [[76, 150, 29, 255, 4]]
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (300, 300, 3), dtype=np.uint8)
    b, g, r = (image[..., i].astype(np.float64) for i in range(3))
    expected = np.floor(0.2989 * r + 0.5870 * g + 0.1140 * b + 0.5)
    assert ((2989 * r + 5870 * g + 1140 * b) % 10000 == 5000).sum() > 3  # halfway cases included
    np.testing.assert_array_equal(matlab_rgb2gray(image), expected)
    grey = image[..., 0]
    assert matlab_rgb2gray(grey) is grey


def test_preprocess_matlab_front_end_and_opencv_choices():
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (60, 120, 3), dtype=np.uint8)
    prep = Preprocess(width=64, height=32, interpolation="matlab-lanczos3")
    np.testing.assert_array_equal(prep.apply(image), matlab_imresize(matlab_rgb2gray(image), 64, 32))
    small = prep.apply(image)
    assert prep.apply(small) is small
    for name in INTERPOLATIONS:
        assert Preprocess(interpolation=name).apply(image).shape == (32, 64)
    assert "interpolation=matlab-lanczos3" in prep.key
    with pytest.raises(UserError, match="matlab-lanczos3"):
        Preprocess(interpolation="bicubic")
