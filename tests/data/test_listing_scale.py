"""folders / utm-folders list large layouts in one pass: no stat per file, the same order as before."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from vprbench.core.errors import UserError
from vprbench.core.registry import get_dataset
from vprbench.data.traverse import IMAGE_SUFFIXES, natural_key
from vprbench.datasets._common import list_image_tree


def reference_listing(folder: Path) -> list[Path]:
    """The listing as pathlib gives it: every file under folder, images in natural order."""
    files = [p for p in folder.rglob("*") if p.is_file() and not p.name.startswith(".")]
    images = [p for p in files if p.suffix.lower() in IMAGE_SUFFIXES]
    return sorted(images, key=lambda p: natural_key(str(p.relative_to(folder))))


def touch_many(folder: Path, names: list[str]) -> None:
    for name in names:
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch()


def utm_names(n: int, seed: int) -> list[str]:
    rng = np.random.default_rng(seed)
    east = 543000 + rng.uniform(0, 5000, n)
    north = 4178000 + rng.uniform(0, 5000, n)
    return [f"@{e:.2f}@{no:.2f}@10@S@{i:06d}@.jpg" for i, (e, no) in enumerate(zip(east, north))]


def test_many_empty_files_listed_without_a_stat_each(tmp_path, monkeypatch):
    root = tmp_path / "db"
    names = [f"sub{i % 7}/img{i}.jpg" for i in range(6000)] + [
        "img10.png",
        "img2.PNG",
        "notes.txt",
        ".hidden.jpg",
    ]
    touch_many(root, names)
    (root / "deep" / "er").mkdir(parents=True)
    (root / "deep" / "er" / "x1.jpeg").touch()
    want = reference_listing(root)
    calls = []
    real_stat = os.stat
    monkeypatch.setattr(os, "stat", lambda *a, **k: calls.append(a) or real_stat(*a, **k))
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        got = list_image_tree(root, role="test")
    monkeypatch.undo()
    assert got == want and len(got) == 6003
    assert len(calls) < 10, f"{len(calls)} stat calls for {len(got)} files"
    assert any("notes.txt" in str(w.message) for w in said)
    with pytest.raises(UserError, match="non-image files"):
        list_image_tree(root, role="test", strict=True)


@pytest.mark.slow
def test_utm_folders_of_many_images(tmp_path):
    root = tmp_path / "utm"
    touch_many(root / "database", utm_names(20000, 0))
    touch_many(root / "queries", utm_names(500, 1))
    pair = get_dataset("utm-folders", root=root).pair()
    assert len(pair.reference) == 20000 and len(pair.query) == 500
    names = [Path(f).name for f in pair.reference.frames]
    assert names == [p.name for p in reference_listing(root / "database")]
    east = [float(n.split("@")[1]) for n in names[:5]]
    np.testing.assert_allclose(pair.reference.positions[:5, 0], east)
    assert pair.ground_truth.n_ref == 20000 and pair.ground_truth.has_positive.any()
