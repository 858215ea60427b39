"""A stop signal while ``--workers N`` starts its local Dask cluster: vprbench's one line, exit 130.

The child is ``vprbench compare --robustness ... --workers 2`` in a session of its own, with a
default SIGINT. Each try waits for its first Dask worker process to be spawned (the cluster is
starting) and sends SIGINT a little later: to the child alone, or to its whole process group as a
terminal's Ctrl-C does (the worker processes get it too). Before, about half of these tries printed
distributed's own tracebacks (``AssertionError: Status.init`` from its exit-time close of a cluster
whose workers were still starting, the workers' ``KeyboardInterrupt``, their heartbeat errors).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import BIN

pytest.importorskip("distributed")
pytestmark = [pytest.mark.subprocess, pytest.mark.slow]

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
