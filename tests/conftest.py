"""Shared fixtures: an isolated cache, the real data beside the repository, small pairs."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("VPRBENCH_SHARED_DATA", REPO.parent / "shared" / "data"))
GARDENS = SHARED_DATA / "gardens_point_walking"
NORDLAND_SHARED = SHARED_DATA / "nordland_subset_100"


def pytest_configure(config):
    from _hypothesis_profile import load_profile

    load_profile()  # deterministic property tests
    # every test run decodes into its own cache, never the user's
    if "VPRBENCH_CACHE" not in os.environ or not os.environ.get("VPRBENCH_KEEP_CACHE"):
        import tempfile

        os.environ["VPRBENCH_CACHE"] = tempfile.mkdtemp(prefix="vprbench-test-cache-")
    os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def gardens() -> Path:
    """The Gardens Point Walking copy in ../shared/data (skips when absent)."""
    if not (GARDENS / "day_right").is_dir():
        pytest.skip(f"real data not found at {GARDENS} (../shared/data beside the repository)")
    return GARDENS


def write_images(folder: Path, images: list[np.ndarray], names: list[str] | None = None) -> list[Path]:
    """Write uint8 arrays as PNG files (``0.png``, ``1.png``, ... unless names are given)."""
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, image in enumerate(images):
        path = folder / (names[i] if names else f"{i}.png")
        assert cv2.imwrite(str(path), image)
        paths.append(path)
    return paths


@pytest.fixture
def tiny_folders(tmp_path: Path) -> tuple[Path, Path]:
    """Two index-aligned folders of 12 random-texture frames (query = noisy reference)."""
    rng = np.random.default_rng(0)
    ref = [rng.integers(0, 256, (40, 80), dtype=np.uint8) for _ in range(12)]
    qry = [np.clip(r.astype(int) + rng.integers(-10, 11, r.shape), 0, 255).astype(np.uint8) for r in ref]
    write_images(tmp_path / "ref", ref)
    write_images(tmp_path / "query", qry)
    return tmp_path / "ref", tmp_path / "query"
