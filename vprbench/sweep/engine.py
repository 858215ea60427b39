"""The sweep engine: plan the cells, check memory, skip finished ones, run the rest, write the tables.

Sequentially the cells run in this process (threads unlimited). With ``workers`` or ``scheduler``
they run on Dask distributed (see :mod:`vprbench.sweep.dask_exec`); either way this process writes
every file of the sweep folder.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from vprbench.core.errors import UserError
from vprbench.core.memory import mem_available
from vprbench.sweep.limits import check_bootstrap
from vprbench.sweep.spec import Cell, Spec
from vprbench.sweep.store import Store


@dataclass
class SweepOptions:
    workers: int | None = None
    scheduler: str | None = None
    retry_failed: bool = False
    #: recompute every cell, complete or not (a new folder replaces the old one when it is complete)
    redo: bool = False
    bootstrap: int = 0
    command: str = ""
    progress: bool = True
    #: figures on the full 0-1 frame instead of axes fitted to the data
    full_axes: bool = False
    #: seconds to wait for a --scheduler to answer / have a worker, and for a worker to come back
    scheduler_timeout: float = 10.0
    #: allow more local workers than cores
    oversubscribe: bool = False


@dataclass
class SweepOutcome:
    cells: list[Cell]
    done: int = 0
    skipped: int = 0
    failed: int = 0
    failed_kept: int = 0
    stale_removed: list[str] = field(default_factory=list)
    parallel: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0
    results: Any = None
    summary: Any = None


# ---- memory -------------------------------------------------------------------------------------


def estimate_bytes(n_ref: int, n_query: int, frame_bytes: int, method: str | None = None) -> int:
    """A cell's memory by :func:`vprbench.api.streaming.estimate_memory`, the one estimate of run,
    compare and sweep: S whole for methods that hold it, one block for those that stream it past
    KEEP_SCORES_LIMIT entries. ``method`` None: a method that holds S whole."""
    from vprbench.api.method import Method
    from vprbench.api.streaming import estimate_memory
    from vprbench.core.registry import method_class

    cls = Method if method is None else method_class(method)
    return estimate_memory(cls, n_query, n_ref, frame_bytes).bytes


def frame_bytes(method_name: str, config: dict, method: Any = None) -> int:
    """Bytes of one decoded frame as the method preprocesses it (0 for methods that read no images);
    ``method``: an instance of it with ``config`` already made (else one is made here)."""
    from vprbench.core.registry import method_class

    if method is None:
        method = method_class(method_name)(seed=0, **config)
    prep = method.preprocess()
    return 0 if prep is None else prep.width * prep.height * (1 if prep.grey else 3)


def _gb(n: float) -> str:
    return f"{n / 2**30:.1f} GiB"


def check_memory(
    cells: list[Cell], sizes: dict[str, tuple[int, int]], concurrent: int, limit: int | None, what: str
) -> None:
    """Refuse (one line) a cell that cannot fit in ``limit`` bytes, or ``concurrent`` cells at once."""
    if limit is None:
        return
    frames: dict[tuple, int] = {}
    need = []
    for cell in cells:
        fkey = (cell.method.name, json.dumps(cell.method.config, sort_keys=True, default=str))
        if fkey not in frames:
            frames[fkey] = frame_bytes(cell.method.name, cell.method.config)
        n_ref, n_query = sizes[cell.pair.name]
        need.append((estimate_bytes(n_ref, n_query, frames[fkey], cell.method.name), cell))
    need.sort(key=lambda t: -t[0])
    if need and need[0][0] > limit:
        from vprbench.api.streaming import estimate_memory
        from vprbench.core.registry import method_class

        size, cell = need[0]
        n_ref, n_query = sizes[cell.pair.name]
        held = estimate_memory(method_class(cell.method.name), n_query, n_ref, 0).scores
        raise UserError(
            f"cell {cell.describe()} needs about {_gb(size)} of memory ({n_query} queries x "
            f"{n_ref} references, S {held}), but {what} has {_gb(limit)}; use a smaller pair"
        )
    together = sum(size for size, _ in need[: max(1, concurrent)])
    if concurrent > 1 and together > limit:
        raise UserError(
            f"{concurrent} cells at once need about {_gb(together)} of memory, but {what} has "
            f"{_gb(limit)}; use fewer --workers"
        )


def quick_sizes(spec: Spec) -> dict[str, tuple[int, int]]:
    """Sizes of pairs whose dataset declares its length as option ``n`` (known without building it)."""
    out = {}
    for pair in spec.pairs:
        n = pair.resolved["options"].get("n")
        if isinstance(n, int) and not isinstance(n, bool) and not pair.condition.resampling:
            resampling = pair.resolved["resampling"]
            speed = float(resampling.get("speed", 1.0)) or 1.0
            extra = int(resampling.get("pauses", 0)) * int(resampling.get("pause_length", 0))
            out[pair.name] = (n, int(n / speed) + 1 + extra)
    return out


def sweep_inputs(spec: Spec, resolved: bool = False) -> list[tuple[str, str]]:
    """Every input of the sweep a folder must keep away from: the spec file, each pair's paths as
    the spec gives them and (``resolved``: the pairs are built) their image folders, ground-truth
    files and method options that name files."""
    from vprbench.data.pairing import _arg_inputs, _pair_inputs
    from vprbench.sweep.worker import resolved_pair

    out = [("spec file", spec.source)] if spec.source else []
    for pair in spec.pairs:
        out += _arg_inputs(pair.root, pair.reference, pair.query, pair.ground_truth)
        if resolved:
            configs = {m.label: m.config for m in spec.methods}
            out += _pair_inputs(resolved_pair(pair.resolve_args()), configs)
    return out


def resolve_sizes(spec: Spec) -> dict[str, tuple[int, int]]:
    """(n_ref, n_query) of every pair, resolving it here (also checks the pairs up front)."""
    from vprbench.sweep.worker import condition_pair

    return {
        pair.name: (len(p.reference), len(p.query))
        for pair in spec.pairs
        for p in [condition_pair(pair.resolve_args(), pair.condition.options)]
    }


# ---- progress -----------------------------------------------------------------------------------


class Progress:
    """A rich bar over the cells with done / skipped / failed counts and an ETA on a terminal;
    one line per finished cell otherwise."""

    def __init__(self, total: int, skipped: int, enabled: bool) -> None:
        self.total, self.counts, self.n = total, {"done": 0, "skipped": skipped, "failed": 0}, skipped
        self.bar = None
        if enabled and sys.stderr.isatty():
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
            from rich.progress import Progress as Bar

            from vprbench.core.terminal import make_console

            self.bar = Bar(
                TextColumn("sweep"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[counts]}"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                console=make_console(stderr=True),
                transient=True,
            )
            self.task = self.bar.add_task("sweep", total=total, completed=skipped, counts=self._text())
            self.bar.start()
        self.enabled = enabled

    def _text(self) -> str:
        c = self.counts
        return f"done {c['done']}  skipped {c['skipped']}  failed {c['failed']}"

    def advance(self, cell: Cell, outcome: dict) -> None:
        status = "done" if outcome.get("status") == "ok" else "failed"
        self.counts[status] += 1
        self.n += 1
        if self.bar is not None:
            self.bar.update(self.task, advance=1, counts=self._text())
        elif self.enabled:
            extra = f": {outcome.get('error', '')}" if status == "failed" else ""
            print(
                f"[{self.n}/{self.total}] {status:6} {cell.describe()} "
                f"({outcome.get('elapsed_s', 0):.1f} s){extra}",
                file=sys.stderr,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


# ---- running ------------------------------------------------------------------------------------


def make_task(cell: Cell, spec: Spec, parallel: dict, workers_by_host: dict[str, int]) -> dict:
    """The plain dict :func:`~vprbench.sweep.worker.run_cell` takes."""
    return {
        "key": cell.key,
        "method": cell.method.name,
        "config": cell.method.config,
        "pair": cell.pair.resolve_args(),
        "pair_name": cell.pair.name,
        "seed": cell.run_seed,
        "seeded": cell.method.seeded,
        "repeats": cell.repeats,
        "warmup": cell.warmup,
        "cache": spec.cache,
        "recall_at": list(spec.recall_at),
        "parallel": parallel,
        "workers_by_host": workers_by_host,
        "condition": cell.pair.condition.options,
    }


def run_sweep(
    spec: Spec,
    out: str | Path,
    opts: SweepOptions,
    before_run: Callable[[SweepOutcome, int], None] | None = None,
) -> SweepOutcome:
    """Run the cells of ``spec`` that are not complete in ``out``; write the tables and reports."""
    from vprbench.sweep.report import write_reports
    from vprbench.sweep.worker import run_cell

    check_parallel(opts)
    from vprbench.core.output_checks import check_sweep_output

    start = time.perf_counter()
    check_sweep_output(out, sweep_inputs(spec))  # before any pair is built
    cells = spec.cells()
    check_bootstrap(opts.bootstrap, len(cells))
    local_workers = opts.workers or 1
    if opts.scheduler is None:  # refuse what cannot fit before building anything big
        quick = quick_sizes(spec)
        check_memory(
            [c for c in cells if c.pair.name in quick], quick, local_workers, mem_available(), "this machine"
        )
    sizes = resolve_sizes(spec)
    if opts.scheduler is None:
        check_memory(cells, sizes, local_workers, mem_available(), "this machine")
    outcome = SweepOutcome(cells=cells)
    store = Store(out)
    outcome.stale_removed = store.open(sweep_inputs(spec, resolved=True))
    try:
        markers = store.markers()
        todo = []
        for cell in cells:
            marker = None if opts.redo else markers.get(cell.key, (None, None))[1]
            if marker is not None and marker.get("status") == "ok":
                outcome.skipped += 1
            elif marker is not None and not opts.retry_failed:
                outcome.skipped += 1
                outcome.failed_kept += 1
            else:
                todo.append(cell)
        store.write_plan(spec, cells, opts.command)
        if before_run:
            before_run(outcome, len(todo))
        progress = Progress(len(cells), outcome.skipped, opts.progress)

        def on_done(cell: Cell, result: dict, tmp: Path | None = None) -> None:
            store.write_outcome(cell, result, tmp)
            outcome.done += result.get("status") == "ok"
            outcome.failed += result.get("status") != "ok"
            progress.advance(cell, result)

        try:
            if todo and (opts.workers is not None or opts.scheduler):
                outcome.parallel = on_cluster(spec, todo, opts, sizes, on_done)
            else:
                outcome.parallel = {"workers": 1, "scheduler": None}
                for cell in todo:
                    tmp = store.new_temp(cell)
                    try:
                        result = run_cell(make_task(cell, spec, {"workers": 1}, {}), folder=str(tmp))
                    except BaseException:
                        shutil.rmtree(tmp, ignore_errors=True)
                        raise
                    on_done(cell, result, tmp)
        finally:
            progress.close()
        outcome.results, outcome.summary = write_reports(store, spec, cells, opts)
    finally:
        store.close()
    outcome.wall_s = time.perf_counter() - start
    return outcome


def on_cluster(
    spec: Spec,
    todo: list[Cell],
    opts: SweepOptions,
    sizes: dict[str, tuple[int, int]],
    on_done: Callable[[Cell, dict], None],
    seed_of: Callable[[Cell], int] | None = None,
    started: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Run the cells ``todo`` of ``spec`` on the Dask cluster of ``opts`` (``--workers``: a local
    one), calling ``on_done(cell, outcome)`` as each finishes; ``seed_of``: each cell's run seed
    (default :attr:`Cell.run_seed`); ``started(n_workers)`` once the cluster has its workers.
    Returns the cluster's layout (workers, scheduler, per host)."""
    from vprbench.sweep.dask_exec import dask_client, run_on_dask, worker_layout

    with dask_client(opts.workers, opts.scheduler, opts.scheduler_timeout) as client:
        wait = opts.scheduler_timeout if opts.scheduler else 60.0
        n_workers, per_host, limits = worker_layout(client, wait, len(todo))
        if opts.scheduler and limits:
            check_memory(todo, sizes, 1, max(limits), "the largest Dask worker")
        parallel = {"workers": n_workers, "scheduler": opts.scheduler or "local"}
        if started is not None:
            started(n_workers)
        tasks = [(c, make_task(c, spec, parallel, per_host)) for c in todo]
        for cell, task in tasks if seed_of is not None else ():
            task["seed"] = seed_of(cell)
        run_on_dask(client, tasks, on_done, no_worker_s=max(opts.scheduler_timeout, 10.0))
    return {**parallel, "workers_by_host": per_host}


def check_one_executor(workers: int | None, scheduler: str | None) -> None:
    """``--workers`` (local) or ``--scheduler`` (a Dask cluster) chooses the executor: never both."""
    if workers is not None and scheduler:
        raise UserError("give --workers N or --scheduler ADDRESS, not both")


def check_parallel(opts: SweepOptions) -> None:
    """``--workers`` and ``--scheduler`` before any work: one of them, a usable address, and no more
    local workers than cores unless ``oversubscribe`` says so knowingly."""
    from vprbench.sweep.worker import cpu_count

    check_one_executor(opts.workers, opts.scheduler)
    if opts.workers is not None and opts.workers < 1:
        raise UserError(f"--workers must be at least 1, got {opts.workers}")
    if opts.scheduler:
        from vprbench.sweep.dask_exec import check_address

        check_address(opts.scheduler)
    cores = cpu_count()
    if opts.workers is not None and opts.workers > cores and not opts.oversubscribe:
        raise UserError(
            f"--workers {opts.workers} is more than the {cores} cores this process may use; each worker "
            "runs one cell at a time on its own core: give --workers at most "
            f"{cores}, or add --oversubscribe to run them anyway"
        )
