"""``vprbench compare --robustness``: every method under the standard query resamplings, one
folder with robustness.md, robustness.csv, robustness.png, and every run's folder under cells/
(``cells/CONDITION__METHOD/``; with ``--seeds`` a seeded method's runs in
``cells/CONDITION__METHOD__seed-S/``), listed in index.json (:mod:`vprbench.results.cell_index`)."""

from __future__ import annotations

from contextlib import nullcontext

from vprbench.core.errors import UserError
from vprbench.core.terminal import make_console


def robustness_seeds(seeds=None, bootstrap=None, **_) -> list[int] | None:
    """The seeds of ``compare --robustness --seeds`` (None without it); refuses what it cannot do."""
    from vprbench.sweep.spec_parse import parse_seeds

    if bootstrap is not None:
        raise UserError(
            "--robustness does not combine with --bootstrap; drop it (with --seeds the report "
            "shows mean ± sd [min, max] over the seeds)"
        )
    return None if seeds is None else parse_seeds(seeds)


def robustness_runs(plan, executor, pair, configs, progress, first):
    """The runs of ``plan``'s cells: in this process (``executor`` None; ``progress``: the bars'
    factory, ``first``: the instances the checks made) or on the Dask cluster of ``executor`` (a
    :class:`~vprbench.sweep.SweepOptions`), which says on stderr where they run."""
    if executor is None:
        from vprbench.run.execute import in_process

        return in_process(plan, pair, configs, progress, first)
    from rich.markup import escape

    from vprbench.sweep.planning import on_dask

    where = "a local Dask cluster" if executor.workers else f"the Dask cluster at {executor.scheduler}"

    def started(n: int) -> None:
        make_console(stderr=True).print(escape(f"{len(plan.cells)} runs on {where} of {n} worker(s)"))

    return on_dask(plan, executor, started)


def robustness_compare(
    plan, runs, pair, out, force, inputs, seen, full_axes=False, free=None, progress=None
) -> None:
    """Write ``compare --robustness`` into ``out``, which the caller checked (``_prepare``: the one
    output check of the command): ``runs`` gives a :class:`~vprbench.run.execute.CellRun` per cell
    of ``plan`` (run here or on a Dask cluster), ``pair`` is the pair as given (its label titles
    the report); ``progress``: the bars' context, open while ``runs`` runs."""
    from rich.markup import escape

    from vprbench.core.output import atomic_folder
    from vprbench.results.cell_index import CELLS, IndexedCell, cell_name, write_index
    from vprbench.run.robustness import (
        cells,
        derived,
        markdown,
        plot,
        robustness_table,
        seeds_text,
        summarise,
    )

    seeds = None if plan.seeds is None else list(plan.seeds)
    records, indexed = [], []
    with atomic_folder(out, force, "robustness", inputs, seen, free=free, checked=True) as tmp:
        with progress or nullcontext():
            for done in runs:
                cell = done.cell
                tag = cell.seed  # None without --seeds (plan_cells), and for unseeded methods
                folder = tmp / CELLS / cell_name(done.label, cell.condition.name, tag)
                folder.mkdir(parents=True)
                done.write(folder)
                records.append((cell.condition.name, cell.method.name, done.label, tag, done.metrics))
                name, condition = cell.method.name, cell.condition.name
                indexed.append(IndexedCell(folder.name, name, done.label, pair.label, condition, tag))
        write_index(tmp, "robustness", indexed)
        full = robustness_table(records, seeds)
        import pandas as pd

        tidy = pd.concat([full, derived(full)], ignore_index=True)
        tidy.to_csv(tmp / "robustness.csv", index=False)
        written = "robustness.md, robustness.csv, robustness.png, index.json, cells/"
        if seeds is not None:
            summarise(tidy).to_csv(tmp / "robustness_summary.csv", index=False)
            written = written.replace("robustness.csv", "robustness.csv, robustness_summary.csv")
        (tmp / "robustness.md").write_text(
            markdown(full, pair.label, seeds) + "\n![auc_pr](robustness.png)\n"
        )
        plot(full, tmp / "robustness.png", pair.label, seeds, full_axes)
    out = free.path if free is not None else out
    title = f"auc_pr under query resampling: {pair.label}" + (f", seeds {seeds_text(seeds)}" if seeds else "")
    make_console().print(terminal_table(cells(full, "auc_pr", brief=True), title))
    make_console().print(escape(f"wrote {out}/ ({written})"))


def terminal_table(grid, title: str, width: int | None = None):
    """Methods x conditions of formatted auc_pr cells as a table fitted to the terminal: the
    conditions furthest right are left out first (the caption names them), the best per column
    marked."""
    from vprbench.core.fitted_table import Column, fitted_table
    from vprbench.core.terminal import table_width

    conditions = [str(c) for c in grid.columns]
    columns = [Column("method", "method", 100, label=True)] + [
        Column(c, c, 90 - i, "high") for i, c in enumerate(conditions)
    ]
    rows = [{"method": str(m), **dict(zip(conditions, map(str, r)))} for m, r in grid.iterrows()]

    def value(row: dict, key: str):
        head = row.get(key, "").split(" ")[0]
        try:
            return None if key == "method" else float(head)
        except ValueError:
            return None

    return fitted_table(
        title, columns, rows, width or table_width(), text=lambda row, key: row.get(key, "–"), value=value
    )
