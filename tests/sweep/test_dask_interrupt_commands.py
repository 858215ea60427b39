"""Ctrl-C during ``compare --robustness --workers 2`` with ``external-command``: the outside
commands the Dask workers' cells run (each in a session of its own, so neither the terminal's
SIGINT nor the workers' end reaches them) are stopped too; before, they ran on after vprbench had
exited 130."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import BIN

from vprbench.api.command import run_command, stop_running_commands

pytest.importorskip("distributed")


def sleeper(tmp_path: Path) -> Path:
    """A command that writes a file named by its pid, then sleeps a minute."""
    script = tmp_path / "slow.py"
    script.write_text(
        "import os, sys, time\n"
        f"open(os.path.join({str(tmp_path)!r}, f'pid-{{os.getpid()}}'), 'w').write('')\n"
        "time.sleep(60)\n"
    )
    return script


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except OSError:
        return False


def pids(tmp_path: Path) -> list[int]:
    return [int(p.name.split("-")[1]) for p in tmp_path.glob("pid-*")]


def test_stop_running_commands_stops_a_command_another_thread_waits_on(tmp_path: Path) -> None:
    import threading

    script = sleeper(tmp_path)
    errors: list[BaseException] = []

    def wait() -> None:
        try:
            run_command([sys.executable, str(script)], 60, tmp_path)
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    thread = threading.Thread(target=wait, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not pids(tmp_path) and time.monotonic() < deadline:
        time.sleep(0.05)
    [pid] = pids(tmp_path)
    assert stop_running_commands(grace=0.5) == 1
    thread.join(10)
    assert not thread.is_alive() and not alive(pid) and not errors  # the wait returned: it was stopped
    assert stop_running_commands() == 0  # nothing left running


@pytest.mark.slow
@pytest.mark.subprocess
def test_ctrl_c_on_the_dask_path_leaves_no_outside_command(tmp_path: Path) -> None:
    script = sleeper(tmp_path)
    command = f"{sys.executable} {script} {{images}} {{out}}"
    args = [str(BIN / "vprbench"), "compare", "--robustness", "--method", "external-command"]
    args += ["--set", f"command={command}", "--dataset", "synthetic", "--set", "n=8", "--warmup", "0"]
    args += ["--workers", "2", "--output", str(tmp_path / "out")]

    def default_sigint() -> None:
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    child = subprocess.Popen(
        args, preexec_fn=default_sigint, start_new_session=True, stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + 120
        while not pids(tmp_path) and time.monotonic() < deadline and child.poll() is None:
            time.sleep(0.1)
        assert pids(tmp_path), "no outside command started"
        time.sleep(0.5)
        os.killpg(child.pid, signal.SIGINT)  # a terminal's Ctrl-C: the whole foreground group
        _, err = child.communicate(timeout=90)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
    started = pids(tmp_path)
    deadline = time.monotonic() + 10
    while any(alive(p) for p in started) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [p for p in started if alive(p)]
    for pid in left:  # never leave one behind, whatever the outcome
        os.kill(pid, signal.SIGKILL)
    assert child.returncode == 130, err
    assert err.strip().splitlines()[-1] == "interrupted; no unfinished result was left behind"
    assert not left, f"outside commands left running: {left} of {started}"
    assert not (tmp_path / "out").exists()
