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
import threading
import time
from contextlib import contextmanager
from typing import Any, Callable, Iterator
from urllib.parse import urlparse

from vprbench.core.errors import UserError
from vprbench.sweep.dask_local import close_after_stop, start_local
from vprbench.sweep.worker import cpu_count, run_cell, thread_env

#: seconds to wait for a scheduler to answer, and for it to have a worker (``--scheduler-timeout``)
DEFAULT_TIMEOUT = 10.0
SCHEMES = ("tcp", "tls")
_START = "start one with `dask scheduler` and workers with `dask worker ADDRESS`"


def check_address(address: str) -> str:
    """``address`` when it is ``tcp://HOST:PORT`` (or ``tls://``) with a port in 1-65535."""
    what = f"--scheduler {address!r}"
    if "://" not in address:
        raise UserError(f"{what} has no scheme; give it as tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786")
    url = urlparse(address)
    if url.scheme not in SCHEMES:
        raise UserError(f"{what}: the scheme must be one of {', '.join(SCHEMES)}, got {url.scheme!r}")
    try:
        port = url.port
    except ValueError:
        raise UserError(f"{what}: the port must be a number from 1 to 65535; e.g. tcp://HOST:8786") from None
    if not url.hostname or port is None or not 1 <= port <= 65535 or url.path not in ("", "/"):
        raise UserError(f"{what} is not HOST:PORT with a port from 1 to 65535; e.g. tcp://127.0.0.1:8786")
    return address


def connect(address: str, timeout: float) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address``, in bounded time: a server that
    never answers, answers something else, or is not there is one line naming the address."""
    from distributed import Client

    check_address(address)
    got: dict[str, Any] = {}

    def attempt() -> None:
        try:
            got["client"] = Client(address, timeout=f"{timeout}s")
        except BaseException as exc:  # noqa: BLE001 (reported below, in the caller's thread)
            got["error"] = exc

    thread = threading.Thread(target=attempt, name="vprbench-dask-connect", daemon=True)
    thread.start()
    thread.join(timeout + 2.0)
    if thread.is_alive():
        raise UserError(
            f"the Dask scheduler at {address!r} did not answer within {timeout:g} s (is a Dask scheduler "
            f"listening there?); {_START}, or raise --scheduler-timeout"
        )
    if "error" in got:
        exc = got["error"]
        why = " ".join(f"{type(exc).__name__}: {exc}".split())[:160]
        raise UserError(f"could not connect to the Dask scheduler at {address!r} ({why}); {_START}")
    return got["client"]


@contextmanager
def dask_client(
    workers: int | None = None, scheduler: str | None = None, timeout: float = DEFAULT_TIMEOUT
) -> Iterator[Any]:
    """A connected ``distributed.Client``; a local cluster is shut down on leaving."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a dependency
        raise UserError(
            "--workers and --scheduler need dask distributed: pip install 'distributed'"
        ) from None
    cluster = None
    if scheduler:
        client = connect(scheduler, timeout)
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
            # in a thread of its own, and closed quietly on a stop signal (see dask_local)
            cluster = start_local(
                lambda: LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                    env=env,
                )
            )
        try:
            client = Client(cluster)
        except BaseException as exc:
            _close(None, cluster, exc)
            raise
    try:
        yield client
    except BaseException as exc:
        _close(client, cluster, exc)
        raise
    _close(client, cluster)


def _close(client: Any, cluster: Any, exc: BaseException | None = None) -> None:
    """Close ``client`` and ``cluster`` (either may be None) as usual, or, leaving on a stop signal
    (``exc`` a KeyboardInterrupt or another non-Exception), quietly (:func:`close_after_stop`)."""
    if exc is not None and not isinstance(exc, Exception):
        close_after_stop(client, cluster)
        return
    try:
        if client is not None:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def worker_layout(
    client: Any, wait_s: float = 30.0, n_cells: int | None = None
) -> tuple[int, dict[str, int], list[int]]:
    """(worker count, workers per host, memory limits in bytes) of the cluster; waits ``wait_s``
    seconds for one worker."""
    try:
        client.wait_for_workers(1, timeout=wait_s)
    except (TimeoutError, OSError):
        cells = f"; none of the {n_cells} cell(s) to run was started" if n_cells else ""
        raise UserError(
            f"the Dask cluster has no workers after {wait_s:g} s{cells} (finished cells are kept); start "
            "some with `dask worker SCHEDULER_ADDRESS`, or raise --scheduler-timeout"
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


def _n_workers(client: Any) -> int | None:
    try:
        return (
            len(client.scheduler_info(n_workers=-1)["workers"])
            if _takes_n_workers(client)
            else len(client.scheduler_info()["workers"])
        )
    except Exception:  # noqa: BLE001 (the scheduler itself is gone: no worker either)
        return 0


def run_on_dask(
    client: Any,
    tasks: list[tuple[Any, dict]],
    on_done: Callable[[Any, dict], None],
    no_worker_s: float = DEFAULT_TIMEOUT,
    func: Callable[[Any], Any] = run_cell,
    retries: int = 0,
) -> None:
    """Submit every (cell, task) as ``func(task)`` (default :func:`run_cell`; ``retries`` times
    again where it fails) and call ``on_done(cell, outcome)`` as each one finishes.

    A worker that dies on a cell (out of memory, killed) makes that cell a failed one. When the
    cluster has had no worker for ``no_worker_s`` seconds (all died or left), every cell still
    waiting fails with that reason, in bounded time; finished cells are kept.
    """
    from distributed import as_completed

    futures = {}
    for cell, task in tasks:
        future = client.submit(func, task, key=f"vprbench-cell-{cell.key}", pure=False, retries=retries)
        futures[future] = cell
    pending = as_completed(list(futures))
    alone_since: float | None = None
    last_look = 0.0
    try:
        while futures:
            batch = pending.next_batch(block=False)
            if not batch:
                now = time.monotonic()
                if now - last_look >= 0.5:
                    last_look = now
                    alone_since = (alone_since or now) if _n_workers(client) == 0 else None
                if alone_since is not None and now - alone_since >= no_worker_s:
                    why = f"no Dask worker was left to run it for {no_worker_s:g} s (all died or left)"
                    for future, cell in list(futures.items()):
                        del futures[future]
                        on_done(cell, {"key": cell.key, "status": "failed", "error": why})
                    break
                time.sleep(0.05)
                continue
            for future in batch:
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
