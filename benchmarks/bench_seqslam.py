"""Benchmark of the `seqslam` method on synthetic traverses: stage times and peak RSS per N.

Each N runs in a fresh subprocess, so its peak RSS is its own. Stages: decode (render the
synthetic frames, grey, 64x32 Lanczos), preprocess (8x8 patch normalisation), then the match
stage split into difference (exact SAD), enhance (contrast enhancement) and search (sequence
search, ratio test, top 10). Times are medians over repeats of the match stage (decode and
preprocess are timed once, with the cache off).

    .venv/bin/python benchmarks/bench_seqslam.py                 # N = 1000, 5000, 20000
    .venv/bin/python benchmarks/bench_seqslam.py --sizes 1000 --repeats 5

Writes reports/seqslam_benchmark.md and reports/seqslam_benchmark.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TARGET_1000_S = 0.5
TARGET_20000_MB = 2048.0
STAGES = ("difference", "enhance", "search")


def worker(n: int, repeats: int) -> dict:
    """One N in this process: decode, preprocess, ``repeats`` match runs; figures as a dict."""
    import numpy as np

    from vprbench.evaluate import evaluate
    from vprbench.images import load_traverse
    from vprbench.registry import get_dataset, method_class
    from vprbench.timing import StageTimer, peak_rss_mb

    pair = get_dataset("synthetic", n=n).pair()
    method = method_class("seqslam")()
    prep = method.preprocess()
    start = time.perf_counter()
    ref_img = load_traverse(pair.reference, prep, use_cache=False)
    qry_img = load_traverse(pair.query, prep, use_cache=False)
    decode_s = time.perf_counter() - start
    start = time.perf_counter()
    ref = method.extract(ref_img, pair.reference, "reference")
    qry = method.extract(qry_img, pair.query, "query")
    preprocess_s = time.perf_counter() - start
    del ref_img, qry_img
    samples: dict[str, list[float]] = {s: [] for s in STAGES + ("match", "match_cpu")}
    result = None
    for _ in range(repeats):
        method = method_class("seqslam")()
        method.timer = timer = StageTimer()
        cpu = time.process_time()
        with timer("match"):
            result = method.match(ref, qry)
        samples["match_cpu"].append(time.process_time() - cpu)
        for stage in STAGES:
            samples[stage].append(timer.times.get(f"match/{stage}", 0.0))
        samples["match"].append(timer.times["match"])
    metrics, _, _ = evaluate(result, pair.ground_truth)
    med = {k: float(np.median(v)) for k, v in samples.items()}
    return {
        "n": n, "repeats": repeats, "decode_s": decode_s, "preprocess_s": preprocess_s,
        "median_s": med, "all_s": samples, "peak_rss_mb": peak_rss_mb(),
        "kept_scores": result.scores is not None, "recall_at_1": metrics["recall_at_1"],
        "auc_pr": metrics["auc_pr"], "n_unmatched": metrics["n_unmatched"],
        "load_average": list(os.getloadavg()),
    }


def kernels(n: int = 1000, repeats: int = 3) -> dict:
    """Exact SAD kernels on n x n patch-normalised synthetic frames (64x32): median seconds."""
    import numpy as np
    import torch

    from vprbench.images import load_traverse
    from vprbench.algorithms.sad import sad_matrix
    from vprbench.registry import get_dataset, method_class

    pair = get_dataset("synthetic", n=n).pair()
    method = method_class("seqslam")()
    ref = method.extract(load_traverse(pair.reference, method.preprocess(), use_cache=False), None, "reference")
    qry = method.extract(load_traverse(pair.query, method.preprocess(), use_cache=False), None, "query")
    q2, r2 = qry.reshape(n, -1), ref.reshape(n, -1)
    truth = sad_matrix(qry, ref, threads=1)

    def cdist():
        with torch.no_grad():
            qt, rt = torch.from_numpy(q2.astype(np.float32)), torch.from_numpy(r2.astype(np.float32))
            return (torch.cdist(qt, rt, p=1) / q2.shape[1]).numpy()

    def int16_blocks(block: int = 16):
        out = np.empty((n, n), dtype=np.float32)
        r16 = r2.astype(np.int16)
        for a in range(0, n, block):
            diff = np.abs(q2[a:a + block, None, :].astype(np.int16) - r16[None])
            out[a:a + block] = diff.sum(axis=2, dtype=np.int32) / np.float32(q2.shape[1])
        return out

    def bitplane_gemm():
        levels = np.union1d(np.unique(q2), np.unique(r2))
        weights = np.sqrt(np.diff(levels)).astype(np.float32)
        def planes(x):
            return torch.from_numpy(((x[:, None, :] > levels[:-1, None]) * weights[:, None]).reshape(len(x), -1)
                                    .astype(np.float32))
        a, b = planes(q2), planes(r2)
        inner = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2 * (a @ b.T)
        return (inner / q2.shape[1]).numpy()

    candidates = {"sad_matrix (OpenCV L1, all cores)": lambda: sad_matrix(qry, ref),
                  "sad_matrix (OpenCV L1, 1 thread)": lambda: sad_matrix(qry, ref, threads=1),
                  "torch.cdist p=1 float32": cdist, "numpy int16 blocks": int16_blocks,
                  "bit-plane GEMM float32 (torch)": bitplane_gemm}
    rows = {}
    for name, fn in candidates.items():
        out = fn()
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        rows[name] = {"median_s": float(np.median(times)), "exact": bool(np.array_equal(out, truth)),
                      "max_abs_error": float(np.abs(out - truth).max())}
    return {"n": n, "pixels": int(q2.shape[1]), "repeats": repeats, "kernels": rows,
            "load_average": list(os.getloadavg())}


def machine() -> dict:
    import cv2
    import numpy as np

    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem_gb = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gb": round(mem_gb, 1),
            "python": platform.python_version(), "numpy": np.__version__, "opencv": cv2.__version__,
            "platform": platform.platform(), "date": time.strftime("%Y-%m-%d %H:%M:%S")}


def write_report(rows: list[dict], command: str, kern: dict | None) -> None:
    info = machine()
    out = ROOT / "reports"
    out.mkdir(exist_ok=True)
    notes = []
    for r in rows:
        after = r["median_s"]["match"]
        if r["n"] == 1000:
            ok = after < TARGET_1000_S
            notes.append(f"N = 1000 after preprocessing: {after:.3f} s, target < {TARGET_1000_S} s: "
                         + ("met" if ok else f"missed by {after - TARGET_1000_S:.3f} s"))
        if r["n"] == 20000:
            ok = r["peak_rss_mb"] < TARGET_20000_MB
            notes.append(f"N = 20000 peak RSS: {r['peak_rss_mb']:.0f} MiB, target < {TARGET_20000_MB:.0f} MiB: "
                         + ("met" if ok else f"missed by {r['peak_rss_mb'] - TARGET_20000_MB:.0f} MiB"))
    data = {"benchmark": "seqslam", "command": command, "machine": info, "results": rows, "kernels": kern,
            "targets": {"n1000_after_preprocessing_s": TARGET_1000_S, "n20000_peak_rss_mb": TARGET_20000_MB},
            "notes": notes}
    (out / "seqslam_benchmark.json").write_text(json.dumps(data, indent=2) + "\n")
    lines = [
        "# SeqSLAM benchmark (synthetic traverses)", "",
        f"Machine: {info['cpu']}, {info['cores']} cores, {info['memory_gb']} GiB; Python {info['python']}, "
        f"numpy {info['numpy']}, OpenCV {info['opencv']}; {info['date']}.", "",
        f"Command: `{command}`", "",
        "`seqslam` with its defaults (64x32 Lanczos, 8x8 patch normalisation, exact SAD, R = 10, "
        "ds = 10, v = 0.8..1.2 step 0.1, Rwindow = 10) on `synthetic` with `n = N` (reference and query "
        "of N frames each). Each N ran in a fresh process; decode and preprocess were timed once "
        "(no cache), the match stage is the median of the repeats. *After preprocessing* = "
        "difference + enhance + search (the whole match stage). Peak RSS is the process's, "
        "decoding included.", "",
        "The machine was shared with other jobs: *CPU s* is the process's CPU time for the match "
        "stage and *load* the 1-minute load average at the end of the run. The difference, "
        "enhancement and search are split over two threads; CPU s close to the wall time means "
        "the run got about one core's worth, so wall times on an idle machine may be lower.", "",
        "| N | repeats | decode s | preprocess s | difference s | enhance s | search s | "
        "after preprocessing s | CPU s | load | peak RSS MiB | S kept | recall@1 |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        m = r["median_s"]
        lines.append(f"| {r['n']} | {r['repeats']} | {r['decode_s']:.2f} | {r['preprocess_s']:.2f} | "
                     f"{m['difference']:.3f} | {m['enhance']:.3f} | {m['search']:.3f} | {m['match']:.3f} | "
                     f"{m['match_cpu']:.2f} | {r['load_average'][0]:.1f} | "
                     f"{r['peak_rss_mb']:.0f} | {'yes' if r['kept_scores'] else 'no'} | "
                     f"{r['recall_at_1']:.3f} |")
    lines += ["", "Targets (2-core machine): " + "; ".join(notes) + ".", ""]
    if kern:
        lines += [f"## Exact SAD kernels, {kern['n']} x {kern['n']} frames of {kern['pixels']} pixels", "",
                  f"Patch-normalised synthetic frames (uint8); median of {kern['repeats']} runs; "
                  f"'exact' = bit-identical to `sad_matrix` with one thread (load {kern['load_average'][0]:.1f}).",
                  "", "| kernel | seconds | exact | max abs error |", "|---|---|---|---|"]
        for name, k in kern["kernels"].items():
            lines.append(f"| {name} | {k['median_s']:.3f} | {'yes' if k['exact'] else 'no'} | "
                         f"{k['max_abs_error']:.2g} |")
        lines.append("")
    (out / "seqslam_benchmark.md").write_text("\n".join(lines))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 5000, 20000])
    parser.add_argument("--repeats", type=int, nargs="+", default=None,
                        help="repeats per size (one value for all, or one per size); default 5, 3, 3")
    parser.add_argument("--no-kernels", action="store_true", help="skip the SAD kernel comparison")
    parser.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--kernel-worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.kernel_worker:
        print(json.dumps(kernels()))
        return
    if args.worker:
        print(json.dumps(worker(args.worker, args.repeats[0] if args.repeats else 3)))
        return
    reps = args.repeats or [{1000: 5, 5000: 3}.get(n, 3) for n in args.sizes]
    if len(reps) == 1:
        reps = reps * len(args.sizes)
    rows = []
    for n, rep in zip(args.sizes, reps):
        proc = subprocess.run([sys.executable, __file__, "--worker", str(n), "--repeats", str(rep)],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            sys.exit(f"benchmark for N={n} failed:\n{proc.stderr}")
        row = json.loads(proc.stdout.strip().splitlines()[-1])
        print(f"N={n}: match {row['median_s']['match']:.3f} s, peak RSS {row['peak_rss_mb']:.0f} MiB",
              flush=True)
        rows.append(row)
    kern = None
    if not args.no_kernels:
        proc = subprocess.run([sys.executable, __file__, "--kernel-worker"], capture_output=True,
                              text=True, check=False)
        if proc.returncode != 0:
            sys.exit(f"kernel comparison failed:\n{proc.stderr}")
        kern = json.loads(proc.stdout.strip().splitlines()[-1])
    command = "python benchmarks/bench_seqslam.py " + " ".join(sys.argv[1:])
    write_report(rows, command.strip(), kern)


if __name__ == "__main__":
    main()
