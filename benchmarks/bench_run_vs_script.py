"""Benchmark: ``vprbench run --method seqslam`` as a process against a plain NumPy SeqSLAM script.

N synthetic frames per traverse (``synthetic`` dataset, 128 x 64 grey) are written once as PNG
folders; then, alternating round by round, each of these runs as a fresh process on the same files:

- ``script``: ``benchmarks/seqslam_numpy.py`` (decode, 64 x 32 Lanczos, patch normalisation, SAD
  difference, contrast enhancement, sequence search; the same parameters as ``seqslam``'s defaults);
- ``vprbench``: ``vprbench run --method seqslam --reference DIR --query DIR --tolerance 2 --warmup 0``
  with the preprocessed-image cache warm (the usual second run), figure included;
- ``vprbench --no-cache``: the same, decoding the images again.

Medians of wall times; the ratio is vprbench / script (target 0.8x). pySeqSLAM (tmadl/pySeqSLAM) is
Python 2 and is not on PyPI, so no pySeqSLAM column. The load average before each run is recorded.

    .venv/bin/python benchmarks/bench_run_vs_script.py --n 1000 --rounds 5

Writes reports/run_vs_script_benchmark.md and reports/run_vs_script_benchmark.json.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NAME = "run_vs_script"
VPRBENCH = Path(sys.executable).parent / "vprbench"
TARGET_RATIO = 0.8


def write_frames(n: int, folder: Path) -> None:
    """The synthetic pair's frames as PNG files, reference/ and query/."""
    import cv2

    from vprbench.core.registry import get_dataset

    pair = get_dataset("synthetic", n=n).pair()
    for role, trav in (("reference", pair.reference), ("query", pair.query)):
        (folder / role).mkdir(parents=True)
        for i in range(len(trav)):
            cv2.imwrite(str(folder / role / f"{i:05d}.png"), trav.loader(i))


def commands(folder: Path) -> dict[str, list[str]]:
    run = [str(VPRBENCH), "run", "--method", "seqslam", "--reference", str(folder / "reference")]
    run += ["--query", str(folder / "query"), "--tolerance", "2", "--warmup", "0", "--force"]
    script = [sys.executable, str(ROOT / "benchmarks" / "seqslam_numpy.py")]
    return {
        "script": script + [str(folder / "reference"), str(folder / "query"), str(folder / "script.npz")],
        "vprbench": run + ["--output", str(folder / "run")],
        "vprbench --no-cache": run + ["--no-cache", "--output", str(folder / "run-nocache")],
    }


def timed(cmd: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"{cmd[1]} failed:\n{proc.stderr[-2000:]}")
    return wall


def agreement(folder: Path) -> float:
    """Share of queries where the script and vprbench report the same reference (or none)."""
    import numpy as np

    script = np.load(folder / "script.npz")["match"]
    with open(folder / "run" / "matches.csv") as fh:
        ours = np.array([int(row["ref_index"]) for row in csv.DictReader(fh)])
    return float((script == ours).mean())


def ours(path: Path) -> bool:
    """A report this benchmark wrote before (it names the benchmark's script), which it may replace."""
    return f"benchmarks/bench_{NAME}.py" in path.read_text(errors="replace")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    command = f"python benchmarks/bench_run_vs_script.py --n {args.n} --rounds {args.rounds}"
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_frames(args.n, folder)
        env = os.environ | {"VPRBENCH_CACHE": str(folder / "cache")}
        cmds = commands(folder)
        for cmd in cmds.values():  # untimed: fills the image cache and the OS file cache
            timed(cmd, env)
        samples: dict[str, list[float]] = {name: [] for name in cmds}
        loads = []
        for _ in range(args.rounds):
            for name, cmd in cmds.items():
                loads.append(round(os.getloadavg()[0], 2))
                samples[name].append(round(timed(cmd, env), 3))
        agree = agreement(folder)
    med = {name: statistics.median(v) for name, v in samples.items()}
    from vprbench.core.output import write_text_atomic
    from vprbench.results.schema import SCHEMA_VERSION

    data = {
        "schema_version": SCHEMA_VERSION,
        "report": "run_vs_script_benchmark",
        "command": command,
        "machine": {"cores": os.cpu_count()},
        "results": {
            "n": args.n,
            "medians_s": med,
            "samples_s": samples,
            "ratio": {name: round(med[name] / med["script"], 3) for name in cmds if name != "script"},
            "match_agreement": agree,
            "load_1min_before_runs": loads,
        },
        "notes": ["measured on a shared machine: wall times inflated, the ratio is the comparable figure"],
    }
    print(json.dumps(data), flush=True)  # before any file, so a failed write loses nothing

    reports = ROOT / "reports"
    write_text_atomic(
        reports / "run_vs_script_benchmark.json",
        json.dumps(data, indent=2) + "\n",
        force=True,
        recognise=ours,
    )
    lines = [
        f"# `vprbench run --method seqslam` against a NumPy SeqSLAM script, N = {args.n}",
        "",
        f"`{command}`: each a fresh process on the same PNG folders, alternating, medians of "
        f"{args.rounds}; 1-minute load {min(loads)}-{max(loads)} on {os.cpu_count()} cores (a shared "
        "machine: wall times inflated, the ratio is the comparable figure).",
        "",
        "| process | median wall s | samples s | / script | target |",
        "|---|---:|---|---:|---|",
    ]
    for name in cmds:
        ratio = med[name] / med["script"]
        verdict = (
            ""
            if name == "script"
            else f"{TARGET_RATIO}x "
            + ("met" if ratio <= TARGET_RATIO else f"missed by {ratio / TARGET_RATIO:.2f}x")
        )
        lines.append(f"| {name} | {med[name]:.3f} | {samples[name]} | {ratio:.2f} | {verdict} |")
    lines += [
        "",
        f"The script and vprbench report the same reference for {agree:.1%} of the queries (the script "
        "resizes with OpenCV's Lanczos, vprbench with MATLAB's lanczos3, OpenSeqSLAM's front end).",
        "pySeqSLAM (tmadl/pySeqSLAM) is Python 2 and is not on PyPI: no pySeqSLAM column.",
    ]
    write_text_atomic(
        reports / "run_vs_script_benchmark.md", "\n".join(lines) + "\n", force=True, recognise=ours
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
