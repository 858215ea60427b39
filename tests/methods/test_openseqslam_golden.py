"""Golden tests: vprbench's SeqSLAM against the output of the original OpenSeqSLAM.

The fixtures in ``../shared/reference/openseqslam/`` (its README says what each file is) are what
the 2013 ``openSeqSLAM.m`` gave, run unchanged under GNU Octave, on three real pairs, and the
64x32 grey inputs it was fed, made with MATLAB's rgb2gray + imresize lanczos3 definition.
"""

from __future__ import annotations

import csv
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from helpers import SHARED_DATA

GOLDEN = SHARED_DATA.parent / "reference" / "openseqslam"
PAIRS = {
    "gp_dr_nr": ("gp_day_right", "gp_night_right"),
    "gp_dl_dr": ("gp_day_left", "gp_day_right"),
    "nl_su_wi": ("nl_summer", "nl_winter"),
}
RATIO_RTOL = 1e-5  # OpenSeqSLAM works in single precision (the fixtures' README)

pytestmark = [
    pytest.mark.data,
    pytest.mark.skipif(
        not (GOLDEN / "inputs").is_dir(),
        reason=f"OpenSeqSLAM golden fixtures not found at {GOLDEN} "
        "(../shared/reference beside the repository)",
    ),
]


def read_png(path: Path) -> np.ndarray:
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert image is not None, path
    return image


def traverse(name: str):
    """The 64x32 ``inputs/<name>`` as a traverse of files, in index order."""
    from vprbench.data.traverse import Traverse

    frames = sorted((GOLDEN / "inputs" / name).glob("*.png"), key=lambda p: int(p.stem))
    assert [int(p.stem) for p in frames] == list(range(len(frames)))
    return Traverse(name=name, frames=[str(p) for p in frames])


@lru_cache(maxsize=None)
def features(name: str) -> np.ndarray:
    """``seqslam``'s front end (its default preprocessing and patch normalisation) on ``inputs/``."""
    from vprbench.core.registry import get_method
    from vprbench.data.images import load_traverse

    method = get_method("seqslam")
    images = load_traverse(traverse(name), method.preprocess(), use_cache=False)
    assert images.shape[1:] == (32, 64)  # already 64x32: no resize
    return method.extract(images, None, "reference")


def expected_matches(pair: str, ds: int) -> tuple[np.ndarray, np.ndarray]:
    rows = list(csv.DictReader(open(GOLDEN / f"openseqslam_{pair}_ds{ds}.csv")))
    assert [int(r["query_index"]) for r in rows] == list(range(len(rows)))
    ref = np.array([int(r["ref_index"]) for r in rows])
    ratio = np.array([float(r["ratio"]) if r["ratio"] else np.nan for r in rows])
    return ref, ratio


def check_against_openseqslam(result, pair: str, ds: int) -> None:
    ref, ratio = expected_matches(pair, ds)
    np.testing.assert_array_equal(result.best, ref, err_msg=f"{pair} ds={ds}: ref_index")
    matched = ref >= 0
    assert np.isneginf(result.confidence[~matched]).all()
    got = 1.0 - result.confidence[matched]  # seqslam's confidence is 1 - OpenSeqSLAM's ratio
    np.testing.assert_allclose(got, ratio[matched], rtol=RATIO_RTOL, atol=0, err_msg=f"{pair} ds={ds}: ratio")


@pytest.mark.parametrize("ds", [10, 11, 20])
@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_seqslam_matches_openseqslam(pair, ds):
    """The registered ``seqslam`` with its defaults, only ``ds`` set, as the fixtures were made."""
    from vprbench.core.registry import get_method

    ref_name, query_name = PAIRS[pair]
    method = get_method("seqslam", ds=ds)
    result = method.match(features(ref_name), features(query_name))
    check_against_openseqslam(result, pair, ds)


@pytest.mark.slow
def test_seqslam_from_the_original_images(gardens):
    """End to end from the original JPEGs (vprbench's own resize): OpenSeqSLAM's matches again."""
    from vprbench.core.registry import get_method
    from vprbench.data.images import load_traverse
    from vprbench.data.traverse import Traverse

    method = get_method("seqslam")
    feats = {}
    for name in ("day_right", "night_right"):
        frames = [str(gardens / name / f"Image{i:03d}.jpg") for i in range(200)]
        images = load_traverse(Traverse(name=name, frames=frames), method.preprocess(), use_cache=False)
        feats[name] = method.extract(images, None, "reference")
    for ds in (10, 11, 20):
        result = get_method("seqslam", ds=ds).match(feats["day_right"], feats["night_right"])
        check_against_openseqslam(result, "gp_dr_nr", ds)


def test_difference_and_enhanced_matrices():
    """D is float32(SAD / 200) in OpenSeqSLAM; vprbench's D is SAD / 2048 (mean per pixel)."""
    from vprbench.algorithms.sad import sad_matrix
    from vprbench.api.seqsearch import enhance

    ref, query = features("gp_day_right"), features("gp_night_right")
    D = sad_matrix(query, ref)  # (query, reference)
    n_pixels, n_images = ref[0].size, len(ref)
    sad = D.astype(np.float64) * n_pixels
    np.testing.assert_array_equal(sad, np.round(sad))  # exact integers
    golden_D = np.load(GOLDEN / "openseqslam_gp_dr_nr_D.npy")  # [reference, query]
    np.testing.assert_array_equal((sad / n_images).astype(np.float32).T, golden_D)
    E = enhance(D, 10)
    np.testing.assert_allclose(
        (E - E.min()).T, np.load(GOLDEN / "openseqslam_gp_dr_nr_DD.npy"), rtol=0, atol=1e-4
    )


def test_front_end_makes_the_expected_64x32():
    from vprbench.core.registry import get_method

    prep = get_method("seqslam").preprocess()
    rows = list(csv.DictReader(open(GOLDEN / "resize_expected" / "manifest.csv")))
    assert len(rows) == 25
    same = total = 0
    for row in rows:
        original = SHARED_DATA / row["original"]
        if not original.is_file():
            pytest.skip(f"original image {original} not found (../shared/data)")
        from vprbench.data.traverse import read_image

        got = prep.apply(read_image(original)).astype(np.int64)
        expected = read_png(GOLDEN / "resize_expected" / row["expected"]).astype(np.int64)
        assert got.shape == expected.shape == (32, 64)
        assert np.abs(got - expected).max() <= 1, row["original"]
        same += int((got == expected).sum())
        total += got.size
    assert same >= 0.999 * total, f"{same} of {total} pixels identical"


def test_flynet_seqslam_search_is_openseqslams_at_ds20(monkeypatch):
    """flynet+seqslam's back end, given OpenSeqSLAM's D as its difference, gives its matches."""
    from vprbench.core.registry import get_method

    method = get_method("flynet+seqslam")
    assert method.config["ds"] == 20
    D = np.load(GOLDEN / "openseqslam_gp_dr_nr_D.npy").astype(np.float64).T  # (query, reference)
    # its difference is -log p of the softmax; hand it p = exp(-D), i.e. the same D
    monkeypatch.setattr(method, "probabilities", lambda query_features: np.exp(-D))
    result = method.match(None, None)
    check_against_openseqslam(result, "gp_dr_nr", 20)
