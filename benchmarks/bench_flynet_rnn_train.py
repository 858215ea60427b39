"""flynet+rnn training at N = 1 000: fp32 (the default), bf16 (opt-in), and the previous path, in one run.

The synthetic route with N = 1 000 places (``get_dataset("synthetic", n=1000)``), FNA codes of
its reference traverse, then, alternating, ``repeats`` times each:

- **flynet+rnn training, fp32**: ``FlyNetRNN.fit`` as a run calls it (the paper's 200 epochs, lr
  0.001, window 10, FC 1 000, RNN 512, seed 0): the recurrence's backward written out, the input
  projection once per frame (:mod:`vprbench.algorithms.rnn_windows`);
- **flynet+rnn training, bf16**: the same with ``precision=bf16`` (only where the CPU has native bf16);
- **yardstick: autograd path**: the same network from the same seed trained by autograd through
  ``net(causal_windows(...))`` with multi-tensor Adam (flynet+rnn's training before the written-out
  backward).

Beside them: the rate of a plain ``torch.mm`` 1000 x 512 x 512 loop in the same process (the
ceiling of the recurrence's products), each row's achieved GFLOP/s (the FLOPs of its path counted
from the shapes), a forward / backward / optimizer split of one epoch, the largest weight change
of fp32 and bf16 against the yardstick after the full training, and the load average before and
after every run. Medians of the repeats.

    .venv/bin/python benchmarks/bench_flynet_rnn_train.py              # 3 repeats each
    .venv/bin/python benchmarks/bench_flynet_rnn_train.py --repeats 5 --threads 1
    .venv/bin/python benchmarks/bench_flynet_rnn_train.py --repeats 1 --epochs 2 --output /tmp/x  # try it

Writes reports/flynet_rnn_training.md and reports/flynet_rnn_training.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from vprbench.core.output import write_text_atomic
from vprbench.results.schema import report_document

ROOT = Path(__file__).resolve().parent.parent
N = 1000
TARGET_S = 15.0
TITLE = "# flynet+rnn training, N = 1 000"
FP32, BF16, YARD = (
    "flynet+rnn training, fp32 (default)",
    "flynet+rnn training, bf16",
    "yardstick: autograd path",
)


def epoch_flops(n: int, n_in: int, fc: int, units: int, window: int, per_frame: bool) -> float:
    """FLOPs of one training epoch (forward and backward matrix products; elementwise work left out)."""
    rows = n + window - 1 if per_frame else n * window  # rows of the input projection
    combine = 3 * 2 * units * fc * n_in  # W_ih @ W_fc and its two gradients
    projection = 2 * 2 * rows * n_in * units  # forward and its weight gradient
    recurrence = 3 * (window - 1) * 2 * n * units * units  # forward, dh and dW
    output = 3 * 2 * n * units * n  # forward, dh and dW of Linear(units, n)
    return float(combine + projection + recurrence + output)


def mm_rate(seconds: float = 2.0) -> float:
    """GFLOP/s of a plain fp32 ``torch.mm`` 1000 x 512 x 512 loop (the recurrence's step)."""
    import torch

    a, b, c = torch.randn(N, 512), torch.randn(512, 512), torch.empty(N, 512)
    for _ in range(10):
        torch.mm(a, b, out=c)
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        torch.mm(a, b, out=c)
        count += 1
    return 2 * N * 512 * 512 * count / (time.perf_counter() - start) / 1e9


def autograd_training(method, codes: np.ndarray) -> dict[str, np.ndarray]:
    """The yardstick: flynet+rnn's network trained by autograd through its forward on the windows."""
    from vprbench.algorithms.rnn_windows import reference_training
    from vprbench.api.torchtrain import rnn_classifier

    o = method.opts
    net = rnn_classifier(o.fna_units, N, o.rnn_units, N, method.seed, "cpu")
    reference_training(net, method.windows(codes), o.epochs, o.lr)
    return {k: v.detach().numpy() for k, v in net.state_dict().items()}


def epoch_split(method, codes: np.ndarray, epochs: int = 5) -> dict[str, float]:
    """Median seconds of the forward, backward and Adam step of one fp32 epoch (after one untimed)."""
    import torch

    from vprbench.api.torchtrain import rnn_classifier

    o = method.opts
    net = rnn_classifier(o.fna_units, N, o.rnn_units, N, method.seed, "cpu")
    x, labels, loss = torch.from_numpy(codes.astype(np.float32)), torch.arange(N), torch.nn.CrossEntropyLoss()
    opt = torch.optim.Adam(net.parameters(), lr=o.lr, foreach=True)
    split: dict[str, list[float]] = {"forward": [], "backward": [], "optimizer": []}
    for i in range(epochs + 1):
        t0 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        value = loss(net.forward_windows(x, o.window), labels)
        t1 = time.perf_counter()
        value.backward()
        t2 = time.perf_counter()
        opt.step()
        t3 = time.perf_counter()
        if i:
            for key, s in zip(split, (t1 - t0, t2 - t1, t3 - t2)):
                split[key].append(s)
    return {key: float(np.median(v)) for key, v in split.items()}


def timed(fn) -> tuple[dict, object]:
    load0, start, cpu0 = list(os.getloadavg()), time.perf_counter(), time.process_time()
    out = fn()
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu0
    return {"seconds": seconds, "cpu_s": cpu, "load_before": load0, "load_after": list(os.getloadavg())}, out


def max_change(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> float:
    return max(float(np.abs(got[k] - want[k]).max()) for k in want)


def main() -> None:
    import torch

    from vprbench.algorithms.rnn_windows import reference_training
    from vprbench.api.torchtrain import native_bf16, rnn_classifier
    from vprbench.core.registry import get_dataset, get_method
    from vprbench.data.images import load_traverse
    from vprbench.results.provenance import provenance

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch's default)")
    parser.add_argument("--epochs", type=int, default=200, help="epochs (200: the paper's; fewer to try it)")
    parser.add_argument("--output", type=Path, default=ROOT / "reports")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    command = ("python benchmarks/bench_flynet_rnn_train.py " + " ".join(sys.argv[1:])).strip()
    info = {**provenance(), "torch_threads": torch.get_num_threads(), "load_average_start": os.getloadavg()}
    info["native_bf16"] = native_bf16()

    pair = get_dataset("synthetic", n=N).pair()
    method = get_method("flynet+rnn", seed=0, epochs=args.epochs)
    codes = method.extract(load_traverse(pair.reference, method.preprocess()), pair.reference, "reference")
    contenders = {FP32: method}
    if info["native_bf16"]:
        contenders[BF16] = get_method("flynet+rnn", seed=0, epochs=args.epochs, precision="bf16")
    runs: dict[str, list[dict]] = {name: [] for name in [*contenders, YARD]}
    change: dict[str, float] = {}
    mm_rates = []
    split = epoch_split(method, codes)  # also the untimed warm-up of the written-out path
    reference_training(
        rnn_classifier(method.opts.fna_units, N, method.opts.rnn_units, N, 0, "cpu"),
        method.windows(codes),
        1,
        method.opts.lr,
    )  # and of the yardstick's
    for i in range(args.repeats):
        print(f"  repeat {i + 1}/{args.repeats}", file=sys.stderr, flush=True)
        mm_rates.append(mm_rate())
        run, want = timed(lambda: autograd_training(method, codes))
        runs[YARD].append(run)
        for name, m in contenders.items():
            run, _ = timed(lambda: m.fit(codes))  # noqa: B023 (called at once)
            runs[name].append(run)
            change[name] = max_change(m.weights(), want)
    info["load_average_end"] = os.getloadavg()

    o = method.opts
    flops = {
        FP32: epoch_flops(N, o.fna_units, N, o.rnn_units, o.window, per_frame=True) * o.epochs,
        YARD: epoch_flops(N, o.fna_units, N, o.rnn_units, o.window, per_frame=False) * o.epochs,
    }
    flops[BF16] = flops[FP32]
    rows = []
    for name, rr in runs.items():
        secs = [r["seconds"] for r in rr]
        median = float(np.median(secs))
        rows.append(
            {
                "row": name,
                "median_s": median,
                "median_cpu_s": float(np.median([r["cpu_s"] for r in rr])),
                "seconds_all": secs,
                "gflop": flops[name] / 1e9,
                "gflop_per_s": flops[name] / median / 1e9,
                "max_weight_change_vs_yardstick": change.get(name, 0.0),
                "runs": rr,
            }
        )
    by = {r["row"]: r for r in rows}
    ceiling = float(np.median(mm_rates))
    result = {
        "n": N,
        "epochs": o.epochs,
        "rows": rows,
        "mm_1000x512x512_gflop_per_s": ceiling,
        "fp32_epoch_split_s": split,
        "speed_up_fp32": by[YARD]["median_s"] / by[FP32]["median_s"],
        "speed_up_bf16": by[YARD]["median_s"] / by[BF16]["median_s"] if BF16 in by else None,
        "fp32_floor_s_at_mm_rate": flops[FP32] / ceiling / 1e9,
        "target_s": TARGET_S,
        # the target is for the paper's 200 epochs; a shorter try says nothing about it
        "meets_target": by[FP32]["median_s"] <= TARGET_S if o.epochs == 200 else None,
    }
    write_reports(args.output, result, info, command)
    print((args.output / "flynet_rnn_training.md").read_text())


def ours(path: Path) -> bool:
    """A report this script wrote earlier (replaced on a rerun; any other file is never touched)."""
    text = path.read_text(errors="replace")[:4096]
    return text.startswith(TITLE) or '"report": "flynet_rnn_training"' in text


def write_reports(out: Path, result: dict, info: dict, command: str) -> None:
    loads = ", ".join(f"{x:.2f}" for x in info["load_average_start"])
    loads_end = ", ".join(f"{x:.2f}" for x in info["load_average_end"])
    split = result["fp32_epoch_split_s"]
    fp32 = result["rows"][0]
    lines = [
        TITLE,
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {info['cpu']}, {info['cpu_count']} cores (torch threads {info['torch_threads']}, native "
        f"bf16 {'yes' if info['native_bf16'] else 'no'}); Python {info['python']}, torch {info['torch']}; "
        f"git {info['git_commit']}; {info['date']}. Load average (1, 5, 15 min) at start {loads}, at end "
        f"{loads_end}: where it exceeds the cores the machine was shared, so compare the rows (alternated "
        "in the same run) and the CPU seconds, not the wall seconds alone.",
        "",
        f"The synthetic route's {result['n']} reference frames, FNA codes, {result['epochs']} full-batch "
        "Adam epochs (window 10, FC 1 000, RNN 512, lr 0.001, seed 0). GFLOP: the matrix products of "
        "each path, counted from the shapes (forward and backward).",
        "",
        "| row | median wall | median CPU | all runs (wall) | GFLOP | GFLOP/s | max abs weight change "
        "vs yardstick | load before each run (1 min) |",
        "|---|---:|---:|---|---:|---:|---:|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['row']} | {r['median_s']:.1f} s | {r['median_cpu_s']:.1f} s | "
            + ", ".join(f"{s:.1f}" for s in r["seconds_all"])
            + f" | {r['gflop']:,.0f} | {r['gflop_per_s']:.0f} | {r['max_weight_change_vs_yardstick']:.2g} | "
            + ", ".join(f"{x['load_before'][0]:.2f}" for x in r["runs"])
            + " |"
        )
    bf16 = result["speed_up_bf16"]
    lines += [
        "",
        f"Plain `torch.mm` 1000 x 512 x 512 in the same process (median of the repeats): "
        f"{result['mm_1000x512x512_gflop_per_s']:.0f} GFLOP/s; at that rate fp32's products alone take "
        f"{result['fp32_floor_s_at_mm_rate']:.1f} s. One fp32 epoch (median of 5): forward "
        f"{split['forward'] * 1e3:.0f} ms, backward {split['backward'] * 1e3:.0f} ms, Adam "
        f"{split['optimizer'] * 1e3:.0f} ms.",
        "",
        f"Speed-up against the yardstick: fp32 {result['speed_up_fp32']:.2f}x"
        + (f", bf16 {bf16:.2f}x" if bf16 else "")
        + f". Target {result['target_s']:.0f} s for the default (fp32): "
        + (
            "not judged (it is for the paper's 200 epochs)."
            if result["meets_target"] is None
            else "met."
            if result["meets_target"]
            else f"NOT met, by {fp32['median_s'] / result['target_s']:.1f}x: the products are "
            f"{fp32['gflop']:,.0f} GFLOP, which in {result['target_s']:.0f} s need "
            f"{fp32['gflop'] / result['target_s']:.0f} GFLOP/s sustained."
        ),
        "",
    ]
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "flynet_rnn_training.md", "\n".join(lines), force=True, recognise=ours)
    doc = report_document("flynet_rnn_training", command, result, machine=info)
    text = json.dumps(doc, indent=2) + "\n"
    write_text_atomic(out / "flynet_rnn_training.json", text, force=True, recognise=ours)


if __name__ == "__main__":
    main()
