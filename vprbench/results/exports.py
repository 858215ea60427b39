"""The interchange files of a run folder, for other tools: ``retrievals.npz`` (every query's top-K
references and scores), ``pairs.txt`` (hloc's retrieval pairs) and ``descriptors/`` (one float32
row per frame, for methods that have descriptors).

They are written into the run's temporary folder with the rest of the run contract, so they appear
only in a complete result (:func:`vprbench.core.output.atomic_folder`). ``--top-k K`` chooses K (default:
the largest ``--recall-at``); ``--no-descriptors`` leaves ``descriptors/`` out.
"""

from __future__ import annotations

import contextvars
import re
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from vprbench.api.method import Method
from vprbench.core.output_consts import SIMILARITY_LIMIT
from vprbench.data.traverse import Traverse
from vprbench.results.retrievals import retrievals

RETRIEVALS = "retrievals.npz"
PAIRS = "pairs.txt"
DESCRIPTORS = "descriptors"
#: bytes per pairs.txt line assumed by the free-space check (two relative names and a space)
PAIR_LINE_BYTES = 96


@dataclass(frozen=True)
class ExportSettings:
    """``--top-k`` (None: the largest ``--recall-at``) and whether ``descriptors/`` is written."""

    top_k: int | None = None
    descriptors: bool = True


_SETTINGS: contextvars.ContextVar[ExportSettings | None] = contextvars.ContextVar(
    "vprbench_export_settings", default=None
)


def export_settings() -> ExportSettings:
    """The settings of the current command (defaults outside one)."""
    return _SETTINGS.get() or ExportSettings()


@contextmanager
def exporting(top_k: int | None = None, descriptors: bool = True) -> Iterator[ExportSettings]:
    """Runs inside the block write retrievals and pairs of ``top_k`` and (or not) descriptors."""
    token = _SETTINGS.set(ExportSettings(top_k, descriptors))
    try:
        yield export_settings()
    finally:
        _SETTINGS.reset(token)


def export_k(recall_at: tuple[int, ...], settings: ExportSettings | None = None) -> int:
    """K of retrievals.npz and pairs.txt: ``--top-k``, else the largest K of ``--recall-at``."""
    settings = settings or export_settings()
    return int(settings.top_k) if settings.top_k else max(recall_at)


def export_bytes(n_query: int, k: int) -> int:
    """Roughly the bytes retrievals.npz and pairs.txt take (descriptors are checked when known)."""
    return n_query * k * (12 + PAIR_LINE_BYTES)


def descriptor_pair(
    method: Method, reference_features: Any, query_features: Any, n_ref: int, n_query: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """The method's descriptors (:meth:`Method.descriptors`) as float32 (n, d) arrays, or None."""
    got = method.descriptors(reference_features, query_features)
    if got is None:
        return None
    out = []
    for role, value, n in (("reference", got[0], n_ref), ("query", got[1], n_query)):
        if hasattr(value, "detach"):  # a torch tensor
            value = value.detach().cpu().numpy()
        arr = np.asarray(value, dtype=np.float32)
        if arr.ndim != 2 or arr.shape[0] != n:
            raise RuntimeError(
                f"method {method.label} returned {role} descriptors of shape {arr.shape}, expected ({n}, d)"
            )
        out.append(np.ascontiguousarray(arr))
    return out[0], out[1]


def frame_names(trav: Traverse) -> list[str]:
    """Frame names as other tools know them: image paths relative to the traverse's folder (the
    folder config.json records), or the dataset's frame identifiers for rendered frames."""
    from vprbench.results.run_record import traverse_one

    files = traverse_one(trav)["files"]
    return list(files) if files is not None else [str(f) for f in trav.frames]


def write_exports(run: Any, folder: Path) -> list[str]:
    """Write retrievals.npz, pairs.txt and descriptors/ into ``folder``; returns notes on what was
    left out (for metrics.json)."""
    notes: list[str] = []
    k = int(run.settings.get("top_k") or 1)
    n_ref = len(run.pair.reference)
    ret = retrievals(run.result, min(k, n_ref))
    width = ret.k
    if width < min(k, n_ref):
        notes.append(f"retrievals.npz holds {width} references per query: the method ranks no more")
    indices = np.full((ret.indices.shape[0], k), -1, dtype=np.int64)
    scores = np.full(indices.shape, -np.inf, dtype=np.float32)
    indices[:, :width], scores[:, :width] = ret.indices, ret.scores
    q_names, r_names = frame_names(run.pair.query), frame_names(run.pair.reference)
    with open(folder / RETRIEVALS, "wb") as fh:
        np.savez(
            fh,
            indices=indices,
            scores=scores,
            k=np.int64(k),
            query_names=np.array(q_names, dtype=str),
            reference_names=np.array(r_names, dtype=str),
        )
    spaced = next((n for n in [*q_names, *r_names] if re.search(r"\s", n) or not n), None)
    if spaced is not None:
        notes.append(f"pairs.txt not written: the frame name {spaced!r} is empty or holds white space")
    else:
        with open(folder / PAIRS, "w", encoding="utf-8") as fh:
            for q, row in enumerate(indices):
                fh.writelines(f"{q_names[q]} {r_names[r]}\n" for r in row if r >= 0)
    if run.descriptors is not None:
        (folder / DESCRIPTORS).mkdir()
        for role, arr in zip(("reference", "query"), run.descriptors):
            np.save(folder / DESCRIPTORS / f"{role}.npy", arr)
    return notes


def descriptor_bytes(run: Any) -> int:
    """The bytes descriptors/ will take (0 when the run has none)."""
    return 0 if run.descriptors is None else sum(int(a.nbytes) + 128 for a in run.descriptors)


def run_size_estimate(n_query: int, n_ref: int, k: int = 10) -> int:
    """Roughly how many bytes one run folder takes (similarity.npy dominates when it is written), with
    the top ``k`` retrievals and pairs (descriptors/ is checked when its size is known)."""
    matrix = 4 * n_query * n_ref if n_query * n_ref <= SIMILARITY_LIMIT else 0
    return matrix + 100 * n_query + export_bytes(n_query, min(k, n_ref)) + 256 * 1024
