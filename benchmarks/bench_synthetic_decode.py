"""Benchmark: decoding the synthetic pair (rendering its frames) against the code of a git revision.

The decode stage of ``bench_seqslam.py``: ``load_traverse`` of both traverses of ``synthetic`` with
``n = N`` through seqslam's front end (64 x 32 MATLAB lanczos3, grey), no cache, the loader's
threads as a run has them. Alternating round by round, each in a fresh process: this tree, and the
yardstick: the ``vprbench`` package as it was at ``--against`` (``git archive``, first on the
path; its compiled kernels are not needed to decode). Both must give the same bytes (their SHA-256
is compared); the figures are medians of wall and CPU seconds (CPU time counts less of what other
work on the machine takes), with the load average before each run.

    .venv/bin/python benchmarks/bench_synthetic_decode.py --n 20000 --rounds 3 --against 923c7e1

Writes reports/synthetic_decode_benchmark.md and reports/synthetic_decode_benchmark.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NAME = "synthetic_decode"

CHILD = """
import hashlib, json, os, sys, time
import vprbench
print(os.path.dirname(vprbench.__file__), file=sys.stderr)
from vprbench.core.registry import get_dataset, method_class
from vprbench.data.images import load_traverse
pair = get_dataset("synthetic", n=int(sys.argv[1])).pair()
prep = method_class("seqslam")().preprocess()
load = [round(x, 2) for x in os.getloadavg()]
cpu, wall = time.process_time(), time.perf_counter()
frames = [load_traverse(t, prep, use_cache=False) for t in (pair.reference, pair.query)]
cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
digest = hashlib.sha256(b"".join(f.tobytes() for f in frames)).hexdigest()
print(json.dumps({"wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "load_before": load, "sha256": digest}))
"""


def one(root: Path | None, n: int) -> dict:
    """One decode in a fresh process: this tree's vprbench, or the one unpacked under ``root``."""
    env = dict(os.environ)
    if root is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(n)], capture_output=True, text=True, env=env, cwd=root or ROOT
    )
    if proc.returncode != 0:
        raise SystemExit(f"decode failed:\n{proc.stderr[-2000:]}")
    used = Path(proc.stderr.strip().splitlines()[0])
    expected = (root or ROOT) / "vprbench"
    if used.resolve() != expected.resolve():
        raise SystemExit(f"the decode imported vprbench from {used}, not {expected}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def ours(path: Path) -> bool:
    """A report this benchmark wrote before (it names the benchmark's script), which it may replace."""
    return f"benchmarks/bench_{NAME}.py" in path.read_text(errors="replace")


def write_report(doc: dict) -> None:
    from vprbench.core.output import write_text_atomic
    from vprbench.results.schema import report_document

    reports = ROOT / "reports"
    results = {k: doc[k] for k in ("n", "against", "summary", "runs")}
    document = report_document(f"{NAME}_benchmark", doc["command"], results, {"cpu_count": os.cpu_count()})
    write_text_atomic(
        reports / f"{NAME}_benchmark.json", json.dumps(document, indent=2) + "\n", force=True, recognise=ours
    )
    s, n = doc["summary"], doc["n"]
    loads = [r["load_before"][0] for r in doc["runs"]]
    lines = [
        f"# Decoding the synthetic pair, N = {n}: this tree against {doc['against']}",
        "",
        f"`{doc['command']}`: `load_traverse` of reference and query (2 x {n} frames) through seqslam's "
        "front end, no cache, each a fresh process, alternating; medians.",
        f"{os.cpu_count()} cores; 1-minute load before the runs {min(loads)}-{max(loads)}"
        + (
            ": above the cores, so other work shared the machine and wall times are inflated."
            if max(loads) > (os.cpu_count() or 1)
            else "."
        ),
        "",
        "| code | wall s | CPU s | frames (SHA-256) |",
        "|---|---:|---:|---|",
    ]
    for key, label in (("tree", "this tree"), ("against", f"`{doc['against']}` (yardstick)")):
        lines.append(
            f"| {label} | {s[key]['wall_s']:.2f} | {s[key]['cpu_s']:.2f} | {s[key]['sha256'][:16]} |"
        )
    lines += [
        "",
        f"This tree / yardstick: wall {s['ratio_wall']}x, CPU {s['ratio_cpu']}x; the frames are "
        + ("bit-identical (same SHA-256)." if s["identical"] else "NOT identical."),
        "",
        "Runs in order: "
        + "; ".join(
            f"{r['renderer']} wall {r['wall_s']} s, CPU {r['cpu_s']} s, load {r['load_before']}"
            for r in doc["runs"]
        ),
    ]
    write_text_atomic(reports / f"{NAME}_benchmark.md", "\n".join(lines) + "\n", force=True, recognise=ours)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=20000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--against", required=True, help="git revision whose vprbench is the yardstick")
    args = parser.parse_args()
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(
            f"git archive {args.against} vprbench | tar -x -C {tmp}",
            shell=True,
            cwd=ROOT,
            capture_output=True,
        )
        if archive.returncode != 0 or not (Path(tmp) / "vprbench").is_dir():
            raise SystemExit(f"git archive {args.against}: {archive.stderr.decode().strip()}")
        for _ in range(args.rounds):
            for renderer, root in (("against", Path(tmp)), ("tree", None)):
                row = {"renderer": renderer, **one(root, args.n)}
                print(json.dumps(row), flush=True)
                runs.append(row)
    summary: dict = {}
    for renderer in ("tree", "against"):
        mine = [r for r in runs if r["renderer"] == renderer]
        summary[renderer] = {
            "wall_s": statistics.median(r["wall_s"] for r in mine),
            "cpu_s": statistics.median(r["cpu_s"] for r in mine),
            "sha256": mine[0]["sha256"],
        }
    summary["ratio_wall"] = round(summary["tree"]["wall_s"] / summary["against"]["wall_s"], 2)
    summary["ratio_cpu"] = round(summary["tree"]["cpu_s"] / summary["against"]["cpu_s"], 2)
    summary["identical"] = len({r["sha256"] for r in runs}) == 1
    command = (
        f"python benchmarks/bench_{NAME}.py --n {args.n} --rounds {args.rounds} --against {args.against}"
    )
    doc = {"command": command, "n": args.n, "against": args.against, "summary": summary, "runs": runs}
    write_report(doc)
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
