"""Bounded waits and sizes: scheduler addresses that are malformed, silent, not Dask or without workers,
workers that are gone, ``--workers`` above the cores, and seeds, grids and bootstrap counts beyond
what a sweep can finish: each one line in bounded time, before any work, finished cells kept."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import pytest
from helpers import SYNTH, method_args, one_line_error, run_cli, synthetic_args, write_spec

from vprbench.sweep.worker import cpu_count

pytest.importorskip("distributed")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class FakeServer:
    """A TCP listener on 127.0.0.1 that accepts and then stays silent, or answers with HTTP."""

    def __init__(self, reply: bytes | None) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.sock.settimeout(0.2)
        self.reply, self.conns, self.stop = reply, [], threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    @property
    def address(self) -> str:
        return f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"

    def _serve(self) -> None:
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.conns.append(conn)
            if self.reply:
                conn.sendall(self.reply)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        for conn in self.conns:
            conn.close()
        self.sock.close()


def _sweep(capsys, tmp_path: Path, *extra: str, spec: str = SYNTH) -> tuple[int, str, float]:
    start = time.monotonic()
    code, _, err = run_cli(
        capsys, "sweep", str(write_spec(tmp_path, spec)), "--output", str(tmp_path / "sw"), *extra
    )
    return code, err, time.monotonic() - start


@pytest.mark.parametrize(
    "address, needle",
    [
        ("127.0.0.1:8786", "has no scheme"),
        ("http://127.0.0.1:8786", "scheme must be one of"),
        ("tcp://127.0.0.1:70000", "port must be a number from 1 to 65535"),
        ("tcp://127.0.0.1:eighty", "port must be a number"),
        ("tcp://127.0.0.1", "HOST:PORT"),
        ("tcp://:8786", "HOST:PORT"),
    ],
)
def test_malformed_scheduler_addresses_are_refused_at_once(tmp_path, capsys, address, needle):
    code, err, took = _sweep(capsys, tmp_path, "--scheduler", address)
    one_line_error(code, err, "--scheduler", needle)
    assert took < 5 and not (tmp_path / "sw").exists()


@pytest.mark.slow
@pytest.mark.parametrize(
    "reply", [None, b"HTTP/1.0 200 OK\r\n\r\n" + b"hello " * 200], ids=["silent", "http"]
)
def test_a_server_that_is_not_dask_is_one_line_in_bounded_time(tmp_path, capsys, reply):
    server = FakeServer(reply)
    address = server.address
    try:
        code, err, took = _sweep(capsys, tmp_path, "--scheduler", address, "--scheduler-timeout", "1")
    finally:
        server.close()
    one_line_error(code, err, address)
    assert took < 15, took


@pytest.mark.slow
def test_nothing_listening_is_one_line_in_bounded_time(tmp_path, capsys):
    address = f"tcp://127.0.0.1:{_free_port()}"
    code, err, took = _sweep(capsys, tmp_path, "--scheduler", address, "--scheduler-timeout", "1")
    one_line_error(code, err, address)
    assert took < 15, took


@pytest.fixture
def empty_scheduler():
    """A real Dask scheduler (in this process) with no workers."""
    from distributed import LocalCluster

    cluster = LocalCluster(
        n_workers=0, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None
    )
    try:
        yield cluster
    finally:
        cluster.close()


@pytest.fixture
def scheduler_process(tmp_path):
    """A real ``dask scheduler`` with no workers, in a process of its own, as a user runs one (a
    scheduler inside the test's own process shares its event loops with the client under test)."""
    from helpers import dask_cluster

    with dask_cluster(tmp_path, 0) as cluster:
        yield cluster.address


@pytest.mark.subprocess
def test_scheduler_without_workers_fails_in_bounded_time_and_keeps_finished_cells(
    tmp_path, capsys, scheduler_process, sweep_folder
):
    sweep = sweep_folder  # sad on the pair: one finished cell
    before = sorted(p.name for p in (sweep / "cells").iterdir())
    more = SYNTH.replace(
        'name = "sad"', 'name = "sad"\n\n[[method]]\nname = "flynet"\noptions = { epochs = 2 }'
    )
    start = time.monotonic()
    code, _, err = run_cli(
        capsys,
        "sweep",
        str(write_spec(tmp_path, more, "more.toml")),
        "--output",
        str(sweep),
        "--scheduler",
        scheduler_process,
        "--scheduler-timeout",
        "5",  # long enough to connect to a scheduler process on a loaded machine
    )
    one_line_error(code, err, "no workers after 5 s", "finished cells are kept")
    assert time.monotonic() - start < 30
    assert sorted(p.name for p in (sweep / "cells").iterdir()) == before


@pytest.mark.subprocess
def test_cells_waiting_when_no_worker_is_left_fail_in_bounded_time(empty_scheduler):
    """The watchdog of run_on_dask: cells submitted to a cluster without any worker fail after the
    grace time with the reason, instead of waiting for ever."""
    from types import SimpleNamespace

    from distributed import Client

    from vprbench.sweep.dask_exec import run_on_dask

    done = []
    cells = [SimpleNamespace(key=f"k{i}") for i in range(3)]
    with Client(empty_scheduler) as client:
        start = time.monotonic()
        run_on_dask(client, [(c, {"key": c.key}) for c in cells], lambda c, o: done.append(o), no_worker_s=1)
    assert time.monotonic() - start < 10
    assert [o["status"] for o in done] == ["failed"] * 3
    assert all("no Dask worker was left" in o["error"] for o in done)


@pytest.mark.subprocess
def test_workers_above_the_cores_need_oversubscribe(tmp_path, capsys):
    n = cpu_count() + 1
    code, err, took = _sweep(capsys, tmp_path, "--workers", str(n))
    one_line_error(code, err, f"--workers {n}", f"{cpu_count()} cores", "--oversubscribe")
    assert not (tmp_path / "sw").exists() and took < 10
    args = ("compare", "--method", "sad", "--dataset", "synthetic", "--set", "n=12", "--workers", "1000")
    code, _, err = run_cli(capsys, *args, "--output", str(tmp_path / "cmp"))
    one_line_error(code, err, "--workers 1000", "--oversubscribe")


@pytest.mark.slow
@pytest.mark.parametrize(
    "spec_edit, extra, needle",
    [
        (
            lambda t: t.replace("seeds = [0]", 'seeds = "0-1000000000000000"'),
            (),
            "1,000,000,000,000,001 seeds",
        ),
        (
            lambda t: t.replace(
                'name = "sad"',
                'name = "flynet"\ngrid = { epochs = ' + str(list(range(1, 200))) + ", "
                "n_kc = " + str(list(range(1, 200))) + " }",
            ),
            (),
            "199 x 199 make 39,601 method variants",
        ),
        (lambda t: t, ("--bootstrap", "1000000000"), "--bootstrap 1,000,000,000 over 1 cell(s)"),
        (
            lambda t: t.replace("seeds = [0]", 'seeds = "0-9999"').replace(
                'name = "sad"', 'name = "flynet"\ngrid = { epochs = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11] }'
            ),
            (),
            "110,000 cells",
        ),
    ],
    ids=["seeds", "grid", "bootstrap", "cells"],
)
def test_work_beyond_reach_is_refused_before_anything_starts(tmp_path, capsys, spec_edit, extra, needle):
    code, err, took = _sweep(capsys, tmp_path, *extra, spec=spec_edit(SYNTH))
    one_line_error(code, err, needle)
    assert took < 20 and not (tmp_path / "sw").exists()
    code, _, err = run_cli(capsys, "sweep", str(tmp_path / "spec.toml"), "--dry-run")
    if not extra:
        one_line_error(code, err, needle)


def test_compare_seeds_and_bootstrap_ranges(tmp_path, capsys):
    base = ("compare", *method_args("sad"), *synthetic_args(12), "--output", str(tmp_path / "c"))
    code, _, err = run_cli(capsys, *base, "--seeds", "0-99999999999")
    one_line_error(code, err, "seeds", "give at most 10,000")
    code, _, err = run_cli(capsys, *base, "--seeds", "0-1", "--bootstrap", "10000000")
    one_line_error(code, err, "--bootstrap 10,000,000", "hours of work")
    assert not (tmp_path / "c").exists()


@pytest.mark.subprocess
def test_a_worker_killed_mid_sweep_fails_the_waiting_cells_in_bounded_time(tmp_path, empty_scheduler):
    """A real worker process (no nanny, so nothing restarts it) is killed while the sweep runs on it:
    the sweep ends in bounded time, the waiting cells failed with the reason, the finished cell kept."""
    import signal
    import subprocess
    import sys

    from helpers import snapshot_bytes

    bin_dir = Path(sys.executable).parent
    spec = write_spec(tmp_path, SYNTH)
    out = tmp_path / "sw"
    subprocess.run(
        [str(bin_dir / "vprbench"), "sweep", str(spec), "--output", str(out)], check=True, capture_output=True
    )
    kept = snapshot_bytes(out / "cells")
    slow = (
        SYNTH.replace("seeds = [0]", 'seeds = "0-3"')
        + '\n[[method]]\nname = "flynet"\noptions = { epochs = 400 }\n'
    )
    address = empty_scheduler.scheduler_address
    worker = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_worker",
            address,
            "--nthreads",
            "1",
            "--no-nanny",
            "--no-dashboard",
            "--host",
            "127.0.0.1",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    sweep = None
    try:
        deadline = time.monotonic() + 120
        while not empty_scheduler.scheduler.workers and time.monotonic() < deadline:
            time.sleep(0.2)
        sweep = subprocess.Popen(
            [
                str(bin_dir / "vprbench"),
                "sweep",
                str(write_spec(tmp_path, slow, "slow.toml")),
                "--output",
                str(out),
                "--scheduler",
                address,
                "--scheduler-timeout",
                "5",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 120
        while not any(empty_scheduler.scheduler.tasks) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert empty_scheduler.scheduler.tasks, "the sweep never submitted its cells"
        worker.send_signal(signal.SIGKILL)
        start = time.monotonic()
        _, err = sweep.communicate(timeout=120)
        took = time.monotonic() - start
    finally:
        for proc in (worker, sweep):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(10)
    assert sweep.returncode != 0 and "4 cell(s) failed" in err, err
    assert took < 90, took
    failed = (out / "failed.csv").read_text()
    assert failed.count("no Dask worker was left") == 4
    assert {k: v for k, v in snapshot_bytes(out / "cells").items() if k in kept} == kept
