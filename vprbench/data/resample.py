"""Query resampling: drive the query at another speed, from another start, with stops, backwards,
or with frames dropped, before any method runs.

Each resampling picks frames of the original query by index, so the ground truth of the new query is
the original ground truth of the frames it shows: rows are selected, never assumed aligned. This
works the same for index-aligned, position-based and explicit ground truth.

Options (dataset options, ``--set dataset.speed=2`` or ``--set speed=2``), applied in this order:

- ``offset``: the query starts at original frame ``offset``;
- ``speed``: frame k of the new query is original frame ``floor(offset + k * speed)`` (0.5 shows each
  frame twice, 2 skips every other one; the query ends at the last original frame);
- ``pauses``: that many stops at seeded random frames, each repeating one frame ``pause_length``
  times (zero velocity);
- ``drop``: a fraction of the frames dropped at random (seeded);
- ``reverse``: the query driven the other way (negative velocity).

``resample_seed`` seeds the random ones.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from vprbench.core.errors import UserError
from vprbench.core.options import Option, parse_options
from vprbench.data.traverse import DatasetPair
from vprbench.groundtruth.groundtruth import GroundTruth

RESAMPLE_OPTIONS: dict[str, Option] = {
    "speed": Option(
        1.0, "original frames per new frame (0.5 shows each twice, 2 skips every other)", low=0.01, high=1000
    ),
    "offset": Option(0, "original frame the query starts at", low=0),
    "pauses": Option(0, "stops at random frames (zero velocity)", low=0, high=100_000),
    "pause_length": Option(10, "frames each stop repeats", low=1, high=100_000),
    "reverse": Option(False, "drive the query the other way (negative velocity)"),
    "drop": Option(0.0, "fraction of frames dropped at random", low=0, high=0.99),
    "resample_seed": Option(0, "seed of the pauses and drops (--seed sets it)", low=0, high=2**32 - 1),
}
RESAMPLE_DEFAULTS: dict[str, Any] = {key: spec.default for key, spec in RESAMPLE_OPTIONS.items()}
#: the longest resampled query, so a tiny speed or many pauses cannot exhaust memory
MAX_QUERY_FRAMES = 10_000_000


def is_identity(options: dict[str, Any]) -> bool:
    return all(options.get(k, v) == v for k, v in RESAMPLE_DEFAULTS.items() if k != "resample_seed")


def query_indices(n: int, options: dict[str, Any]) -> np.ndarray:
    """Original query frame indices of the resampled query, in its order."""
    o = parse_options("resampling", RESAMPLE_OPTIONS, options)
    speed, offset = float(o["speed"]), int(o["offset"])
    if speed <= 0:
        raise UserError(f"speed must be > 0 (use reverse=true to drive backwards), got {speed:g}")
    if not 0 <= offset < n:
        raise UserError(f"offset must be within the query's {n} frames (0..{n - 1}), got {offset}")
    if not 0.0 <= float(o["drop"]) < 1.0:
        raise UserError(f"drop must be a fraction in [0, 1), got {o['drop']}")
    if int(o["pauses"]) < 0 or int(o["pause_length"]) < 1:
        raise UserError(f"pauses must be >= 0 and pause_length >= 1, got {o['pauses']}, {o['pause_length']}")
    count = int(np.floor((n - 1 - offset) / speed)) + 1
    longest = count + min(int(o["pauses"]), count) * int(o["pause_length"])
    if longest > MAX_QUERY_FRAMES:
        raise UserError(
            f"the resampled query would have {longest:,} frames (speed={speed:g}, "
            f"pauses={o['pauses']}, pause_length={o['pause_length']}); at most "
            f"{MAX_QUERY_FRAMES:,}: choose a larger speed or fewer pauses"
        )
    idx = np.floor(offset + np.arange(count) * speed + 1e-9).astype(np.int64)
    idx = idx[idx < n]
    rng = np.random.default_rng([int(o["resample_seed"]), 7])
    if int(o["pauses"]) > 0:
        stops = np.sort(rng.choice(idx.size, size=min(int(o["pauses"]), idx.size), replace=False))
        repeats = np.ones(idx.size, dtype=np.int64)
        repeats[stops] += int(o["pause_length"])
        idx = np.repeat(idx, repeats)
    if float(o["drop"]) > 0:
        keep = rng.random(idx.size) >= float(o["drop"])
        keep[0] = True  # never an empty query
        idx = idx[keep]
    if o["reverse"]:
        idx = idx[::-1].copy()
    return idx


def select_queries(gt: GroundTruth, indices: np.ndarray) -> GroundTruth:
    """The ground truth of the queries ``indices`` (in that order, repeats allowed)."""
    indices = np.asarray(indices, dtype=np.int64)
    starts, counts = gt.indptr[indices], np.diff(gt.indptr)[indices]
    indptr = np.concatenate([[0], np.cumsum(counts)])
    pos = np.repeat(starts, counts) + (np.arange(indptr[-1]) - np.repeat(indptr[:-1], counts))
    ignore = None if getattr(gt, "ignore", None) is None else select_queries(gt.ignore, indices)
    out = GroundTruth(indptr, gt.indices[pos], gt.n_ref, gt.description)
    if ignore is not None:
        out.ignore = ignore
    return out


def resample_pair(pair: DatasetPair, options: dict[str, Any]) -> DatasetPair:
    """The pair with its query resampled by ``options`` (unchanged when they are the defaults)."""
    options = parse_options("resampling", RESAMPLE_OPTIONS, options)
    if is_identity(options):
        return pair
    idx = query_indices(len(pair.query), options)
    from vprbench.core.config import _short

    # as config_name writes them (speed=2, not speed=2.0), so a run and a sweep name a pair alike
    described = ",".join(f"{k}={_short(v)}" for k, v in options.items() if RESAMPLE_DEFAULTS[k] != v)
    query = pair.query.subset(idx, name=f"{pair.query.name}[{described}]", share_decode=True)
    gt = select_queries(pair.ground_truth, idx)
    config = {**pair.config, "resample": {k: v for k, v in options.items() if RESAMPLE_DEFAULTS[k] != v}}
    return replace(pair, dataset=pair.dataset, query=query, ground_truth=gt, config=config)
