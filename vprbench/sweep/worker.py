"""What runs a cell: on a Dask worker, or in the sweep's own process when it runs sequentially.

:func:`run_cell` takes a plain dict (the cell's method, options, pair, seed and run settings) and
returns a plain dict: the run folder's files as bytes (or written into ``folder`` when given), the
metrics, and the per-query masks the bootstrap needs. It never raises for a failing method: the
error and its traceback come back as ``status = "failed"``, so one bad cell does not stop a sweep.
Workers therefore need vprbench (with the same methods and datasets) installed and the data at the
same paths, but no shared folder: the client writes every result file.
"""

from __future__ import annotations

import functools
import json
import os
import socket
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

from vprbench.core.threads import (  # noqa: F401 (cpu_count, thread_env: the sweep's)
    cpu_count,
    set_pools,
    thread_env,
)


def limit_threads(threads: int) -> None:
    """Limit this (worker) process to ``threads`` threads: BLAS/OpenMP through threadpoolctl and the
    environment, torch, OpenCV, and code that sizes its own pools from ``os.cpu_count()`` (SeqSLAM's
    search, SAD, image decoding), which from then on reports the share."""
    set_pools(threads)


def relax_malloc_trim() -> None:
    """Undo what ``MALLOC_TRIM_THRESHOLD_`` does to this process's allocator.

    Dask's nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536`` (to hand freed memory back
    to the system). Setting it also switches off glibc's dynamic mmap threshold, so every buffer
    over 128 KiB becomes a fresh mmap with its page faults: flynet+rnn ran 40-90% slower per cell
    on a worker than in a plain process. This puts the thresholds near where the dynamic rule would
    take them (glibc only; elsewhere nothing happens).
    """
    if "MALLOC_TRIM_THRESHOLD_" not in os.environ:
        return
    try:
        import ctypes
        import ctypes.util

        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3
        libc.mallopt(m_mmap_threshold, 32 * 2**20)
        libc.mallopt(m_trim_threshold, 64 * 2**20)
    except (OSError, AttributeError):
        pass


def _worker_host() -> str | None:
    """The host part of this Dask worker's address (None outside a worker)."""
    try:
        from distributed import get_worker

        address = get_worker().address
    except (ImportError, ValueError):
        return None
    from urllib.parse import urlparse

    return urlparse(address).hostname


def share_of_cores(workers_by_host: dict[str, int], default_workers: int) -> int:
    """This worker's share of its machine's cores: cores // workers on the same host (at least 1)."""
    host = _worker_host()
    count = workers_by_host.get(host or "", default_workers) if host else default_workers
    if host and host not in workers_by_host:
        try:  # the scheduler may report a worker by its name rather than its address
            count = workers_by_host.get(socket.gethostbyname(host), default_workers)
        except OSError:
            pass
    return max(1, cpu_count() // max(1, count))


@functools.lru_cache(maxsize=8)
def _pair(args_json: str):
    from vprbench.data.pairing import resolve_pair

    return resolve_pair(**json.loads(args_json))


def resolved_pair(args: dict[str, Any]):
    """The pair of ``args`` (resolve_pair's keywords), built once per process."""
    return _pair(json.dumps(args, sort_keys=True))


def condition_pair(args: dict[str, Any], condition: dict[str, Any] | None):
    """The pair of ``args`` with its query resampled by ``condition`` after it is built (a
    robustness condition; None or empty: the pair itself)."""
    pair = resolved_pair(args)
    if not condition:
        return pair
    from vprbench.data.resample import resample_pair

    return resample_pair(pair, condition)


def run_cell(task: dict[str, Any], folder: str | None = None) -> dict[str, Any]:
    """Run one cell; the run folder's files go to ``folder``, or come back as bytes when None."""
    start = time.perf_counter()
    out: dict[str, Any] = {"key": task["key"], "host": socket.gethostname(), "pid": os.getpid()}
    try:
        parallel = dict(task.get("parallel") or {"workers": 1})
        if parallel.get("workers", 1) > 1 or task.get("workers_by_host"):
            threads = share_of_cores(task.get("workers_by_host") or {}, parallel.get("workers", 1))
            limit_threads(threads)
            relax_malloc_trim()
            parallel["threads_per_worker"] = threads
        out["parallel"] = parallel
        import numpy as np

        from vprbench.results.evaluate import DEFAULT_RECALL_AT
        from vprbench.run.runner import run_method
        from vprbench.run.writer import write_run_files

        pair = condition_pair(task["pair"], task.get("condition"))
        run = run_method(
            task["method"],
            task["config"],
            pair,
            seed=task["seed"],
            repeats=task["repeats"],
            warmup=task["warmup"],
            use_cache=task.get("cache", True),
            recall_at=tuple(task.get("recall_at") or DEFAULT_RECALL_AT),
            threads=parallel.get("threads_per_worker"),
        )
        run.settings["parallel"] = parallel
        run.settings["sweep"] = {"key": task["key"], "pair": task["pair_name"], "seeded": task["seeded"]}
        run.timing["parallel_workers"] = parallel.get("workers", 1)
        if parallel.get("workers", 1) > 1:
            run.timing["parallel_note"] = (
                f"timed while up to {parallel['workers']} cells ran at once "
                f"({parallel.get('threads_per_worker', '?')} thread(s) each)"
            )
        gt = pair.ground_truth
        counted = np.asarray(gt.has_positive, dtype=bool)
        ignored = np.zeros_like(counted)
        if getattr(gt, "ignore", None) is not None:
            best = run.result.best
            ignored = counted & ~run.correct & gt.ignore.contains(np.arange(gt.n_query), best)
        out.update(
            status="ok",
            label=run.method.label,
            pair_label=pair.label,
            metrics=run.metrics,
            timing={k: v for k, v in run.timing.items() if k != "stages"},
            not_counted=np.flatnonzero(~counted).tolist(),
            ignored=np.flatnonzero(ignored).tolist(),
        )
        # the cell's one marker is the store's to write, last (vprbench.sweep.store.Store.commit)
        if folder is not None:
            write_run_files(run, Path(folder), marker=False)
        else:
            with tempfile.TemporaryDirectory(prefix="vprbench-cell-") as tmp:
                write_run_files(run, Path(tmp), marker=False)
                out["files"] = {p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir()) if p.is_file()}
    except Exception as exc:  # a failing method is a result of the sweep, not its end
        from vprbench.core.errors import UserError

        out.update(
            status="failed",
            error=f"{type(exc).__name__}: {exc}" if not isinstance(exc, UserError) else str(exc),
            traceback=traceback.format_exc(),
        )
    out["elapsed_s"] = time.perf_counter() - start
    return out
