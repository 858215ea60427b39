"""The FlyNet paper's Table I (model sizes) and Table III (processing time) for this implementation.

Table I: layers, parameters and neurons of each FlyNet method for N = 1 000 places, from the
methods' ``model_size``, next to the paper's. Table III: every FlyNet method next to ``seqslam``
and ``sad`` on the synthetic route with N = 1 000 places (``get_dataset("synthetic", n=1000)``),
timed by the harness (``vprbench.runner.run_method``): extract (reference + training + query),
match, and per query = (extract + match) / 1 000 as in the paper, medians over repeats after a
warm-up (flynet+rnn, whose training takes minutes on 2 cores, runs ``--rnn-repeats`` times with
no warm-up). Decoding is reported apart. Then FlyNet+CANN's throughput after training: with the
model trained once, ``extract(query) + match`` over all 1 000 queries, median of ``--repeats``.

    .venv/bin/python benchmarks/bench_flynet.py                 # 3 repeats (rnn: 1)
    .venv/bin/python benchmarks/bench_flynet.py --repeats 5 --rnn-repeats 3 --device cpu

Writes reports/flynet_table1.md, reports/flynet_table3.md and reports/flynet_table3.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from vprbench.schema import report_document

ROOT = Path(__file__).resolve().parent.parent
FAMILY = ("flynet", "flynet+seqslam", "flynet+rnn", "flynet+cann")
OTHERS = ("seqslam", "sad")
PAPER_TABLE1 = {"flynet": (2, "64k", 1064), "flynet+rnn": (4, "1.3M", 2576), "flynet+cann": (3, "72k", 2066)}
PAPER_TABLE3 = {
    "flynet+cann": ("35s", "25s", "0.06s (16.66 Hz)"),
    "seqslam": ("50s", "40s", "0.09s (11.11 Hz)"),
}
N = 1000
TARGET_QPS = 1000.0


def machine(device: str) -> dict:
    import torch

    from vprbench.provenance import provenance

    info = provenance()
    info.update(
        {
            "torch_threads": torch.get_num_threads(),
            "device": device,
            "gpu": torch.cuda.get_device_name(0) if device.startswith("cuda") else None,
            "load_average_start": list(os.getloadavg()),
        }
    )
    return info


def table1() -> list[dict]:
    from vprbench.registry import get_method

    rows = []
    for name in FAMILY:
        size = get_method(name).model_size(N)
        paper = PAPER_TABLE1.get(name)
        rows.append(
            {
                "method": name,
                **size,
                "paper": None
                if paper is None
                else {"layers": paper[0], "params": paper[1], "neurons": paper[2]},
            }
        )
    return rows


def table3(repeats: int, rnn_repeats: int, device: str) -> list[dict]:
    from vprbench.registry import get_dataset, method_class
    from vprbench.runner import run_method

    pair = get_dataset("synthetic", n=N).pair()
    rows = []
    for name in FAMILY + OTHERS:
        config = {"device": device} if "device" in method_class(name).default_config else {}
        reps, warm = (rnn_repeats, 0) if name == "flynet+rnn" else (repeats, 1)
        print(f"  {name}: {warm} warm-up + {reps} timed runs", file=sys.stderr, flush=True)
        run = run_method(name, config, pair, seed=0, repeats=reps, warmup=warm)
        t = run.timing
        rows.append(
            {
                "method": name,
                "label": run.method.label,
                "repeats": reps,
                "warmup": warm,
                "extract_s": t["extract_s"],
                "match_s": t["match_s"],
                "per_query_s": t["per_query_s"],
                "queries_per_s": 1.0 / t["per_query_s"],
                "decode_s": t["decode_s"],
                "spread": t["spread"],
                "stages": {k: v["median"] for k, v in t["stages"].items()},
                "auc_pr": run.metrics["auc_pr"],
                "recall_at_1": run.metrics["recall_at_1"],
                "recall_at_100_precision": run.metrics["recall_at_100_precision"],
                "model": run.model,
            }
        )
    return rows


def cann_throughput(repeats: int, device: str) -> dict:
    """Queries/s of flynet+cann after training: extract(query) + match, median of repeats."""
    import numpy as np

    from vprbench.images import load_traverse
    from vprbench.registry import get_dataset, get_method

    pair = get_dataset("synthetic", n=N).pair()
    method = get_method("flynet+cann", seed=0, device=device)
    prep = method.preprocess()
    ref_img, qry_img = load_traverse(pair.reference, prep), load_traverse(pair.query, prep)
    ref = method.extract(ref_img, pair.reference, "reference")
    method.fit(ref)
    method.match(ref, method.extract(qry_img, pair.query, "query"))  # warm-up
    total, cann = [], []
    for _ in range(repeats):
        method.timer.times.clear()
        start = time.perf_counter()
        with method.timer("match"):
            method.match(ref, method.extract(qry_img, pair.query, "query"))
        total.append(time.perf_counter() - start)
        cann.append(method.timer.times["match/cann"])
    med, med_cann = float(np.median(total)), float(np.median(cann))
    return {
        "n_query": len(pair.query),
        "repeats": repeats,
        "seconds_median": med,
        "seconds_all": total,
        "queries_per_s": len(pair.query) / med,
        "cann_only_queries_per_s": len(pair.query) / med_cann,
        "target_queries_per_s": TARGET_QPS,
        "meets_target": len(pair.query) / med > TARGET_QPS,
    }


def fmt_s(x: float) -> str:
    return f"{x * 1e3:.1f} ms" if x < 1 else f"{x:.2f} s"


def write_reports(out: Path, t1: list[dict], t3: list[dict], qps: dict, info: dict, command: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# FlyNet Table I counterpart: model sizes for N = 1 000 places",
        "",
        f"Command: `{command}` (sizes come from each method's `model_size(1000)`; "
        "`vprbench info METHOD --n-ref 1000` shows the same).",
        "",
        "| method | layers | params | neurons | trainable | fixed (pre-assigned) "
        "| paper: layers / params / neurons |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in t1:
        p = r["paper"]
        paper = "not in Table I" if p is None else f"{p['layers']} / {p['params']} / {p['neurons']}"
        lines.append(
            f"| {r['method']} | {r['layers']} | {r['params']:,} | {r['neurons']:,} | "
            f"{r['trainable_params']:,} | {r['fixed_params']:,} | {paper} |"
        )
    lines += [
        "",
        "How the counts are made:",
        "",
        "- Neurons exclude the 2 048 input pixels: FNA 64 + one output unit per place (+ 512 "
        "recurrent units and an FC(1 000) layer for FlyNet+RNN; + the CANN's N place units, "
        "1 velocity unit and 1 global-inhibition unit for FlyNet+CANN).",
        "- FlyNet: the FNA has no trainable weights (its 64 x 204 binary connections are drawn, "
        "not learnt); the FC layer has 64 x N weights and no bias: 64 000.",
        "- FlyNet+RNN: FC 64 x 1 000 (no bias) + RNN 1 000 x 512 + 512 x 512 + 2 x 512 biases "
        "(torch's b_ih and b_hh) + output FC 512 x 1 000 + 1 000 biases = 1 352 168, which the paper "
        "gives as 1.3M (1.35M truncated; without any bias it would be 1 350 144).",
        "- FlyNet+CANN: FlyNet's 64 000 trainable weights + the CANN's pre-assigned ones: the banded "
        "local weights (5 taps per place, fewer at the two ends: 4 994), FC -> place injection (1 000), "
        "place -> global inhibition (1 000) and global inhibition -> place (1 000) = 7 994; total "
        "71 994 = 72k. The shift-and-copy movement is an operation, not weights. The paper does not "
        "say how it counted; this count comes to the same 72k and 2 066.",
        "- FlyNet+SeqSLAM is not in Table I: SeqSLAM adds no weights.",
        "",
    ]
    (out / "flynet_table1.md").write_text("\n".join(lines))

    lines = [
        "# FlyNet Table III counterpart: processing time, synthetic route, N = 1 000",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {info['cpu']}, {info['cpu_count']} cores (torch threads {info['torch_threads']}), "
        f"device {info['device']}{' (' + info['gpu'] + ')' if info['gpu'] else ''}; Python {info['python']}, "
        f"numpy {info['numpy']}, torch {info['torch']}; git {info['git_commit']}; {info['date']}. "
        f"Load average at start: {', '.join(f'{x:.2f}' for x in info['load_average_start'])} "
        "(the machine is shared, so timings are noisy).",
        "",
        "Extract = reference features + training + query features; match = scoring + temporal "
        "back end; per query = (extract + match) / 1 000, as the paper's Table III. Medians over the "
        "timed runs (after one warm-up, except flynet+rnn); decoding (rendering the synthetic "
        "frames) is not included.",
        "",
        "| method | extract | match | per query | queries/s | runs | auc_pr | recall@1 "
        "| paper (GPU / MATLAB CPU) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in t3:
        paper = PAPER_TABLE3.get(r["method"])
        paper = " / ".join(paper) if paper else ""
        lines.append(
            f"| {r['method']} | {fmt_s(r['extract_s'])} | {fmt_s(r['match_s'])} | "
            f"{fmt_s(r['per_query_s'])} | {r['queries_per_s']:,.0f} | {r['repeats']} | "
            f"{r['auc_pr']:.3f} | {r['recall_at_1']:.3f} | {paper} |"
        )
    train = {r["method"]: r["stages"].get("extract/train") for r in t3}
    lines += [
        "",
        "Training time inside extract (median): "
        + ", ".join(f"{k} {fmt_s(v)}" for k, v in train.items() if v),
        "",
        "## FlyNet+CANN after training",
        "",
        f"With the model trained once, `extract(query) + match` for all {qps['n_query']} queries "
        f"(FNA codes, FC softmax, CANN filtering): median {fmt_s(qps['seconds_median'])} over "
        f"{qps['repeats']} runs = **{qps['queries_per_s']:,.0f} queries/s** (target: over "
        f"{qps['target_queries_per_s']:,.0f}; {'met' if qps['meets_target'] else 'NOT met'}). "
        f"The CANN alone runs at {qps['cann_only_queries_per_s']:,.0f} queries/s. The paper reports "
        "16.66 Hz for FlyNet+CANN on a GTX 1080 Ti, training included in its 35 s of feature extraction.",
        "",
    ]
    (out / "flynet_table3.md").write_text("\n".join(lines))
    (out / "flynet_table3.json").write_text(
        json.dumps(
            report_document(
                "flynet_tables",
                command,
                {"n": N, "table1": t1, "table3": t3, "cann_after_training": qps},
                machine=info,
            ),
            indent=2,
        )
        + "\n"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rnn-repeats", type=int, default=1)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--output", type=Path, default=ROOT / "reports")
    args = parser.parse_args()
    command = "python benchmarks/bench_flynet.py " + " ".join(sys.argv[1:])
    info = machine(args.device)
    print("Table I", file=sys.stderr)
    t1 = table1()
    print("Table III", file=sys.stderr)
    t3 = table3(args.repeats, args.rnn_repeats, args.device)
    print("FlyNet+CANN throughput", file=sys.stderr)
    qps = cann_throughput(max(args.repeats, 5), args.device)
    write_reports(args.output, t1, t3, qps, info, command.strip())
    print((args.output / "flynet_table3.md").read_text())


if __name__ == "__main__":
    main()
