"""The options of SeqSLAM's back end and the trajectories they define (see :mod:`.seqsearch`).

Velocity grids (``vgrid``), each over ds steps of the effective (even, by default) ds:

- ``"moves"`` (default, OpenSeqSLAM): ``move = vmin*ds : vmax*ds`` with MATLAB's colon (step 1,
  from ``vmin*ds``, so ``9.6, 10.6, ..., 13.6`` at ds = 12), ``v = move / ds``;
- ``"whole-moves"`` (pySeqSLAM): ``move = int(vmin*ds) .. int(vmax*ds)`` (``9 .. 14`` at ds = 12);
- ``"vstep"``: ``vmin, vmin + vstep, ... <= vmax``.

The first two give 0.8 .. 1.2 for ds = 10 and ``vstep`` is unused by them. Reference offsets
along a trajectory are ``floor(k v)`` for k = 0..ds. With the two OpenSeqSLAM-style grids that is
the float64 product floored exactly as MATLAB and NumPy evaluate it (at ds = 36, say, two
offsets fall one below the "intended" integer, in OpenSeqSLAM too); with ``vstep`` it is
``floor(k v + 1e-9)``, so that decimal velocities give the intended integers, and
``rounding="round"`` (OpenSeqSLAM2-like) adds 0.5 first.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vprbench.core.config import merge_config
from vprbench.core.errors import UserError
from vprbench.core.options import Option

#: OpenSeqSLAM's defaults (``defaultParameters.m``) and the switches for other variants
SEQSLAM_DEFAULTS: dict[str, Any] = {
    "ds": 10,
    "vmin": 0.8,
    "vmax": 1.2,
    "vstep": 0.1,
    "R": 10,
    "Rwindow": 10,
    "search": "centred",
    "even_ds": True,
    "rounding": "floor",
    "vgrid": "moves",
    "enhance_window": "inclusive",
    "ratio_window": "inclusive",
    "precision": "float32",
    "block": 0,
    "threads": 0,
}

CHOICES = {
    "search": ("centred", "backward"),
    "rounding": ("floor", "round"),
    "vgrid": ("moves", "whole-moves", "vstep"),
    "enhance_window": ("inclusive", "half-open"),
    "ratio_window": ("inclusive", "half-open"),
    "precision": ("float32", "float64"),
}

#: doc and range of each option (defaults and choices above): the one table every SeqSLAM user shares
_OPTION_DOCS: dict[str, tuple[str, float | None, float | None]] = {
    "ds": ("sequence length in query frames", 1, 10_000),
    "vmin": ("lowest velocity searched (reference frames per query frame)", 0, 100),
    "vmax": ("highest velocity searched", 0, 100),
    "vstep": ("velocity step (vgrid=vstep only)", 1e-3, 100),
    "R": ("contrast-enhancement window in reference rows (0 = off; 1 is refused)", 0, 100_000),
    "Rwindow": ("ratio-test window around the best match (reference frames)", 0, 1_000_000),
    "even_ds": ("round an odd ds up to even, as OpenSeqSLAM does", None, None),
    "search": ("centred (OpenSeqSLAM's code) or backward (causal) sequences", None, None),
    "rounding": ("trajectory steps: floor (OpenSeqSLAM) or round (OpenSeqSLAM2)", None, None),
    "vgrid": ("velocity grid: moves (OpenSeqSLAM's), whole-moves (pySeqSLAM) or vstep", None, None),
    "enhance_window": ("contrast window: inclusive +-R//2 or half-open R wide", None, None),
    "ratio_window": ("ratio window: inclusive +-Rwindow//2 or half-open Rwindow wide", None, None),
    "precision": ("arithmetic of the search", None, None),
    "block": ("queries per block (0 = automatic; memory only, results unchanged)", 0, 10_000_000),
    "threads": ("worker threads (0 = automatic; results unchanged)", 0, 1024),
}

_EPS = 1e-9


def seqslam_option_specs(ds: int | None = None, prefix: str = "") -> dict[str, Option]:
    """The back end's options declared (default, range or choices, doc); ``ds`` overrides its default
    (flynet+seqslam: 20), ``prefix`` starts each doc (e.g. ``"backend=seqslam: "``)."""
    specs = {}
    for key, default in SEQSLAM_DEFAULTS.items():
        doc, low, high = _OPTION_DOCS[key]
        value = ds if key == "ds" and ds is not None else default
        specs[key] = Option(value, prefix + doc, low=low, high=high, choices=CHOICES.get(key))
    return specs


def seqslam_options(**options: Any) -> dict[str, Any]:
    """SEQSLAM_DEFAULTS updated by ``options``, checked (unknown keys or bad values: UserError)."""
    opts = merge_config("seqslam back end", SEQSLAM_DEFAULTS, options)
    for key, allowed in CHOICES.items():
        if opts[key] not in allowed:
            raise UserError(f"seqslam: {key} must be one of {', '.join(allowed)}, got {opts[key]!r}")
    if opts["ds"] < 1:
        raise UserError(f"seqslam: ds (sequence length) must be >= 1, got {opts['ds']}")
    if not 0 <= opts["vmin"] <= opts["vmax"]:
        raise UserError(f"seqslam: need 0 <= vmin <= vmax, got vmin={opts['vmin']} vmax={opts['vmax']}")
    if opts["vstep"] <= 0:
        raise UserError(f"seqslam: vstep must be > 0, got {opts['vstep']}")
    if opts["R"] < 0 or opts["R"] == 1:
        raise UserError(f"seqslam: R (contrast window) must be 0 (off) or >= 2, got {opts['R']}")
    if opts["Rwindow"] < 0:
        raise UserError(f"seqslam: Rwindow must be >= 0, got {opts['Rwindow']}")
    if opts["block"] < 0 or opts["threads"] < 0:
        raise UserError(
            f"seqslam: block and threads must be >= 0 (0 = automatic), "
            f"got block={opts['block']} threads={opts['threads']}"
        )
    return opts


def effective_ds(opts: dict[str, Any]) -> int:
    """ds after OpenSeqSLAM's rounding up to even when ``even_ds`` is set."""
    ds = int(opts["ds"])
    return ds + ds % 2 if opts["even_ds"] else ds


def velocities(opts: dict[str, Any]) -> np.ndarray:
    """The velocities searched (reference frames per query frame)."""
    ds, vmin, vmax = effective_ds(opts), opts["vmin"], opts["vmax"]
    if opts["vgrid"] == "moves":
        lo, hi = vmin * ds, vmax * ds
        n = int(math.floor(hi - lo + _EPS))
        return (lo + np.arange(n + 1)) / ds
    if opts["vgrid"] == "whole-moves":
        return np.arange(int(vmin * ds), int(vmax * ds) + 1) / ds
    n = int(math.floor((vmax - vmin) / opts["vstep"] + _EPS))
    return vmin + opts["vstep"] * np.arange(n + 1)


def trajectories(**options: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(dq, dr)``: query offsets (ds+1,) and distinct reference offsets (n_traj, ds+1) relative
    to the matched query and reference."""
    opts = seqslam_options(**options)
    ds = effective_ds(opts)
    k = np.arange(ds + 1)
    exact = opts["vgrid"] != "vstep" and opts["rounding"] == "floor"
    half = 0.5 if opts["rounding"] == "round" else 0.0

    def step(x: np.ndarray) -> np.ndarray:
        return np.floor(x if exact else x + half + _EPS).astype(np.int64)

    rows = []
    for v in velocities(opts):
        if opts["search"] == "centred":
            rows.append(step(k * v) - ds // 2)
        else:
            rows.append(-step((ds - k) * v))
    dq = k - ds // 2 if opts["search"] == "centred" else k - ds
    return dq, np.unique(np.array(rows), axis=0)


def seqslam_min_length(ds: int, **options: Any) -> int:
    """The shortest traverse (query or reference) a sequence of length ``ds`` fits in."""
    dq, dr = trajectories(ds=ds, **options)
    ref_span = int((dr.max(axis=1) - dr.min(axis=1)).min()) + 1
    return max(len(dq), ref_span)


def seqslam_unmatched(n_query: int, ds: int, **options: Any) -> int:
    """How many queries have no full sequence and so stay unmatched by design."""
    dq, _ = trajectories(ds=ds, **options)
    return min(int(n_query), len(dq) - 1)
