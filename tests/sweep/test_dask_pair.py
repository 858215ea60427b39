"""One pair's query blocks on Dask workers give the single-process streamed run exactly.

A real ``dask scheduler`` and two ``dask worker`` processes (tests/helpers.py); each run is
compared with the same ``--blocks`` run in one process: every metric of metrics.json (timing aside)
and every array of retrievals.npz. One worker is killed (SIGKILL) while it holds a block: the block
runs again on the other worker and the result is still the same.
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")

from helpers import dask_cluster  # noqa: E402

pytestmark = pytest.mark.subprocess
VPRBENCH = [str(Path(sys.executable).parent / "vprbench")]
COMMON = ["--warmup", "0", "--no-descriptors"]


def vprbench(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "200"}
    return subprocess.run(
        [*VPRBENCH, *args], capture_output=True, text=True, timeout=timeout, env=env, check=False
    )


def assert_same_results(a: Path, b: Path) -> None:
    ma, mb = (json.loads((f / "metrics.json").read_text()) for f in (a, b))
    ma.pop("timing", None), mb.pop("timing", None)
    assert ma == mb
    ra, rb = np.load(a / "retrievals.npz"), np.load(b / "retrievals.npz")
    assert sorted(ra.files) == sorted(rb.files)
    for key in ra.files:
        np.testing.assert_array_equal(ra[key], rb[key], err_msg=key)


def descriptor_root(folder: Path, n_ref: int, n_query: int, dim: int) -> Path:
    """A --dataset descriptors folder: references 1 m apart, noisy queries near every few."""
    rng = np.random.default_rng(3)
    root = folder / "descriptors"
    root.mkdir()
    places = rng.standard_normal((n_ref, dim)).astype(np.float32)
    step = n_ref // n_query
    np.save(root / "reference.npy", places)
    query = places[::step][:n_query] + 0.8 * rng.standard_normal((n_query, dim)).astype(np.float32)
    np.save(root / "query.npy", query)
    np.save(root / "reference_positions.npy", np.stack([np.arange(n_ref, dtype=float), np.zeros(n_ref)], 1))
    q_pos = np.arange(0.0, n_ref, step)[:n_query] + 0.5
    np.save(root / "query_positions.npy", np.stack([q_pos, np.zeros(n_query)], 1))
    return root


SAD = ["run", "--method", "sad", "--dataset", "synthetic", "--set", "dataset.n=60", *COMMON]


def descriptors_run(root: Path) -> list[str]:
    return ["run", "--method", "external-descriptors", "--dataset", "descriptors", "--root", str(root)]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with dask_cluster(tmp_path_factory.mktemp("dask-pair"), 2, nanny=False) as c:
        yield c


def test_sad_on_two_workers_is_the_single_process_run(cluster, tmp_path):
    one = vprbench(*SAD, "--blocks", "7", "--output", str(tmp_path / "one"))
    assert one.returncode == 0, one.stderr
    two = vprbench(*SAD, "--blocks", "7", "--scheduler", cluster.address, "--output", str(tmp_path / "two"))
    assert two.returncode == 0, two.stderr
    assert_same_results(tmp_path / "one", tmp_path / "two")
    config = json.loads((tmp_path / "two" / "config.json").read_text())
    assert config["scores"] == "streamed" and config["query_blocks"] == 7


def test_external_descriptors_on_two_workers_is_the_single_process_run(cluster, tmp_path):
    root = descriptor_root(tmp_path, 600, 120, 24)
    args = [*descriptors_run(root), *COMMON, "--blocks", "5"]
    one = vprbench(*args, "--output", str(tmp_path / "one"))
    assert one.returncode == 0, one.stderr
    two = vprbench(*args, "--scheduler", cluster.address, "--output", str(tmp_path / "two"))
    assert two.returncode == 0, two.stderr
    assert_same_results(tmp_path / "one", tmp_path / "two")
    # and the blocks give the metrics of the method's own (unsplit) streamed search
    whole = json.loads((tmp_path / "one" / "metrics.json").read_text())
    assert 0.3 < whole["recall_at_1"] <= 1.0


def test_a_memory_mapped_array_travels_as_its_path(tmp_path):
    from vprbench.sweep.dask_pair import portable

    array = np.arange(200_000, dtype=np.float32).reshape(-1, 8)
    np.save(tmp_path / "a.npy", array)
    mapped = np.load(tmp_path / "a.npy", mmap_mode="r")
    for view in (mapped, np.ascontiguousarray(mapped, dtype=np.float32)):
        data = pickle.dumps(portable(view))
        assert len(data) < 1000  # the path, not the 800 kB
        np.testing.assert_array_equal(pickle.loads(data), array)
    part = mapped[10:20]  # not the whole file: pickled as its values
    assert portable(part) is part
    plain = np.ones(3)
    assert portable(plain) is plain


def _kill_when_busy(address: str, victim: subprocess.Popen, name: str, killed: dict) -> None:
    """SIGKILL worker ``name`` as soon as it is processing a query block (a second block done)."""
    from distributed import Client

    with Client(address, timeout="30s") as client:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and "at" not in killed:
            info = client.scheduler_info()["workers"]
            busy = {
                w["name"]: client.processing().get(addr, ()) for addr, w in info.items() if w["name"] == name
            }
            if any(k.startswith("vprbench-cell-block") for keys in busy.values() for k in keys):
                victim.send_signal(signal.SIGKILL)
                killed["at"] = time.monotonic()
                return
            time.sleep(0.02)


def test_a_worker_killed_mid_run_gives_the_same_results(tmp_path):
    """Many small blocks of a slow-enough search (10 000 references of 64 numbers per block)."""
    root = descriptor_root(tmp_path, 10_000, 200, 64)
    args = [*descriptors_run(root), *COMMON, "--blocks", "20", "--set", "method.metric=l1"]
    one = vprbench(*args, "--output", str(tmp_path / "one"))
    assert one.returncode == 0, one.stderr
    with dask_cluster(tmp_path, 2, nanny=False) as c:
        killed: dict = {}
        watcher = threading.Thread(target=_kill_when_busy, args=(c.address, c.workers[0], "w1", killed))
        watcher.start()
        two = vprbench(*args, "--scheduler", c.address, "--output", str(tmp_path / "two"))
        watcher.join(timeout=30)
        assert "at" in killed, "the worker was never seen busy"
        assert c.workers[0].wait(timeout=10) == -signal.SIGKILL
        assert two.returncode == 0, two.stderr
    assert_same_results(tmp_path / "one", tmp_path / "two")


def test_compare_splits_each_runs_queries(tmp_path):
    args = ["compare", "--method", "sad", "--method", "prior", "--dataset", "synthetic"]
    args += ["--set", "dataset.n=50", *COMMON, "--blocks", "3"]
    one = vprbench(*args, "--output", str(tmp_path / "one"))
    two = vprbench(*args, "--workers", "2", "--output", str(tmp_path / "two"))
    assert one.returncode == 0 and two.returncode == 0, one.stderr + two.stderr
    for name in ("sad", "prior"):
        assert_same_results(tmp_path / "one" / "cells" / name, tmp_path / "two" / "cells" / name)
        assert (
            json.loads((tmp_path / "two" / "cells" / name / "config.json").read_text())["query_blocks"] == 3
        )
    seeds = vprbench(*args, "--workers", "2", "--seeds", "0-1", "--output", str(tmp_path / "seeds"))
    assert seeds.returncode != 0 and "drop --blocks" in seeds.stderr, seeds.stderr
    assert not (tmp_path / "seeds").exists()


def test_a_cluster_without_workers_fails_in_bounded_time(tmp_path):
    with dask_cluster(tmp_path, 0) as c:
        start = time.monotonic()
        out = tmp_path / "never"
        proc = vprbench(*SAD, "--scheduler", c.address, "--scheduler-timeout", "2", "--output", str(out))
        took = time.monotonic() - start
    assert not out.exists()  # nothing written
    assert proc.returncode != 0
    lines = [line for line in proc.stderr.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and "no workers after 2 s" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert took < 30, took


def test_local_workers_match_and_refusals_are_one_line(tmp_path):
    one = vprbench(*SAD, "--blocks", "4", "--output", str(tmp_path / "one"))
    two = vprbench(*SAD, "--blocks", "4", "--workers", "2", "--output", str(tmp_path / "two"))
    assert one.returncode == 0 and two.returncode == 0, two.stderr
    assert_same_results(tmp_path / "one", tmp_path / "two")
    bad = vprbench(*SAD, "--no-stream", "--workers", "2", "--output", str(tmp_path / "bad"))
    assert bad.returncode != 0 and "--no-stream" in bad.stderr and "Traceback" not in bad.stderr
    root = descriptor_root(tmp_path, 60, 20, 8)
    seq = vprbench(
        *descriptors_run(root),
        *COMMON,
        "--set",
        "method.backend=seqslam",
        "--workers",
        "1",
        "--output",
        str(tmp_path / "seq"),
    )
    assert seq.returncode != 0 and "backend=seqslam needs the whole score matrix" in seq.stderr, seq.stderr
    assert len(seq.stderr.strip().splitlines()) == 1, seq.stderr
    flynet = vprbench(
        "run",
        "--method",
        "flynet",
        "--dataset",
        "synthetic",
        "--blocks",
        "3",
        *COMMON,
        "--output",
        str(tmp_path / "flynet"),
    )
    assert flynet.returncode != 0 and "cannot split its queries" in flynet.stderr, flynet.stderr
    assert not any((tmp_path / name).exists() for name in ("bad", "seq", "flynet"))


def test_progress_counts_the_blocks_done():
    """The run's progress display gets one tick per block that comes back from the cluster."""
    from distributed import Client, LocalCluster

    from vprbench.core.registry import list_methods
    from vprbench.run.runner import run_method
    from vprbench.run.testing import hard_pair
    from vprbench.sweep.dask_pair import DaskBlocks

    list_methods()  # loaded before the in-process worker warms up (it loads the same registry)
    bars: dict[str, list] = {}

    def progress(label: str, total: int):
        bars[label] = [total]
        return lambda n: bars[label].append(n)

    with (
        LocalCluster(n_workers=1, processes=False, dashboard_address=None) as local,
        Client(local) as client,
    ):
        run = run_method(
            "sad", {}, hard_pair(), warmup=0, blocks=5, executor=DaskBlocks(client), progress=progress
        )
    assert bars["scoring sad in blocks"] == [5, 1, 1, 1, 1, 1]
    assert run.settings["query_blocks"] == 5
