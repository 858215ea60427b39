"""``vprbench report``: tabulate run, compare, robustness and sweep folders.

Each input is recognised by its ``.vprbench-result`` marker (``run``, ``compare``, ``robustness``)
or, for a sweep, by its sweep.json; a folder with a metrics.json and no marker is read as a run (one
written by hand or by an older vprbench). A compare, robustness or sweep folder's runs are those its
index.json lists under cells/, or those of the layout an older vprbench wrote
(:mod:`vprbench.reports.result_layout`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

import click

from vprbench.cli._prepare import handle_errors
from vprbench.core.errors import UserError

if TYPE_CHECKING:
    from vprbench.reports.report import Found

EXPECTED = "a run, compare, robustness or sweep folder that vprbench wrote"


@click.command("report")
@click.argument("run_dirs", nargs=-1, required=True, type=click.Path(), metavar="FOLDER...")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["markdown", "csv", "json"]),
    default=None,
    help="Output format [default: a table on a terminal, markdown when piped or with --output].",
)
@click.option("--output", type=click.Path(dir_okay=False), help="Write to this file instead of stdout.")
@click.option("--force", is_flag=True, help="Replace an existing --output file (one vprbench wrote).")
@handle_errors
def report_cmd(run_dirs, fmt, output, force) -> None:
    """Tabulate result folders: run, compare, robustness and sweep folders, in any mix.

    Every run found is one row (kind, pair, condition, seed, tolerance, every metric). With a
    sweep among several folders, the markdown shows mean ± sd over the runs of each method, pair,
    condition and tolerance; a single sweep folder shows its own report.
    """
    from vprbench.core.output import check_new_file, write_text_atomic
    from vprbench.reports.report import render_found

    found = [collect(d) for d in run_dirs]
    if fmt is None and not output and stdout_is_terminal():
        from vprbench.core.terminal import make_console
        from vprbench.reports.report import terminal_report

        make_console().print(terminal_report(found))
        return
    fmt = fmt or "markdown"
    if output:
        inputs = [("result folder", d) for d in run_dirs]
        check_new_file(output, force, inputs, recognise=_is_report_file, what="--output")
    text = render_found(found, fmt)
    if output:
        write_text_atomic(
            output, text, force=force, inputs=inputs, recognise=_is_report_file, what="--output"
        )
        click.echo(f"wrote {output}")
    else:
        click.echo(text, nl=False)


def stdout_is_terminal() -> bool:
    """Whether the report goes to a terminal (a rich table) rather than a pipe or file (markdown)."""
    import sys

    return sys.stdout.isatty()


#: how each report vprbench writes begins: per-run markdown, a grouped or sweep report, tidy CSV
#: (a run table or a sweep's summary.csv)
REPORT_HEADS = (b"| dataset | method |", b"# vprbench report", b"# vprbench sweep: ")
CSV_HEADS = ((b"dataset", b"method", b"run"), (b"method_label", b"pair", b"metric", b"n", b"mean"))


def _is_report_file(path: Path) -> bool:
    """Whether ``path`` looks like a report vprbench wrote (markdown, CSV or JSON), so that
    --force may replace it."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
        if head.startswith(REPORT_HEADS):
            return True
        columns = tuple(head.split(b"\n", 1)[0].strip().split(b","))
        if b"metric" in columns and any(columns[: len(h)] == h for h in CSV_HEADS):
            return True
        if not head.lstrip().startswith(b"[") or os.path.getsize(path) > 64 << 20:
            return False
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(data, list) and all(
        isinstance(r, dict)
        and ({"dataset", "method", "run"} <= set(r) or {"method_label", "pair", "metric"} <= set(r))
        for r in data
    )


# ---- what each input holds ----------------------------------------------------------------------


def collect(path: str | Path) -> Found:
    """What one report input is (by its marker, or sweep.json) and the runs it holds."""
    from vprbench.core.result_marker import check_marker_version, read_marker
    from vprbench.reports.report import Found
    from vprbench.reports.result_layout import held_runs, origin
    from vprbench.sweep.report import is_sweep_folder

    path = Path(path)
    if not path.is_dir():
        what = "a file" if path.exists() else "missing"
        raise UserError(f"{str(path)!r} is {what}: expected {EXPECTED}")
    try:
        if is_sweep_folder(path):
            held = held_runs(path, "sweep")
            return Found(path, "sweep", held.runs, held.failed)
        check_marker_version(path)
        kind = (read_marker(path) or {}).get("kind")
        if kind == "run" or (kind is None and (path / "metrics.json").is_file()):
            return Found(path, "run", [(path, origin("run"))])
        if kind == "failed-cell":
            raise UserError(
                f"{str(path)!r} is a sweep cell whose method failed: it holds no run; fix the cause and "
                "rerun the sweep with --retry-failed"
            )
        if kind not in ("compare", "robustness"):
            from vprbench.results.cell_index import cells_folder_hint

            hint = cells_folder_hint(path)
            if hint:
                raise UserError(hint)
            raise UserError(
                f"{str(path)!r} is not a vprbench result (no .vprbench-result marker, no sweep.json): "
                f"expected {EXPECTED}"
            )
        runs = held_runs(path, kind).runs
    except OSError as exc:
        raise UserError(f"cannot read {str(path)!r} ({exc.strerror or exc}); check its permissions") from None
    if not runs:
        raise UserError(f"{kind} folder {str(path)!r} holds no finished run; re-run vprbench {kind}")
    return Found(path, kind, runs)
