"""The thread policy: how many threads torch, BLAS/OpenMP, OpenCV and vprbench's own pools use.

Set once per run (:func:`thread_policy`, opened by :func:`vprbench.run.runner.run_method`) from the run's
``--threads N``; by default every core this process may use (``os.sched_getaffinity``), so that a
run's results never depend on how loaded the machine was (torch's and BLAS's sums change in their last
bits with the thread count). ``--threads auto`` sizes the pools to the cores no other process is busy
on (the runnable tasks now and the 1-minute load average, whichever is more): oversubscribing cores is
what makes torch collapse beside other work (two torch threads on two cores, one of them busy, ran many
times slower than one thread; one thread too few costs at most the share of that core), at the price of
results that may differ in their last bits from a run with another count.

Idle OpenMP threads (torch's intra-op pool and the MKL inside it) wait passively
(``OMP_WAIT_POLICY=PASSIVE``, :func:`set_wait_policy`) unless the user set the variable: the OpenMP
runtime reads it once, when it loads (``import torch``), so the console entry sets it first, and so do
the environment of Dask workers and :func:`set_pools` (where torch is not imported yet). By default
they spin, and a spinning thread beside another busy process holds the core the thread it waits for
needs: two torch threads on two cores, one of them busy, trained flynet+rnn 5-10x slower than one
thread; waiting passively, about as fast as one thread. The wait policy changes no result: the work
is split by the thread count alone.
"""

from __future__ import annotations

import math
import os
import sys
import time
from contextlib import contextmanager
from typing import Any, Iterator

#: environment variables that size the thread pools of BLAS, OpenMP and friends
THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


def cpu_count() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


#: how idle OpenMP threads wait (read once, when the OpenMP runtime loads) and vprbench's choice
WAIT_POLICY_VAR = "OMP_WAIT_POLICY"
WAIT_POLICY = "PASSIVE"


def wait_env() -> dict[str, str]:
    """The OpenMP wait policy for this process and those it starts: the user's, or passive."""
    return {WAIT_POLICY_VAR: os.environ.get(WAIT_POLICY_VAR) or WAIT_POLICY}


def set_wait_policy() -> str:
    """Set :data:`WAIT_POLICY_VAR` in this process's environment unless the user set it; returns it.

    Only an OpenMP runtime loaded later sees it: call before torch is imported (the console entry does).
    """
    os.environ.update(wait_env())
    return os.environ[WAIT_POLICY_VAR]


def thread_env(threads: int) -> dict[str, str]:
    """Environment for a process that should use ``threads`` threads (and wait passively)."""
    return {var: str(threads) for var in THREAD_VARS} | wait_env()


def _loadavg_now() -> tuple[float, int] | None:
    """The 1-minute load and the tasks runnable now less this one, from /proc/loadavg (one read)."""
    try:
        with open("/proc/loadavg") as fh:
            fields = fh.read().split()
        return float(fields[0]), max(0, int(fields[3].split("/")[0]) - 1)
    except (OSError, IndexError, ValueError):
        return None


def _own_load() -> float:
    """This process's estimated share of the 1-minute load: its CPU time per second of its life,
    weighted by how much of the load's minute it has lived (a fresh process counts for little, a
    sweep that ran cells for minutes for the threads it kept busy)."""
    try:
        with open("/proc/self/stat") as fh:
            start_ticks = int(fh.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as fh:
            elapsed = float(fh.read().split()[0]) - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0
    if elapsed <= 0:
        return 0.0
    return time.process_time() / elapsed * (1.0 - math.exp(-elapsed / 60.0))


def busy_cores() -> int:
    """Cores other processes keep busy: runnable tasks now or the 1-minute load less this process's
    own share, whichever is more."""
    now = _loadavg_now()
    if now is None:
        try:
            now = (os.getloadavg()[0], 0)
        except (AttributeError, OSError):
            now = (0.0, 0)
    load, runnable = now
    return max(runnable, int(math.floor(max(0.0, load - _own_load()) + 0.25)))


def auto_threads() -> dict[str, Any]:
    """The thread count for a run on this machine now, with what it was chosen from."""
    cores = cpu_count()
    busy = busy_cores()
    return {"policy": "auto", "threads": max(1, cores - busy), "cores": cores, "busy_cores": busy}


def resolve_threads(threads: int | str | dict[str, Any] | None) -> dict[str, Any]:
    """``threads`` as asked (``--threads N``), a record resolved before, :func:`auto_threads` for
    ``"auto"``, or every core (None: the default, the same count whatever the load)."""
    if isinstance(threads, dict):
        return dict(threads)
    if threads == "auto":
        return auto_threads()
    if threads is None:
        return {"policy": "cores", "threads": cpu_count(), "cores": cpu_count()}
    return {"policy": "fixed", "threads": int(threads), "cores": cpu_count()}


def applied_counts() -> dict[str, Any]:
    """The thread counts the libraries report now: torch (when imported), OpenCV, BLAS."""
    counts: dict[str, Any] = {}
    if "torch" in sys.modules:
        counts["torch"] = sys.modules["torch"].get_num_threads()
    if "cv2" in sys.modules:
        counts["opencv"] = sys.modules["cv2"].getNumThreads()
    try:
        from threadpoolctl import threadpool_info

        blas = [lib["num_threads"] for lib in threadpool_info() if lib.get("user_api") == "blas"]
        if blas:
            counts["blas"] = max(blas)
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
        pass
    return counts


def set_torch_threads(threads: int) -> None:
    """Size torch's intra-op pool, where torch is imported (before import, OMP_NUM_THREADS does it)."""
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


def set_pools(threads: int) -> None:
    """Size every pool of this process to ``threads``: environment, BLAS, torch, OpenCV, os.cpu_count;
    the OpenMP wait policy too (:func:`set_wait_policy`: for torch imported from now on; it stays set)."""
    os.environ.update(thread_env(threads))
    os.cpu_count = lambda: threads  # SeqSLAM's search, SAD and image decoding size their pools by it
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=threads)
    except ImportError:  # pragma: no cover
        pass
    set_torch_threads(threads)
    import cv2

    cv2.setNumThreads(threads)


@contextmanager
def thread_policy(threads: int | dict[str, Any] | None) -> Iterator[dict[str, Any]]:
    """Set every pool once for a run (``threads`` or the automatic count); restored on leaving.

    Yields the record for config.json: the policy, the count and what it was chosen from, and the
    OpenMP wait policy in the environment (``omp_wait_policy``); the caller adds :func:`applied_counts`
    once the method has run (torch may be imported by the method).
    """
    record = resolve_threads(threads)
    saved_env = {var: os.environ.get(var) for var in THREAD_VARS}
    saved_cpu_count = os.cpu_count
    saved_torch = sys.modules["torch"].get_num_threads() if "torch" in sys.modules else None
    import cv2

    saved_cv2 = cv2.getNumThreads()
    try:
        from threadpoolctl import threadpool_limits

        limits: Any = threadpool_limits(limits=record["threads"])
    except ImportError:  # pragma: no cover
        limits = None
    try:
        set_pools(record["threads"])
        record["omp_wait_policy"] = os.environ[WAIT_POLICY_VAR]
        yield record
    finally:
        if limits is not None:
            limits.restore_original_limits()
        for var, value in saved_env.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value
        os.cpu_count = saved_cpu_count
        if saved_torch is not None:
            set_torch_threads(saved_torch)
        cv2.setNumThreads(saved_cv2)
