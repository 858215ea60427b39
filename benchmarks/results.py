"""The README's results table: every built-in method on the embedded Nordland and Gardens Point pairs.

Usage: python benchmarks/results.py [--gardens ../shared/data/gardens_point_walking] [--out reports]

Runs ``vprbench compare`` once per pair (through the CLI, as a user would) and writes
``reports/results.md`` (auc_pr / recall@1 / recall@100%precision per method and pair, with the
commands) and ``reports/results.json``. Timings are not the point here (see the benchmarks), so each
method runs once without warm-up.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

METHODS = ["sad", "seqslam", "flynet", "flynet+seqslam", "flynet+rnn", "flynet+cann", "mpf", "prior"]


def pairs(gardens: str) -> list[tuple[str, list[str]]]:
    gp = ["--dataset", "gardens-point", "--root", gardens]
    return [
        (
            "nordland-100 summer → fall",
            ["--dataset", "nordland-100", "--reference", "summer", "--query", "fall"],
        ),
        (
            "nordland-100 summer → winter",
            ["--dataset", "nordland-100", "--reference", "summer", "--query", "winter"],
        ),
        (
            "gardens-point day_right → night_right",
            gp + ["--reference", "day_right", "--query", "night_right"],
        ),
        ("gardens-point day_left → night_right", gp + ["--reference", "day_left", "--query", "night_right"]),
        ("gardens-point day_left → day_right", gp + ["--reference", "day_left", "--query", "day_right"]),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--gardens", default="../shared/data/gardens_point_walking")
    parser.add_argument("--out", default="reports")
    parser.add_argument("--methods", nargs="*", default=METHODS)
    args = parser.parse_args()
    exe = str(Path(sys.executable).with_name("vprbench"))
    results, commands = {}, []
    with tempfile.TemporaryDirectory() as tmp:
        for label, options in pairs(args.gardens):
            out = Path(tmp) / label.replace(" ", "_").replace("→", "to")
            cmd = [
                exe,
                "compare",
                *sum((["--method", m] for m in args.methods), []),
                *options,
                "--warmup",
                "0",
                "--output",
                str(out),
            ]
            shown = "vprbench " + " ".join(cmd[1:-2])
            commands.append(shown)
            print(shown, flush=True)
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            for folder in sorted(p for p in out.iterdir() if (p / "metrics.json").is_file()):
                m = json.loads((folder / "metrics.json").read_text())
                results.setdefault(label, {})[m["method"]] = {
                    k: m[k]
                    for k in ("auc_pr", "recall_at_1", "recall_at_100_precision", "n_queries", "n_unmatched")
                }
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    from vprbench.schema import report_document

    (out_dir / "results.json").write_text(
        json.dumps(
            report_document(
                "results", "python benchmarks/results.py", results, notes=[f"ran: {c}" for c in commands]
            ),
            indent=2,
        )
        + "\n"
    )
    labels = list(results)
    lines = [
        "# Results: auc_pr / recall@1 / recall@100%precision",
        "",
        "Each pair at its dataset's default tolerance (±2 frames); seed 0. Produced by "
        "`python benchmarks/results.py`, which ran:",
        "",
        "```sh",
        *commands,
        "```",
        "",
        "| method | " + " | ".join(labels) + " |",
        "|---" * (len(labels) + 1) + "|",
    ]
    for method in args.methods:
        cells = []
        for label in labels:
            r = results[label].get(method)
            cells.append(
                "–"
                if r is None
                else f"{r['auc_pr']:.3f} / {r['recall_at_1']:.3f} / {r['recall_at_100_precision']:.3f}"
            )
        lines.append(f"| `{method}` | " + " | ".join(cells) + " |")
    (out_dir / "results.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out_dir / 'results.md'}")


if __name__ == "__main__":
    main()
