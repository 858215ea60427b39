"""VPR-Bench's cached results, ``precomputed_matches/<dataset>/<technique>/precomputed_data_corrected.npy``,
read without ``pickle`` as a score matrix for ``external-similarity``.

Layout (MubarizZaffar/VPR-Bench, ``performance_comparison.py``, which saves it with ``np.save`` and
reads it back with ``allow_pickle=True``): an object array whose items are ``[0]`` the query
indices, ``[1]`` the matched reference per query, ``[2]`` the matching scores, ``[3]`` every
query's scores over all references (``all_retrievedindices_scores_allqueries``: one row per query,
higher = more similar, the best match being the row maximum), ``[4]`` the encoding and ``[5]``
the matching time. Only item ``[3]`` and the query indices are used: S row ``q`` is the row of
query index ``q``. The pickle goes through the safe ground-truth interpreter
(:mod:`vprbench.groundtruth.gtpickle`) with floats accepted and the same caps.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vprbench.core.errors import UserError
from vprbench.groundtruth.gtfiles import parse_object_npy, read_npy_header, where
from vprbench.groundtruth.gtpickle import DEFAULT_LIMITS, Array, Limits, Refused, describe

NAME = "precomputed_data_corrected.npy"
EXPECTED = (
    "VPR-Bench's precomputed_data_corrected.npy (an object array: query indices, matches, scores, "
    "every query's scores over the references, times)"
)


def is_object_npy(path: str | Path) -> bool:
    """Whether ``path`` is a ``.npy`` file whose header says object dtype (a pickle inside)."""
    path = Path(path)
    if path.suffix.lower() != ".npy" or not path.is_file():
        return False
    try:
        with open(path, "rb") as fh:
            return bool(read_npy_header(fh, f"file {where(path)}")[2].hasobject)
    except UserError:
        return False


def _numbers(value: Any, what: str) -> np.ndarray:
    """A float64 array from a parsed numeric array, a list of numbers, or a list/object array of
    equal-length numeric rows."""
    if isinstance(value, Array) and not value.is_object:
        return np.asarray(value.values, dtype=np.float64)
    items = value.values if isinstance(value, Array) else value if isinstance(value, (list, tuple)) else None
    if items is None:
        raise Refused(f"its {what} is {describe(value)}, not numbers")
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
        return np.asarray(items, dtype=np.float64)
    rows = [_numbers(v, what) for v in items]
    if any(r.ndim != 1 for r in rows) or len({r.size for r in rows}) > 1:
        raise Refused(f"its {what} rows are not numeric rows of one length")
    return np.stack(rows) if rows else np.zeros((0, 0))


def read_precomputed(
    path: str | Path, n_query: int, n_ref: int, limits: Limits = DEFAULT_LIMITS
) -> np.ndarray:
    """S (n_query, n_ref) float64 from VPR-Bench's precomputed file; anything else is one UserError."""
    path = Path(path)
    label = f"VPR-Bench file {where(path)}"
    try:
        arr = parse_object_npy(path, label, EXPECTED, limits, floats=True)
        if len(arr.shape) != 1 or len(arr.values) < 4:
            raise Refused(f"it is an object array of shape {arr.shape}, not of 4 to 6 items")
        queries = _numbers(arr.values[0], "query indices")
        scores = _numbers(arr.values[3], "scores over the references")
    except Refused as exc:
        raise UserError(f"refused {label}: {exc}; give {EXPECTED}") from None
    return _arrange(scores, queries, n_query, n_ref, label)


def _arrange(scores: np.ndarray, queries: np.ndarray, n_query: int, n_ref: int, label: str) -> np.ndarray:
    """Rows in query order, checked against the pair."""
    if scores.ndim != 2 or scores.shape != (n_query, n_ref):
        raise UserError(
            f"{label}: its scores are {' x '.join(map(str, scores.shape))}, but this pair has {n_query} "
            f"queries x {n_ref} references; give the file of this pair's traverses"
        )
    if queries.shape != (n_query,) or not np.array_equal(np.sort(queries), np.arange(n_query)):
        raise UserError(
            f"{label}: its query indices are not 0..{n_query - 1} once each; give the file VPR-Bench "
            "wrote for this query traverse"
        )
    if not np.isfinite(scores).all():
        raise UserError(f"{label}: its scores hold NaN or infinite values; expected finite similarities")
    out = np.empty_like(scores)
    out[queries.astype(np.int64)] = scores
    return out
