"""Starting and stopping the local Dask cluster of ``--workers N`` so that a stop signal is clean.

A Ctrl-C (SIGINT to the whole foreground process group), SIGTERM or SIGHUP may arrive while the
cluster starts or runs. Three things kept distributed's own output off the one line vprbench prints:

- the cluster is built in a thread of its own (:func:`start_local`), which a signal never
  interrupts: the start always ends whole, and a stop that came meanwhile closes a whole cluster
  (closing one whose workers were still starting raised ``AssertionError: Status.init`` in
  distributed's close, at exit);
- that thread, and so every thread and worker process distributed starts from it, has SIGINT
  blocked: the worker processes, which share the terminal, never see Ctrl-C (each printed its own
  ``KeyboardInterrupt`` traceback); this process tears them down, and a worker exits by itself when
  this process is gone (distributed watches its parent);
- after a stop, :func:`close_after_stop` closes the client and the cluster with distributed's,
  tornado's and asyncio's loggers switched off (here and in the workers), distributed's close-time
  errors suppressed, the outside commands the workers' cells run (``external-command``, in sessions
  of their own) stopped, its exit-time close disarmed and any worker process still alive killed.

``vprbench --verbose`` (``VPRBENCH_VERBOSE=1``) keeps the loggers on. Errors that are not a stop
signal (a start that fails, a cell that fails) are never hidden: they go up as they came.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from contextlib import suppress
from typing import Any, Callable

#: seconds a stop waits for a cluster's start to end, and for each close after a stop
STOP_WAIT_S = 20.0
#: the libraries whose log records a stopped run's teardown keeps off the terminal
LOGGERS = ("distributed", "tornado", "asyncio")


def start_local(make: Callable[[], Any]) -> Any:
    """``make()`` (it builds a local cluster) run in a thread with SIGINT blocked; the calling
    (main) thread still takes every signal. A stop meanwhile waits, at most :data:`STOP_WAIT_S`, for
    the start to end, closes the cluster (:func:`close_after_stop`) and goes on up."""
    got: dict[str, Any] = {}
    finished = threading.Event()  # not Thread.join: Python 3.11 takes an interrupted join as the end

    def attempt() -> None:
        try:
            if hasattr(signal, "pthread_sigmask"):  # inherited by distributed's threads and processes
                from multiprocessing import resource_tracker

                # started now: starting it later, from a worker's spawn, unblocks SIGINT in that thread
                resource_tracker.ensure_running()
                signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            got["cluster"] = make()
        except BaseException as exc:  # noqa: BLE001 (raised below, in the caller's thread)
            got["error"] = exc
        finally:
            finished.set()

    before = _clusters()
    threading.Thread(target=attempt, name="vprbench-dask-start", daemon=True).start()
    try:
        while not finished.wait(0.1):
            pass
    except BaseException:  # a stop signal (anything else cannot come from the wait)
        quiet_logs()
        with suppress(BaseException):  # a second signal: stop waiting, close what there is
            finished.wait(STOP_WAIT_S)
        started = got.get("cluster") or next(iter(_clusters() - before), None)  # one still starting
        close_after_stop(None, started)
        raise
    if "error" in got:
        raise got["error"]
    return got["cluster"]


def close_after_stop(client: Any, cluster: Any) -> None:
    """Close ``client`` and ``cluster`` (either may be None) after a stop signal: quietly, in bounded
    time, and with no worker process left alive, even when a second signal cuts the close short."""
    from vprbench.api.command import stop_running_commands  # run in each worker, as its cells' commands

    quiet_logs()
    if client is not None and cluster is not None:
        with suppress(Exception):  # the workers' own close-time records (a heartbeat cut short)
            client.sync(client._run, quiet_logs, on_error="ignore", callback_timeout=2.0)
        with suppress(Exception):  # the outside commands the workers' cells wait on (own sessions)
            client.sync(client._run, stop_running_commands, on_error="ignore", callback_timeout=5.0)
    try:
        if client is not None:
            with suppress(Exception):
                client.close(timeout=STOP_WAIT_S)
        if cluster is not None:
            with suppress(Exception):
                cluster.close(timeout=STOP_WAIT_S)
    finally:
        if cluster is not None:
            cluster.shutdown_on_close = False  # distributed's exit-time close would try (and print) again
            _kill_workers(cluster)


def quiet_logs() -> None:
    """Switch off the log records of :data:`LOGGERS` in this process (not under ``--verbose``)."""
    from vprbench.core.environment import flag

    with suppress(Exception):
        if flag("VPRBENCH_VERBOSE"):
            return
    _disable_loggers()


def _disable_loggers() -> None:
    names = [n for n in list(logging.Logger.manager.loggerDict) if n.split(".")[0] in LOGGERS]
    for name in {*LOGGERS, *names}:
        logging.getLogger(name).disabled = True


def _clusters() -> set:
    """The distributed clusters of this process that are not closed yet (their exit-time close's list)."""
    try:
        from distributed.deploy.spec import SpecCluster

        return set(getattr(SpecCluster, "_instances", ()))
    except Exception:  # noqa: BLE001 (another distributed: only the cluster start_local got is closed)
        return set()


def _kill_workers(cluster: Any) -> None:
    """SIGKILL every worker process of ``cluster`` that is still alive."""
    for nanny in list(getattr(cluster, "workers", {}).values()):
        process = getattr(getattr(nanny, "process", None), "process", None)  # distributed's AsyncProcess
        with suppress(Exception):
            if process is not None and process.is_alive() and process.pid:  # not reaped: its own pid
                os.kill(process.pid, signal.SIGKILL)
