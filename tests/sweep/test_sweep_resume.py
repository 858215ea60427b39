"""A sweep killed with SIGKILL midway resumes: finished cells are kept untouched, the rest completes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pandas as pd
import pytest
from helpers import BIN, sweep_spec, write_spec

#: flynet trained 60 epochs (6 seeds) and sad (unseeded: one cell) on a 40-frame synthetic pair
SPEC = sweep_spec(n=40, seeds="0-5", epochs=60)
N_CELLS = 6 + 1


def complete(out: Path) -> list[Path]:
    cells = out / "cells"
    if not cells.is_dir():
        return []
    return [p for p in cells.iterdir() if not p.name.startswith(".") and (p / ".vprbench-result").is_file()]


def files(folders: list[Path]) -> dict[str, tuple[int, int]]:
    return {
        str(f): (f.stat().st_mtime_ns, f.stat().st_ino)
        for folder in folders
        for f in folder.rglob("*")
        if f.is_file()
    }


@pytest.mark.subprocess
@pytest.mark.parametrize("extra", [[], ["--workers", "2"]], ids=["sequential", "workers-2"])
def test_sigkill_midway_then_rerun(tmp_path: Path, extra: list[str]) -> None:
    spec = write_spec(tmp_path, SPEC)
    out = tmp_path / "sweep"
    cmd = [str(BIN / "vprbench"), "sweep", str(spec), "--output", str(out), *extra]
    log = open(tmp_path / "first.log", "w")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while len(complete(out)) < 2:
            assert proc.poll() is None, (tmp_path / "first.log").read_text()
            assert time.monotonic() < deadline, "no cell finished in time"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)  # the sweep process only: its Dask workers must notice
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        log.close()
    assert proc.returncode == -signal.SIGKILL
    kept = complete(out)
    assert 2 <= len(kept) < N_CELLS, "the sweep was not killed midway"
    before = files(kept)

    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr + rerun.stdout
    assert f"{len(kept)} complete, {N_CELLS - len(kept)} to run" in rerun.stderr
    after = files(kept)
    assert after == before  # same files, same mtimes, not rewritten
    assert len(complete(out)) == N_CELLS
    leftovers = [
        p.name
        for p in list((out / "cells").iterdir()) + list(out.iterdir())
        if p.name.startswith(".") and p.name != ".lock"
    ]
    assert leftovers == []
    results = pd.read_parquet(out / "results.parquet")
    per_cell = results.groupby(["key", "metric"]).size()
    assert per_cell.max() == 1 and results["key"].nunique() == N_CELLS
    markers = [json.loads((p / ".vprbench-result").read_text()) for p in complete(out)]
    assert all(m["cell"]["status"] == "ok" for m in markers)
    # no Dask worker of the killed sweep is left running (they shared its process group)
    deadline = time.monotonic() + 30
    while True:
        ps = subprocess.run(["ps", "-eo", "pid=,pgid=,args="], capture_output=True, text=True).stdout
        left = [line for line in ps.splitlines() if line.split()[1] == str(proc.pid)]
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    try:
        assert left == [], left
    finally:
        for line in left:
            try:
                os.kill(int(line.split()[0]), signal.SIGKILL)
            except ProcessLookupError:
                pass
