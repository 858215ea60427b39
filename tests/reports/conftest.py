"""Fixtures of the report and inspect tests: a colour pair with known wrong matches and its run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import SWAPPED, pair_args, run_cli, write_images


@pytest.fixture
def colour_pair(tmp_path: Path) -> tuple[Path, Path]:
    """12 colour reference frames; query i a noisy copy of reference i, except SWAPPED ones."""
    rng = np.random.default_rng(3)
    small = [rng.integers(0, 256, (10, 16, 3), dtype=np.uint8) for _ in range(12)]
    ref = [np.kron(s, np.ones((6, 6, 1), dtype=np.uint8)) for s in small]  # 60 x 96 blocks
    qry = []
    for i in range(12):
        src = ref[SWAPPED.get(i, i)].astype(int)
        noise = 8 + 6 * i  # distinct distances, so distinct confidences
        qry.append(np.clip(src + rng.integers(-noise, noise + 1, src.shape), 0, 255).astype(np.uint8))
    write_images(tmp_path / "images" / "ref", ref)
    write_images(tmp_path / "images" / "query", qry)
    return tmp_path / "images" / "ref", tmp_path / "images" / "query"


@pytest.fixture
def run_dir(capsys, colour_pair, tmp_path) -> Path:
    ref, qry = colour_pair
    out = tmp_path / "run"
    code, _, err = run_cli(capsys, "run", *pair_args(ref, qry), "--warmup", "0", "--output", str(out))
    assert code == 0, err
    return out
