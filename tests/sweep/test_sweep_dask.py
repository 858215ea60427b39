"""Sweeps on Dask distributed give the same metrics as sequential ones.

One test starts a real cluster as separate processes (``dask scheduler`` and two ``dask worker``
on 127.0.0.1, ports chosen by the OS) and runs the sweep through ``--scheduler``; another uses
``--workers 2`` (a local cluster the sweep starts and stops itself). Both compare every metric with
the same sweep run sequentially.
"""

from __future__ import annotations

import json
import os
import subprocess
import textwrap
from pathlib import Path

import pandas as pd
import pytest
from helpers import BIN, METRICS, dask_cluster

pytest.importorskip("distributed")

SPEC = """
[sweep]
seeds = "0-2"
warmup = 0

[[method]]
name = "flynet"
options = { epochs = 10 }

[[method]]
name = "flynet+seqslam"
options = { epochs = 10, ds = 5 }

[[pair]]
name = "synthetic"
dataset = "synthetic"
options = { n = 40 }

[[pair]]
name = "synthetic-fast"
dataset = "synthetic"
options = { n = 40, speed = 2.0 }
"""
QUALITY = (*METRICS, "n_unmatched", "params")


def sweep(spec: Path, out: Path, *extra: str, timeout: float = 600) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [str(BIN / "vprbench"), "sweep", str(spec), "--output", str(out), *extra],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, proc.stderr + proc.stdout
    return proc


def quality(out: Path) -> pd.Series:
    results = pd.read_parquet(out / "results.parquet")
    assert results.groupby(["key", "metric"]).size().max() == 1
    return results[results.metric.isin(QUALITY)].set_index(["key", "metric"])["value"].sort_index()


def markers(out: Path) -> list[dict]:
    return [json.loads(p.read_text())["cell"] for p in sorted((out / "cells").glob("*/.vprbench-result"))]


@pytest.fixture(scope="module")
def sequential(tmp_path_factory) -> tuple[Path, pd.Series]:
    folder = tmp_path_factory.mktemp("sweep-dask")
    spec = folder / "spec.toml"
    spec.write_text(textwrap.dedent(SPEC))
    sweep(spec, folder / "sequential")
    values = quality(folder / "sequential")
    assert values.index.get_level_values("key").nunique() == 2 * 2 * 3
    return spec, values


def check_parallel(out: Path, expected: pd.Series, workers: int) -> None:
    pd.testing.assert_series_equal(quality(out), expected)  # identical, not approximately equal
    cells = markers(out)
    assert len(cells) == 12 and all(c["status"] == "ok" for c in cells)
    assert {c["parallel"]["workers"] for c in cells} == {workers}
    assert len({c["pid"] for c in cells}) == workers  # the cells really ran in that many processes
    config = json.loads(next((out / "cells").glob("*/config.json")).read_text())
    assert config["parallel"]["workers"] == workers and config["parallel"]["threads_per_worker"] >= 1
    # each worker's pools are its share of the cores, recorded as the run's thread policy
    assert config["threads"]["policy"] == "fixed"
    assert config["threads"]["threads"] == config["parallel"]["threads_per_worker"]
    assert config["threads"].get("opencv") == config["threads"]["threads"]
    # and their idle OpenMP threads wait passively, unless this environment chose otherwise
    assert config["threads"]["omp_wait_policy"] == (os.environ.get("OMP_WAIT_POLICY") or "PASSIVE")
    results = pd.read_parquet(out / "results.parquet")
    assert results[results.metric == "extract_s"]["timing_parallel"].all()
    assert "‡" in (out / "report.md").read_text()


@pytest.mark.subprocess
def test_local_cluster_of_two_workers_matches_sequential(sequential, tmp_path: Path) -> None:
    spec, expected = sequential
    proc = sweep(spec, tmp_path / "local", "--workers", "2")
    assert "local Dask cluster of 2 worker(s)" in proc.stderr
    check_parallel(tmp_path / "local", expected, 2)


@pytest.mark.subprocess
def test_existing_cluster_through_scheduler_matches_sequential(sequential, tmp_path: Path) -> None:
    spec, expected = sequential
    with dask_cluster(tmp_path, 2) as cluster:
        address = cluster.address
        assert address.startswith("tcp://127.0.0.1:")
        proc = sweep(spec, tmp_path / "cluster", "--scheduler", address)
        assert f"on the Dask cluster at {address}" in proc.stderr
        check_parallel(tmp_path / "cluster", expected, 2)
        # rerun: everything is complete, the cluster gets no work
        proc = sweep(spec, tmp_path / "cluster", "--scheduler", address)
        assert "12 complete, 0 to run" in proc.stderr
    assert all(p.poll() is not None for p in [cluster.scheduler, *cluster.workers])
