"""Sweep benchmark: a 60-cell sweep on nordland-100, sequentially and with ``--workers 2``.

Usage: python benchmarks/bench_sweep.py [--out reports] [--workers 2] [--seeds 0-9] [--rounds 3]

The sweep is flynet+cann and flynet+rnn (paper defaults) x the three nordland-100 pairs x seeds 0-9:
60 cells. It runs through the CLI as a user would, each time into a fresh sweep folder, after a
warm-up that fills the image cache all runs share: sequentially (one process, threads unlimited),
sequentially with one thread (OMP/MKL/OPENBLAS_NUM_THREADS=1), and on a local Dask cluster
(``--workers 2``: worker processes with one thread each, cluster start-up included in the wall
time), ``--rounds`` times each (interleaved; medians reported). It checks that all give the same
metrics, and writes ``reports/sweep_benchmark.md`` and ``.json`` with the wall-time ratio (target
<= 0.6 on 2 cores), the median per-cell times (those of the parallel run marked: cells competed for
cores), and the machine's load averages before and after each run (other work skews the ratios).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PAIRS = [("summer", "fall"), ("summer", "winter"), ("fall", "winter")]
METHODS = ["flynet+cann", "flynet+rnn"]


def spec_text(seeds: str, methods: list[str], warmup_only: bool = False) -> str:
    lines = [
        "[sweep]",
        f'name = "{"warm-up" if warmup_only else "bench"}"',
        f'seeds = "{"0" if warmup_only else seeds}"',
        "repeats = 1",
        "warmup = 0",
        "",
    ]
    for m in ["flynet"] if warmup_only else methods:
        options = ["options = { epochs = 1 }"] if warmup_only else []
        lines += ["[[method]]", f'name = "{m}"', *options, ""]
    for ref, qry in PAIRS:
        lines += [
            "[[pair]]",
            f'name = "{ref} → {qry}"',
            'dataset = "nordland-100"',
            f'reference = "{ref}"',
            f'query = "{qry}"',
            "",
        ]
    return "\n".join(lines)


def load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def timed_sweep(exe: str, spec: Path, out: Path, extra: list[str], env: dict) -> dict:
    before = load()
    start = time.perf_counter()
    proc = subprocess.run(
        [exe, "sweep", str(spec), "--output", str(out), *extra], env=env, capture_output=True, text=True
    )
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        sys.exit(f"sweep failed:\n{proc.stderr}\n{proc.stdout}")
    import pandas as pd

    results = pd.read_parquet(out / "results.parquet")
    per_cell = results[results.metric.isin(["extract_s", "match_s"])].groupby("key")["value"].sum()
    return {
        "wall_s": wall,
        "cells": int(results["key"].nunique()),
        "load_before": before,
        "load_after": load(),
        "median_cell_s": float(per_cell.median()),
        "results": results,
        "command": "vprbench sweep SPEC --output DIR " + " ".join(extra),
    }


def _spin(n: int) -> float:
    start = time.perf_counter()
    total = 0
    for i in range(n):
        total += i * i
    return time.perf_counter() - start


def free_cores_probe(workers: int, n: int = 4_000_000) -> float:
    """How much slower a pure-Python loop runs ``workers`` at once than alone (1.0: the machine has
    ``workers`` free cores; 2.0 on two cores: one of them is taken by other work)."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers) as pool:
        alone = min(pool.submit(_spin, n).result() for _ in range(2))
        together = max(f.result() for f in [pool.submit(_spin, n) for _ in range(workers)])
    return together / alone


def cluster_overhead(workers: int) -> float:
    """Seconds to start a local Dask cluster of ``workers`` processes, wait for them, and stop it."""
    from vprbench.sweep.dask_exec import dask_client, worker_layout

    start = time.perf_counter()
    with dask_client(workers=workers) as client:
        worker_layout(client)
    return time.perf_counter() - start


def median_run(runs: list[dict]) -> dict:
    """The run with the median wall time (the lower middle one for an even count), with every
    round's wall time beside it."""
    ordered = sorted(runs, key=lambda r: r["wall_s"])
    mid = ordered[(len(ordered) - 1) // 2]
    return {**mid, "all_wall_s": [round(r["wall_s"], 1) for r in runs]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="reports")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--rounds", type=int, default=3, help="repetitions of the three runs (medians)")
    args = parser.parse_args()
    exe = str(Path(sys.executable).with_name("vprbench"))
    from vprbench.results.evaluate import METRIC_KEYS
    from vprbench.results.provenance import provenance
    from vprbench.results.schema import report_document

    with tempfile.TemporaryDirectory(prefix="vprbench-bench-sweep-") as tmp:
        tmp = Path(tmp)
        env = {**os.environ, "VPRBENCH_CACHE": str(tmp / "cache")}
        (tmp / "warm.toml").write_text(spec_text(args.seeds, METHODS, warmup_only=True))
        (tmp / "bench.toml").write_text(spec_text(args.seeds, METHODS))
        subprocess.run(
            [exe, "sweep", str(tmp / "warm.toml"), "--output", str(tmp / "warm")],
            env=env,
            check=True,
            capture_output=True,
        )
        uptime_before = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
        probe = free_cores_probe(args.workers)
        print(f"{args.workers} loops at once run {probe:.2f}x slower than one alone", flush=True)
        print(f"machine: {uptime_before}", flush=True)
        one = {**env, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
        kinds = [
            ("sequential", [], env),
            ("sequential, one thread", [], one),
            (f"--workers {args.workers}", ["--workers", str(args.workers)], env),
        ]
        rounds: dict[str, list[dict]] = {name: [] for name, _, _ in kinds}
        for r in range(args.rounds):  # the three runs interleaved, so drifting load hits each alike
            for i, (name, extra, run_env) in enumerate(kinds):
                got = timed_sweep(exe, tmp / "bench.toml", tmp / f"run-{r}-{i}", extra, run_env)
                rounds[name].append(got)
                print(f"round {r + 1}, {name}: {got['cells']} cells in {got['wall_s']:.1f} s", flush=True)
        seq, seq1, par = (median_run(rounds[name]) for name, _, _ in kinds)
        cluster_s = cluster_overhead(args.workers)
        print(f"starting and stopping a {args.workers}-worker local cluster: {cluster_s:.1f} s", flush=True)
        uptime_after = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()

        def quality(frame):
            q = frame[frame.metric.isin(METRIC_KEYS)]
            return q.set_index(["key", "metric"])["value"].sort_index()

        first = quality(rounds["sequential"][0]["results"])
        same = all(quality(run["results"]).equals(first) for runs in rounds.values() for run in runs)
    ratio = par["wall_s"] / seq["wall_s"]
    ratio1 = par["wall_s"] / seq1["wall_s"]
    ratio_cells = (par["wall_s"] - cluster_s) / seq1["wall_s"]
    cores = os.cpu_count()
    every = [run for runs in rounds.values() for run in runs]
    busy = max(r[k][0] for r in every for k in ("load_before", "load_after"))
    loaded = busy > 0.5 * (cores or 1) + 0.5 or probe > 1.3
    verdict = "meets" if ratio <= 0.6 else "misses"
    runs = (
        ("sequential", 1, seq),
        ("sequential, OMP/MKL/OpenBLAS threads = 1", 1, seq1),
        (f"--workers {args.workers}", args.workers, par),
    )
    rows = [
        {
            "run": name,
            "workers": workers,
            "cells": run["cells"],
            "wall_s": round(run["wall_s"], 2),
            "all_wall_s": run["all_wall_s"],
            "median_cell_s": round(run["median_cell_s"], 3),
            "timing_parallel": workers > 1,
            "load_before": run["load_before"],
            "load_after": run["load_after"],
        }
        for name, workers, run in runs
    ]
    load_note = (
        f"The machine was loaded by other work (1-minute load average up to {busy:.1f} on "
        f"{cores} cores; free-core probe {probe:.2f}), so the wall times and their ratios are "
        "skewed; rerun on a quiet machine."
        if loaded
        else f"The machine was quiet (1-minute load average at most {busy:.1f} on {cores} cores)."
    )
    notes = [
        f"wall-time ratio (--workers {args.workers} / sequential): {ratio:.3f}; target <= 0.6: {verdict}",
        f"against a sequential run with one BLAS/OpenMP/torch thread: {ratio1:.3f} (the parallel "
        "gain alone, without the cost of oversubscribed threads)",
        f"metrics identical in every run: {same}",
        f"the parallel wall time includes starting and stopping the local Dask cluster "
        f"({cluster_s:.1f} s measured apart); without it, against one thread: {ratio_cells:.3f}",
        "median_cell_s of the parallel run is marked timing_parallel: its cells competed for cores",
        load_note,
        f"{args.workers} pure-Python loops at once ran {probe:.2f}x slower than one alone "
        "(1.0: as many free cores as workers)",
        f"uptime before: {uptime_before}",
        f"uptime after: {uptime_after}",
    ]
    command = "python benchmarks/bench_sweep.py " + (
        f"--workers {args.workers} --seeds {args.seeds} --rounds {args.rounds}"
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    p = provenance()
    machine = {
        k: p.get(k)
        for k in ("cpu", "cpu_count", "platform", "python", "torch", "numpy", "vprbench", "git_commit")
    }
    doc = report_document(
        "sweep_benchmark",
        command,
        {
            "ratio": round(ratio, 4),
            "target": 0.6,
            "ratio_vs_one_thread": round(ratio1, 4),
            "cluster_start_stop_s": round(cluster_s, 2),
            "free_cores_probe": round(probe, 3),
            "ratio_vs_one_thread_without_cluster_start": round(ratio_cells, 4),
            "identical_metrics": same,
            "runs": rows,
        },
        machine=machine,
        notes=notes,
    )
    (out / "sweep_benchmark.json").write_text(json.dumps(doc, indent=2) + "\n")
    md = [
        "# Sweep benchmark: sequential vs a local Dask cluster",
        "",
        f"A {seq['cells']}-cell sweep ({' and '.join(METHODS)} at paper defaults x nordland-100 "
        f"{', '.join(f'{r} → {q}' for r, q in PAIRS)} x seeds {args.seeds}), run through the CLI into "
        "fresh sweep folders after a warm-up that filled the image cache. Produced by:",
        "",
        "```sh",
        command,
        "```",
        "",
        f"| run | workers | cells | wall s (median of {args.rounds}) | every round | median s per cell "
        "| load avg before | load avg after |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        mark = " ‡" if r["timing_parallel"] else ""
        md.append(
            f"| {r['run']} | {r['workers']} | {r['cells']} | {r['wall_s']:.1f} | "
            f"{', '.join(map(str, r['all_wall_s']))} | "
            f"{r['median_cell_s']:.3f}{mark} | {' / '.join(map(str, r['load_before']))} | "
            f"{' / '.join(map(str, r['load_after']))} |"
        )
    md += [
        "",
        f"**Wall-time ratio: {ratio:.3f}** (`--workers {args.workers}` / sequential; target <= 0.6 "
        f"on 2 cores: {verdict}). Against the sequential run limited to one thread: {ratio1:.3f}, the "
        "gain of running cells side by side alone. "
        + (
            f"Here the sequential run gained from torch's threads ({seq1['wall_s'] / seq['wall_s']:.2f}x "
            f"faster than with one), so even {args.workers} perfectly parallel one-thread workers would "
            f"reach only {seq1['wall_s'] / args.workers / seq['wall_s']:.3f} against it."
            if seq["wall_s"] < seq1["wall_s"]
            else "The rest of the first ratio is what unlimited torch/OpenMP threads cost a sequential "
            "run when the cores are contended."
        )
        + f" Metrics identical in every run: {'yes' if same else 'NO'}.",
        "",
        f"Starting and stopping the {args.workers}-worker local cluster takes {cluster_s:.1f} s (measured "
        f"apart) and is inside the parallel wall time; without it the ratio against one thread is "
        f"{ratio_cells:.3f}. The median cell computes for {seq1['median_cell_s']:.2f} s at one thread; "
        "each worker also pays its own start-up (imports, plugins, the pair) on its first cell.",
        "",
        "‡ timed while the cells ran two at once: each cell's own extract + match time competes for "
        "cores and is not comparable with the sequential column.",
        "",
        load_note,
        "",
        f"Free-core probe: {args.workers} pure-Python loops at once ran {probe:.2f}x slower than one "
        f"alone (1.0 means {args.workers} free cores; 2.0 on 2 cores means other work held one).",
        "",
        f"`uptime` before: `{uptime_before}`; after: `{uptime_after}`.",
        "",
    ]
    (out / "sweep_benchmark.md").write_text("\n".join(md))
    print(f"ratio {ratio:.3f}; wrote {out / 'sweep_benchmark.md'}")


if __name__ == "__main__":
    main()
