"""Shared fixtures: an isolated cache, the real data beside the repository, small pairs, a run folder.

Plain helpers (paths, the CLI runner, sweep specs) are in ``helpers.py``; the names imported from it
here stay importable from ``conftest`` too."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import GARDENS, NORDLAND_SHARED, REPO, SHARED_DATA, make_sweep, run_cli, write_images

__all__ = ["GARDENS", "NORDLAND_SHARED", "REPO", "SHARED_DATA", "write_images"]


def pytest_configure(config):
    from _hypothesis_profile import load_profile

    load_profile()  # deterministic property tests
    # every test run decodes into its own cache, never the user's
    if "VPRBENCH_CACHE" not in os.environ or not os.environ.get("VPRBENCH_KEEP_CACHE"):
        import tempfile

        os.environ["VPRBENCH_CACHE"] = tempfile.mkdtemp(prefix="vprbench-test-cache-")
    os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_collection_modifyitems(config, items):
    """Tests that take the real data (the ``gardens`` fixture) are marked ``data``."""
    for item in items:
        if "gardens" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.data)


@pytest.fixture
def gardens() -> Path:
    """The Gardens Point Walking copy in ../shared/data (skips when absent)."""
    if not (GARDENS / "day_right").is_dir():
        pytest.skip(f"real data not found at {GARDENS} (../shared/data beside the repository)")
    return GARDENS


@pytest.fixture
def tiny_folders(tmp_path: Path) -> tuple[Path, Path]:
    """Two index-aligned folders of 12 random-texture frames (query = noisy reference)."""
    rng = np.random.default_rng(0)
    ref = [rng.integers(0, 256, (40, 80), dtype=np.uint8) for _ in range(12)]
    qry = [np.clip(r.astype(int) + rng.integers(-10, 11, r.shape), 0, 255).astype(np.uint8) for r in ref]
    write_images(tmp_path / "ref", ref)
    write_images(tmp_path / "query", qry)
    return tmp_path / "ref", tmp_path / "query"


@pytest.fixture
def own_cache(tmp_path: Path, monkeypatch) -> Path:
    """A cache of the test's own (``pytestmark = pytest.mark.usefixtures("own_cache")`` in a file)."""
    monkeypatch.setenv("VPRBENCH_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.fixture(scope="session")
def finished_run(tmp_path_factory) -> Path:
    """One finished run folder, sad on a 12-frame synthetic pair, made once a session: never change it."""
    out = tmp_path_factory.mktemp("finished-run") / "a-run"
    args = ("run", "--dataset", "synthetic", "--set", "n=12", "--warmup", "0", "--output", str(out))
    code, _, _ = run_cli(None, *args)
    assert code == 0 and (out / "metrics.json").is_file()
    return out


@pytest.fixture
def run_folder(tmp_path: Path, finished_run: Path) -> Path:
    """A finished run folder of the test's own (a copy of ``finished_run``): sad on a 12-frame
    synthetic pair."""
    return Path(shutil.copytree(finished_run, tmp_path / "a-run", symlinks=True))


@pytest.fixture(scope="session")
def finished_sweep(tmp_path_factory) -> Path:
    """One finished one-cell sweep (``helpers.SYNTH``), made once a session: read it, never change it."""
    return make_sweep(tmp_path_factory.mktemp("finished-sweep"), None)


@pytest.fixture
def sweep_folder(tmp_path: Path, finished_sweep: Path) -> Path:
    """A finished one-cell sweep folder of the test's own (a copy of ``finished_sweep``) to damage."""
    return Path(shutil.copytree(finished_sweep, tmp_path / "a-sweep", symlinks=True))
