"""Freeze the metrics of every built-in method on two real pairs into tests/fixtures/builtin_metrics.json.

Usage: VPRBENCH_SHARED_DATA=/path/to/shared/data python scripts/freeze_metrics.py [--out PATH]

Each method runs through the public command line (``vprbench run``, the console script's entry point
called in this process, one thread, no warm-up) with its defaults and seed 0 on the embedded
Nordland-100 (FlyNet's Nordland-Subset-100, summer -> winter) and on the shared Gardens Point Walking
(day_left -> night_right), each at its dataset's default tolerance. A method that cannot run without
user files (weights, descriptors, a command) gets the files its conformance test uses
(``Method.conformance_config``: seeded random weights at a small input size, stand-in descriptors), and
the fixture records those options. Every key of the run's ``metrics.json`` but ``timing`` is kept at
full precision (this machine's paths as ``$WORKDIR``/``$PYTHON``); ``tests/methods/test_builtin_metrics.py``
runs the same and compares with ``==``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
FIXTURE = REPO / "tests" / "fixtures" / "builtin_metrics.json"
SHARED_DATA = Path(os.environ.get("VPRBENCH_SHARED_DATA", REPO.parent / "shared" / "data"))

#: the pairs frozen: dataset, its folder under the shared data ("" = embedded), reference and query
PAIRS: dict[str, dict[str, str]] = {
    "nordland-100": {"dataset": "nordland-100", "folder": "", "reference": "summer", "query": "winter"},
    "gardens-point": {
        "dataset": "gardens-point",
        "folder": "gardens_point_walking",
        "reference": "day_left",
        "query": "night_right",
    },
}

#: methods that need files the user supplies, so they run with their conformance-test files
NEEDS_FILES = (
    "cnn",
    "cosplace",
    "eigenplaces",
    "mixvpr",
    "netvlad",
    "external-command",
    "external-descriptors",
    "external-similarity",
)

#: options every run gets: one thread (BLAS sums in a fixed order on any machine), no warm-up
#: (timing only), no descriptor export (not a metric)
RUN_FLAGS = ("--seed", "0", "--threads", "1", "--warmup", "0", "--repeats", "1", "--no-descriptors")


def vprbench_command() -> list[str]:
    """The ``vprbench`` command of this Python's environment."""
    script = Path(sys.executable).with_name("vprbench")
    return (
        [str(script)]
        if script.is_file()
        else [sys.executable, "-c", "from vprbench.cli.main import main; main()"]
    )


def builtin_methods() -> list[str]:
    """Every registered method, as ``vprbench list methods --json`` gives them."""
    out = subprocess.run([*vprbench_command(), "list", "methods", "--json"], capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"vprbench list failed: {out.stderr.strip()}")
    return [m["name"] for m in json.loads(out.stdout)["methods"]]


def root(pair_name: str) -> str | None:
    """The pair's dataset folder under the shared data; None for an embedded dataset."""
    folder = PAIRS[pair_name]["folder"]
    return str(SHARED_DATA / folder) if folder else None


def data_missing(pair_name: str) -> str | None:
    """None when the pair's folders are there (or it is embedded), else why not."""
    spec, folder = PAIRS[pair_name], root(pair_name)
    if folder is None:
        return None
    if not (Path(folder) / spec["reference"]).is_dir() or not (Path(folder) / spec["query"]).is_dir():
        return f"shared data not found at {folder} (set VPRBENCH_SHARED_DATA)"
    return None


def file_options(method: str, pair_name: str, workdir: Path) -> dict[str, Any]:
    """The conformance test's options (and files, written under ``workdir``) for ``method``."""
    from vprbench.core.registry import get_dataset, method_class  # the registry, by name

    spec = PAIRS[pair_name]
    dataset = get_dataset(spec["dataset"], root=root(pair_name))
    pair = dataset.pair(spec["reference"], spec["query"])
    return method_class(method).conformance_config(workdir, pair)


def vprbench_main(args: list[str]) -> tuple[int, str]:
    """``vprbench ARGS`` in this process, through the console script's own entry point (so torch is
    imported once for all runs): the exit code and what it printed on stderr."""
    (entry,) = entry_points(group="console_scripts", name="vprbench")
    main, saved, err = entry.load(), sys.argv, io.StringIO()
    sys.argv = ["vprbench", *args]
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            main()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        sys.argv = saved
    return code, err.getvalue()


def run_one(method: str, pair_name: str, options: dict[str, Any], workdir: Path) -> dict[str, Any]:
    """``vprbench run`` of ``method`` on the pair; the run's metrics.json as written."""
    spec = PAIRS[pair_name]
    out = workdir / f"run-{method}-{pair_name}"
    sets = [arg for key, value in options.items() for arg in ("--set", f"method.{key}={value}")]
    where = ["--root", root(pair_name)] if root(pair_name) else []
    args = ["run", "--method", method, "--dataset", spec["dataset"], *where]
    args += [
        "--reference",
        spec["reference"],
        "--query",
        spec["query"],
        *RUN_FLAGS,
        *sets,
        "--output",
        str(out),
    ]
    code, err = vprbench_main(args)
    if code != 0:
        tail = err.strip().splitlines()[-1:]
        raise RuntimeError(f"{method} on {pair_name} exited {code}: {' '.join(tail)}")
    return json.loads((out / "metrics.json").read_text())


def portable(value: Any, workdir: Path) -> Any:
    """``value`` with this machine's paths (the run's folder, the Python running it) as placeholders."""
    text = json.dumps(value)
    for path, mark in ((str(workdir), "$WORKDIR"), (shlex.quote(sys.executable), "$PYTHON")):
        text = text.replace(json.dumps(path)[1:-1], mark)
    return json.loads(text)


def collect(pair_name: str, methods: list[str]) -> dict[str, Any]:
    """Every method on the pair: ``{method: {"options": ..., "metrics": ...}}``, the metrics without
    ``timing`` (measured, never equal twice) and with machine paths as placeholders."""
    runs: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="vprbench-freeze-") as tmp:
        for method in methods:
            workdir = Path(tmp) / method
            workdir.mkdir()
            options = file_options(method, pair_name, workdir) if method in NEEDS_FILES else {}
            metrics = run_one(method, pair_name, options, workdir)
            metrics.pop("timing", None)
            runs[method] = portable({"options": options, "metrics": metrics}, workdir)
            shutil.rmtree(workdir, ignore_errors=True)
    return runs


def git_commit() -> str:
    done = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=REPO)
    return done.stdout.strip() or "unknown"


def machine() -> str:
    """The CPU and the numeric libraries: float sums may differ in the last bit on another CPU or BLAS."""
    import numpy
    import torch

    cpu = platform.processor() or platform.machine()
    info = Path("/proc/cpuinfo")
    if info.is_file():
        names = [
            line.split(":", 1)[1].strip() for line in info.read_text().splitlines() if "model name" in line
        ]
        cpu = names[0] if names else cpu
    versions = f"Python {platform.python_version()}, numpy {numpy.__version__}, torch {torch.__version__}"
    return f"{cpu}, {platform.machine()}, {versions}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=FIXTURE, help="fixture to write")
    args = parser.parse_args(argv)
    for pair_name in PAIRS:
        if data_missing(pair_name):
            raise SystemExit(data_missing(pair_name))
    methods = builtin_methods()
    frozen = {"runs": {pair_name: collect(pair_name, methods) for pair_name in PAIRS}}
    document = {
        "command": "VPRBENCH_SHARED_DATA=/work/shared/data python scripts/freeze_metrics.py",
        "vprbench_commit": git_commit(),
        "machine": machine(),
        "pairs": {
            name: {k: spec[k] for k in ("dataset", "reference", "query")}
            | {
                "root": f"$VPRBENCH_SHARED_DATA/{spec['folder']}" if spec["folder"] else "embedded",
                "tolerance": "dataset default",
            }
            for name, spec in PAIRS.items()
        },
        "run_flags": list(RUN_FLAGS),
        "user_files": (
            "methods in 'files_from_conformance_config' need user files; they run with the files "
            "and options of their conformance test (Method.conformance_config: seeded random weights "
            "at a small input size, stand-in thumbnail descriptors, a thumbnail command), not real "
            "released weights"
        ),
        "files_from_conformance_config": list(NEEDS_FILES),
        "skipped": {},
        "not_frozen": "metrics.json's 'timing' (measured); paths of the run as $WORKDIR and $PYTHON",
        **frozen,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(document, indent=1, sort_keys=False) + "\n")
    tmp.replace(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
