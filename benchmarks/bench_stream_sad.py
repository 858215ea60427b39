"""Benchmark of streamed SAD: exact top-10 of N x N frames of 2 048 bytes without holding S.

Each measurement runs in a process of its own, so its peak resident memory (``ru_maxrss``) is its
own: synthetic uint8 frames (32 x 64; references random, queries a shuffled copy of them with
noise, so every query has one clear match and many near scores), then

* ``streamed``: ``vprbench.api.streaming.match_streamed`` with the ``sad`` method (default blocks), the
  exact top-10 per query;
* ``dense`` (the yardstick, at sizes where S fits): ``sad`` method's ``match`` (the whole S, float32)
  and ``top_k`` of it, the path every run took before streaming.

Where both run on the same N their top-10 (indices and scores) must be equal. At sizes where the
dense S does not fit, ``--check`` queries drawn at random are checked against their own full row of S
(the dense computation for one query).

    .venv/bin/python benchmarks/bench_stream_sad.py                  # N = 5000 (3 rounds), 100000 (1)
    .venv/bin/python benchmarks/bench_stream_sad.py --sizes 5000 --rounds 1

Writes reports/stream_sad_benchmark.md and reports/stream_sad_benchmark.json.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

PIXELS = (32, 64)
K = 10
#: issue 22's target: peak memory of the streamed 100 000 x 100 000 run
TARGET_PEAK_BYTES = 4 * 10**9
#: the largest N whose dense S (float32, and its top-K pass) this benchmark runs
DENSE_MAX_N = 20_000


def frames(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(reference, query, order), frames (n, 32, 64) uint8; query i is a noisy copy of reference
    ``order[i]``."""
    rng = np.random.default_rng(seed)
    ref = rng.integers(0, 256, (n, *PIXELS), dtype=np.uint8)
    query = np.empty_like(ref)
    order = rng.permutation(n)
    for lo in range(0, n, 4096):  # the noise in chunks: no int64 copy of the whole traverse
        part = ref[order[lo : lo + 4096]].astype(np.int16)
        part += rng.integers(-40, 41, part.shape, dtype=np.int16)
        query[lo : lo + 4096] = np.clip(part, 0, 255).astype(np.uint8)
    return ref, query, order


def child(mode: str, n: int, seed: int, out: Path, check: int) -> None:
    """One measurement in this process; writes its top-10 and figures to ``out`` (npz + json)."""
    from vprbench.algorithms.ranking import top_k
    from vprbench.api.streaming import block_shape, match_streamed
    from vprbench.core.registry import method_class

    ref, query, order = frames(n, seed)
    method = method_class("sad")(seed=0)
    method.setup()
    start, cpu = time.perf_counter(), time.process_time()
    if mode == "streamed":
        result = match_streamed(method, ref, query, k=K)
        idx, sc = result.topk, result.topk_scores
    else:
        scores = method.match(ref, query).scores
        idx = top_k(scores, K)
        sc = np.take_along_axis(scores, idx, axis=1)
        del scores
    wall, cpu_s = time.perf_counter() - start, time.process_time() - cpu
    checked = mismatched = 0
    if check:
        rng = np.random.default_rng(seed + 1)
        for q in rng.choice(n, size=min(check, n), replace=False):
            row = method.score_block(ref, query, slice(int(q), int(q) + 1), slice(0, n))
            want = top_k(row, K)[0]
            checked += 1
            mismatched += int(not (np.array_equal(want, idx[q]) and np.array_equal(row[0, want], sc[q])))
    np.savez(out.with_suffix(".npz"), indices=idx, scores=sc)
    figures = {
        "mode": mode,
        "n": n,
        "wall_s": wall,
        "cpu_s": cpu_s,
        "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
        "frame_bytes": int(np.prod(PIXELS)),
        "frames_bytes": int(ref.nbytes + query.nbytes),
        "block": list(block_shape(n, n)) if mode == "streamed" else [n, n],
        "rows_checked": checked,
        "rows_mismatched": mismatched,
        "top1_is_the_copy": float(np.mean(idx[:, 0] == order)),
    }
    out.with_suffix(".json").write_text(json.dumps(figures))


def measure(mode: str, n: int, seed: int, workdir: Path, check: int) -> tuple[dict, dict]:
    """Run :func:`child` in a fresh process; its figures and its top-10."""
    out = workdir / f"{mode}-{n}"
    load_before = list(os.getloadavg())
    cmd = [sys.executable, __file__, "--child", mode, str(n), str(seed), str(out), str(check)]
    subprocess.run(cmd, check=True)
    figures = json.loads(out.with_suffix(".json").read_text())
    figures["load_before"], figures["load_after"] = load_before, list(os.getloadavg())
    with np.load(out.with_suffix(".npz")) as data:
        topk = {"indices": data["indices"], "scores": data["scores"]}
    return figures, topk


def _ours(path: Path) -> bool:
    """A report this benchmark wrote (the only files it replaces)."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError):
        return False
    return text.startswith(f"# Streamed SAD: exact top-{K}") or '"report": "stream_sad_benchmark"' in text


def write_report(rows: list[dict], command: str) -> None:
    from bench_seqslam import machine, machine_line

    from vprbench.core.output import write_text_atomic
    from vprbench.results.schema import report_document

    info = machine()
    notes = []
    for r in rows:
        s = r["streamed"]
        line = (
            f"N = {r['n']}: streamed exact top-{K} in {s['wall_s']:.1f} s, peak RSS "
            f"{s['peak_rss_bytes'] / 1e9:.2f} GB"
        )
        if r.get("dense"):
            d = r["dense"]
            line += (
                f"; dense in {d['wall_s']:.1f} s, peak RSS {d['peak_rss_bytes'] / 1e9:.2f} GB "
                f"(streamed / dense wall {s['wall_s'] / d['wall_s']:.2f}x); "
                f"top-{K} identical: {r['identical']}"
            )
        else:
            line += f"; dense S ({r['n'] ** 2 * 4 / 1e9:.0f} GB float32) not run"
        if s["rows_checked"]:
            line += (
                f"; {s['rows_checked']} random queries against their full row of S: "
                f"{s['rows_mismatched']} differ"
            )
        if r["n"] >= 100_000:
            met = s["peak_rss_bytes"] < TARGET_PEAK_BYTES
            line += f"; target peak < 4 GB: {'met' if met else 'missed'}"
        notes.append(line)
    out = ROOT / "reports"
    out.mkdir(exist_ok=True)
    data = report_document("stream_sad_benchmark", command, {"rows": rows, "k": K}, machine=info, notes=notes)
    write_text_atomic(
        out / "stream_sad_benchmark.json", json.dumps(data, indent=2) + "\n", force=True, recognise=_ours
    )
    lines = [
        f"# Streamed SAD: exact top-{K} of N x N frames of 2 048 bytes",
        "",
        machine_line(info),
        "",
        f"Command: `{command}`",
        "",
        "Synthetic uint8 frames of 32 x 64 (queries: shuffled references with noise). *streamed*: "
        "`vprbench.api.streaming.match_streamed` with the `sad` method, S scored block by block "
        "(block = queries x references) and merged into each query's exact top-10; *dense*: the whole "
        "S (float32) and its top-10, the path before streaming. Each in a process of its own; peak "
        "RSS is its `ru_maxrss`. *load*: 1-minute load average before / after "
        f"({info['cores']} cores; above that the machine was shared and wall times are inflated).",
        "",
        "| N | mode | wall s | CPU s | peak RSS GB | block | top-10 identical | top-1 = the copy | load |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        for mode in ("dense", "streamed"):
            f = r.get(mode)
            if not f:
                continue
            same = (
                r["identical"]
                if r.get("dense")
                else (
                    f"{f['rows_checked'] - f['rows_mismatched']}/{f['rows_checked']} rows"
                    if f["rows_checked"]
                    else "-"
                )
            )
            lines.append(
                f"| {r['n']} | {mode} | {f['wall_s']:.1f} | {f['cpu_s']:.1f} | "
                f"{f['peak_rss_bytes'] / 1e9:.2f} | {f['block'][0]} x {f['block'][1]} | {same} | "
                f"{f['top1_is_the_copy']:.3f} | "
                f"{f['load_before'][0]:.1f} / {f['load_after'][0]:.1f} |"
            )
    lines += ["", "Results: " + "; ".join(notes) + ".", ""]
    write_text_atomic(out / "stream_sad_benchmark.md", "\n".join(lines), force=True, recognise=_ours)


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        mode, n, seed, out, check = sys.argv[2:7]
        child(mode, int(n), int(seed), Path(out), int(check))
        return
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[5000, 100_000])
    parser.add_argument("--rounds", type=int, default=3, help="rounds at sizes where dense runs too")
    parser.add_argument("--check", type=int, default=20, help="random queries checked row by row (large N)")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-stream-sad-") as tmp:
        for n in args.sizes:
            dense_fits = n <= DENSE_MAX_N
            rounds = args.rounds if dense_fits else 1
            runs: dict[str, list[dict]] = {"streamed": [], "dense": []}
            tops = {}
            for _ in range(rounds):
                for mode in ("dense", "streamed") if dense_fits else ("streamed",):
                    figures, tops[mode] = measure(mode, n, n, Path(tmp), 0 if dense_fits else args.check)
                    runs[mode].append(figures)
                    print(
                        f"N={n} {mode}: {figures['wall_s']:.1f} s, {figures['peak_rss_bytes'] / 1e9:.2f} GB"
                    )
            row = {"n": n, "rounds": rounds}
            for mode, figs in runs.items():
                if figs:
                    median = sorted(figs, key=lambda f: f["wall_s"])[len(figs) // 2]
                    row[mode] = {**median, "all_wall_s": [f["wall_s"] for f in figs]}
            if dense_fits:
                row["identical"] = bool(
                    np.array_equal(tops["dense"]["indices"], tops["streamed"]["indices"])
                    and np.array_equal(tops["dense"]["scores"], tops["streamed"]["scores"])
                )
            rows.append(row)
            saved = Path(tempfile.gettempdir()) / "bench_stream_sad_rows.json"
            saved.write_text(json.dumps(rows))  # the figures so far, should the report fail
            print(f"rows so far in {saved}", flush=True)
    command = ("python benchmarks/bench_stream_sad.py " + " ".join(sys.argv[1:])).strip()
    write_report(rows, command)


if __name__ == "__main__":
    main()
