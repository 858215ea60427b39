"""The in-process executor of a :class:`~vprbench.run.plan.Plan`: its cells one after the other,
each a :class:`CellRun` that a command writes where its layout puts it. The Dask executor
(:func:`vprbench.sweep.planning.on_dask`) gives the same :class:`CellRun` values."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

from vprbench.data.traverse import DatasetPair
from vprbench.run.plan import Plan, PlanCell
from vprbench.run.runner import ProgressFactory, RunResult


@dataclass
class CellRun:
    """A finished cell: its method's label and metrics, and how to write its run folder."""

    cell: PlanCell
    label: str
    metrics: dict[str, Any]
    write: Callable[[Path], None]
    #: the run itself (in this process only)
    run: RunResult | None = None


def in_process(
    plan: Plan,
    pair: DatasetPair,
    configs: dict[str, dict],
    progress: ProgressFactory | None = None,
    first: dict[str, Any] | None = None,
    blocks: int | None = None,
    executor: Any = None,
) -> Iterator[CellRun]:
    """Run every cell of ``plan`` here on ``pair`` (resampled by each cell's condition) with
    ``configs[method]`` and the plan's settings; ``first``: instances made for the checks, each the
    first pass of its method's first run (taken out as used; dropped where that run has another
    seed); ``blocks``/``executor``: as
    :func:`~vprbench.run.runner.run_method`'s."""
    from vprbench.data.resample import resample_pair
    from vprbench.run.runner import run_method  # looked up when called, so it can be replaced
    from vprbench.run.writer import write_run_files

    first = {} if first is None else first
    shown: tuple[Any, DatasetPair] | None = None
    for cell in plan.cells:
        if shown is None or shown[0] != cell.condition:  # conditions outermost: one pair at a time
            shown = (cell.condition, resample_pair(pair, cell.condition.options))
        name, seed = cell.method.name, cell.run_seed(plan.settings)
        made = first.pop(name, None)
        run = run_method(
            name,
            configs[name],
            shown[1],
            plan.settings,
            progress,
            made if made is not None and made.seed == seed else None,
            blocks,
            executor,
            seed=seed,
        )
        yield CellRun(
            cell, run.method.label, run.metrics, lambda folder, run=run: write_run_files(run, folder), run
        )
