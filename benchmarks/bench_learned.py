"""Benchmark of the learned baselines' extraction: frames per second at the authors' input sizes.

Each method runs with seeded RANDOM weights written in its published format (throughput does not
depend on the values; no real weights are needed or used), on synthetic frames already at the input
size, through the method's own ``extract`` (batched, ``torch.inference_mode()``, channels-last).
Times are medians of ``--repeats`` runs after one warm-up; a yardstick (a fixed 1024 x 1024
float32 matmul, 20 times) is timed in the same process before each row so that rows measured on a
busy machine can be compared through their ratio to it. The 1-minute load average is recorded
before and after each row: the machine may be shared. CUDA rows are added when torch sees a GPU.

    .venv/bin/python benchmarks/bench_learned.py                    # 8 frames, 3 repeats
    .venv/bin/python benchmarks/bench_learned.py --frames 4 --repeats 2 --methods mixvpr

Writes reports/learned_benchmark.md and reports/learned_benchmark.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: (method, options): the authors' default files and input sizes
ROWS = {
    "netvlad": {},
    "cosplace": {},
    "eigenplaces": {},
    "mixvpr": {},
    "cosplace-resnet18-512": {"backbone": "resnet18", "dim": 512},
}


TITLE = "# Learned baselines: extraction speed"


def ours(path: Path) -> bool:
    """A report this script wrote earlier (replaced on a rerun; any other file is never touched)."""
    text = path.read_text(errors="replace")[:4096]
    return text.startswith(TITLE) or '"command": "python benchmarks/bench_learned.py' in text


def yardstick_s() -> float:
    import torch

    a = torch.rand(1024, 1024)
    start = time.perf_counter()
    for _ in range(20):
        a @ a
    return time.perf_counter() - start


def bench_row(
    label: str, options: dict, frames: int, repeats: int, device: str, folder: Path, threads: int = 0
) -> dict:
    import numpy as np
    import torch

    from vprbench.api.learned_method import save_random
    from vprbench.core.registry import method_class

    name = label.split("-")[0]
    cls = method_class(name)
    probe = cls(**options)
    weights = folder / f"{label}.pth"
    save_random(probe, weights)
    method = cls(**options, weights=str(weights), device=device, batch=frames, threads=threads)
    method.setup()
    o = method.opts
    images = np.random.default_rng(0).integers(0, 256, (frames, o.height, o.width, 3), dtype=np.uint8)
    load_before = os.getloadavg()[0]
    yard = yardstick_s()
    desc = method.extract(images, None, "reference")  # warm-up
    times = []
    for _ in range(repeats):
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        start = time.perf_counter()
        method.extract(images, None, "reference")
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        times.append(time.perf_counter() - start)
    weights.unlink()
    median = statistics.median(times)
    return {
        "method": name,
        "label": label,
        "options": {k: v for k, v in method.config.items() if k != "weights"},
        "device": device,
        "input": f"{o.width}x{o.height}",
        "params": method.model_size(0)["params"],
        "descriptor": int(desc.shape[1]),
        "frames": frames,
        "times_s": times,
        "median_s": median,
        "frames_per_s": frames / median,
        "ms_per_frame": 1000.0 * median / frames,
        "yardstick_s": yard,
        "ratio_to_yardstick": median / yard,
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--methods", nargs="*", default=list(ROWS))
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch's default)")
    parser.add_argument("--out", type=Path, default=ROOT / "reports")
    args = parser.parse_args()
    import torch

    from vprbench.core.output import write_text_atomic
    from vprbench.results.schema import SCHEMA_VERSION

    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    rows = []
    with tempfile.TemporaryDirectory(prefix="vprbench-bench-learned-") as tmp:
        for device in devices:
            for label in args.methods:
                row = bench_row(
                    label, ROWS[label], args.frames, args.repeats, device, Path(tmp), args.threads
                )
                print(
                    f"{label:<24} {device:<5} {row['input']:>8} {row['frames_per_s']:8.2f} frames/s",
                    flush=True,
                )
                rows.append(row)
    doc = {
        "schema_version": SCHEMA_VERSION,
        "report": "learned_benchmark",
        "machine": {
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "torch": torch.__version__,
            "torch_threads": args.threads or torch.get_num_threads(),
            "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        },
        "command": "python benchmarks/bench_learned.py "
        + f"--frames {args.frames} --repeats {args.repeats} --threads {args.threads} "
        + f"--methods {' '.join(args.methods)}",
        "results": rows,
        "notes": [
            "seeded random weights in each published format (throughput only)",
            "load = 1-minute load average before / after each row; the machine may be shared",
        ],
    }
    args.out.mkdir(parents=True, exist_ok=True)
    report = json.dumps(doc, indent=2) + "\n"
    write_text_atomic(args.out / "learned_benchmark.json", report, force=True, recognise=ours)
    md = [
        TITLE,
        "",
        f"`{doc['command']}` on {doc['machine']['platform']}, {doc['machine']['cpu_count']} cores, torch "
        f"{doc['machine']['torch']} ({doc['machine']['torch_threads']} threads). Random weights in each "
        "published format (speed does not depend on the values). Medians of the repeats after one "
        "warm-up, one batch of all frames; the yardstick is 20 float32 1024 x 1024 matmuls timed just "
        "before each row; load = 1-minute load average before / after the row.",
        "",
        "| method | device | input | params | descriptor | frames/s | ms/frame | / yardstick | load |",
        "|---|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        md.append(
            f"| {r['label']} | {r['device']} | {r['input']} | {r['params'] / 1e6:.1f} M "
            f"| {r['descriptor']} | "
            f"{r['frames_per_s']:.2f} | {r['ms_per_frame']:.0f} | {r['ratio_to_yardstick']:.1f} | "
            f"{r['load_before']:.1f} / {r['load_after']:.1f} |"
        )
    if doc["machine"]["cuda"] is None:
        md += ["", "No GPU on this machine: no CUDA rows (they are added when torch sees one)."]
    write_text_atomic(args.out / "learned_benchmark.md", "\n".join(md) + "\n", force=True, recognise=ours)


if __name__ == "__main__":
    main()
