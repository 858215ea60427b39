"""A real Dask cluster for tests: a ``dask scheduler`` process and ``dask worker`` processes on
127.0.0.1 (ports chosen by the OS), started as a user starts them and stopped on leaving."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

DASK = [sys.executable, "-m", "dask"]


def stop(procs: list[subprocess.Popen]) -> None:
    """SIGTERM each process still running, then SIGKILL those that outlive 20 s."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + 20
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


@dataclass
class Cluster:
    address: str
    scheduler: subprocess.Popen
    workers: list[subprocess.Popen] = field(default_factory=list)


@contextmanager
def dask_cluster(folder: Path, n_workers: int, nanny: bool = True) -> Iterator[Cluster]:
    """A scheduler and ``n_workers`` one-thread workers (``nanny=False``: each worker is the
    process itself, so killing it kills the worker); logs in ``folder/dask-*.log``."""
    scheduler_file = folder / "scheduler.json"
    logs = [open(folder / f"dask-{i}.log", "w") for i in range(n_workers + 1)]  # noqa: SIM115
    procs: list[subprocess.Popen] = []
    try:
        args = ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
        args += ["--scheduler-file", str(scheduler_file)]
        procs.append(subprocess.Popen(DASK + args, stdout=logs[0], stderr=subprocess.STDOUT))
        deadline = time.monotonic() + 60
        while not scheduler_file.is_file() or not scheduler_file.read_text().strip():
            log = (folder / "dask-0.log").read_text()
            assert procs[0].poll() is None and time.monotonic() < deadline, log
            time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        for i in range(1, n_workers + 1):
            args = ["worker", address, "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"]
            args += ["--name", f"w{i}", "--death-timeout", "60"] + ([] if nanny else ["--no-nanny"])
            procs.append(subprocess.Popen(DASK + args, stdout=logs[i], stderr=subprocess.STDOUT))
        if n_workers:
            from distributed import Client

            with Client(address, timeout="60s") as client:
                client.wait_for_workers(n_workers, timeout=120)
        yield Cluster(address, procs[0], procs[1:])
    finally:
        stop(procs[1:])
        stop(procs[:1])
        for log in logs:
            log.close()
