"""The options ``run`` and ``compare`` share (the pair, the run settings, the output), and where
results go by default."""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable

import click

from vprbench.core.config import safe_name as _safe
from vprbench.core.errors import UserError
from vprbench.data.damaged import set_policy


@dataclass(frozen=True)
class PairChoice:
    """What the dataset options of ``run`` and ``compare`` chose: the pair, the ``--set`` options,
    the device and the seed; everything settled before any image is decoded."""

    dataset_name: str | None = None
    root: str | None = None
    reference: str | None = None
    query: str | None = None
    tolerance: float | None = None
    ground_truth: str | None = None
    clip_ground_truth: bool = False
    set_options: tuple[str, ...] = ()
    device: str | None = None
    seed: int = 0

    @classmethod
    def pop_from(cls, options: dict[str, Any]) -> "PairChoice":
        """Take this class's fields out of a command's keyword arguments (the rest stay)."""
        return cls(**{f.name: options.pop(f.name) for f in fields(cls) if f.name in options})


def count_option(flag: str, low: int, default: int, help: str) -> Callable:
    """``FLAG N``: a whole number of at least ``low``, whose default ``--help`` shows."""
    return click.option(flag, type=click.IntRange(min=low), default=default, show_default=True, help=help)


def full_axes_option(func: Callable) -> Callable:
    """``--full-axes``: figures on the full 0-1 frame instead of axes fitted to the data."""
    return click.option(
        "--full-axes",
        is_flag=True,
        help="Draw the figures' score axes over the full 0-1 range (default: fitted to the data).",
    )(func)


def stream_option(func: Callable) -> Callable:
    """``--stream/--no-stream``: score S in blocks keeping each query's top-K, or hold it whole."""
    return click.option(
        "--stream/--no-stream",
        "stream",
        default=None,
        help="Score S in blocks and keep each query's top-K only (memory O(queries x K + one block); "
        "no similarity.npy, no auc_pr_multi), or hold S whole. Default: stream where the method can "
        "(`vprbench info METHOD`: streams) and S would exceed 25 000 000 entries.",
    )(func)


def dataset_options(func: Callable) -> Callable:
    """Options shared by ``run`` and ``compare`` that choose the pair and the run settings."""
    options = [
        click.option("--dataset", "dataset_name", help="Named dataset (see `vprbench list datasets`)."),
        click.option("--root", type=click.Path(file_okay=False), help="Folder of a dataset's files."),
        click.option("--reference", help="Traverse name of --dataset, or a folder of images."),
        click.option("--query", help="Traverse name of --dataset, or a folder of images."),
        click.option(
            "--tolerance",
            type=float,
            help="Correct within K frames (index-aligned) or metres (positioned datasets).",
        ),
        click.option(
            "--ground-truth",
            "ground_truth",
            type=click.Path(),
            help="Ground-truth file: VPR-Bench .npy, boolean .npy/.npz matrix, or CSV.",
        ),
        click.option(
            "--clip-ground-truth",
            is_flag=True,
            help="Drop ground-truth indices past the ends of the traverse instead of failing.",
        ),
        click.option(
            "--set",
            "set_options",
            multiple=True,
            metavar="KEY=VALUE",
            help="Method or dataset option, e.g. --set method.ds=20 --set dataset.n=500.",
        ),
        click.option(
            "--seed",
            type=int,
            default=0,
            show_default=True,
            help="Seed of every random choice: the method's, the dataset's (e.g. synthetic's "
            "world) and the query resampling's, unless set apart with --set dataset.seed=...",
        ),
        click.option("--device", default=None, help="cpu (default) or cuda, for methods that use torch."),
        count_option("--repeats", 1, 1, "Timed runs; timings are medians over them."),
        count_option("--warmup", 0, 1, "Untimed runs before the timed ones."),
        click.option(
            "--threads",
            default=None,
            metavar="N|auto",
            callback=lambda ctx, param, value: _threads(value),
            help="Threads for torch, BLAS, OpenCV and vprbench's own pools, set once per run "
            "(default: every core, so results do not depend on the load; auto: the cores no other "
            "process is busy on, chosen when the command starts).",
        ),
        click.option(
            "--recall-at",
            "recall_at",
            default="1,5,10",
            show_default=True,
            metavar="K,K,...",
            callback=lambda ctx, param, value: _recall_at(value),
            help="The K of recall@K (recall@1 is always reported).",
        ),
        click.option("--no-cache", is_flag=True, help="Decode images again instead of using the cache."),
        click.option(
            "--damaged-images",
            type=click.Choice(["refuse", "warn"]),
            default=None,
            expose_value=False,
            callback=set_policy,
            help="A JPEG that libjpeg reports as damaged: refuse it (default) or decode it with a "
            "warning recorded in config.json.",
        ),
        click.option("--output", type=click.Path(), help="Folder for the results (default: runs/...)."),
        click.option("--force", is_flag=True, help="Replace an existing result folder."),
    ]
    for option in reversed(options):
        func = option(func)
    return func


def _recall_at(value: str) -> tuple[int, ...]:
    from vprbench.results.evaluate import parse_recall_at

    try:
        return parse_recall_at(value)
    except UserError as exc:
        raise click.BadParameter(str(exc).removeprefix("--recall-at ")) from None


def _threads(value: str | None) -> int | str | None:
    """``--threads``: a count of at least 1, or ``auto``."""
    if value is None or value.strip().lower() == "auto":
        return None if value is None else "auto"
    try:
        count = int(value)
    except ValueError:
        count = 0
    if count < 1:
        raise click.BadParameter(f"expected a whole number >= 1 or 'auto', got {value!r}")
    return count


def _output_path(output: str | None, stem: str) -> Path:
    """``--output`` as given, else a fresh ``runs/STAMP-STEM``."""
    if output is None:
        return _default_output(stem)
    if not output.strip():
        raise UserError("--output is empty; give a folder path such as runs/my-run, or leave it out")
    return Path(output)


def _default_output(stem: str) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{stamp}-{_safe(stem)}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f"{base.name}-{n}")
    return path


def export_options(func: Callable) -> Callable:
    """``--top-k``, ``--no-descriptors`` and ``--json``, shared by ``run`` and ``compare``."""
    from vprbench.results.evaluate import MAX_RECALL_AT

    options = [
        click.option(
            "--top-k",
            "top_k",
            type=click.IntRange(1, MAX_RECALL_AT),
            default=None,
            metavar="K",
            help="References per query in retrievals.npz and pairs.txt (default: the largest --recall-at).",
        ),
        click.option(
            "--no-descriptors",
            is_flag=True,
            help="Do not write descriptors/ (methods that have descriptors).",
        ),
        json_option,
    ]
    for option in reversed(options):
        func = option(func)
    return func


json_option = click.option(
    "--json",
    "as_json",
    is_flag=True,
    help="Print one JSON document (metrics and written paths) on stdout; the table goes to stderr.",
)
