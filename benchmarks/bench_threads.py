"""Benchmark of the thread policy: flynet+rnn on Nordland-100 beside one busy process and without.

Each run is a fresh ``vprbench run --method flynet+rnn --dataset nordland-100`` process. The busy
case starts one CPU-burning subprocess (a Python ``while True`` loop) just before the run and stops
it after; the quiet case runs without it. Both cases run in the same benchmark, alternating round by
round, under each policy: the default (no ``--threads``: every core), ``--threads auto`` (the cores
no other process is busy on) and ``--threads 2`` forced; ``--spin`` adds ``--threads 2`` with
``OMP_WAIT_POLICY=ACTIVE`` (idle OpenMP threads spin, as before vprbench set them passive) as the
yardstick of what the wait policy buys. The figure is the run's own timed work (extract, training
included, + match; medians over rounds) and the process's wall time; the load average before each
run is recorded, because the machine may be shared with other work, which a "quiet" case then
includes.

    .venv/bin/python benchmarks/bench_threads.py --rounds 2          # 12 runs; 4.3-7.4 min at load 3-12
    .venv/bin/python benchmarks/bench_threads.py --rounds 2 --spin   # + the spinning yardstick

Writes reports/threads_benchmark.md and reports/threads_benchmark.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vprbench.results.provenance import cpu_name

ROOT = Path(__file__).resolve().parent.parent
NAME = "threads"
VPRBENCH = Path(sys.executable).parent / "vprbench"
TARGET_RATIO = 2.0
RUN = ["run", "--method", "flynet+rnn", "--dataset", "nordland-100", "--warmup", "0"]
#: policy name: (vprbench run's options, environment over this process's)
POLICIES: dict[str, tuple[list[str], dict[str, str]]] = {
    "default": ([], {}),
    "auto": (["--threads", "auto"], {}),
    "threads-2": (["--threads", "2"], {}),
}
SPIN = {"threads-2-spin": (["--threads", "2"], {"OMP_WAIT_POLICY": "ACTIVE"})}


def one_run(busy: bool, policy: str, folder: Path, timeout: float) -> dict:
    """One run in a fresh process, with or without a CPU burner beside it."""
    options, extra_env = {**POLICIES, **SPIN}[policy]
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"} | extra_env
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if busy else None
    try:
        if burner is not None:
            time.sleep(0.5)  # the burner is running (and runnable) when the run starts
        load = [round(x, 2) for x in os.getloadavg()]
        out = folder / f"run-{time.monotonic_ns()}"
        start = time.perf_counter()
        try:
            proc = subprocess.run(
                [str(VPRBENCH), *RUN, *options, "--output", str(out)],
                capture_output=True,
                text=True,
                timeout=timeout,
                env=env,
            )
        except subprocess.TimeoutExpired:
            return {"busy": busy, "policy": policy, "load_before": load, "timed_out": timeout}
        wall = time.perf_counter() - start
    finally:
        if burner is not None:
            burner.kill()
            burner.wait()
    if proc.returncode != 0:
        raise SystemExit(f"vprbench run failed:\n{proc.stderr[-2000:]}")
    timing = json.loads((out / "metrics.json").read_text())["timing"]
    threads = json.loads((out / "config.json").read_text())["threads"]
    return {
        "busy": busy,
        "policy": policy,
        "load_before": load,
        "wall_s": round(wall, 3),
        "work_s": round(timing["extract_s"] + timing["match_s"], 3),
        "extract_s": round(timing["extract_s"], 3),
        "threads": threads,
    }


def summary(rows: list[dict]) -> dict:
    """Medians per (policy, case) and the busy / quiet ratio per policy."""
    out: dict = {}
    for policy in dict.fromkeys(r["policy"] for r in rows):
        cell = {}
        for case, busy in (("quiet", False), ("busy", True)):
            done = [r for r in rows if r["policy"] == policy and r["busy"] == busy and "work_s" in r]
            cell[case] = {
                "work_s": statistics.median(r["work_s"] for r in done) if done else None,
                "wall_s": statistics.median(r["wall_s"] for r in done) if done else None,
                "threads": sorted({r["threads"]["threads"] for r in done}),
                "wait": sorted({r["threads"].get("omp_wait_policy", "-") for r in done}),
                "timed_out": sum(
                    "timed_out" in r for r in rows if r["policy"] == policy and r["busy"] == busy
                ),
            }
        # a median of the runs that finished says little where others were given up: no ratio then
        complete = not (cell["quiet"]["timed_out"] or cell["busy"]["timed_out"])
        q, b = cell["quiet"]["work_s"], cell["busy"]["work_s"]
        cell["ratio_work"] = round(b / q, 2) if q and b and complete else None
        qw, bw = cell["quiet"]["wall_s"], cell["busy"]["wall_s"]
        cell["ratio_wall"] = round(bw / qw, 2) if qw and bw and complete else None
        out[policy] = cell
    return out


def shared_note(rows: list[dict]) -> str:
    """Whether other work ran beside the quiet cases, from the 1-minute load before them."""
    quiet = [r["load_before"][0] for r in rows if not r["busy"]]
    if not quiet:
        return ""
    top = max(quiet)
    if top >= 0.5:
        return (
            f"the 1-minute load before the quiet runs reached {top}; that average lags and counts this "
            "benchmark's own runs and burner of the minute before as well as any other work, so the "
            "quiet case may not be an idle machine"
        )
    return f"the 1-minute load before the quiet runs stayed at or below {top}: a quiet machine"


def verdict(ratio: float | None, timed_out: int = 0) -> str:
    """The target's verdict for a busy / quiet ratio (none where runs were given up)."""
    if ratio is None:
        return f"not judged: {timed_out} run(s) over the limit" if timed_out else ""
    return "met" if ratio <= TARGET_RATIO else f"missed by {ratio / TARGET_RATIO:.2f}x"


def write_report(rows: list[dict], summ: dict, command: str, loads: tuple) -> None:
    from vprbench.core.output import write_text_atomic
    from vprbench.results.schema import SCHEMA_VERSION

    note = shared_note(rows)
    data = {
        "schema_version": SCHEMA_VERSION,
        "report": "threads_benchmark",
        "command": command,
        "machine": {"cores": os.cpu_count(), "cpu": cpu_name()},
        "results": {"load_start_end": loads, "summary": summ, "runs": rows},
        "notes": [note] if note else [],
    }
    reports = ROOT / "reports"
    write_text_atomic(
        reports / "threads_benchmark.json", json.dumps(data, indent=2) + "\n", force=True, recognise=ours
    )
    timeouts = sorted({r["timed_out"] for r in rows if "timed_out" in r})

    def shown(case: dict, key: str) -> str:
        limit = timeouts[0] if timeouts else "?"
        if case[key] is None:
            return f"> {limit} ({case['timed_out']} timed out)" if case["timed_out"] else "-"
        late = f" (+{case['timed_out']} over {limit})" if case["timed_out"] else ""
        return f"{case[key]:.2f}{late}"

    lines = [
        "# flynet+rnn on Nordland-100 beside one busy process / quiet",
        "",
        f"`{command}` (each run a fresh `vprbench {' '.join(RUN)}` process, the busy case beside one "
        "`python -c 'while True: pass'`; one untimed run first fills the caches; medians over rounds).",
        f"{os.cpu_count()} cores ({cpu_name() or 'processor unknown'}); load average (1, 5, 15 min) at "
        f"the start and end: {loads[0]} / {loads[1]}.",
    ]
    lines += [f"Note: {note}.", ""] if note else [""]
    lines += [
        "| policy | threads quiet / busy | OpenMP wait | quiet work s | busy work s | busy / quiet "
        "| quiet wall s | busy wall s | busy / quiet (wall) | target |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for policy, cell in summ.items():
        q, b = cell["quiet"], cell["busy"]
        judged = verdict(cell["ratio_work"], q["timed_out"] + b["timed_out"])
        wait = "/".join(sorted(set(q.get("wait", [])) | set(b.get("wait", [])))) or "-"
        lines.append(
            f"| {policy} | {q['threads']} / {b['threads']} | {wait} | {shown(q, 'work_s')} | "
            f"{shown(b, 'work_s')} | {cell['ratio_work']} | {shown(q, 'wall_s')} | {shown(b, 'wall_s')} | "
            f"{cell['ratio_wall']} | <= {TARGET_RATIO}x {judged} |"
        )
    lines += [
        "",
        "policy: `default` no `--threads` (every core); `auto` `--threads auto`; `threads-2` `--threads 2`; "
        "`threads-2-spin` `--threads 2` with `OMP_WAIT_POLICY=ACTIVE` (idle OpenMP threads spin).",
        "work: the run's extract (training included) + match seconds from metrics.json; a median is of "
        "the runs that finished (+k over the limit: runs given up, not counted).",
        "",
        "Runs in order (load before each):",
        "",
    ]
    for r in rows:
        case = "busy" if r["busy"] else "quiet"
        got = (
            f"work {r['work_s']} s, wall {r['wall_s']} s"
            if "work_s" in r
            else f"timed out at {r['timed_out']} s"
        )
        lines.append(f"- {r['policy']} {case}: {got}, load {r['load_before']}")
    write_text_atomic(reports / "threads_benchmark.md", "\n".join(lines) + "\n", force=True, recognise=ours)


def ours(path: Path) -> bool:
    """A report this benchmark wrote before (it names the benchmark's script), which it may replace."""
    return f"benchmarks/bench_{NAME}.py" in path.read_text(errors="replace")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--timeout", type=float, default=240.0, help="Seconds before a run is given up.")
    parser.add_argument(
        "--spin", action="store_true", help="Also --threads 2 with OMP_WAIT_POLICY=ACTIVE (the yardstick)."
    )
    parser.add_argument(
        "--report-only", action="store_true", help="Rewrite the report from reports/threads_benchmark.json."
    )
    args = parser.parse_args()
    if args.report_only:
        doc = json.loads((ROOT / "reports" / "threads_benchmark.json").read_text())
        runs = doc["results"]["runs"]
        write_report(runs, summary(runs), doc["command"], tuple(doc["results"]["load_start_end"]))
        return
    command = f"python benchmarks/bench_threads.py --rounds {args.rounds}" + (" --spin" if args.spin else "")
    command += f" --timeout {args.timeout:g}" if args.timeout != 240.0 else ""
    policies = [*POLICIES, *(SPIN if args.spin else {})]
    rows = []
    start_load = [round(x, 2) for x in os.getloadavg()]
    with tempfile.TemporaryDirectory() as tmp:
        # one untimed run first: every timed run then finds the decoded frames in vprbench's cache
        # and the files in the page cache (the first run of a cold machine decodes them)
        one_run(False, policies[0], Path(tmp), args.timeout)
        for _ in range(args.rounds):
            for policy in policies:
                for busy in (False, True):
                    row = one_run(busy, policy, Path(tmp), args.timeout)
                    print(json.dumps(row), flush=True)
                    rows.append(row)
    summ = summary(rows)
    write_report(rows, summ, command, (start_load, [round(x, 2) for x in os.getloadavg()]))
    print(json.dumps(summ, indent=2))


if __name__ == "__main__":
    main()
