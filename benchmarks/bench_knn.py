"""Benchmark of exact nearest neighbours at scale: 10^6 references x 10^4 queries of 256-d float32.

Per round, in the same process and alternating: the *bare* float32 matrix product of every query
against every reference (the same blocks the top-K uses, 2 048 x 8 192, each product thrown away:
the yardstick, nothing below it is possible on BLAS), then the whole ``vprbench run --dataset
descriptors --method external-descriptors --no-descriptors --warmup 0`` as a child process (reading
the memory-mapped files, the KD-tree ground truth, the exact top-10, every metric, the result
folder written), its wall time and its peak RSS (``wait4``) against the bytes of the descriptors.
Then ground truth by a 25 m radius over 10^6 reference x 10^6 query positions
(``GroundTruth.distance_tolerance``), and optionally faiss-cpu's exact ``IndexFlatIP`` on the same
files run by another interpreter (``--faiss-python``; faiss is no dependency of vprbench), checked
against the tie rule.

    .venv/bin/python benchmarks/bench_knn.py --rounds 2
    .venv/bin/python benchmarks/bench_knn.py --refs 131072 --queries 2000 --rounds 1   # a quick look

The descriptors come from ``synthetic --set kind=descriptors`` (seed 0) and are written once under
``--workdir``. Writes reports/knn_benchmark.md and reports/knn_benchmark.json.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

#: issue 22's targets on the 2-core machine
TARGET_WALL_RATIO = 1.3
TARGET_RSS_RATIO = 1.6
TARGET_GT_S = 5.0


def prepare(workdir: Path, n_ref: int, n_query: int, dim: int) -> Path:
    """The descriptor pair as ``--dataset descriptors`` reads it (made once per size)."""
    from vprbench.datasets.synthetic_descriptors import make_descriptors, query_positions

    root = workdir / f"pair-{n_ref}x{n_query}x{dim}"
    if (root / "done").is_file():
        return root
    root.mkdir(parents=True, exist_ok=True)
    along_q = query_positions(n_ref, n_query, 0)
    np.save(root / "query.npy", make_descriptors(along_q, dim, 3.0, 0, 1))
    ref = np.lib.format.open_memmap(root / "reference.npy", mode="w+", dtype=np.float32, shape=(n_ref, dim))
    for lo in range(0, n_ref, 262144):
        along = np.arange(lo, min(n_ref, lo + 262144), dtype=np.float64)
        ref[lo : lo + len(along)] = make_descriptors(along, dim, 0.3, 0, 0)
    ref.flush()
    del ref
    np.save(
        root / "reference_positions.npy", np.stack([np.arange(n_ref, dtype=np.float64), np.zeros(n_ref)], 1)
    )
    np.save(root / "query_positions.npy", np.stack([along_q, np.zeros(n_query)], 1))
    (root / "done").write_text("")
    return root


def bare_product(root: Path) -> float:
    """Seconds of every block product Q_b @ R_b.T (float32, NumPy BLAS), nothing kept."""
    from vprbench.algorithms.knn import BLOCK_ENTRIES, BLOCK_QUERY

    q = np.load(root / "query.npy")
    r = np.load(root / "reference.npy", mmap_mode="r")
    bq = min(BLOCK_QUERY, len(q))
    br = BLOCK_ENTRIES // bq
    buf = np.empty((bq, br), dtype=np.float32)
    start = time.perf_counter()
    for r0 in range(0, len(r), br):
        ref = np.ascontiguousarray(r[r0 : r0 + br])
        for q0 in range(0, len(q), bq):
            qb = q[q0 : q0 + bq]
            np.matmul(qb, ref.T, out=buf[: len(qb), : len(ref)])
    return time.perf_counter() - start


def full_run(root: Path, out: Path, extra: tuple[str, ...] = ()) -> dict:
    """``vprbench run`` on the pair in a child process (``extra``: more options): wall seconds,
    peak RSS, its metrics."""
    cmd = [
        str(ROOT / ".venv" / "bin" / "vprbench"), "run", "--dataset", "descriptors", "--root", str(root),
        "--method", "external-descriptors", "--no-descriptors", "--warmup", "0", "--force",
        "--output", str(out), *extra,
    ]  # fmt: skip
    start = time.perf_counter()
    child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - start
    err = child.stderr.read().decode() if child.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"vprbench run failed: {err.strip()}")
    metrics = json.loads((out / "metrics.json").read_text())
    return {
        "wall_s": wall,
        "peak_rss_bytes": usage.ru_maxrss * 1024,
        "metrics": {
            k: metrics[k] for k in ("auc_pr", "recall_at_1", "recall_at_5", "recall_at_10", "n_queries")
        },
        "match_s": metrics["timing"]["match_s"],
        "extract_s": metrics["timing"]["extract_s"],
        "similarity_kept": (out / "similarity.npy").exists(),
    }


def ground_truth_time(n: int, rounds: int, pair_root: Path | None = None) -> dict:
    """Seconds (wall and process CPU) of 25 m ground truth over n reference and n query positions
    (uniform over 10 km x 10 km: about 20 references per query), and over the benchmark pair's
    own positions (10^6 references 1 m apart, 10^4 queries)."""
    from vprbench.groundtruth.groundtruth import GroundTruth

    rng = np.random.default_rng(0)
    r, q = rng.uniform(0, 10_000, (n, 2)), rng.uniform(0, 10_000, (n, 2))
    times, cpu, pairs = [], [], 0
    for _ in range(rounds):
        start, cpu_start = time.perf_counter(), time.process_time()
        gt = GroundTruth.distance_tolerance(q, r, 25.0)
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - cpu_start)
        pairs = int(gt.indices.size)
        del gt
    out = {
        "n": n,
        "metres": 25.0,
        "pairs": pairs,
        "all_s": times,
        "median_s": float(np.median(times)),
        "median_cpu_s": float(np.median(cpu)),
        "load_after": list(os.getloadavg()),
    }
    if pair_root is not None:
        rp, qp = np.load(pair_root / "reference_positions.npy"), np.load(pair_root / "query_positions.npy")
        start = time.perf_counter()
        GroundTruth.distance_tolerance(qp, rp, 25.0)
        out["benchmark_pair_s"] = time.perf_counter() - start
    return out


FAISS_SCRIPT = """
import json, sys, time, numpy as np, faiss
root, k = sys.argv[1], int(sys.argv[2])
q = np.load(root + "/query.npy"); r = np.load(root + "/reference.npy", mmap_mode="r")
qn = (q / np.linalg.norm(q.astype(np.float64), axis=1, keepdims=True)).astype(np.float32)
index = faiss.IndexFlatIP(r.shape[1])
for lo in range(0, len(r), 262144):
    part = np.asarray(r[lo:lo + 262144], dtype=np.float64)
    index.add((part / np.linalg.norm(part, axis=1, keepdims=True)).astype(np.float32))
start = time.perf_counter(); _, found = index.search(qn, k); wall = time.perf_counter() - start
tie = faiss.IndexFlatIP(4); tie.add(np.tile(np.float32([[1, 0, 0, 0]]), (20, 1)))
_, tied = tie.search(np.float32([[1, 0, 0, 0]]), 5)
np.save(root + "/faiss_topk.npy", found)
print(json.dumps({"search_s": wall, "threads": faiss.omp_get_max_threads(), "version": faiss.__version__,
                  "ties_of_20_equal_references": tied[0].tolist()}))
"""


def faiss_run(python: str, root: Path, ours: np.ndarray) -> dict:
    """faiss-cpu IndexFlatIP (cosine as inner product of unit rows) by another interpreter."""
    got = subprocess.run(
        [python, "-c", FAISS_SCRIPT, str(root), str(ours.shape[1])], capture_output=True, text=True
    )
    if got.returncode != 0:
        return {"error": got.stderr.strip().splitlines()[-1] if got.stderr.strip() else "failed"}
    info = json.loads(got.stdout.strip().splitlines()[-1])
    found = np.load(root / "faiss_topk.npy")
    info["same_topk_as_vprbench"] = float((found == ours).all(axis=1).mean())
    info["tie_rule_kept"] = info["ties_of_20_equal_references"] == [0, 1, 2, 3, 4]
    return info


def write_report(results: dict, command: str) -> list[str]:
    from bench_seqslam import machine, machine_line

    from vprbench.results.schema import report_document

    info = machine()
    rounds = results["rounds"]
    bare = float(np.median([r["bare_s"] for r in rounds]))
    wall = float(np.median([r["run"]["wall_s"] for r in rounds]))
    ratios = [r["run"]["wall_s"] / r["bare_s"] for r in rounds]
    ratio = float(np.median(ratios))
    rss = max(r["run"]["peak_rss_bytes"] for r in rounds)
    desc = results["descriptor_bytes"]
    gt = results["ground_truth"]
    notes = [
        f"{results['n_ref']} x {results['n_query']} x {results['dim']} float32: vprbench run {wall:.1f} s, "
        f"bare product {bare:.1f} s in the same rounds: {ratio:.2f}x (per round "
        + ", ".join(f"{x:.2f}x" for x in ratios)
        + f"); target <= {TARGET_WALL_RATIO}x: {'met' if ratio <= TARGET_WALL_RATIO else 'missed'}",
        f"peak RSS {rss / 2**30:.2f} GiB = {rss / desc:.2f}x the descriptors ({desc / 2**30:.2f} GiB); "
        f"target <= {TARGET_RSS_RATIO}x: {'met' if rss / desc <= TARGET_RSS_RATIO else 'missed'}",
        f"ground truth by 25 m over {gt['n']} x {gt['n']} positions: {gt['median_s']:.2f} s wall, "
        f"{gt['median_cpu_s']:.2f} s CPU (medians of {len(gt['all_s'])}; {gt['pairs']} pairs; one thread, "
        f"load {gt['load_after'][0]:.1f} after); target <= {TARGET_GT_S} s: "
        + ("met" if gt["median_s"] <= TARGET_GT_S else "missed on wall time")
        + (
            f"; the benchmark pair's own ({results['n_ref']} x {results['n_query']}): "
            f"{gt['benchmark_pair_s']:.2f} s"
            if "benchmark_pair_s" in gt
            else ""
        ),
    ]
    if "faiss" in results:
        f = results["faiss"]
        notes.append(
            "faiss-cpu IndexFlatIP: "
            + (
                f.get("error")
                or f"search {f['search_s']:.1f} s ({f['threads']} threads), same top-10 as vprbench for "
                f"{100 * f['same_topk_as_vprbench']:.2f} % of queries; 5 best of 20 equal references: "
                f"{f['ties_of_20_equal_references']} (the tie rule wants [0, 1, 2, 3, 4]): "
                + ("kept" if f["tie_rule_kept"] else "broken")
            )
        )
    out = ROOT / "reports"
    out.mkdir(exist_ok=True)
    doc = report_document("knn_benchmark", command, results, machine=info, notes=notes)
    (out / "knn_benchmark.json").write_text(json.dumps(doc, indent=2) + "\n")
    loads = [x for r in rounds for x in (r["load_before"][0], r["load_after"][0])]
    lines = [
        "# Exact nearest neighbours at scale: descriptor pair, top-10, every metric",
        "",
        f"{machine_line(info)} 1-minute load average {min(loads):.1f} to {max(loads):.1f} "
        f"during the rounds ({info['cores']} cores: above that other work shared the machine).",
        "",
        f"Command: `{command}`",
        "",
        "| round | bare s | vprbench run s | ratio | match s | peak RSS GiB | R@1 | load before/after |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, r in enumerate(rounds):
        run = r["run"]
        lines.append(
            f"| {i + 1} | {r['bare_s']:.1f} | {run['wall_s']:.1f} | {run['wall_s'] / r['bare_s']:.2f} | "
            f"{run['match_s']:.1f} | {run['peak_rss_bytes'] / 2**30:.2f} | "
            f"{run['metrics']['recall_at_1']:.4f} | "
            f"{r['load_before'][0]:.1f} / {r['load_after'][0]:.1f} |"
        )
    lines += ["", *[f"- {n}" for n in notes], ""]
    (out / "knn_benchmark.md").write_text("\n".join(lines))
    return notes


def pair_arguments(description: str) -> argparse.ArgumentParser:
    """A parser with the pair's size (``--refs``, ``--queries``, ``--dim``), ``--rounds`` and
    ``--workdir`` (where :func:`prepare` keeps the pair)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--refs", type=int, default=1_000_000)
    parser.add_argument("--queries", type=int, default=10_000)
    parser.add_argument("--dim", type=int, default=256)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/vprbench-knn-bench"))
    return parser


def main() -> None:
    parser = pair_arguments(__doc__.split("\n")[0])
    parser.add_argument("--gt-positions", type=int, default=1_000_000)
    parser.add_argument("--gt-rounds", type=int, default=3)
    parser.add_argument("--faiss-python", default="", help="an interpreter with faiss-cpu (optional)")
    parser.add_argument(
        "--gt-only", action="store_true", help="re-measure the ground truth only, keep the rest of the report"
    )
    args = parser.parse_args()
    root = prepare(args.workdir, args.refs, args.queries, args.dim)
    if args.gt_only:
        doc = json.loads((ROOT / "reports" / "knn_benchmark.json").read_text())
        results = doc["results"]
        results["ground_truth"] = ground_truth_time(args.gt_positions, args.gt_rounds, root)
        for line in write_report(results, doc["command"] + " (ground truth: " + " ".join(sys.argv[1:]) + ")"):
            print(line)
        return
    results: dict = {
        "n_ref": args.refs,
        "n_query": args.queries,
        "dim": args.dim,
        "descriptor_bytes": (args.refs + args.queries) * args.dim * 4,
        "rounds": [],
    }
    for i in range(args.rounds):
        before = list(os.getloadavg())
        bare = bare_product(root)
        run = full_run(root, args.workdir / "out")
        results["rounds"].append(
            {"bare_s": bare, "run": run, "load_before": before, "load_after": list(os.getloadavg())}
        )
        print(
            f"round {i + 1}: bare {bare:.1f} s, run {run['wall_s']:.1f} s, "
            f"RSS {run['peak_rss_bytes'] / 2**30:.2f} GiB",
            flush=True,
        )
    results["ground_truth"] = ground_truth_time(args.gt_positions, args.gt_rounds, root)
    if args.faiss_python:
        with np.load(args.workdir / "out" / "retrievals.npz") as ret:
            results["faiss"] = faiss_run(args.faiss_python, root, ret["indices"])
    command = ("python benchmarks/bench_knn.py " + " ".join(sys.argv[1:])).strip()
    for line in write_report(results, command):
        print(line)


if __name__ == "__main__":
    main()
