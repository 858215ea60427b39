"""The command line: ``vprbench list | info | check | run | compare | report``."""

from __future__ import annotations

import os
import signal
import sys
import warnings
from contextlib import nullcontext

import click

from vprbench.cli._options import (
    PairChoice,
    _output_path,
    dataset_options,
    export_options,
    full_axes_option,
    stream_option,
)
from vprbench.cli._pair_cluster import blocks_option, check_split, pair_cluster_options, pair_executor
from vprbench.cli._prepare import _check_run_settings, _prepare, handle_errors
from vprbench.cli.sweep import sweep_options
from vprbench.core.errors import UserError
from vprbench.core.terminal import make_console, metrics_row, metrics_table, progress_factory


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="vprbench")
@click.option(
    "--verbose",
    is_flag=True,
    help="Also show the warnings of the libraries vprbench uses (Dask, torch, OpenCV).",
)
def cli(verbose: bool) -> None:
    """Benchmark visual place recognition methods on reference-query traverse pairs."""
    from vprbench.core.environment import check_environment, flag

    if verbose:
        os.environ[VERBOSE_ENV] = "1"  # also for Dask workers started later
    try:
        check_environment()  # every VPRBENCH_* setting, like an option, before any command starts
        if not flag(VERBOSE_ENV):
            quiet_libraries()
    except UserError as exc:
        raise click.ClickException(str(exc)) from None


#: set (by --verbose) to show third-party libraries' warnings
VERBOSE_ENV = "VPRBENCH_VERBOSE"
#: the libraries whose own warnings stay out of the output unless --verbose ("Port 8787 is already
#: in use", torch's deprecation notes)
THIRD_PARTY = r"(distributed|dask|tornado|torch|torchvision|cv2|PIL|numba)(\.|$)"


def quiet_libraries() -> None:
    """Ignore the warnings raised inside third-party libraries (not vprbench's own)."""
    warnings.filterwarnings("ignore", module=THIRD_PARTY)


@cli.command("run")
@click.option("--method", "method_name", default="sad", show_default=True, help="Method name.")
@dataset_options
@export_options
@stream_option
@pair_cluster_options
@handle_errors
def run_cmd(
    method_name,
    repeats,
    warmup,
    threads,
    recall_at,
    no_cache,
    output,
    force,
    top_k,
    no_descriptors,
    as_json,
    stream=None,
    workers=None,
    scheduler=None,
    scheduler_timeout=None,
    blocks=None,
    **pair_options,
):
    """Run one method on one pair and write its run folder."""
    from vprbench.cli._plan import run_plan
    from vprbench.core.output import FreeName, write_policy
    from vprbench.core.timing import loaded_note
    from vprbench.results.exports import exporting
    from vprbench.run.execute import in_process
    from vprbench.run.writer import add_run_figure, write_run

    choice = PairChoice(**pair_options)
    _check_run_settings(choice.seed, choice.tolerance)
    check_split(stream, blocks, workers, scheduler, [method_name])
    split = blocks is not None or workers is not None or bool(scheduler)
    out = _output_path(output, method_name)
    configs, pair, inputs, seen, methods = _prepare(
        out,
        force,
        [method_name],
        choice,
        k=top_k or max(recall_at),
        chosen=output is None,
        stream=True if split else stream,
    )
    progress, factory = progress_factory()
    from vprbench.cli._json_out import emit, human_to_stderr, result_document

    with write_policy(force, inputs, [out]), exporting(top_k, not no_descriptors), human_to_stderr(as_json):
        flags = {"repeats": repeats, "warmup": warmup, "no_cache": no_cache, "recall_at": recall_at}
        plan = run_plan(method_name, choice, threads=threads, stream=stream, **flags)
        with pair_executor(workers, scheduler, scheduler_timeout) as executor, progress or nullcontext():
            (done,) = in_process(plan, pair, configs, factory, methods, blocks, executor)
        run = done.run
        out = write_run(
            run,
            out,
            force=force,
            inputs=inputs,
            seen=seen,
            free=FreeName(out) if output is None else None,
            figure=False,
            checked=True,
        )
    from rich.markup import escape

    with human_to_stderr(as_json):
        console = make_console()
        console.print(
            metrics_table(
                [metrics_row(run)],
                f"{pair.label}  ({run.metrics['n_queries']} queries, {pair.ground_truth.description})",
            )
        )
        loaded = loaded_note(run.load.get("start"))
        if loaded:
            console.print(escape(loaded))
        console.print(escape(f"wrote {out}/"))
    add_run_figure(run, out)  # results before pictures: the figure is drawn once they are safe
    if as_json:
        emit(result_document("run", out))


@cli.command("compare")
@click.option(
    "--method",
    "method_names",
    multiple=True,
    help="Method to compare (repeatable; default: every built-in method).",
)
@click.option(
    "--robustness",
    is_flag=True,
    help="Also run every method under the standard query resamplings (speeds, offset, "
    "pauses, reverse), with front ends and the prior control added; with --seeds, seeded "
    "methods once per seed (with --workers/--scheduler on a Dask cluster).",
)
@dataset_options
@export_options
@sweep_options  # --seeds, --workers, --scheduler, --bootstrap: through the sweep engine (sweep_cli)
@full_axes_option
@stream_option
@blocks_option
@handle_errors
def compare_cmd(top_k, no_descriptors, as_json, **options):
    """Run several methods on one pair: a run folder each, summary.csv and report.md."""
    from vprbench.cli._json_out import emit, human_to_stderr, result_document
    from vprbench.results.exports import exporting

    with exporting(top_k, not no_descriptors), human_to_stderr(as_json):
        out = _compare(**options)  # every other option, by name
    if as_json:
        emit(result_document("compare", out))


def _compare(
    method_names, robustness, repeats, warmup, recall_at, no_cache, output, force, full_axes, **options
):
    """``compare`` itself: the checks, the plan, its executor (this process, or the Dask cluster of
    --workers/--scheduler) and the folder its layout writes; returns the folder."""
    from dataclasses import replace

    from vprbench.cli._plan import check_compare, compare_plan
    from vprbench.core.output import FreeName, atomic_folder, write_policy
    from vprbench.core.threads import resolve_threads
    from vprbench.reports.compare_report import write_compare_files
    from vprbench.results.cell_index import CELLS, IndexedCell, cell_name, write_index
    from vprbench.results.exports import export_k
    from vprbench.run.execute import in_process
    from vprbench.run.robustness import n_runs

    threads, stream, blocks = (options.pop(k, None) for k in ("threads", "stream", "blocks"))
    choice = PairChoice.pop_from(options)
    checked = check_compare(method_names, robustness, choice, threads, stream, blocks, options)
    names, cluster, seeds, executor = checked
    flags = {"repeats": repeats, "warmup": warmup, "no_cache": no_cache, "recall_at": recall_at}
    if executor is not None and not robustness:  # a sweep folder: resumable, mean ± sd over seeds
        from vprbench.cli.sweep import compare_sweep

        sweep_out = _output_path(output, "compare")
        plan = compare_plan(names, choice, seeds=options.get("seeds"), **flags)
        compare_sweep(plan.source, sweep_out, executor, options.get("bootstrap") or 0, force, full_axes)
        return sweep_out
    out = _output_path(output, "compare")
    free = FreeName(out) if output is None else None
    configs, pair, inputs, seen, methods = _prepare(
        out,
        force,
        names,
        choice,
        runs=(n_runs(names, seeds) if robustness else len(names)) + 1,
        query_factor=2 if robustness else 1,
        k=export_k(recall_at),
        chosen=output is None,
        stream=True if blocks is not None else stream,
    )
    plan = compare_plan(
        names, choice, robustness=robustness, seeds=seeds, checked=True, n_query=len(pair.query), **flags
    )
    progress, factory = progress_factory()
    if robustness:
        from vprbench.cli.robustness import robustness_compare, robustness_runs

        runs = robustness_runs(plan, executor, pair, configs, factory, methods)
        with write_policy(force, inputs, [out]):
            robustness_compare(plan, runs, pair, out, force, inputs, seen, full_axes, free, progress)
            return free.path if free is not None else out
    # chosen once, before this compare's own runs load the machine
    plan = replace(plan, settings=replace(plan.settings, threads=resolve_threads(threads), stream=stream))
    runs, indexed = [], []
    with (
        write_policy(force, inputs, [out]),
        atomic_folder(out, force, "compare", inputs, seen, free=free, checked=True) as tmp,
    ):
        with pair_executor(**cluster) if cluster else nullcontext() as executor, progress or nullcontext():
            for done in in_process(plan, pair, configs, factory, methods, blocks, executor):
                folder = tmp / CELLS / cell_name(done.label)
                folder.mkdir(parents=True)
                done.write(folder)
                runs.append((done.run, folder))
                indexed.append(IndexedCell(folder.name, done.cell.method.name, done.label, pair.label))
        write_index(tmp, "compare", indexed)
        write_compare_files(tmp, runs, pair, choice.seed, repeats, warmup, full_axes)
    out = free.path if free is not None else out
    from rich.markup import escape

    make_console().print(
        metrics_table([metrics_row(r) for r, _ in runs], f"{pair.label}  ({pair.ground_truth.description})")
    )
    written = "report.md, summary.csv, index.json, cells/: a run folder per method"
    make_console().print(escape(f"wrote {out}/ ({written})"))
    return out


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    click.echo(f"warning: {message}", err=True)


class Stopped(BaseException):
    """SIGTERM or SIGHUP arrived: raised like KeyboardInterrupt so that every temporary file and
    folder is removed on the way out (not an Exception, so nothing swallows it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _stop_signals() -> dict:
    """Make SIGTERM and SIGHUP raise :class:`Stopped` once (later ones are ignored while the first
    unwinds); returns the handlers to put back."""
    if sys.platform == "win32":
        return {}
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    seen: list[int] = []

    def handler(signum, frame) -> None:
        if not seen:
            seen.append(signum)
            raise Stopped(signum)

    previous = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) in (signal.SIG_DFL, None):
            previous[sig] = signal.signal(sig, handler)
    return previous


def main() -> None:
    """Console entry point: user errors are one line and exit code 2; interrupts (SIGINT, SIGTERM,
    SIGHUP) remove what the run had started to write and exit 130, 143 or 129."""
    from vprbench.core.threads import set_wait_policy

    set_wait_policy()  # before any command imports torch: its OpenMP runtime reads it once, on load
    warnings.showwarning = _show_warning
    previous = _stop_signals()
    try:
        code = cli.main(standalone_mode=False)
    except click.ClickException as exc:
        click.echo(f"error: {exc.format_message()}", err=True)
        sys.exit(2)
    except (click.exceptions.Abort, KeyboardInterrupt) as exc:
        if isinstance(exc.__context__, EOFError):  # click turns EOFError into Abort
            text = " ".join(str(exc.__context__).split())[:300] or "unexpected end of a file"
            click.echo(
                f"error: {text}; a file is truncated or empty: check the inputs and the cache "
                "(vprbench --no-cache)",
                err=True,
            )
            sys.exit(2)
        click.echo("interrupted; no unfinished result was left behind", err=True)
        sys.exit(130)
    except Stopped as exc:
        click.echo(
            f"stopped by {signal.Signals(exc.signum).name}; no unfinished result was left behind", err=True
        )
        sys.exit(128 + exc.signum)
    except UserError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        click.echo(f"error: {exc.strerror or exc}{where}; check the path and its permissions", err=True)
        sys.exit(2)
    except MemoryError:
        click.echo("error: out of memory; use a smaller pair or smaller options", err=True)
        sys.exit(2)
    except Exception as exc:  # noqa: BLE001 (never a traceback; VPRBENCH_DEBUG=1 shows it)
        if os.environ.get("VPRBENCH_DEBUG", "0").strip().lower() not in ("", "0", "false", "no", "off"):
            raise
        text = " ".join(str(exc).split())[:300]
        click.echo(
            f"error: internal error ({type(exc).__name__}: {text}); please report it "
            "(VPRBENCH_DEBUG=1 shows the traceback)",
            err=True,
        )
        sys.exit(1)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    sys.exit(code if isinstance(code, int) else 0)


from vprbench.cli.cache import cache_cmd  # noqa: E402  (the cache commands live in their own module)
from vprbench.cli.info import check_cmd, info_cmd, list_cmd  # noqa: E402
from vprbench.cli.inspect_results import inspect_cmd  # noqa: E402
from vprbench.cli.report import report_cmd  # noqa: E402
from vprbench.cli.sweep import sweep_cmd  # noqa: E402  (sweeps live in their own module)
from vprbench.cli.weights import weights_cmd  # noqa: E402  (released weights of the learned baselines)

cli.add_command(sweep_cmd)
cli.add_command(cache_cmd)
cli.add_command(report_cmd)
cli.add_command(inspect_cmd)
cli.add_command(weights_cmd)
for _command in (list_cmd, info_cmd, check_cmd):
    cli.add_command(_command)
