"""The FlyNet paper's Table I (model sizes) and Table III (processing time) for this implementation.

Table I: layers, parameters and neurons of each FlyNet method for N = 1 000 places, from the
methods' ``model_size``, next to the paper's. Table III: every FlyNet method next to ``seqslam``
and ``sad`` on the synthetic route with N = 1 000 places (``get_dataset("synthetic", n=1000)``),
timed by the harness (``vprbench.run.runner.run_method``): extract (reference + training + query),
match, and per query = (extract + match) / 1 000 as in the paper, medians over repeats after a
warm-up (flynet+rnn, whose training takes minutes on 2 cores, runs ``--rnn-repeats`` times with
no warm-up). Decoding is reported apart. Then FlyNet+CANN's throughput after training: with the
model trained once, ``extract(query) + match`` over all 1 000 queries, median of ``--repeats``
(at least 5), beside the same stage with the CANN's NumPy steps and the CANN filter alone, all
interleaved in the same run; ``--cann-only`` measures only that.

    .venv/bin/python benchmarks/bench_flynet.py                 # 3 repeats (rnn: 1)
    .venv/bin/python benchmarks/bench_flynet.py --repeats 5 --rnn-repeats 3 --device cpu

    .venv/bin/python benchmarks/bench_flynet.py --cann-only --repeats 15

Writes reports/flynet_table1.md, reports/flynet_table3.md and reports/flynet_table3.json
(``--cann-only``: reports/flynet_cann_speed.md and .json).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from vprbench.core.output import write_text_atomic
from vprbench.results.schema import report_document

ROOT = Path(__file__).resolve().parent.parent
FAMILY = ("flynet", "flynet+seqslam", "flynet+rnn", "flynet+cann")
OTHERS = ("seqslam", "sad")
PAPER_TABLE1 = {"flynet": (2, "64k", 1064), "flynet+rnn": (4, "1.3M", 2576), "flynet+cann": (3, "72k", 2066)}
PAPER_TABLE3 = {
    "flynet+cann": ("35s", "25s", "0.06s (16.66 Hz)"),
    "seqslam": ("50s", "40s", "0.09s (11.11 Hz)"),
}
N = 1000
TARGET_QPS = 30_000.0


def machine(device: str) -> dict:
    import torch

    from vprbench.results.provenance import provenance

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
    from vprbench.core.registry import get_method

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
    from vprbench.core.registry import get_dataset, method_class
    from vprbench.run.runner import run_method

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
    """Queries/s of flynet+cann after training: extract(query) + match, median of repeats.

    Beside it, in the same run and interleaved with it (so they share the machine's load): the
    same stage on the NumPy code (``CANN.run(kernel="numpy")`` and NumPy ``top_k``, the
    yardstick) and the CANN filter alone on both paths; the two paths' results are compared bit
    for bit."""
    import numpy as np

    from vprbench.algorithms import cann as cann_module
    from vprbench.algorithms import ranking as method_module
    from vprbench.core.registry import get_dataset, get_method
    from vprbench.data.images import load_traverse

    pair = get_dataset("synthetic", n=N).pair()
    method = get_method("flynet+cann", seed=0, device=device)
    prep = method.preprocess()
    ref_img, qry_img = load_traverse(pair.reference, prep), load_traverse(pair.query, prep)
    ref = method.extract(ref_img, pair.reference, "reference")
    method.fit(ref)
    probs = method.probabilities(method.extract(qry_img, pair.query, "query"))
    cann = method.cann
    kernels = [cann_module.KERNEL] + (["numpy"] if cann_module.KERNEL != "numpy" else [])
    stage: dict[str, list[float]] = {k: [] for k in kernels}
    steps: dict[str, dict[str, list[float]]] = {k: {} for k in kernels}
    alone: dict[str, list[float]] = {k: [] for k in kernels}
    results = {}
    default, rank = cann_module.KERNEL, method_module._rank_kernel
    try:
        for rep in range(repeats + 1):  # the first round is a warm-up
            for kernel in kernels:
                cann_module.KERNEL = kernel
                method_module._rank_kernel = rank if kernel == "c" else None
                method.timer.times.clear()
                start = time.perf_counter()
                with method.timer("extract"):
                    codes = method.extract(qry_img, pair.query, "query")
                with method.timer("match"):
                    result = method.match(ref, codes)
                took = time.perf_counter() - start
                parts = method.timer.times
                split = {
                    "extract": parts["extract"],
                    "fc": parts["match/fc"],
                    "cann": parts["match/cann"],
                    "best_and_top_k": parts["match"] - parts["match/fc"] - parts["match/cann"],
                }
                start = time.perf_counter()
                cann.run(probs)
                took_alone = time.perf_counter() - start
                if rep:
                    stage[kernel].append(took)
                    alone[kernel].append(took_alone)
                    for name, seconds in split.items():
                        steps[kernel].setdefault(name, []).append(seconds)
                results[kernel] = result
    finally:
        cann_module.KERNEL, method_module._rank_kernel = default, rank
    n_query = len(pair.query)
    qps = {k: n_query / float(np.median(v)) for k, v in stage.items()}
    qps_alone = {k: n_query / float(np.median(v)) for k, v in alone.items()}
    first = results[kernels[0]]
    split_ms = {k: {name: 1e3 * float(np.median(v)) for name, v in steps[k].items()} for k in kernels}
    return {
        "n_query": n_query,
        "repeats": repeats,
        "kernel": kernels[0],
        "seconds_median": float(np.median(stage[kernels[0]])),
        "seconds_all": stage[kernels[0]],
        "queries_per_s": qps[kernels[0]],
        "cann_only_queries_per_s": qps_alone[kernels[0]],
        "steps_ms_median": split_ms[kernels[0]],
        "numpy_path": None
        if len(kernels) == 1
        else {
            "seconds_median": float(np.median(stage["numpy"])),
            "seconds_all": stage["numpy"],
            "queries_per_s": qps["numpy"],
            "cann_only_queries_per_s": qps_alone["numpy"],
            "speedup": qps[kernels[0]] / qps["numpy"],
            "steps_ms_median": split_ms["numpy"],
            "identical": all(
                np.array_equal(getattr(first, f), getattr(results["numpy"], f))
                for f in ("best", "confidence", "topk", "scores")
            ),
        },
        "target_queries_per_s": TARGET_QPS,
        "meets_target": qps[kernels[0]] >= TARGET_QPS,
        "load_average_end": list(os.getloadavg()),
    }


def load_words(info: dict) -> str:
    """How loaded the machine was at the start, in words (the 1-minute load against the cores)."""
    if info["load_average_start"][0] > info["cpu_count"]:
        return "more runnable work than cores: other work shared the machine and the timings are inflated"
    return "no more runnable work than cores at the start"


def cann_lines(qps: dict) -> list[str]:
    """The report's paragraph on FlyNet+CANN after training."""
    lines = [
        f"With the model trained once, `extract(query) + match` for all {qps['n_query']} queries "
        f"(FNA codes, FC softmax, CANN filtering, best match and top-k): median "
        f"{fmt_s(qps['seconds_median'])} over {qps['repeats']} runs = **{qps['queries_per_s']:,.0f} "
        f"queries/s** with the {'compiled' if qps['kernel'] == 'c' else 'NumPy'} CANN filter and top-k "
        f"(target: {qps['target_queries_per_s']:,.0f} or more; "
        f"{'met' if qps['meets_target'] else 'NOT met'}). The CANN filter alone runs at "
        f"{qps['cann_only_queries_per_s']:,.0f} queries/s.",
    ]
    ref = qps.get("numpy_path")
    if ref:
        lines += [
            "",
            "Yardstick, interleaved with it in the same run: the same stage on the NumPy code "
            f"(CANN.step per frame, NumPy top-k), {ref['queries_per_s']:,.0f} queries/s "
            f"(CANN alone {ref['cann_only_queries_per_s']:,.0f}); "
            f"the compiled path is {ref['speedup']:.2f}x faster, and its results (best match, "
            f"confidence, top-k, S) are {'bit-identical' if ref['identical'] else 'NOT identical'}.",
        ]
    lines += ["", "Median milliseconds per step (all 1 000 queries):", ""]
    lines += [
        "| path | FNA codes | FC softmax (torch) | CANN | best match + top-k |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, part in (("compiled", qps["steps_ms_median"]), ("NumPy", (ref or {}).get("steps_ms_median"))):
        if part:
            lines.append(
                f"| {label} | {part['extract']:.1f} | {part['fc']:.1f} | {part['cann']:.1f} "
                f"| {part['best_and_top_k']:.1f} |"
            )
    lines += [
        "",
        f"Load average at the end: {', '.join(f'{x:.2f}' for x in qps['load_average_end'])}. "
        "The paper reports 16.66 Hz for FlyNet+CANN on a GTX 1080 Ti, training included in its 35 s "
        "of feature extraction.",
    ]
    return lines


CANN_TITLE = "# FlyNet+CANN after training: queries per second"


def ours(path: Path) -> bool:
    """A CANN report this script wrote earlier (replaced on a rerun; any other file is never touched)."""
    text = path.read_text(errors="replace")[:4096]
    return text.startswith(CANN_TITLE) or '"report": "flynet_cann_speed"' in text


def write_cann_report(out: Path, qps: dict, info: dict, command: str) -> None:
    """reports/flynet_cann_speed.md and .json: the after-training throughput alone."""
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        f"{CANN_TITLE}, synthetic route, N = 1 000",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {info['cpu']}, {info['cpu_count']} cores (torch threads {info['torch_threads']}), "
        f"device {info['device']}; Python {info['python']}, numpy {info['numpy']}, torch {info['torch']}; "
        f"git {info['git_commit']}; {info['date']}. Load average at start: "
        f"{', '.join(f'{x:.2f}' for x in info['load_average_start'])} ({load_words(info)}; the two "
        "paths are interleaved so that they share the machine's load).",
        "",
        *cann_lines(qps),
        "",
    ]
    write_text_atomic(out / "flynet_cann_speed.md", "\n".join(lines), force=True, recognise=ours)
    document = report_document(
        "flynet_cann_speed", command, {"n": N, "cann_after_training": qps}, machine=info
    )
    text = json.dumps(document, indent=2) + "\n"
    write_text_atomic(out / "flynet_cann_speed.json", text, force=True, recognise=ours)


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
        f"({load_words(info)}).",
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
        *cann_lines(qps),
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
    parser.add_argument(
        "--cann-only",
        action="store_true",
        help="only FlyNet+CANN after training (reports/flynet_cann_speed.*), not Tables I and III",
    )
    args = parser.parse_args()
    threads = os.environ.get("OMP_NUM_THREADS")
    command = (f"OMP_NUM_THREADS={threads} " if threads else "") + "python benchmarks/bench_flynet.py "
    command += " ".join(sys.argv[1:])
    info = machine(args.device)
    if args.cann_only:
        write_cann_report(
            args.output, cann_throughput(max(args.repeats, 5), args.device), info, command.strip()
        )
        print((args.output / "flynet_cann_speed.md").read_text())
        return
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
