"""Benchmark of the `seqslam` method on synthetic traverses: stage times and peak RSS per N.

Each N runs in a fresh subprocess, so its peak RSS is its own. Stages: decode (render the
synthetic frames, grey, 64x32 MATLAB lanczos3), preprocess (8x8 patch normalisation), then the
match stage split into difference (exact SAD on bytes), enhance (contrast enhancement) and search
(sequence search, ratio test, top 10). Times are medians over repeats of the match stage (decode
and preprocess are timed once, with the cache off). The 1-minute load average is recorded before
and after each N: the machine is shared, and a load above its 2 cores inflates the times.

    .venv/bin/python benchmarks/bench_seqslam.py                 # N = 1000, 5000, 20000, 35768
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
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: targets on the 2-core machine (issue 11; issue 19 for N = 20000 and 35768): seconds after
#: preprocessing at N = 1000, seconds for the difference matrix at N = 20000, seconds and peak MiB
#: for the match stage at N = 35768
TARGET_1000_S = 0.05
TARGET_20000_DIFF_S = 7.0
TARGET_35768_S = 45.0
TARGET_MB = 2048.0
STAGES = ("difference", "enhance", "search")
DEFAULT_REPEATS = {1000: 7, 5000: 3, 20000: 3, 35768: 1}


def worker(n: int, repeats: int) -> dict:
    """One N in this process: decode, preprocess, ``repeats`` match runs; figures as a dict."""
    import numpy as np

    import vprbench
    from vprbench.algorithms.sad import sad_kernel
    from vprbench.core.registry import get_dataset, method_class
    from vprbench.core.timing import StageTimer, peak_rss_mb
    from vprbench.data.images import load_traverse
    from vprbench.results.evaluate import evaluate

    load_before = list(os.getloadavg())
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
        "n": n,
        "repeats": repeats,
        "decode_s": decode_s,
        "preprocess_s": preprocess_s,
        "median_s": med,
        "all_s": samples,
        "peak_rss_mb": peak_rss_mb(),
        "kept_scores": result.scores is not None,
        "recall_at_1": metrics["recall_at_1"],
        "auc_pr": metrics["auc_pr"],
        "n_unmatched": metrics["n_unmatched"],
        "load_before": load_before,
        "load_average": list(os.getloadavg()),
        "sad_kernel": sad_kernel(),
        "code": str(Path(vprbench.__file__).resolve().parent.parent),
    }


def kernels(n: int = 1000, repeats: int = 5) -> dict:
    """Exact SAD kernels on n x n patch-normalised synthetic frames (64x32): median seconds."""
    import cv2
    import numpy as np
    import torch

    from vprbench.algorithms.sad import _REF_BLOCK, sad_kernel, sad_matrix
    from vprbench.core.registry import get_dataset, method_class
    from vprbench.data.images import load_traverse

    pair = get_dataset("synthetic", n=n).pair()
    method = method_class("seqslam")()
    prep = method.preprocess()
    ref = method.extract(load_traverse(pair.reference, prep, use_cache=False), None, "reference")
    qry = method.extract(load_traverse(pair.query, prep, use_cache=False), None, "query")
    q2, r2 = qry.reshape(n, -1), ref.reshape(n, -1)
    truth = sad_matrix(qry, ref, threads=1)
    pixels = np.float32(q2.shape[1])

    def per_reference(block: int = 512, threads: int = 2):  # the kernel before issue 11
        out = np.empty((n, n), dtype=np.float32)
        for a in range(0, n, block):
            rows = q2[a : a + block]
            sums = np.empty((len(rows), n), dtype=np.int32)

            def work(j0, j1, rows=rows, sums=sums):
                for j in range(j0, j1):
                    dist, _ = cv2.batchDistance(rows, r2[j : j + 1], cv2.CV_32S, normType=cv2.NORM_L1, K=1)
                    sums[:, j] = dist[:, 0]

            edges = np.linspace(0, n, threads + 1).astype(int)
            with ThreadPoolExecutor(threads) as pool:
                list(pool.map(work, edges[:-1], edges[1:]))
            out[a : a + block] = sums / pixels
        return out

    def absdiff_reduce(block: int = 64):
        out = np.empty((n, n), dtype=np.float32)
        diff = np.empty((block, q2.shape[1]), dtype=np.uint8)
        for j in range(n):
            tiled = np.broadcast_to(r2[j], (block, q2.shape[1]))
            for a in range(0, n, block):
                rows = q2[a : a + block]
                d = cv2.absdiff(rows, np.ascontiguousarray(tiled[: len(rows)]), dst=diff[: len(rows)])
                out[a : a + block, j] = cv2.reduce(d, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[:, 0] / pixels
        return out

    def cdist():
        with torch.no_grad():
            qt, rt = torch.from_numpy(q2.astype(np.float32)), torch.from_numpy(r2.astype(np.float32))
            return (torch.cdist(qt, rt, p=1) / q2.shape[1]).numpy()

    def int16_blocks(block: int = 16):
        out = np.empty((n, n), dtype=np.float32)
        r16 = r2.astype(np.int16)
        for a in range(0, n, block):
            diff = np.abs(q2[a : a + block, None, :].astype(np.int16) - r16[None])
            out[a : a + block] = diff.sum(axis=2, dtype=np.int32) / pixels
        return out

    def bitplane_gemm():
        levels = np.union1d(np.unique(q2), np.unique(r2))
        weights = np.sqrt(np.diff(levels)).astype(np.float32)

        def planes(x):
            bits = (x[:, None, :] > levels[:-1, None]) * weights[:, None]
            return torch.from_numpy(bits.reshape(len(x), -1).astype(np.float32))

        a, b = planes(q2), planes(r2)
        inner = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2 * (a @ b.T)
        return (inner / q2.shape[1]).numpy()

    candidates = {
        f"sad_matrix: compiled kernel {sad_kernel()} (now)": lambda: sad_matrix(qry, ref),
        f"OpenCV batchDistance L1, {_REF_BLOCK} references per call (issue 11)": lambda: _opencv(qry, ref),
        "OpenCV batchDistance L1, 1 reference per call, 2 Python threads (before)": per_reference,
        "OpenCV absdiff + reduce": absdiff_reduce,
        "torch.cdist p=1 float32": cdist,
        "numpy int16 blocks": int16_blocks,
        "bit-plane GEMM float32 (torch)": bitplane_gemm,
    }
    rows = {}
    load_before = list(os.getloadavg())
    for name, fn in candidates.items():
        out = fn()
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        rows[name] = {
            "median_s": float(np.median(times)),
            "exact": bool(np.array_equal(out, truth)),
            "max_abs_error": float(np.abs(out - truth).max()),
            "ns_per_pair": float(np.median(times)) / (n * n) * 1e9,
        }
    return {
        "n": n,
        "pixels": int(q2.shape[1]),
        "repeats": repeats,
        "kernels": rows,
        "load_before": load_before,
        "load_average": list(os.getloadavg()),
    }


def _opencv(query, reference):
    """``sad_matrix`` on OpenCV's kernel (the path without the compiled extension)."""
    from vprbench.algorithms.sad import sad_matrix

    os.environ["VPRBENCH_SAD_KERNEL"] = "opencv"
    try:
        return sad_matrix(query, reference)
    finally:
        del os.environ["VPRBENCH_SAD_KERNEL"]


def before_table(before: dict) -> list[str]:
    """The rows of ``before`` (another tree's or an earlier run's) as a markdown table."""
    label = before.get("label", "the previous run")
    lines = [
        f"Before: the code of {label}, on the same machine, for comparison:",
        "",
        "| N | difference s | enhance s | search s | after preprocessing s | CPU s | load | peak RSS MiB "
        "| recall@1 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in before["results"]:
        m = r["median_s"]
        load = f"{r.get('load_before', r['load_average'])[0]:.1f} / {r['load_average'][0]:.1f}"
        lines.append(
            f"| {r['n']} | {m['difference']:.3f} | {m['enhance']:.3f} | {m['search']:.3f} | "
            f"{m['match']:.3f} | {m['match_cpu']:.2f} | {load} | "
            f"{r['peak_rss_mb']:.0f} | {r.get('recall_at_1', float('nan')):.3f} |"
        )
    return lines + [""]


def run_worker(n: int, repeats: int, tree: str | None) -> dict:
    """One N in a fresh process, on this tree or (``tree``) on the code checked out there."""
    env = dict(os.environ)
    if tree:
        env["PYTHONPATH"] = str(Path(tree).resolve())
    proc = subprocess.run(
        [sys.executable, __file__, "--worker", str(n), "--repeats", str(repeats)],
        capture_output=True,
        text=True,
        check=False,
        env=env,
    )
    if proc.returncode != 0:
        sys.exit(f"benchmark for N={n} failed:\n{proc.stderr}")
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    if tree and Path(row["code"]) != Path(tree).resolve():
        sys.exit(f"--before-tree {tree}: the worker imported vprbench from {row['code']} instead")
    return row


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
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "memory_gb": round(mem_gb, 1),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "opencv": cv2.__version__,
        "platform": platform.platform(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def machine_line(info: dict, opencv: bool = False) -> str:
    """The ``Machine: ...`` sentence of a benchmark report, from :func:`machine`."""
    versions = f"numpy {info['numpy']}" + (f", OpenCV {info['opencv']}" if opencv else "")
    return (
        f"Machine: {info['cpu']}, {info['cores']} cores, {info['memory_gb']} GiB; Python {info['python']}, "
        f"{versions}; {info['date']}."
    )


def target_notes(rows: list[dict]) -> list[str]:
    """One line per target of issue 11: the figure, the target, met or by how much it missed."""

    def verdict(value: float, target: float, unit: str) -> str:
        return "met" if value <= target else f"missed by {value - target:.3g} {unit}"

    notes = []
    for r in rows:
        m = r["median_s"]
        if r["n"] == 1000:
            notes.append(
                f"N = 1000 after preprocessing: {m['match']:.3f} s, target <= {TARGET_1000_S} s: "
                + verdict(m["match"], TARGET_1000_S, "s")
            )
        if r["n"] == 20000:
            notes.append(
                f"N = 20000 difference matrix: {m['difference']:.2f} s, "
                f"target <= {TARGET_20000_DIFF_S} s: " + verdict(m["difference"], TARGET_20000_DIFF_S, "s")
            )
        if r["n"] == 35768:
            notes.append(
                f"N = 35768 after preprocessing: {m['match']:.1f} s, "
                f"target <= {TARGET_35768_S:.0f} s: " + verdict(m["match"], TARGET_35768_S, "s")
            )
        if r["n"] >= 20000:
            notes.append(
                f"N = {r['n']} peak RSS: {r['peak_rss_mb']:.0f} MiB, target <= {TARGET_MB:.0f} MiB: "
                + verdict(r["peak_rss_mb"], TARGET_MB, "MiB")
            )
    return notes


def write_report(
    rows: list[dict], command: str, kern: dict | None, before: dict | None = None, note: str = ""
) -> None:
    info = machine()
    out = ROOT / "reports"
    out.mkdir(exist_ok=True)
    notes = target_notes(rows)
    from vprbench.results.schema import report_document

    results = {
        "rows": rows,
        "kernels": kern,
        "before": before,
        "targets": {
            "n1000_after_preprocessing_s": TARGET_1000_S,
            "n20000_difference_s": TARGET_20000_DIFF_S,
            "n35768_after_preprocessing_s": TARGET_35768_S,
            "peak_rss_mb": TARGET_MB,
        },
    }
    data = report_document(
        "seqslam_benchmark", command, results, machine=info, notes=([note] if note else []) + list(notes)
    )
    (out / "seqslam_benchmark.json").write_text(json.dumps(data, indent=2) + "\n")
    lines = [
        "# SeqSLAM benchmark (synthetic traverses)",
        "",
        machine_line(info, opencv=True),
        "",
        f"Command: `{command}`",
        "",
        "`seqslam` with its defaults (OpenSeqSLAM's: 64x32 MATLAB lanczos3, 8x8 patch normalisation, "
        "exact SAD on bytes (the compiled kernel named in the JSON's `sad_kernel`), R = 10, ds = 10, "
        "v = 0.8..1.2, Rwindow = 10) on `synthetic` with `n = N` "
        "(reference and query of N frames each). Each N ran in a fresh process; decode and "
        "preprocess were timed once (no cache), the match stage is the median of the repeats. "
        "*After preprocessing* = difference + enhance + search (the whole match stage). Peak RSS "
        "is the process's, decoding included.",
        "",
        "*CPU s* is the process's CPU time for the match stage, *load* the 1-minute load average "
        "before and after the N (the machine is shared: a load above 2 means other work competed "
        "for its 2 cores and the wall times are inflated; two runs compare by wall time only at "
        "similar load, by CPU s better, since a program with more threads takes a larger share of a "
        "busy machine).",
        "",
        "| N | repeats | decode s | preprocess s | difference s | enhance s | search s | "
        "after preprocessing s | CPU s | load | peak RSS MiB | S kept | recall@1 |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        m = r["median_s"]
        load = f"{r.get('load_before', r['load_average'])[0]:.1f} / {r['load_average'][0]:.1f}"
        lines.append(
            f"| {r['n']} | {r['repeats']} | {r['decode_s']:.2f} | {r['preprocess_s']:.2f} | "
            f"{m['difference']:.3f} | {m['enhance']:.3f} | {m['search']:.3f} | {m['match']:.3f} | "
            f"{m['match_cpu']:.2f} | {load} | "
            f"{r['peak_rss_mb']:.0f} | {'yes' if r['kept_scores'] else 'no'} | "
            f"{r['recall_at_1']:.3f} |"
        )
    lines += ["", "Targets (2-core machine): " + "; ".join(notes) + ".", ""]
    if note:
        lines += [note, ""]
    for earlier in (before, (before or {}).get("earlier")):
        if earlier:
            lines += before_table(earlier)
    if kern:
        lines += [
            f"## Exact SAD kernels, {kern['n']} x {kern['n']} frames of {kern['pixels']} pixels",
            "",
            f"Patch-normalised synthetic frames (uint8); median of {kern['repeats']} runs; "
            f"'exact' = bit-identical to `sad_matrix` with one thread (load "
            f"{kern.get('load_before', kern['load_average'])[0]:.1f} / {kern['load_average'][0]:.1f}).",
            "",
            "| kernel | seconds | ns per pair | exact | max abs error |",
            "|---|---|---|---|---|",
        ]
        for name, k in kern["kernels"].items():
            lines.append(
                f"| {name} | {k['median_s']:.3f} | {k.get('ns_per_pair', float('nan')):.0f} | "
                f"{'yes' if k['exact'] else 'no'} | {k['max_abs_error']:.2g} |"
            )
        lines.append("")
    (out / "seqslam_benchmark.md").write_text("\n".join(lines))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 5000, 20000, 35768])
    parser.add_argument(
        "--repeats",
        type=int,
        nargs="+",
        default=None,
        help="repeats per size (one value for all, or one per size); default 7, 3, 3, 1",
    )
    parser.add_argument("--no-kernels", action="store_true", help="skip the SAD kernel comparison")
    parser.add_argument("--before", help="a previous run's seqslam_benchmark.json to show beside this one")
    parser.add_argument("--before-label", default="the previous run", help="what --before ran")
    parser.add_argument("--note", default="", help="a paragraph to add under the targets")
    parser.add_argument(
        "--before-tree",
        help="a checkout of the code before (extensions built in place: python setup.py build_ext "
        "--inplace) whose worker runs just before this tree's at each N, so both see the same load",
    )
    parser.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--kernel-worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.kernel_worker:
        print(json.dumps(kernels()))
        return
    if args.worker:
        print(json.dumps(worker(args.worker, args.repeats[0] if args.repeats else 3)))
        return
    reps = args.repeats or [DEFAULT_REPEATS.get(n, 3) for n in args.sizes]
    if len(reps) == 1:
        reps = reps * len(args.sizes)
    rows, same_run = [], []
    for n, rep in zip(args.sizes, reps):
        for tree in ([args.before_tree] if args.before_tree else []) + [None]:
            row = run_worker(n, rep, tree)
            med = row["median_s"]
            print(
                f"N={n}{' (before)' if tree else ''}: difference {med['difference']:.3f} s, "
                f"match {med['match']:.3f} s, CPU {med['match_cpu']:.2f} s, "
                f"peak RSS {row['peak_rss_mb']:.0f} MiB, load {row['load_average'][0]:.1f}",
                flush=True,
            )
            (same_run if tree else rows).append(row)
    kern = None
    if not args.no_kernels:
        proc = subprocess.run(
            [sys.executable, __file__, "--kernel-worker"], capture_output=True, text=True, check=False
        )
        if proc.returncode != 0:
            sys.exit(f"kernel comparison failed:\n{proc.stderr}")
        kern = json.loads(proc.stdout.strip().splitlines()[-1])
    before = None
    if args.before:
        before = json.loads(Path(args.before).read_text())
        rows_before = before["results"]["rows"] if "schema_version" in before else before["results"]
        before = {"label": args.before_label, "results": rows_before}
    if same_run:
        label = f"{args.before_label}, run just before this tree's at each N (same load)"
        before = {"label": label, "results": same_run, "earlier": before}
    command = "python benchmarks/bench_seqslam.py " + " ".join(sys.argv[1:])
    write_report(rows, command.strip(), kern, before, args.note)


if __name__ == "__main__":
    main()
