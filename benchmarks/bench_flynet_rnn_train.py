"""flynet+rnn training at N = 1 000 against the first training path, in the same run.

The synthetic route with N = 1 000 places (``get_dataset("synthetic", n=1000)``), FNA codes of
its reference traverse, then, alternating, ``repeats`` times each:

- **flynet+rnn training**: ``FlyNetRNN.fit`` as a run calls it (the paper's 200 epochs, lr 0.001,
  window 10, FC 1 000, RNN 512, seed 0);
- **yardstick**: the same network from the same seed trained as it was first written (each step
  sliced out of the input projection, Adam's per-tensor loop).

Both trained networks are compared weight for weight (they must be bit-identical). Medians of the
repeats, the load average before and after each run.

    .venv/bin/python benchmarks/bench_flynet_rnn_train.py              # 3 repeats each
    .venv/bin/python benchmarks/bench_flynet_rnn_train.py --repeats 5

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

from vprbench.results.schema import report_document

ROOT = Path(__file__).resolve().parent.parent
N = 1000
TARGET_S = 15.0


def sliced_forward(net, x):
    """The network's forward as first written: the input projection sliced per step."""
    import torch

    r = net.rnn
    u = x @ (r.weight_ih_l0 @ net.fc.weight).T + (r.bias_ih_l0 + r.bias_hh_l0)
    h = torch.tanh(u[:, 0])
    for t in range(1, u.shape[1]):
        h = torch.tanh(u[:, t] + h @ r.weight_hh_l0.T)
    return net.out(h)


def train_first_path(method, codes: np.ndarray) -> dict[str, np.ndarray]:
    """Train flynet+rnn's network as first written (sliced steps, per-tensor Adam); its weights."""
    import torch

    from vprbench.api.torchtrain import rnn_classifier

    o = method.opts
    net = rnn_classifier(o.fna_units, N, o.rnn_units, N, method.seed, "cpu")
    x, labels, loss = method.windows(codes), torch.arange(N), torch.nn.CrossEntropyLoss()
    opt = torch.optim.Adam(net.parameters(), lr=o.lr, foreach=False)
    net.train()
    for _ in range(o.epochs):
        opt.zero_grad(set_to_none=True)
        loss(sliced_forward(net, x), labels).backward()
        opt.step()
    return {k: v.detach().numpy() for k, v in net.state_dict().items()}


def timed(fn) -> tuple[float, list[float], list[float], object]:
    load0 = list(os.getloadavg())
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, load0, list(os.getloadavg()), out


def main() -> None:
    import torch

    from vprbench.core.registry import get_dataset, get_method
    from vprbench.data.images import load_traverse
    from vprbench.results.provenance import provenance

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output", type=Path, default=ROOT / "reports")
    args = parser.parse_args()
    command = ("python benchmarks/bench_flynet_rnn_train.py " + " ".join(sys.argv[1:])).strip()
    info = {**provenance(), "torch_threads": torch.get_num_threads(), "load_average_start": os.getloadavg()}

    pair = get_dataset("synthetic", n=N).pair()
    method = get_method("flynet+rnn", seed=0)
    codes = method.extract(load_traverse(pair.reference, method.preprocess()), pair.reference, "reference")
    runs: dict[str, list[dict]] = {"flynet+rnn training": [], "yardstick: first training path": []}
    identical = True
    for i in range(args.repeats):
        print(f"  repeat {i + 1}/{args.repeats}", file=sys.stderr, flush=True)
        s, l0, l1, want = timed(lambda: train_first_path(method, codes))
        runs["yardstick: first training path"].append({"seconds": s, "load_before": l0, "load_after": l1})
        s, l0, l1, _ = timed(lambda: method.fit(codes))
        runs["flynet+rnn training"].append({"seconds": s, "load_before": l0, "load_after": l1})
        got = method.weights()
        identical &= sorted(got) == sorted(want) and all(np.array_equal(got[k], want[k]) for k in want)
    info["load_average_end"] = os.getloadavg()

    rows = []
    for name, rr in runs.items():
        secs = [r["seconds"] for r in rr]
        rows.append({"row": name, "median_s": float(np.median(secs)), "seconds_all": secs, "runs": rr})
    new, old = rows[0]["median_s"], rows[1]["median_s"]
    result = {
        "n": N,
        "epochs": method.opts.epochs,
        "rows": rows,
        "speed_up": old / new,
        "bit_identical_weights": bool(identical),
        "target_s": TARGET_S,
        "meets_target": new <= TARGET_S,
    }
    write_reports(args.output, result, info, command)
    print((args.output / "flynet_rnn_training.md").read_text())


def write_reports(out: Path, result: dict, info: dict, command: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    loads = ", ".join(f"{x:.2f}" for x in info["load_average_start"])
    loads_end = ", ".join(f"{x:.2f}" for x in info["load_average_end"])
    lines = [
        f"# flynet+rnn training, N = {result['n']:,}".replace(",000", " 000"),
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {info['cpu']}, {info['cpu_count']} cores (torch threads {info['torch_threads']}); "
        f"Python {info['python']}, torch {info['torch']}; git {info['git_commit']}; {info['date']}. "
        f"Load average (1, 5, 15 min) at start {loads}, at end {loads_end}: the machine was shared, "
        "so compare the two rows (alternated in the same run), not the seconds alone.",
        "",
        f"The synthetic route's {result['n']} reference frames, FNA codes, {result['epochs']} full-batch "
        "Adam epochs (window 10, FC 1 000, RNN 512, lr 0.001, seed 0).",
        "",
        "| row | median | all runs | load before each run (1 min) |",
        "|---|---:|---|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['row']} | {r['median_s']:.1f} s | "
            + ", ".join(f"{s:.1f}" for s in r["seconds_all"])
            + " | "
            + ", ".join(f"{x['load_before'][0]:.2f}" for x in r["runs"])
            + " |"
        )
    lines += [
        "",
        f"Speed-up: {result['speed_up']:.2f}x. Trained weights bit-identical to the first path: "
        f"{'yes' if result['bit_identical_weights'] else 'NO'}. Target {result['target_s']:.0f} s: "
        f"{'met' if result['meets_target'] else 'NOT met'}.",
        "",
    ]
    (out / "flynet_rnn_training.md").write_text("\n".join(lines))
    doc = report_document("flynet_rnn_training", command, result, machine=info)
    (out / "flynet_rnn_training.json").write_text(json.dumps(doc, indent=2) + "\n")


if __name__ == "__main__":
    main()
