"""``vprbench sweep SPEC.toml``: the command line of sweeps (registered on the main group by cli.py)."""

from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path
from typing import Callable

import click

from vprbench.cli._options import full_axes_option, json_option
from vprbench.cli._prepare import handle_errors
from vprbench.core.errors import UserError


def parallel_options(func: Callable) -> Callable:
    """``--workers``, ``--scheduler`` and their limits, shared by ``sweep`` and ``compare``."""
    func = click.option(
        "--oversubscribe",
        is_flag=True,
        default=None,
        help="Allow --workers above this machine's cores (each worker then shares a core).",
    )(func)
    func = click.option(
        "--scheduler-timeout",
        type=click.FloatRange(min=0.1, max=3600),
        metavar="SECONDS",
        help="How long to wait for the --scheduler to answer and to have a worker, and for a "
        "worker to come back when none is left (default 10).",
    )(func)
    func = click.option(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="Run the cells on an existing Dask cluster (started with `dask scheduler` and `dask worker`).",
    )(func)
    return click.option(
        "--workers",
        type=click.IntRange(min=1),
        help="Run the cells on a local Dask cluster of N worker processes, one thread each.",
    )(func)


def sweep_options(func: Callable) -> Callable:
    """``compare``'s options that run it through the sweep engine: ``--seeds``, ``--workers``,
    ``--scheduler`` and ``--bootstrap`` (they reach the command as keyword arguments)."""
    func = click.option(
        "--bootstrap",
        type=click.IntRange(min=1),
        metavar="B",
        help="With --seeds: 95% intervals of auc_pr and recall@1 from B resamples of the queries.",
    )(func)
    func = parallel_options(func)
    return click.option(
        "--seeds",
        metavar="SEEDS",
        help="Run every method with each seed (0-4, 0,1,2): a resumable sweep folder with "
        "mean ± sd over seeds (also implied by --workers/--scheduler).",
    )(func)


def execute(spec, out: Path, opts, title: str) -> None:
    """Run ``spec`` into ``out`` by ``opts`` (a :class:`~vprbench.sweep.SweepOptions`: the executor
    and what to redo) and print the table; shared by ``sweep`` and ``compare --seeds/--workers``."""
    from rich.markup import escape

    from vprbench.core.terminal import make_console
    from vprbench.sweep import run_sweep
    from vprbench.sweep.report import terminal_table

    console = make_console()
    err = make_console(stderr=True)
    workers, scheduler = opts.workers, opts.scheduler

    def before(outcome, n_todo: int) -> None:
        where = (
            "sequentially"
            if not (workers or scheduler)
            else f"on a local Dask cluster of {workers} worker(s)"
            if workers
            else f"on the Dask cluster at {scheduler}"
        )
        n_stale, n_kept = len(outcome.stale_removed), outcome.failed_kept
        stale = f"; removed {n_stale} stale temporary folder(s)" if n_stale else ""
        kept = f" ({n_kept} failed, kept: --retry-failed reruns them)" if n_kept else ""
        err.print(
            escape(
                f"{len(outcome.cells)} cells: {outcome.skipped} complete{kept}, {n_todo} to run "
                f"{where}{stale}"
            )
        )

    try:
        outcome = run_sweep(spec, out, opts, before_run=before)
    except BaseException as exc:  # Ctrl-C, SIGTERM (the CLI raises them): say how to resume
        if not isinstance(exc, (Exception, SystemExit)):
            err.print(escape(f"finished cells are kept in {out}/; run the same command again to resume"))
        raise
    if outcome.summary is not None and not outcome.summary.empty:
        console.print(terminal_table(outcome.summary, title))
    n_failed = outcome.failed + outcome.failed_kept
    console.print(
        escape(
            f"{outcome.done} run, {outcome.skipped} skipped, {n_failed} failed in "
            f"{outcome.wall_s:.1f} s; wrote {out}/ (report.md, summary.csv, results.parquet, "
            "results.csv, cells/)"
        )
    )
    if n_failed:
        raise click.ClickException(
            f"{n_failed} cell(s) failed (see {out}/failed.csv); fix the cause and rerun with --retry-failed"
        )


@click.command("sweep")
@click.argument("spec_file", type=click.Path(dir_okay=False))
@click.option(
    "--output",
    type=click.Path(file_okay=False),
    help="Sweep folder (default: runs/sweep-<spec name>); rerunning into it resumes.",
)
@parallel_options
@click.option("--retry-failed", is_flag=True, help="Rerun cells whose method raised before.")
@click.option(
    "--bootstrap",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    metavar="B",
    help="Add 95% intervals of auc_pr and recall@1 from B resamples of the queries.",
)
@click.option(
    "--dry-run", is_flag=True, help="Print the planned cells and what is already done; run nothing."
)
@json_option
@full_axes_option
@handle_errors
def sweep_cmd(
    spec_file,
    output,
    workers,
    scheduler,
    scheduler_timeout,
    oversubscribe,
    retry_failed,
    bootstrap,
    dry_run,
    as_json,
    full_axes,
) -> None:
    """Run a grid of methods x pairs x seeds from a TOML spec (every key: the README's Sweeps section;
    a checkout holds a commented example in benchmarks/sweep_example.toml).

    Each cell (method options, pair, seed) gets an ordinary run folder under OUTPUT/cells/, named
    by a hash of its configuration; results.parquet/.csv, summary.csv (mean, sd, min, max over
    seeds) and report.md sum them up. Rerunning skips complete cells.
    """
    from vprbench.sweep import load_spec
    from vprbench.sweep.engine import check_one_executor

    spec = load_spec(spec_file)
    out = Path(output) if output else Path("runs") / f"sweep-{Path(spec_file).stem}"
    check_one_executor(workers, scheduler)
    check_pairs(spec)  # the same checks in --dry-run as in the run, in the spec's words
    if dry_run:
        return _dry_run(spec, out)
    command = (
        "vprbench sweep " + " ".join(shlex.quote(a) for a in sys.argv[2:])
        if len(sys.argv) > 2
        else f"vprbench sweep {spec_file}"
    )
    from vprbench.cli._json_out import emit, human_to_stderr, result_document
    from vprbench.sweep import SweepOptions

    opts = SweepOptions(workers, scheduler, retry_failed, bootstrap=bootstrap, command=command)
    opts.full_axes, opts.oversubscribe = full_axes, bool(oversubscribe)
    if scheduler_timeout is not None:
        opts.scheduler_timeout = scheduler_timeout
    with human_to_stderr(as_json):
        execute(spec, out, opts, f"sweep {spec.name}")
    if as_json:
        emit(result_document("sweep", out))


_FLAGS = re.compile(r"--(clip-ground-truth|ground-truth|tolerance|reference|query|root)\b( [0-9][^\s;,)]*)?")


def check_pairs(spec) -> None:
    """Resolve every pair of a spec as its cells will (unknown traverses, tolerances, ground-truth
    files), so that ``--dry-run`` refuses what the run would; an error names the pair and the spec's
    keys (``tolerance``, ``ground_truth``), not the command-line flags."""
    from vprbench.sweep.worker import resolved_pair

    for pair in spec.pairs:
        try:
            resolved_pair(pair.resolve_args())
        except UserError as exc:
            text = _FLAGS.sub(lambda m: m[1].replace("-", "_") + (f" ={m[2]}" if m[2] else ""), str(exc))
            raise UserError(f"[[pair]] {pair.name!r}: {text}") from None


def _dry_run(spec, out: Path) -> None:
    from vprbench.sweep.store import Store

    cells = spec.cells()
    markers = Store(out).markers()
    done = sum(markers.get(c.key, (None, {}))[1].get("status") == "ok" for c in cells)
    seeded = sum(m.seeded for m in spec.methods)
    click.echo(
        f"{len(cells)} cells: {len(spec.methods)} method variant(s) ({seeded} seeded) x "
        f"{len(spec.pairs)} pair(s) x {len(spec.seeds)} seed(s); {done} already complete in {out}/"
    )
    for cell in cells:
        status = markers.get(cell.key, (None, {}))[1].get("status", "todo")
        click.echo(f"  {status:6} {cell.key}  {cell.describe()}")


def compare_sweep(spec, output: Path, opts, bootstrap: int, force: bool, full_axes: bool) -> None:
    """``vprbench compare --seeds/--workers/--scheduler``: the compare's plan as a one-pair sweep
    (``spec``, the plan's ``source``) by ``opts``, the executor the command line chose.

    The output folder is a sweep folder (cells/, results.parquet, summary.csv, report.md), so the
    same command with the same ``--output`` resumes; ``--force`` recomputes every cell (each new
    folder replaces its old one only once it is complete).
    """
    opts.bootstrap, opts.redo, opts.full_axes = bootstrap, force, full_axes
    opts.command = "vprbench " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    execute(spec, output, opts, f"compare {spec.pairs[0].name}")
