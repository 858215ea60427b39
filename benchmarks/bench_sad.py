"""Benchmark of the exact SAD difference matrix: the compiled kernel beside OpenCV's, same process.

For each N, ``sad_matrix`` computes the (N, N) float32 mean absolute difference of N x N uint8
frames of 2 048 bytes (64 x 32, what patch normalisation gives; random bytes: the kernels' time
does not depend on the values), once per kernel named in ``VPRBENCH_SAD_KERNEL``: ``avx512bw``
(the default where the CPU has it), ``avx2`` and ``opencv`` (the yardstick, the path before the
compiled kernel). Kernels alternate within each round so that load changes hit all of them; the
table gives medians over rounds, the load average before and after, and whether each result is
bit-identical to OpenCV's.

    .venv/bin/python benchmarks/bench_sad.py                         # N = 5000 (5 rounds), 20000 (1)
    .venv/bin/python benchmarks/bench_sad.py --sizes 5000 --rounds 7

Writes reports/sad_benchmark.md and reports/sad_benchmark.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

#: issue 19's targets on the 2-core machine: seconds for the exact SAD difference matrix
TARGETS_S = {5000: 0.5, 20000: 7.0}
DEFAULT_ROUNDS = {5000: 5, 20000: 1}
PIXELS = 2048


def time_kernels(n: int, rounds: int, kernels: list[str], threads: int) -> dict:
    """Median seconds of ``sad_matrix`` per kernel at N = n (``kernels[0]`` is ``opencv``, whose
    result is the truth), and whether each result is bit-identical to OpenCV's."""
    from vprbench.algorithms.sad import sad_matrix

    rng = np.random.default_rng(n)
    query = rng.integers(0, 256, (n, PIXELS), dtype=np.uint8)
    reference = rng.integers(0, 256, (n, PIXELS), dtype=np.uint8)
    times: dict[str, list[float]] = {k: [] for k in kernels}
    cpu: dict[str, list[float]] = {k: [] for k in kernels}
    exact: dict[str, bool] = {"opencv": True}
    truth = None
    load_before = list(os.getloadavg())
    for _ in range(rounds):
        for kernel in kernels:
            os.environ["VPRBENCH_SAD_KERNEL"] = kernel
            start, cpu_start = time.perf_counter(), time.process_time()
            out = sad_matrix(query, reference, threads=threads)
            times[kernel].append(time.perf_counter() - start)
            cpu[kernel].append(time.process_time() - cpu_start)
            if truth is None:
                truth = out
            elif kernel not in exact:
                exact[kernel] = bool(np.array_equal(out, truth))
            del out
    os.environ.pop("VPRBENCH_SAD_KERNEL", None)
    return {
        "n": n,
        "pixels": PIXELS,
        "rounds": rounds,
        "threads": threads,
        "median_s": {k: float(np.median(v)) for k, v in times.items()},
        "all_s": times,
        "median_cpu_s": {k: float(np.median(v)) for k, v in cpu.items()},
        "exact": exact,
        "load_before": load_before,
        "load_after": list(os.getloadavg()),
    }


def notes_for(row: dict, default: str) -> list[str]:
    """The target line of one N: the default kernel against the target and the yardstick."""
    n, med = row["n"], row["median_s"]
    target = TARGETS_S.get(n)
    got = med[default]
    line = (
        f"N = {n}: {default} {got:.2f} s, OpenCV {med['opencv']:.2f} s in the same run "
        f"({med['opencv'] / got:.1f}x)"
    )
    if target is not None:
        line += f"; target <= {target} s: " + (
            "met" if got <= target else f"missed by {got - target:.2f} s ({got / target:.2f}x the target)"
        )
        cores = os.cpu_count() or 1
        load = max(row["load_before"][0], row["load_after"][0])
        cpu_s = row["median_cpu_s"][default]
        if got > target and load - cpu_s / got >= 1:  # the load less this kernel's own threads
            line += (
                f", at a load average of {load:.1f} on {cores} cores: other work held most of the CPU "
                f"(this kernel used {cpu_s:.2f} CPU s over {got:.2f} s of wall time, i.e. "
                f"{cpu_s / got:.2f} of the {cores} cores), so the wall time measures the load; the ratio "
                "to OpenCV in the same run is the comparable figure"
            )
    return [line]


def write_report(rows: list[dict], command: str, default: str, available: list[str]) -> None:
    from bench_seqslam import machine, machine_line

    from vprbench.results.schema import report_document

    info = machine()
    notes = [line for row in rows for line in notes_for(row, default)]
    out = ROOT / "reports"
    out.mkdir(exist_ok=True)
    data = report_document(
        "sad_benchmark",
        command,
        {"rows": rows, "default_kernel": default, "compiled_kernels": available, "targets_s": TARGETS_S},
        machine=info,
        notes=notes,
    )
    (out / "sad_benchmark.json").write_text(json.dumps(data, indent=2) + "\n")
    kernels = list(rows[0]["median_s"])
    peak = max(max(r["load_before"][0], r["load_after"][0]) for r in rows)
    loaded = (
        "The machine was shared with other work while these ran"
        if peak >= info["cores"] + 1  # the benchmark's own threads count in the load
        else "Nothing else ran beside them (the load stayed within the benchmark's own threads)"
    )
    lines = [
        "# Exact SAD difference matrix: compiled kernel against OpenCV",
        "",
        f"{machine_line(info, opencv=True)} Compiled kernels this CPU runs: "
        f"{', '.join(available) or 'none (extension not built)'}; default: {default}.",
        "",
        f"Command: `{command}`",
        "",
        "`sad_matrix` on N x N random uint8 frames of 2 048 bytes (64 x 32), float32 means out; "
        "each kernel chosen through `VPRBENCH_SAD_KERNEL`, kernels alternating within each round, "
        "medians over rounds (wall and process CPU seconds). `opencv` (cv2.batchDistance NORM_L1, "
        "the path before the compiled kernel) is the yardstick, measured in the same process. "
        + loaded
        + ": *load* is the 1-minute load average before / after each N "
        + f"({info['cores']} cores; above {info['cores']} the wall times are inflated).",
        "",
        "| N | rounds | "
        + " | ".join(f"{k} s" for k in kernels)
        + " | "
        + " | ".join(f"{k} CPU s" for k in kernels)
        + " | bit-identical to OpenCV | load |",
        "|---|---|" + "---|" * (2 * len(kernels)) + "---|---|",
    ]
    for r in rows:
        same = ", ".join(k for k, ok in r["exact"].items() if ok and k != "opencv") or "-"
        lines.append(
            f"| {r['n']} | {r['rounds']} | "
            + " | ".join(f"{r['median_s'][k]:.3f}" for k in kernels)
            + " | "
            + " | ".join(f"{r['median_cpu_s'][k]:.2f}" for k in kernels)
            + f" | {same} | {r['load_before'][0]:.1f} / {r['load_after'][0]:.1f} |"
        )
    lines += ["", "Targets (2-core machine): " + "; ".join(notes) + ".", ""]
    (out / "sad_benchmark.md").write_text("\n".join(lines))


def main() -> None:
    from vprbench.algorithms.sad import compiled_kernels, sad_kernel

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[5000, 20000])
    parser.add_argument("--rounds", type=int, nargs="+", default=None, help="rounds per size (default 5, 1)")
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    available = compiled_kernels()
    default = sad_kernel()
    kernels = ["opencv"] + available
    rounds = args.rounds or [DEFAULT_ROUNDS.get(n, 3) for n in args.sizes]
    if len(rounds) == 1:
        rounds = rounds * len(args.sizes)
    rows = []
    for n, r in zip(args.sizes, rounds):
        row = time_kernels(n, r, kernels, args.threads)
        print(f"N={n}: " + ", ".join(f"{k} {s:.3f} s" for k, s in row["median_s"].items()), flush=True)
        rows.append(row)
    command = ("python benchmarks/bench_sad.py " + " ".join(sys.argv[1:])).strip()
    write_report(rows, command, default, available)


if __name__ == "__main__":
    main()
