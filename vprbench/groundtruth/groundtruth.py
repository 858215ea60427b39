"""Ground truth: for every query, the set of reference indices that count as a correct match.

Stored as a compressed sparse row structure (``indptr``, ``indices``) so that frame tolerances over
20 000 places stay small. Files are parsed without ever executing code from them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from vprbench.core.errors import UserError
from vprbench.groundtruth.gtfiles import (
    npy_dtype,
    read_csv_sets,
    read_npz_matrix,
    read_plain_npy,
    read_vprbench_rows,
    where,
)


class GroundTruth:
    """Per-query sets of correct reference indices (CSR: ``indices[indptr[q]:indptr[q+1]]``).

    ``ignore`` (optional, same shape) holds references that are neither right nor wrong, e.g.
    VPR_Tutorial's GTsoft: a best match in it but not in the correct set leaves precision alone.
    """

    def __init__(
        self,
        indptr: np.ndarray,
        indices: np.ndarray,
        n_ref: int,
        description: str,
        ignore: "GroundTruth | None" = None,
    ) -> None:
        self.indptr = np.asarray(indptr, dtype=np.int64)
        self.indices = np.asarray(indices, dtype=np.int64)
        self.n_ref = int(n_ref)
        self.description = description
        if ignore is not None and (ignore.n_query != self.n_query or ignore.n_ref != self.n_ref):
            raise UserError(
                f"ignore set is {ignore.n_query} x {ignore.n_ref}, ground truth "
                f"{self.n_query} x {self.n_ref}; give both for the same pair"
            )
        self.ignore = ignore

    @property
    def n_query(self) -> int:
        return len(self.indptr) - 1

    def refs(self, query: int) -> np.ndarray:
        """Sorted correct reference indices of one query."""
        return self.indices[self.indptr[query] : self.indptr[query + 1]]

    @property
    def has_positive(self) -> np.ndarray:
        """True for queries with at least one correct reference (the ones that count)."""
        return np.diff(self.indptr) > 0

    def require_positive(self) -> None:
        """Refuse ground truth in which no query has a true reference (every metric would be 0)."""
        if not self.has_positive.any():
            raise UserError(
                f"the ground truth ({self.description}) leaves no query with a true reference "
                f"({self.n_query} queries, {self.n_ref} references): every metric would be 0; check "
                "the tolerance, the positions or the ground-truth file of this pair"
            )

    def contains(self, queries: np.ndarray, refs: np.ndarray) -> np.ndarray:
        """Elementwise: is ``refs[i]`` correct for ``queries[i]``? (-1 refs are never correct)."""
        queries = np.asarray(queries, dtype=np.int64)
        refs = np.asarray(refs, dtype=np.int64)
        out = np.zeros(refs.shape, dtype=bool)
        flat_q, flat_r = np.broadcast_to(queries, refs.shape).ravel(), refs.ravel()
        # each query's set is sorted: key = q * n_ref + r is globally sorted too
        keys = np.repeat(np.arange(self.n_query, dtype=np.int64), np.diff(self.indptr)) * self.n_ref
        keys += self.indices
        probe = flat_q * self.n_ref + flat_r
        pos = np.searchsorted(keys, probe)
        found = (
            (pos < keys.size) & (keys[np.minimum(pos, keys.size - 1)] == probe)
            if keys.size
            else np.zeros(probe.shape, dtype=bool)
        )
        out.ravel()[:] = found & (flat_r >= 0) & (flat_r < self.n_ref)
        return out

    def to_matrix(self) -> np.ndarray:
        """Dense boolean (n_query, n_ref) matrix (for small pairs and tests)."""
        mat = np.zeros((self.n_query, self.n_ref), dtype=bool)
        rows = np.repeat(np.arange(self.n_query), np.diff(self.indptr))
        mat[rows, self.indices] = True
        return mat

    # ---- constructors -------------------------------------------------------------------------

    @classmethod
    def from_sets(
        cls,
        sets: Sequence[Iterable[int]],
        n_ref: int,
        description: str = "explicit sets",
        out_of_range: str = "error",
    ) -> "GroundTruth":
        """From one iterable of reference indices per query.

        ``out_of_range='drop'`` drops indices outside ``0..n_ref-1`` (VPR-Bench files pad their
        tolerance band past the ends of the traverse); ``'error'`` refuses them.
        """
        indptr, chunks = [0], []
        for q, refs in enumerate(sets):
            arr = np.unique(_index_array(refs, q))
            bad = arr[(arr < 0) | (arr >= n_ref)]
            if bad.size:
                if out_of_range == "error":
                    raise UserError(
                        f"ground truth for query {q} names reference {int(bad[0])}, but the reference "
                        f"traverse has {n_ref} images (0..{n_ref - 1}); give the ground truth of this pair, "
                        "or pass --clip-ground-truth to drop indices past the ends (VPR-Bench files "
                        "pad their tolerance bands)"
                    )
                arr = arr[(arr >= 0) & (arr < n_ref)]
            chunks.append(arr)
            indptr.append(indptr[-1] + arr.size)
        indices = np.concatenate(chunks) if chunks else np.zeros(0, dtype=np.int64)
        return cls(np.asarray(indptr), indices, n_ref, description)

    @classmethod
    def frame_tolerance(
        cls, n_query: int, n_ref: int, tolerance: int, query_to_ref: np.ndarray | None = None
    ) -> "GroundTruth":
        """Index-aligned traverses: ref r is correct for query q when |r - aligned(q)| <= tolerance.

        ``query_to_ref`` gives the aligned reference index of each query (identity by default);
        a negative entry means the query has no counterpart.
        """
        if tolerance < 0:
            raise UserError(f"frame tolerance must be >= 0, got {tolerance}")
        centre = np.arange(n_query) if query_to_ref is None else np.asarray(query_to_ref, dtype=np.int64)
        if centre.shape != (n_query,):
            raise UserError(f"index map must have one entry per query ({n_query}), got {centre.shape}")
        if query_to_ref is None and n_query != n_ref:
            raise UserError(
                f"a frame tolerance needs index-aligned traverses of equal length, but the reference has "
                f"{n_ref} images and the query {n_query}; give --ground-truth FILE instead"
            )
        lo = np.clip(centre - tolerance, 0, n_ref)
        hi = np.clip(centre + tolerance + 1, 0, n_ref)
        hi = np.where(centre < 0, lo, hi)
        counts = np.maximum(hi - lo, 0)
        indptr = np.concatenate([[0], np.cumsum(counts)])
        indices = np.repeat(lo, counts) + (np.arange(indptr[-1]) - np.repeat(indptr[:-1], counts))
        return cls(indptr, indices, n_ref, f"frame tolerance {tolerance}")

    @classmethod
    def distance_tolerance(
        cls, query_positions: np.ndarray, ref_positions: np.ndarray, metres: float
    ) -> "GroundTruth":
        """Positions known (metres): ref r is correct when it lies within ``metres`` of the query."""
        from scipy.spatial import cKDTree

        q = np.asarray(query_positions, dtype=np.float64)
        r = np.asarray(ref_positions, dtype=np.float64)
        for name, arr in (("query", q), ("reference", r)):
            if arr.ndim != 2 or arr.shape[1] != 2:
                raise UserError(f"{name} positions must be N x 2 metres, got shape {arr.shape}")
            if not np.isfinite(arr).all():
                raise UserError(f"{name} positions contain NaN or infinite values; fix the positions file")
        description = f"distance tolerance {metres:g} m"
        if not len(r) or not len(q):
            return cls(np.zeros(len(q) + 1, np.int64), np.zeros(0, np.int64), len(r), description)
        # every (query, reference) pair within the radius from two trees at once (no n x n matrix,
        # no Python list per query): 10^6 x 10^6 positions in seconds
        pairs = cKDTree(q).sparse_distance_matrix(cKDTree(r), metres, output_type="ndarray")
        key = pairs["i"].astype(np.int64) * len(r)
        key += pairs["j"]
        del pairs
        key.sort()  # by query, then reference
        indptr = np.searchsorted(key, np.arange(len(q) + 1, dtype=np.int64) * len(r))
        key -= np.repeat(np.arange(len(q), dtype=np.int64) * len(r), np.diff(indptr))
        return cls(indptr, key, len(r), description)

    @classmethod
    def from_matrix(
        cls, matrix: np.ndarray, n_query: int, n_ref: int, description: str = "boolean matrix"
    ) -> "GroundTruth":
        """From a boolean matrix: (n_ref, n_query) as VPR_Tutorial's GThard, or (n_query, n_ref)."""
        m = np.asarray(matrix)
        if m.ndim != 2 or m.dtype.fields is not None or m.dtype.kind not in "biuf":
            raise UserError(
                f"ground-truth matrix must be a 2-D boolean (0/1) array, got {m.ndim}-D {m.dtype.str} data"
            )
        if m.shape not in ((n_ref, n_query), (n_query, n_ref)):
            raise UserError(
                f"ground-truth matrix has shape {m.shape}; expected ({n_ref}, {n_query}) "
                f"(references x queries) or ({n_query}, {n_ref}) for this pair"
            )
        if m.dtype != bool:
            if not np.isin(m, (0, 1)).all():
                raise UserError(f"ground-truth matrix must be boolean (0/1), got other values of {m.dtype}")
            m = m.astype(bool)
        if m.shape == (n_ref, n_query):
            m = m.T  # VPR_Tutorial layout: [database x query] (square: taken as this one)
        rows, cols = np.nonzero(m)
        indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n_query))])
        return cls(indptr, cols, n_ref, description)


def _index_array(refs: Iterable[int], query: int) -> np.ndarray:
    """Reference indices of one query as int64 (refuses bools, non-integers and >= 2**63)."""
    if isinstance(refs, np.ndarray) and refs.dtype == np.int64 and refs.ndim == 1:
        return refs
    values = list(refs)
    if not all(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) for v in values):
        raise UserError(
            f"ground truth for query {query}: expected integer reference indices, got "
            f"{sorted({type(v).__name__ for v in values})[:3]}"
        )
    if any(not -(2**63) <= int(v) < 2**63 for v in values):
        raise UserError(f"ground truth for query {query} holds an index that does not fit in 64 bits")
    return np.asarray([int(v) for v in values], dtype=np.int64)


# ---- files ----------------------------------------------------------------------------------------
# The readers live in gtfiles (and the pickle interpreter in gtpickle); these names stay for callers.


def _npy_dtype(path: Path) -> np.dtype:
    return npy_dtype(Path(path))


def _load_object_npy(path: Path) -> list[tuple[int, np.ndarray]]:
    """VPR-Bench rows ``(query_index, reference indices)``, read without ``pickle``."""
    return read_vprbench_rows(Path(path))


def _sets_from_rows(rows: Sequence[tuple[int, np.ndarray]], n_query: int, path: Path) -> list[np.ndarray]:
    """VPR-Bench rows -> one reference array per query (a query named twice is refused)."""
    sets: list[np.ndarray] = [np.zeros(0, dtype=np.int64)] * n_query
    seen: dict[int, int] = {}
    for i, (q, refs) in enumerate(rows):
        if not 0 <= q < n_query:
            raise UserError(
                f"ground-truth file {where(path)} names query {q}, but the query traverse has "
                f"{n_query} images (0..{n_query - 1}); give the ground truth of this pair"
            )
        if q in seen:
            raise UserError(
                f"ground-truth file {where(path)}: rows {seen[q]} and {i} both name query {q}; "
                "give one row per query"
            )
        seen[q] = i
        sets[q] = refs
    return sets


def vprbench_reference_sets(path: str | Path, n_query: int) -> list[set[int]] | None:
    """Each query's reference indices as a VPR-Bench object ``.npy`` names them, before any range
    check; None for any other file (a boolean matrix or a CSV)."""
    path = Path(path)
    if path.suffix.lower() != ".npy" or not _npy_dtype(path).hasobject:
        return None
    return [set(refs) for refs in _sets_from_rows(_load_object_npy(path), n_query, path)]


def load_ground_truth(
    path: str | Path, n_query: int, n_ref: int, out_of_range: str = "error", soft: bool = False
) -> GroundTruth:
    """Read ground truth from a VPR-Bench ``.npy``, a boolean ``.npy``/``.npz`` matrix, or a CSV.

    CSV rows are ``query_index,ref_index[,ref_index...]``, one row per query (a header of names is
    allowed). ``soft`` picks GTsoft instead of GThard from a VPR_Tutorial ``.npz``. Ground truth
    in which no query has a true reference is refused.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"ground-truth file {where(path)} does not exist")
    try:
        gt = _load(path, n_query, n_ref, out_of_range, soft)
    except UserError as exc:
        if where(path) in str(exc):
            raise
        raise UserError(f"ground-truth file {where(path)}: {exc}") from None
    except OSError as exc:
        raise UserError(
            f"could not read ground-truth file {where(path)}: {exc.strerror or 'I/O error'}"
        ) from None
    if not gt.has_positive.any():
        dropped = " once indices outside the reference traverse are dropped" if out_of_range == "drop" else ""
        raise UserError(
            f"ground-truth file {where(path)} leaves no query with a true reference{dropped} "
            f"({n_query} queries, {n_ref} references): every metric would be 0; "
            "give the ground truth of this pair"
        )
    return gt


def _load(path: Path, n_query: int, n_ref: int, out_of_range: str, soft: bool) -> GroundTruth:
    suffix = path.suffix.lower()
    label = f"file {path.name}"
    if suffix == ".npy":
        if npy_dtype(path).hasobject:  # VPR-Bench rows: parse without executing anything
            sets = _sets_from_rows(read_vprbench_rows(path), n_query, path)
            gt = GroundTruth.from_sets(sets, n_ref, label, out_of_range=out_of_range)
        else:
            arr = read_plain_npy(path, n_query, n_ref)
            if arr.ndim == 2:
                gt = GroundTruth.from_matrix(arr, n_query, n_ref, label)
            else:
                gt = GroundTruth.from_sets(
                    [arr[q : q + 1] if arr[q] >= 0 else arr[:0] for q in range(n_query)],
                    n_ref,
                    label,
                    out_of_range=out_of_range,
                )
    elif suffix == ".npz":
        key, matrix = read_npz_matrix(path, n_query, n_ref, soft)
        gt = GroundTruth.from_matrix(matrix, n_query, n_ref, f"{label}:{key}")
    elif suffix == ".csv":
        gt = GroundTruth.from_sets(read_csv_sets(path, n_query), n_ref, label, out_of_range=out_of_range)
    else:
        raise UserError(
            f"ground-truth file {where(path)}: expected .npy, .npz or .csv, got {suffix[:20] or 'no suffix'}"
        )
    return gt
