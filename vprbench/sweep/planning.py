"""A sweep spec as a :class:`~vprbench.run.plan.Plan`, and the plan's cells on a Dask cluster."""

from __future__ import annotations

from typing import Any

from vprbench.core.errors import UserError
from vprbench.run.plan import ORIGINAL, Plan, plan_cells
from vprbench.run.runner import RunSettings
from vprbench.sweep.spec import Spec


def spec_plan(spec: Spec, *, one_run_per_method: bool = False, seed: int | None = None) -> Plan:
    """The plan of ``spec``: its cells (:func:`~vprbench.run.plan.plan_cells`, conditions outermost)
    and settings. A cell per seed of the spec, or with ``one_run_per_method`` one run per method (as
    a plain compare makes) with ``seed``; ``seed`` (default the spec's first seed) is the settings'."""
    chosen = None if one_run_per_method else spec.seeds
    settings = RunSettings(
        seed=spec.seeds[0] if seed is None else seed,
        repeats=spec.repeats,
        warmup=spec.warmup,
        use_cache=spec.cache,
        recall_at=tuple(spec.recall_at),
    )
    robust = any(p.condition != ORIGINAL for p in spec.pairs)
    cells = plan_cells(spec.methods, spec.pairs, None if chosen is None else list(chosen))
    return Plan(cells, settings, None if chosen is None else tuple(chosen), robust, spec)


def on_dask(plan: Plan, opts: Any, started: Any = None) -> list:
    """Run every cell of ``plan`` (built with its sweep spec as ``source``) on the Dask cluster of
    ``opts`` (a :class:`~vprbench.sweep.engine.SweepOptions`); returns a
    :class:`~vprbench.run.execute.CellRun` per cell, in the plan's order, once all are done. A cell
    that failed is a UserError naming it and why (nothing is written). ``started(n_workers)``: once
    the cluster has its workers."""
    from vprbench.core.memory import mem_available
    from vprbench.run.execute import CellRun
    from vprbench.sweep.engine import check_memory, on_cluster, resolve_sizes

    spec = plan.source

    def ident(method: Any, pair: Any, seed: int | None) -> tuple:
        return (method.label, pair.name) + ((seed,) if plan.seeds is not None else ())

    index = {ident(c.method, c.pair, c.seed): i for i, c in enumerate(plan.cells)}
    cells = [c for c in spec.cells() if ident(c.method, c.pair, c.seed) in index]
    planned = {c.key: index[ident(c.method, c.pair, c.seed)] for c in cells}
    sizes = resolve_sizes(spec)
    if opts.scheduler is None:  # the local workers' runs at once (a Dask cluster's: on_cluster)
        check_memory(cells, sizes, opts.workers or 1, mem_available(), "this machine")
    got: dict[int, dict] = {}
    on_cluster(
        spec,
        cells,
        opts,
        sizes,
        lambda cell, outcome: got.__setitem__(planned[cell.key], outcome),
        seed_of=lambda cell: plan.cells[planned[cell.key]].run_seed(plan.settings),
        started=started,
    )
    for i, outcome in sorted(got.items()):
        if outcome.get("status") != "ok":
            raise UserError(
                f"run {plan.cells[i].describe()} failed on the Dask cluster: {outcome.get('error')}; "
                "nothing was written"
            )
    return [
        CellRun(c, got[i]["label"], got[i]["metrics"], _file_writer(got[i]["files"]))
        for i, c in enumerate(plan.cells)
    ]


def _file_writer(files: dict[str, bytes]):
    """Writes a run folder's files, as a worker sent them, into a new folder."""

    def write(folder) -> None:
        for name, data in files.items():
            (folder / name).write_bytes(data)

    return write
