"""Numbers read from a user's files and flags are validated: descriptors and similarity matrices that
would overflow, of width 0 or not finite are refused naming the file; sizes on the command line; a
sweep spec checked the same in --dry-run as in the run, its errors in the spec's own words."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import assert_user_error, pair_args, run_cli, set_args


def run_on_descriptors(capsys, folders, path: Path, out: Path, *extra: str) -> tuple[int, str, str]:
    """``vprbench run --method external-descriptors`` with ``path`` as both descriptor files."""
    return run_cli(
        capsys,
        "run",
        "--method",
        "external-descriptors",
        *pair_args(folders[0], folders[1]),
        "--set",
        f"ref_descriptors={path}",
        "--set",
        f"query_descriptors={path}",
        "--output",
        str(out),
        *extra,
    )


@pytest.mark.parametrize(
    "values, needle",
    [
        (np.full((12, 4), 1e300), "values beyond +-1e+18"),
        (np.zeros((12, 0)), "rows of width 0"),
        (np.where(np.eye(12, 4) > 0, np.nan, 1.0), "hold NaN or inf"),
    ],
)
def test_bad_descriptor_files_are_refused_naming_the_file(
    capsys, tiny_folders, tmp_path, values, needle
) -> None:
    path = tmp_path / "d.npy"
    np.save(path, values)
    code, _, err = run_on_descriptors(capsys, tiny_folders, path, tmp_path / "out")
    assert_user_error(code, err, needle, str(path))
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("metric", ["cosine", "l2", "l1"])
def test_large_finite_descriptors_give_finite_scores(capsys, tiny_folders, tmp_path, metric) -> None:
    rng = np.random.default_rng(0)
    path = tmp_path / "d.npy"
    np.save(path, rng.random((12, 64)) * 1e18)  # the largest accepted magnitude
    code, _, err = run_on_descriptors(
        capsys, tiny_folders, path, tmp_path / "out", "--warmup", "0", "--set", f"metric={metric}"
    )
    assert code == 0, err
    scores = np.load(tmp_path / "out" / "similarity.npy")
    assert np.isfinite(scores).all()
    assert (scores.argmax(axis=1) == np.arange(12)).all()  # each query matches itself


def test_a_similarity_beyond_float32_is_refused(capsys, tiny_folders, tmp_path) -> None:
    path = tmp_path / "s.npy"
    np.save(path, np.full((12, 12), 1e300))
    args = ("--method", "external-similarity", *set_args(similarity=path))
    code, _, err = run_cli(capsys, "run", *args, *pair_args(*tiny_folders), "--output", str(tmp_path / "out"))
    assert_user_error(code, err, "beyond +-3.4e+38", str(path))


@pytest.mark.parametrize("n", ["-5", "0"])
def test_info_refuses_sizes_below_one(capsys, n) -> None:
    code, _, err = run_cli(capsys, "info", "flynet", "--n-ref", n)
    assert_user_error(code, err, "--n-ref")


SPEC = (
    '[sweep]\nseeds = "0"\nwarmup = 0\n[[method]]\nname = "sad"\n[[pair]]\ndataset = "{dataset}"\n{extra}\n'
)


@pytest.mark.parametrize(
    "dataset, extra, needles",
    [
        (
            "synthetic",
            'reference = "refrence"\noptions = { n = 30 }',
            ["has no traverse 'refrence'", "[[pair]]"],
        ),
        ("synthetic", "tolerance = -1\noptions = { n = 30 }", ["tolerance must be", "[[pair]]"]),
        (
            "gardens-point",
            "options = { n = 30, speed = 2.0 }",
            ["pair #1: options: dataset 'gardens-point' has no option 'n'", "speed"],
        ),
    ],
)
def test_sweep_dry_run_checks_what_the_run_checks_in_the_specs_words(
    capsys, tmp_path: Path, dataset, extra, needles
) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.format(dataset=dataset, extra=extra))
    for dry in (["--dry-run"], []):
        code, _, err = run_cli(capsys, "sweep", str(spec), "--output", str(tmp_path / "sw"), *dry)
        assert_user_error(code, err, *needles)
        assert "--tolerance" not in err and "valid options: (none)" not in err
    assert not (tmp_path / "sw").exists()


@pytest.fixture
def jpeg_folders(tmp_path: Path) -> tuple[Path, Path, Path]:
    """Reference and query folders of 8 JPEGs; query 3 is damaged in the middle of its data."""
    import cv2

    rng = np.random.default_rng(0)
    for role in ("ref", "query"):
        (tmp_path / role).mkdir()
        for i in range(8):
            image = (rng.random((48, 64, 3)) * 255).astype(np.uint8)
            assert cv2.imwrite(str(tmp_path / role / f"{i}.jpg"), image)
    bad = tmp_path / "query" / "3.jpg"
    data = bytearray(bad.read_bytes())
    for i in range(len(data) // 2, len(data) // 2 + 40):
        data[i] = 0xFF if i % 7 == 0 else data[i] ^ 0x5A
    bad.write_bytes(bytes(data))
    return tmp_path / "ref", tmp_path / "query", bad


def test_a_damaged_jpeg_is_refused_naming_it_or_decoded_with_a_recorded_warning(
    capsys, tmp_path: Path, jpeg_folders, monkeypatch
) -> None:
    import json

    monkeypatch.setenv("VPRBENCH_DAMAGED_IMAGES", "refuse")  # restored after the test
    ref, qry, bad = jpeg_folders
    args = ["run", "--reference", str(ref), "--query", str(qry), "--tolerance", "1", "--warmup", "0"]
    code, _, err = run_cli(capsys, *args, "--output", str(tmp_path / "a"))
    assert_user_error(code, err, f"image {str(bad)!r} is damaged", "--damaged-images warn")
    assert "Corrupt JPEG data" not in err.split("libjpeg:")[0]  # libjpeg's own line never leaks
    assert not (tmp_path / "a").exists()
    code, _, err = run_cli(capsys, *args, "--damaged-images", "warn", "--output", str(tmp_path / "b"))
    assert code == 0, err
    assert f"warning: image {str(bad)!r} is damaged" in err
    config = json.loads((tmp_path / "b" / "config.json").read_text())
    assert list(config["dataset"]["damaged_images"]) == [str(bad)]
