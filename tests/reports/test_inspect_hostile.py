"""``vprbench inspect`` on run folders from others: it reads only images inside the recorded traverse
folders (no ``..``, no absolute paths, no symbolic links out), and damaged files are one line."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_user_error, run_cli, write_images


def _edit_config(run: Path, role: str, **changes) -> None:
    path = run / "config.json"
    config = json.loads(path.read_text())
    config["traverses"][role].update(changes)
    path.write_text(json.dumps(config))


@pytest.fixture
def secret(tmp_path: Path) -> Path:
    """An image outside every traverse folder, that a hostile run folder tries to make inspect show."""
    write_images(tmp_path / "private", [np.full((8, 8, 3), 7, dtype=np.uint8)])
    return next((tmp_path / "private").iterdir())


@pytest.mark.parametrize(
    "make_name",
    [
        lambda secret, i: f"../../private/{secret.name}",  # climbs out
        lambda secret, i: str(secret),  # absolute
        lambda secret, i: f"sub/../../{secret.name}",  # .. in the middle
        lambda secret, i: f"frame{i}.txt",  # not an image name
        lambda secret, i: 5,  # not a string
    ],
    ids=["dotdot", "absolute", "dotdot-inner", "not-image", "not-string"],
)
def test_recorded_paths_leaving_the_traverse_folder_are_refused(capsys, run_dir, secret, make_name):  # noqa: F811
    config = json.loads((run_dir / "config.json").read_text())
    n = len(config["traverses"]["query"]["files"])
    _edit_config(run_dir, "query", files=[make_name(secret, i) for i in range(n)])
    code, _, err = run_cli(capsys, "inspect", str(run_dir))
    assert_user_error(code, err, "config.json", "traverses.query.files[0]")
    assert not (run_dir / "inspect_failures.png").exists()


def test_symbolic_link_out_of_the_traverse_folder_is_refused(capsys, run_dir, colour_pair, secret):  # noqa: F811
    query = colour_pair[1]
    for frame in sorted(query.iterdir()):
        frame.unlink()
        os.symlink(secret, frame)
    code, _, err = run_cli(capsys, "inspect", str(run_dir))
    assert_user_error(code, err, "traverses.query.files[0]", "symbolic link")
    assert not (run_dir / "inspect_failures.png").exists()


@pytest.mark.slow
def test_relative_or_wrong_type_folder_and_short_file_lists(capsys, run_dir):  # noqa: F811
    _edit_config(run_dir, "reference", folder="relative/images")
    code, _, err = run_cli(capsys, "inspect", str(run_dir))
    assert_user_error(code, err, "traverses.reference.folder", "not an absolute folder path")
    config = json.loads((run_dir / "config.json").read_text())
    folder = config["traverses"]["query"]["folder"]
    _edit_config(run_dir, "reference", folder=folder, files={"a": 1})
    code, _, err = run_cli(capsys, "inspect", str(run_dir))
    assert_user_error(code, err, "traverses.reference.files", "not a list")
    _edit_config(run_dir, "reference", files=["0000.png"])
    code, _, err = run_cli(capsys, "inspect", str(run_dir), "--force")
    assert_user_error(code, err, "traverses.reference.files", "lists 1 frames")


@pytest.mark.parametrize(
    "name", ["metrics.json", "config.json", "matches.csv", "similarity.npy", "ground_truth.npz"]
)
def test_files_of_the_run_folder_are_never_read_through_a_link(capsys, run_dir, tmp_path, name):  # noqa: F811
    outside = tmp_path / f"outside-{name}"
    (run_dir / name).rename(outside)
    os.symlink(outside, run_dir / name)
    code, _, err = run_cli(capsys, "inspect", str(run_dir))
    assert_user_error(code, err, name, "symbolic link")
    if name in ("metrics.json", "config.json"):
        code, _, err = run_cli(capsys, "report", str(run_dir))
        assert_user_error(code, err, name, "symbolic link")


@pytest.mark.parametrize(
    "array, needle",
    [(np.full((12, 12), np.nan, np.float32), "NaN"), (np.full((12, 12), "x"), "expected numbers")],
    ids=["nan", "strings"],
)
def test_damaged_similarity_is_one_line(capsys, run_dir, array, needle):  # noqa: F811
    np.save(run_dir / "similarity.npy", array)
    code, _, err = run_cli(capsys, "inspect", str(run_dir))
    assert_user_error(code, err, "similarity.npy", needle)
