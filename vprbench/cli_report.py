"""``vprbench report``: tabulate run, compare, robustness and sweep folders."""

from __future__ import annotations

import json
import os
from pathlib import Path

import click

from .cli_prepare import handle_errors
from .errors import UserError


@click.command("report")
@click.argument("run_dirs", nargs=-1, required=True, type=click.Path())
@click.option(
    "--format", "fmt", type=click.Choice(["markdown", "csv", "json"]), default="markdown", show_default=True
)
@click.option("--output", type=click.Path(dir_okay=False), help="Write to this file instead of stdout.")
@click.option("--force", is_flag=True, help="Replace an existing --output file (one vprbench wrote).")
@handle_errors
def report_cmd(run_dirs, fmt, output, force) -> None:
    """Tabulate run folders (a compare folder stands for the runs inside it)."""
    from .output import check_new_file, write_text_atomic
    from .report import render

    folders: list[Path] = []
    for d in map(Path, run_dirs):
        try:
            if not (d / "metrics.json").is_file() and d.is_dir():
                inner = sorted(p for p in d.iterdir() if (p / "metrics.json").is_file())
                folders.extend(inner or [d])
            else:
                folders.append(d)
        except OSError as exc:
            raise UserError(
                f"cannot read run folder {str(d)!r} ({exc.strerror or exc}); check its permissions"
            ) from None
    if output:
        inputs = [("run folder", d) for d in run_dirs]
        check_new_file(output, force, inputs, recognise=_is_report_file, what="--output")
    from .sweep.report import is_sweep_folder, render_sweep

    sweep_dir = len(run_dirs) == 1 and is_sweep_folder(run_dirs[0])
    text = render_sweep(run_dirs[0], fmt) if sweep_dir else render(folders, fmt)
    if output:
        write_text_atomic(
            output, text, force=force, inputs=inputs, recognise=_is_report_file, what="--output"
        )
        click.echo(f"wrote {output}")
    else:
        click.echo(text, nl=False)


def _is_report_file(path: Path) -> bool:
    """Whether ``path`` looks like a report vprbench wrote (markdown, CSV or JSON), so that
    --force may replace it."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
        if head.startswith(b"| dataset | method |") or head.startswith(b"dataset,method,run,metric,value"):
            return True
        if not head.lstrip().startswith(b"[") or os.path.getsize(path) > 64 << 20:
            return False
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(data, list) and all(
        isinstance(r, dict) and {"dataset", "method", "run"} <= set(r) for r in data
    )
