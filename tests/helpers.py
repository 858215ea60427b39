"""Helpers shared by the tests of every package: paths, tiny images, the CLI runner and its one-line
error checks, sweep specs, metric lists and a Dask scheduler process. Fixtures live in ``conftest.py``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from vprbench.results.evaluate import METRIC_KEYS

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("VPRBENCH_SHARED_DATA", REPO.parent / "shared" / "data"))
GARDENS = SHARED_DATA / "gardens_point_walking"
NORDLAND_SHARED = SHARED_DATA / "nordland_subset_100"
BIN = Path(sys.executable).parent
#: the dask command as this interpreter runs it (a venv may have no `dask` script)
DASK = [sys.executable, "-m", "dask"]

#: the evaluator's scores that lie in [0, 1] and every run has (not the multi-match AUC, which
#: needs S, nor extended precision)
SCORES = tuple(k for k in METRIC_KEYS if k not in ("auc_pr_multi", "extended_precision", "n_queries"))
#: the scores and the query count: what two runs of the same matches agree on
METRICS = (*SCORES, "n_queries")

#: the queries of the ``colour_pair`` fixture that show another place: (query, reference it copies)
SWAPPED = {2: 8, 5: 11, 9: 3}

#: a one-cell sweep: sad on a 12-frame synthetic pair, seed 0
SYNTH = """
[sweep]
seeds = [0]
warmup = 0

[[method]]
name = "sad"

[[pair]]
dataset = "synthetic"
options = { n = 12 }
"""


def sweep_spec(
    n: int = 30, seeds: str | None = "0-1", epochs: int | None = 2, pair_name: str | None = None
) -> str:
    """A sweep spec: sad, and flynet trained ``epochs`` (none if None), on an ``n``-frame synthetic pair."""
    text = "[sweep]\n" + (f'seeds = "{seeds}"\n' if seeds else "")
    text += 'warmup = 0\n\n[[method]]\nname = "sad"\n\n'
    if epochs is not None:
        text += f'[[method]]\nname = "flynet"\noptions = {{ epochs = {epochs} }}\n\n'
    name = f'name = "{pair_name}"\n' if pair_name else ""
    return text + f'[[pair]]\ndataset = "synthetic"\n{name}options = {{ n = {n} }}\n'


def write_images(folder: Path, images: list[np.ndarray], names: list[str] | None = None) -> list[Path]:
    """Write uint8 arrays as PNG files (``0.png``, ``1.png``, ... unless names are given)."""
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, image in enumerate(images):
        path = folder / (names[i] if names else f"{i}.png")
        assert cv2.imwrite(str(path), image)
        paths.append(path)
    return paths


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    """Run ``vprbench ARGS`` through the real entry point; return (exit code, stdout, stderr).

    ``capsys`` None (a fixture wider than one test): the output is left to pytest, "" returned."""
    from vprbench.cli import main as cli

    old = sys.argv
    sys.argv = ["vprbench", *args]
    try:
        cli.main()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        sys.argv = old
    out, err = capsys.readouterr() if capsys is not None else ("", "")
    return code, out, err


def pair_args(
    reference: Path, query: Path, tolerance: int = 1, ground_truth: Path | None = None
) -> tuple[str, ...]:
    """``--reference REF --query QRY --tolerance N`` (``--ground-truth FILE`` instead of the tolerance
    where one is given): a pair of image folders on the command line."""
    truth = ("--ground-truth", str(ground_truth)) if ground_truth else ("--tolerance", str(tolerance))
    return ("--reference", str(reference), "--query", str(query), *truth)


def method_args(*names: str) -> tuple[str, ...]:
    """``--method A --method B ...`` on the command line."""
    return tuple(arg for name in names for arg in ("--method", name))


def synthetic_args(n: int) -> tuple[str, ...]:
    """``--dataset synthetic --set n=N``: an ``n``-frame synthetic pair on the command line."""
    return ("--dataset", "synthetic", "--set", f"n={n}")


def set_args(**values: object) -> tuple[str, ...]:
    """``--set KEY=VALUE`` for each keyword, in order."""
    return tuple(arg for key, value in values.items() for arg in ("--set", f"{key}={value}"))


def run_compare(
    capsys, out: Path, reference: Path, query: Path, methods: tuple[str, ...], *extra: str
) -> tuple[int, str, str]:
    """``vprbench compare`` of ``methods`` on a pair of image folders into ``out``, no warm-up."""
    args = ("compare", *method_args(*methods), *extra, *pair_args(reference, query))
    return run_cli(capsys, *args, "--warmup", "0", "--output", str(out))


def assert_user_error(code: int, err: str, *needles: str) -> None:
    """A failed command that said one line, ``error: ...`` (warnings aside), naming every needle."""
    assert code != 0
    lines = [line for line in err.strip().splitlines() if not line.startswith("warning:")]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and "Traceback" not in err
    for needle in needles:
        assert needle in lines[0]


def one_line_error(code: int, err: str, *needles: str) -> None:
    """A failed command whose last line is ``error: ...`` naming every needle (progress may precede it)."""
    lines = [line for line in err.strip().splitlines() if not line.startswith("warning:")]
    assert code != 0 and lines and lines[-1].startswith("error: ") and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[-1], lines[-1]


def write_spec(folder: Path, text: str, name: str = "spec.toml") -> Path:
    """Write a (dedented) sweep spec into ``folder``."""
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def make_sweep(tmp_path: Path, capsys) -> Path:
    """A finished one-cell sweep folder (``SYNTH``); tests take a copy of one through the
    ``sweep_folder`` fixture."""
    out = tmp_path / "a-sweep"
    code, _, err = run_cli(capsys, "sweep", str(write_spec(tmp_path, SYNTH)), "--output", str(out))
    assert code == 0 and (out / "sweep.json").is_file(), err
    return out


def snapshot_bytes(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder`` and its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def pip_install_target(source: Path, site: Path) -> subprocess.CompletedProcess:
    """``pip install --no-deps --no-build-isolation --target SITE SOURCE``, captured, 10 min at most."""
    args = ["install", "-q", "--no-deps", "--no-build-isolation", "--target", str(site), str(source)]
    return subprocess.run([sys.executable, "-m", "pip", *args], capture_output=True, text=True, timeout=600)


def stop_processes(procs: list[subprocess.Popen]) -> None:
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
        stop_processes(procs[1:])
        stop_processes(procs[:1])
        for log in logs:
            log.close()
