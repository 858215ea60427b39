"""The work a sweep implies, checked before anything starts: seeds, grid combinations, cells and
bootstrap resamples, each refused in one line with its estimate when it is beyond what a sweep can
finish (hours of work or memory it cannot have)."""

from __future__ import annotations

import math
from typing import Any

from vprbench.core.errors import UserError

#: the most seeds, method variants of one entry and cells a sweep may plan
MAX_SEEDS = 10_000
MAX_VARIANTS = 10_000
MAX_CELLS = 100_000
#: the most bootstrap resamples, and the most resample-cells (B x cells) they may cost
MAX_BOOTSTRAP = 100_000
MAX_BOOTSTRAP_WORK = 10_000_000
#: seconds one resample of one cell takes (1.7e-4 measured for 200 queries on 2 busy cores), for the estimate
SECONDS_PER_RESAMPLE = 2e-4


def check_seed_count(n: int, part: str) -> None:
    if n > MAX_SEEDS:
        what = f"{part!r} makes" if part else "that is"
        raise UserError(
            f"seeds: {what} {n:,} seeds, each a run of every seeded method on every pair; give at "
            f"most {MAX_SEEDS:,} seeds"
        )


def check_variant_count(where: str, grid_sizes: list[int], variants: Any) -> None:
    n_var = len(variants) if isinstance(variants, list) and variants else 1
    n = math.prod(grid_sizes) * n_var
    if n > MAX_VARIANTS:
        sizes = " x ".join(map(str, grid_sizes)) + (f" x {n_var} variants" if n_var > 1 else "")
        raise UserError(
            f"{where}.grid: {sizes} make {n:,} method variants, each run on every pair and seed; "
            f"give at most {MAX_VARIANTS:,}"
        )


def check_cell_count(spec: Any) -> None:
    n = sum(len(spec.pairs) * (len(spec.seeds) if m.seeded else 1) for m in spec.methods)
    if n > MAX_CELLS:
        raise UserError(
            f"the sweep plans {n:,} cells ({len(spec.methods)} method variant(s) x {len(spec.pairs)} "
            f"pair(s) x {len(spec.seeds)} seed(s)), each a full run; give at most {MAX_CELLS:,} "
            "(fewer seeds, grid values or pairs)"
        )


def check_bootstrap(n_boot: int | None, n_cells: int) -> None:
    """``--bootstrap B`` over ``n_cells`` cells: at most :data:`MAX_BOOTSTRAP` resamples and
    :data:`MAX_BOOTSTRAP_WORK` resample-cells (about half an hour here)."""
    n_boot = n_boot or 0
    if n_boot < 0:
        raise UserError(f"--bootstrap must be 0 or more, got {n_boot}")
    work = n_boot * max(n_cells, 1)
    if n_boot > MAX_BOOTSTRAP or work > MAX_BOOTSTRAP_WORK:
        hours = work * SECONDS_PER_RESAMPLE / 3600
        fit = max(1, min(MAX_BOOTSTRAP, MAX_BOOTSTRAP_WORK // max(n_cells, 1)))
        raise UserError(
            f"--bootstrap {n_boot:,} over {n_cells:,} cell(s) is {work:,} resamples, about {hours:,.1f} "
            f"hours of work; give --bootstrap {fit:,} or less (1000-10000 is usual)"
        )
