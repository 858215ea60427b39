"""A stop signal while ``--workers N`` starts its local Dask cluster: vprbench's one line, exit 130.

The child is ``vprbench compare --robustness ... --workers 2`` in a session of its own, with a
default SIGINT. Each try waits for its first Dask worker process to be spawned (the cluster is
starting) and sends SIGINT a little later: to the child alone, or to its whole process group as a
terminal's Ctrl-C does (the worker processes get it too). Before, nearly every such try printed
distributed's own tracebacks (``AssertionError: Status.init`` from its exit-time close of a cluster
whose workers were still starting, the workers' ``KeyboardInterrupt``, their heartbeat errors).
"""

from __future__ import annotations

import _thread
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from helpers import BIN

from vprbench.sweep import dask_local

pytest.importorskip("distributed")

LINE = "interrupted; no unfinished result was left behind"
#: seconds after the first worker process is spawned: all inside the cluster's start-up here
DELAYS = (0.0, 0.2, 0.4, 0.7)


def _session(sid: int) -> list[tuple[int, str, str]]:
    """(pid, state, command line) of every process in session ``sid`` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # state ppid pgrp session ...
        if int(fields[3]) == sid:
            found.append((int(entry.name), fields[0], cmdline))
    return found


def _live(sid: int, wait_s: float = 10.0) -> list[tuple[int, str, str]]:
    """The processes of session ``sid`` still alive (not zombies) after at most ``wait_s`` s."""
    deadline = time.monotonic() + wait_s
    while True:
        live = [p for p in _session(sid) if p[1] != "Z"]
        if not live or time.monotonic() > deadline:
            return live
        time.sleep(0.1)


def _interrupt(tmp_path: Path, delay: float, group: bool) -> tuple[int | None, str, list, list]:
    """One try: (exit code or None when it finished before the signal, stderr, leftovers, live)."""
    parent = tmp_path / f"try-{delay}-{int(group)}"
    parent.mkdir()
    cmd = [str(BIN / "vprbench"), "compare", "--robustness", "--method", "prior", "--dataset", "synthetic"]
    cmd += ["--set", "n=8", "--warmup", "0", "--workers", "2", "--output", str(parent / "X")]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not any("spawn_main" in p[2] for p in _session(proc.pid)):
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"no Dask worker process was started: {proc.communicate()}")
            time.sleep(0.02)
        time.sleep(delay)
        if proc.poll() is not None:
            return None, proc.communicate()[1], [], []
        (os.killpg if group else os.kill)(proc.pid, signal.SIGINT)
        err = proc.communicate(timeout=120)[1]
        return proc.returncode, err, sorted(p.name for p in parent.iterdir()), _live(proc.pid)
    finally:
        if proc.poll() is None:
            proc.kill()
        for pid, _, _ in _session(proc.pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass


@pytest.mark.subprocess
@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the processes from /proc")
@pytest.mark.parametrize("group", [False, True], ids=["child", "process-group"])
def test_sigint_while_the_local_cluster_starts_is_one_line(tmp_path, group):
    if not (BIN / "vprbench").exists():
        pytest.skip(f"console script not found at {BIN / 'vprbench'}")
    failures, interrupted = [], 0
    for delay in DELAYS:
        code, err, leftovers, live = _interrupt(tmp_path, delay, group)
        if code is None:  # finished before the signal: nothing to judge
            continue
        interrupted += 1
        lines = [line for line in err.splitlines() if line.strip()]
        clean = (
            code == 130
            and lines[-1:] == [LINE]
            and "Traceback" not in err
            and "AssertionError" not in err
            and "distributed" not in err  # no log record of distributed's
            and not leftovers
            and not live
        )
        if not clean:
            failures.append(f"delay {delay} s: exit {code}, leftovers {leftovers}, live {live}\n{err}")
    assert interrupted >= len(DELAYS) // 2, "the runs finished before the signal: raise the delays' window"
    assert not failures, f"{len(failures)} of {interrupted} tries were not clean:\n" + "\n".join(failures)


class _FakeCluster:
    workers: dict = {}

    def __init__(self) -> None:
        self.closed_after: list[float] = []
        self.shutdown_on_close = True

    def close(self, timeout: float | None = None) -> None:
        self.closed_after.append(time.monotonic())
        raise AssertionError("Status.init")  # distributed's close-time error: never shown after a stop


@pytest.fixture
def loggers_back():
    """Puts back the loggers that a stop's teardown switches off."""
    names = [*dask_local.LOGGERS, *logging.Logger.manager.loggerDict]
    before = {n: logging.getLogger(n).disabled for n in names if n.split(".")[0] in dask_local.LOGGERS}
    yield
    for name, disabled in before.items():
        logging.getLogger(name).disabled = disabled


@pytest.mark.skipif(not hasattr(signal, "pthread_sigmask"), reason="POSIX signal masks")
def test_the_cluster_starts_in_a_thread_with_sigint_blocked():
    seen = dask_local.start_local(
        lambda: (threading.current_thread(), signal.pthread_sigmask(signal.SIG_BLOCK, []))
    )
    assert seen[0] is not threading.current_thread() and signal.SIGINT in seen[1]
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, [])  # this thread still takes it


def test_a_failed_start_is_raised_as_it_came():
    def broken():
        raise ValueError("no port free")

    with pytest.raises(ValueError, match="no port free"):
        dask_local.start_local(broken)


def test_a_stop_during_the_start_waits_for_it_then_closes_quietly(monkeypatch, loggers_back):
    monkeypatch.delenv("VPRBENCH_VERBOSE", raising=False)
    cluster = _FakeCluster()
    done: list[float] = []

    def slow_start() -> _FakeCluster:
        time.sleep(0.6)
        done.append(time.monotonic())
        return cluster

    threading.Timer(0.1, _thread.interrupt_main).start()  # a Ctrl-C while it starts
    with pytest.raises(KeyboardInterrupt):
        dask_local.start_local(slow_start)
    assert done and cluster.closed_after and cluster.closed_after[0] >= done[0]  # closed once started
    assert cluster.shutdown_on_close is False  # no second close at exit
    assert logging.getLogger("distributed.deploy.spec").disabled


def test_verbose_keeps_the_loggers(monkeypatch, loggers_back):
    monkeypatch.setenv("VPRBENCH_VERBOSE", "1")
    dask_local.close_after_stop(None, _FakeCluster())
    assert not logging.getLogger("distributed").disabled
