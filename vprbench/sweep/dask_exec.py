"""Running cells on Dask distributed: a local cluster (``--workers N``) or an existing one (``--scheduler``).

``--workers N`` starts ``LocalCluster(n_workers=N, threads_per_worker=1, processes=True)``: N worker
processes on this machine, each with its BLAS/OpenMP/torch threads set to cores // N (through the
environment before the process starts, and again in the process before each cell).
``--scheduler tcp://HOST:PORT`` connects ``distributed.Client(address)`` to a cluster started with
``dask scheduler`` and ``dask worker``; each worker limits its threads to its machine's cores divided
by the number of workers on that machine.

Workers only compute: :func:`~vprbench.sweep.worker.run_cell` returns the run folder's files as
bytes and the client writes them, so workers need vprbench installed and the data at the same
paths, but no shared file system.
"""

from __future__ import annotations

import logging
from contextlib import contextmanager
from typing import Any, Callable, Iterator
from urllib.parse import urlparse

from ..errors import UserError
from .worker import cpu_count, run_cell, thread_env


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A connected ``distributed.Client``; a local cluster is shut down on leaving."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a dependency
        raise UserError(
            "--workers and --scheduler need dask distributed: pip install 'distributed'"
        ) from None
    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout="30s")
        except (OSError, TimeoutError) as exc:
            raise UserError(
                f"could not reach the Dask scheduler at {scheduler!r} ({exc}); start one with "
                "`dask scheduler` and workers with `dask worker ADDRESS`"
            ) from None
    else:
        threads = max(1, cpu_count() // max(1, workers or 1))
        env = thread_env(threads)
        import dask

        # no MALLOC_TRIM_THRESHOLD_, which slows allocation-heavy cells (see worker.relax_malloc_trim)
        spawn_env = {
            k: v
            for k, v in (dask.config.get("distributed.nanny.pre-spawn-environ") or {}).items()
            if k != "MALLOC_TRIM_THRESHOLD_"
        }
        # and no statistical profiler in the workers: it samples the running cell every 10 ms, and a
        # Python-heavy cell (FlyNet's training) ran 25% slower under it. It must be set here, in the
        # config the nanny hands its worker: the worker applies that config over its environment.
        quiet = {
            "distributed.nanny.pre-spawn-environ": spawn_env,
            "distributed.worker.profile.enabled": False,
        }
        with dask.config.set(quiet):
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
                env=env,
            )
        client = Client(cluster)
    try:
        yield client
    finally:
        try:
            client.close()
        finally:
            if cluster is not None:
                cluster.close()


def worker_layout(client: Any, wait_s: float = 30.0) -> tuple[int, dict[str, int], list[int]]:
    """(worker count, workers per host, memory limits in bytes) of the cluster; waits for one worker."""
    try:
        client.wait_for_workers(1, timeout=wait_s)
    except TimeoutError:
        raise UserError(
            "the Dask cluster has no workers; start some with `dask worker SCHEDULER_ADDRESS`"
        ) from None
    info = client.scheduler_info(n_workers=-1) if _takes_n_workers(client) else client.scheduler_info()
    workers = info.get("workers", {})
    per_host: dict[str, int] = {}
    limits = []
    for address, winfo in workers.items():
        host = urlparse(address).hostname or address
        per_host[host] = per_host.get(host, 0) + 1
        if winfo.get("memory_limit"):
            limits.append(int(winfo["memory_limit"]))
    return len(workers), per_host, limits


def _takes_n_workers(client: Any) -> bool:
    import inspect

    try:
        return "n_workers" in inspect.signature(client.scheduler_info).parameters
    except (TypeError, ValueError):  # pragma: no cover
        return False


def run_on_dask(client: Any, tasks: list[tuple[Any, dict]], on_done: Callable[[Any, dict], None]) -> None:
    """Submit every (cell, task) and call ``on_done(cell, outcome)`` as each one finishes.

    A worker that dies on a cell (out of memory, killed) makes that cell a failed one.
    """
    from distributed import as_completed

    futures = {}
    for cell, task in tasks:
        future = client.submit(run_cell, task, key=f"vprbench-cell-{cell.key}", pure=False)
        futures[future] = cell
    try:
        for future in as_completed(list(futures)):
            cell = futures.pop(future)
            try:
                outcome = future.result()
            except Exception as exc:  # the worker, not the method, failed
                outcome = {
                    "key": cell.key,
                    "status": "failed",
                    "error": f"the Dask worker failed: {type(exc).__name__}: {exc}",
                }
            future.release()
            on_done(cell, outcome)
    finally:
        for future in futures:
            future.cancel()
