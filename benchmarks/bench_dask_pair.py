"""Benchmark of one large descriptor pair split over Dask workers: single process vs ``--workers 2``.

Per round, alternating, each as a child process: ``vprbench run --dataset descriptors --method
external-descriptors --no-descriptors --warmup 0`` in one process (the exact blocked top-10 of
:mod:`vprbench.algorithms.knn`, BLAS threads on every core), then the same with ``--workers 2`` (a
local cluster of two one-thread worker processes; the query blocks, one per worker, are scored on
the workers, which map the reference ``.npy`` themselves). Every metric of metrics.json (timing
aside, and the note of how S was held: "own blocks" in one process, "streamed" in blocks) and
every array of retrievals.npz must be equal; the figure is the wall-time ratio
``--workers 2`` / single process of the same round (target <= 1.1x).

    .venv/bin/python benchmarks/bench_dask_pair.py --rounds 2
    .venv/bin/python benchmarks/bench_dask_pair.py --refs 131072 --queries 2000 --rounds 1   # quick

The pair is :func:`bench_knn.prepare`'s (``synthetic`` descriptors, seed 0; made once under
``--workdir``). Writes reports/dask_pair_benchmark.md and reports/dask_pair_benchmark.json.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

#: issue 22's target: the pair on 2 local Dask workers no slower than 1.1x the single process
TARGET_RATIO = 1.1


def same_results(a: Path, b: Path) -> dict:
    """Whether two run folders hold the same metrics (timing aside) and retrievals."""
    ma, mb = (json.loads((f / "metrics.json").read_text()) for f in (a, b))
    for m in (ma, mb):  # how long it took, and the note of how S was held (own blocks / streamed)
        m.pop("timing", None), m.pop("similarity_note", None)
    different = sorted(k for k in set(ma) | set(mb) if ma.get(k) != mb.get(k))
    with np.load(a / "retrievals.npz") as ra, np.load(b / "retrievals.npz") as rb:
        arrays = sorted(set(ra.files) | set(rb.files))
        unequal = [
            k for k in arrays if k not in ra.files or k not in rb.files or not np.array_equal(ra[k], rb[k])
        ]
    return {"metrics_equal": not different, "different_metrics": different, "retrievals_equal": not unequal}


def write_report(results: dict, command: str) -> list[str]:
    from bench_seqslam import machine, machine_line

    from vprbench.results.schema import report_document

    info = machine()
    rounds = results["rounds"]
    ratios = [r["dask"]["wall_s"] / r["single"]["wall_s"] for r in rounds]
    ratio = float(np.median(ratios))
    single = float(np.median([r["single"]["wall_s"] for r in rounds]))
    dask = float(np.median([r["dask"]["wall_s"] for r in rounds]))
    same = all(r["same"]["metrics_equal"] and r["same"]["retrievals_equal"] for r in rounds)
    loads = [x for r in rounds for x in (r["load_before"][0], r["load_after"][0])]
    notes = [
        f"{results['n_ref']} x {results['n_query']} x {results['dim']} float32, exact top-10 + every metric: "
        f"single process {single:.1f} s, --workers 2 {dask:.1f} s (medians of {len(rounds)}): "
        f"{ratio:.2f}x (per round " + ", ".join(f"{x:.2f}x" for x in ratios) + f"); target <= "
        f"{TARGET_RATIO}x: {'met' if ratio <= TARGET_RATIO else 'missed'}",
        "metrics.json (timing aside) and retrievals.npz identical in every round: "
        + ("yes" if same else "NO"),
        f"1-minute load average {min(loads):.1f} to {max(loads):.1f} during the rounds on {info['cores']} "
        "cores: the machine was shared with other work; both runs alternate, so the load falls on both",
    ]
    out = ROOT / "reports"
    out.mkdir(exist_ok=True)
    doc = report_document("dask_pair_benchmark", command, results, machine=info, notes=notes)
    (out / "dask_pair_benchmark.json").write_text(json.dumps(doc, indent=2) + "\n")
    lines = [
        "# One descriptor pair on 2 local Dask workers vs one process",
        "",
        f"{machine_line(info)} Command: `{command}`.",
        "",
        "| round | single process (s) | --workers 2 (s) | ratio | identical | load before / after |",
        "|---|---|---|---|---|---|",
    ]
    for i, r in enumerate(rounds):
        ident = "yes" if r["same"]["metrics_equal"] and r["same"]["retrievals_equal"] else "NO"
        lines.append(
            f"| {i + 1} | {r['single']['wall_s']:.1f} | {r['dask']['wall_s']:.1f} | {ratios[i]:.2f}x "
            f"| {ident} | {r['load_before'][0]:.1f} / {r['load_after'][0]:.1f} |"
        )
    lines += ["", *[f"- {n}" for n in notes], ""]
    (out / "dask_pair_benchmark.md").write_text("\n".join(lines))
    return notes


def main() -> None:
    from bench_knn import full_run, pair_arguments, prepare

    parser = pair_arguments(__doc__.split("\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    root = prepare(args.workdir, args.refs, args.queries, args.dim)
    tag = f"{args.refs}x{args.queries}"
    rounds = []
    for _ in range(args.rounds):
        before = list(os.getloadavg())
        one = full_run(root, args.workdir / f"dask-bench-{tag}-single")
        two = full_run(root, args.workdir / f"dask-bench-{tag}-dask", ("--workers", str(args.workers)))
        same = same_results(
            args.workdir / f"dask-bench-{tag}-single", args.workdir / f"dask-bench-{tag}-dask"
        )
        rounds.append(
            {
                "single": one,
                "dask": two,
                "same": same,
                "load_before": before,
                "load_after": list(os.getloadavg()),
            }
        )
        print(json.dumps(rounds[-1]), flush=True)
    results = {
        "n_ref": args.refs,
        "n_query": args.queries,
        "dim": args.dim,
        "workers": args.workers,
        "rounds": rounds,
    }
    command = "python benchmarks/bench_dask_pair.py " + " ".join(sys.argv[1:])
    for line in write_report(results, command.strip()):
        print(line)


if __name__ == "__main__":
    main()
