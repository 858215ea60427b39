"""Sweeps: many methods (with option variants), pairs and seeds in one resumable call.

- :mod:`.spec`: a spec's method variants, pairs and seeds, and its cells, each with a stable key;
- :mod:`.spec_parse`: reading and checking the TOML spec;
- :mod:`.store`: the sweep folder (a run folder per cell, marker last, lock, stale temp clean-up);
- :mod:`.worker`: running one cell (in this process or on a Dask worker), thread limits;
- :mod:`.dask_exec`: the Dask distributed side (``--workers N``, ``--scheduler ADDRESS``);
- :mod:`.dask_local`: the local cluster's start and, after a stop signal, its quiet teardown;
- :mod:`.engine`: plan, memory check, resume, run, progress;
- :mod:`.tables`, :mod:`.report`: tidy results, spread over seeds, bootstrap, reports.
"""

from vprbench.sweep.engine import SweepOptions, SweepOutcome, run_sweep
from vprbench.sweep.spec import Cell, Spec
from vprbench.sweep.spec_parse import load_spec, parse_seeds, parse_spec

__all__ = [
    "Cell",
    "Spec",
    "SweepOptions",
    "SweepOutcome",
    "load_spec",
    "parse_seeds",
    "parse_spec",
    "run_sweep",
]
