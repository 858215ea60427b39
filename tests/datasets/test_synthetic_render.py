"""synthetic's rendered frames: the same bits as the straightforward per-pixel formula, and as the
renderer with that formula swapped in (digests of whole traverses)."""

from __future__ import annotations

import hashlib

import cv2
import numpy as np
import pytest

from vprbench.core.registry import get_dataset
from vprbench.datasets.synthetic import change_appearance, render


def straightforward(frame, light, change, noise, seed):
    """change_appearance written out pixel by pixel, as it first was (the reference)."""
    img = frame.astype(np.float32) / 255.0
    img = img ** (1.0 + 0.8 * change)
    img = 0.5 + (img - 0.5) * (1.0 - 0.35 * change)
    img = img * light * (1.0 - 0.3 * change)
    if change > 0:
        img = cv2.GaussianBlur(img, (0, 0), sigmaX=0.5 + 1.0 * change)
    img = img * 255.0 + np.random.default_rng(list(seed)).normal(0, noise, size=img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("change", [0.0, 0.5, 1.25, 1.6, 3.0])  # 1.25: gamma 2 (NumPy's square path)
@pytest.mark.parametrize("light", [np.float64(1.13), 0.87])  # a float64 scalar (as the loader) or float
def test_change_appearance_equals_the_per_pixel_formula(change, light):
    world = get_dataset("synthetic", n=30).world
    for i, noise in enumerate((0.0, 10.0, 37.5)):
        frame = render(world, 3.3 + 7 * i, 0.6 * i - 0.5, 128, 40)
        frame[:2] = np.arange(256).reshape(2, 128)  # every grey level the table holds
        seed = (5, 3, i)
        got = change_appearance(frame, light, change, noise, seed)
        assert got.dtype == np.uint8 and got.shape == frame.shape
        np.testing.assert_array_equal(got, straightforward(frame, light, change, noise, seed))
        # a frame that is not uint8 grey takes the per-pixel path, with the same result
        as_float = frame.astype(np.float32)
        np.testing.assert_array_equal(
            change_appearance(as_float, light, change, noise, seed),
            straightforward(as_float, light, change, noise, seed),
        )


#: whole traverses (every frame of reference then query, or the frames named), each option set a
#: different branch of the renderer: changed or not, noise or none, gamma 2, another frame size
TRAVERSES = [
    ({"n": 200}, None),
    ({"n": 60, "change": 0.0, "noise": 0.0}, None),
    ({"n": 60, "change": 1.25}, None),
    ({"n": 60, "change": 3.0, "seed": 7, "width": 96, "height": 40}, None),
    ({"n": 60, "change": 0.5, "noise": 0.0}, None),
    ({"n": 20000}, (0, 1, 9999, 19999)),
]


def _digest(options: dict, frames) -> str:
    pair = get_dataset("synthetic", **options).pair()
    h = hashlib.sha256()
    for trav in (pair.reference, pair.query):
        for i in range(len(trav)) if frames is None else frames:
            h.update(trav.load(i).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("options,frames", TRAVERSES)
def test_whole_traverses_are_bit_identical_to_the_per_pixel_renderer(options, frames, monkeypatch):
    """The loader's frames with the lookup table equal those with the per-pixel formula swapped in
    (the same machine renders both, so the check holds on any CPU and library version)."""
    import vprbench.datasets.synthetic as synthetic

    fast = _digest(options, frames)
    monkeypatch.setattr(
        synthetic,
        "change_appearance",
        lambda f, light, change, noise, seed: straightforward(f, light, change, noise, seed),
    )
    assert _digest(options, frames) == fast


@pytest.mark.parametrize("workers", [2, 3])
def test_threaded_decoding_in_runs_of_frames_fills_every_frame_in_place(workers):
    from vprbench.algorithms.resize import Preprocess
    from vprbench.data.images import load_traverse

    # runs of 12 (2 workers) or 8 frames, the last one shorter
    query = get_dataset("synthetic", n=203).pair().query
    prep = Preprocess(width=32, height=16, interpolation="matlab-lanczos3")
    ticks: list[int] = []
    threaded = load_traverse(query, prep, use_cache=False, workers=workers, progress=ticks.append)
    assert sum(ticks) == 203
    np.testing.assert_array_equal(threaded, load_traverse(query, prep, use_cache=False, workers=1))
    np.testing.assert_array_equal(threaded[202], prep.apply(query.load(202)))
