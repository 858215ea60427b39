"""Ground truth: for every query, the set of reference indices that count as a correct match.

Stored as a compressed sparse row structure (``indptr``, ``indices``) so that frame tolerances over
20 000 places stay small. Files are parsed without ever executing code from them.
"""

from __future__ import annotations

import csv
import io
import pickle
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from .errors import UserError


class GroundTruth:
    """Per-query sets of correct reference indices (CSR: ``indices[indptr[q]:indptr[q+1]]``).

    ``ignore`` (optional, same shape) holds references that are neither right nor wrong, e.g.
    VPR_Tutorial's GTsoft: a best match in it but not in the correct set leaves precision alone.
    """

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, n_ref: int, description: str,
                 ignore: "GroundTruth | None" = None) -> None:
        self.indptr = np.asarray(indptr, dtype=np.int64)
        self.indices = np.asarray(indices, dtype=np.int64)
        self.n_ref = int(n_ref)
        self.description = description
        if ignore is not None and (ignore.n_query != self.n_query or ignore.n_ref != self.n_ref):
            raise UserError(f"ignore set is {ignore.n_query} x {ignore.n_ref}, ground truth "
                            f"{self.n_query} x {self.n_ref}; give both for the same pair")
        self.ignore = ignore

    @property
    def n_query(self) -> int:
        return len(self.indptr) - 1

    def refs(self, query: int) -> np.ndarray:
        """Sorted correct reference indices of one query."""
        return self.indices[self.indptr[query]:self.indptr[query + 1]]

    @property
    def has_positive(self) -> np.ndarray:
        """True for queries with at least one correct reference (the ones that count)."""
        return np.diff(self.indptr) > 0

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
        found = (pos < keys.size) & (keys[np.minimum(pos, keys.size - 1)] == probe) if keys.size else \
            np.zeros(probe.shape, dtype=bool)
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
    def from_sets(cls, sets: Sequence[Iterable[int]], n_ref: int, description: str = "explicit sets",
                  out_of_range: str = "error") -> "GroundTruth":
        """From one iterable of reference indices per query.

        ``out_of_range='drop'`` drops indices outside ``0..n_ref-1`` (VPR-Bench files pad their
        tolerance band past the ends of the traverse); ``'error'`` refuses them.
        """
        indptr, chunks = [0], []
        for q, refs in enumerate(sets):
            arr = np.unique(np.asarray(list(refs), dtype=np.int64))
            bad = arr[(arr < 0) | (arr >= n_ref)]
            if bad.size:
                if out_of_range == "error":
                    raise UserError(
                        f"ground truth for query {q} names reference {int(bad[0])}, but the reference "
                        f"traverse has {n_ref} images (0..{n_ref - 1}); give the ground truth of this pair"
                    )
                arr = arr[(arr >= 0) & (arr < n_ref)]
            chunks.append(arr)
            indptr.append(indptr[-1] + arr.size)
        indices = np.concatenate(chunks) if chunks else np.zeros(0, dtype=np.int64)
        return cls(np.asarray(indptr), indices, n_ref, description)

    @classmethod
    def frame_tolerance(cls, n_query: int, n_ref: int, tolerance: int,
                        query_to_ref: np.ndarray | None = None) -> "GroundTruth":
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
    def distance_tolerance(cls, query_positions: np.ndarray, ref_positions: np.ndarray,
                           metres: float) -> "GroundTruth":
        """Positions known (metres): ref r is correct when it lies within ``metres`` of the query."""
        from scipy.spatial import cKDTree

        q = np.asarray(query_positions, dtype=np.float64)
        r = np.asarray(ref_positions, dtype=np.float64)
        for name, arr in (("query", q), ("reference", r)):
            if arr.ndim != 2 or arr.shape[1] != 2:
                raise UserError(f"{name} positions must be N x 2 metres, got shape {arr.shape}")
            if not np.isfinite(arr).all():
                raise UserError(f"{name} positions contain NaN or infinite values; fix the positions file")
        hits = cKDTree(r).query_ball_point(q, r=metres) if len(r) else [[] for _ in range(len(q))]
        gt = cls.from_sets(hits, len(r), f"distance tolerance {metres:g} m")
        return gt

    @classmethod
    def from_matrix(cls, matrix: np.ndarray, n_query: int, n_ref: int,
                    description: str = "boolean matrix") -> "GroundTruth":
        """From a boolean matrix: (n_ref, n_query) as VPR_Tutorial's GThard, or (n_query, n_ref)."""
        m = np.asarray(matrix)
        if m.dtype != bool:
            if not np.isin(m, (0, 1)).all():
                raise UserError(f"ground-truth matrix must be boolean (0/1), got values of {m.dtype}")
            m = m.astype(bool)
        if m.shape == (n_ref, n_query):
            m = m.T  # VPR_Tutorial layout: [database x query]
        elif m.shape != (n_query, n_ref):
            raise UserError(
                f"ground-truth matrix has shape {m.shape}; expected ({n_ref}, {n_query}) "
                f"(references x queries) or ({n_query}, {n_ref}) for this pair"
            )
        rows, cols = np.nonzero(m)
        indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n_query))])
        return cls(indptr, cols, n_ref, description)


# ---- files ----------------------------------------------------------------------------------------

_ALLOWED_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
}


class _RestrictedUnpickler(pickle.Unpickler):
    """Unpickles numpy object arrays of ints and lists; refuses every other global."""

    def find_class(self, module: str, name: str):
        if (module, name) in _ALLOWED_GLOBALS:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refused global {module}.{name}")


def _read_npy_header(fh, path: Path) -> tuple[tuple, np.dtype]:
    try:
        version = np.lib.format.read_magic(fh)
        reader = np.lib.format.read_array_header_1_0 if version == (1, 0) else \
            np.lib.format.read_array_header_2_0
        shape, _fortran, dtype = reader(fh)
    except (ValueError, OSError) as exc:
        raise UserError(f"ground-truth file {str(path)!r} is not a valid .npy file ({exc})") from None
    return shape, dtype


def _npy_dtype(path: Path) -> np.dtype:
    with open(path, "rb") as fh:
        return _read_npy_header(fh, path)[1]


def _load_object_npy(path: Path) -> np.ndarray:
    with open(path, "rb") as fh:
        shape, _dtype = _read_npy_header(fh, path)
        try:
            arr = _RestrictedUnpickler(io.BytesIO(fh.read())).load()
        except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError) as exc:
            raise UserError(
                f"refused ground-truth file {str(path)!r}: its pickle holds more than ints and lists "
                f"({exc}); give a plain index list, boolean matrix or CSV"
            ) from None
    return np.asarray(arr, dtype=object).reshape(shape)


def _int(value, path: Path) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise UserError(f"{path}: expected integer indices, found {type(value).__name__} {value!r}")
    return int(value)


def _sets_from_rows(rows, n_query: int, path: Path) -> list[list[int]]:
    """VPR-Bench rows ``[query_index, [ref indices]]`` -> one list per query."""
    sets: list[list[int]] = [[] for _ in range(n_query)]
    for row in rows:
        if len(row) != 2:
            raise UserError(f"{path}: expected rows [query_index, [reference indices]], got {row!r}")
        q = _int(row[0], path)
        if not 0 <= q < n_query:
            raise UserError(
                f"{path}: names query {q}, but the query traverse has {n_query} images (0..{n_query - 1})"
            )
        refs = row[1]
        refs = refs.tolist() if isinstance(refs, np.ndarray) else refs
        refs = [refs] if isinstance(refs, (int, np.integer)) else refs
        if not isinstance(refs, (list, tuple)):
            raise UserError(f"{path}: reference set of query {q} is {type(refs).__name__}, not a list")
        sets[q].extend(_int(r, path) for r in refs)
    return sets


def load_ground_truth(path: str | Path, n_query: int, n_ref: int,
                      out_of_range: str = "error", soft: bool = False) -> GroundTruth:
    """Read ground truth from a VPR-Bench ``.npy``, a boolean ``.npy``/``.npz`` matrix, or a CSV.

    CSV rows are ``query_index,ref_index[,ref_index...]`` (a header line is allowed; several rows
    may name the same query). ``soft`` picks GTsoft instead of GThard from a VPR_Tutorial ``.npz``.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"ground-truth file {str(path)!r} does not exist")
    suffix = path.suffix.lower()
    label = f"file {path.name}"
    if suffix == ".npy":
        if _npy_dtype(path).hasobject:  # VPR-Bench rows: parse without executing anything
            rows = _load_object_npy(path)
            sets = _sets_from_rows(rows, n_query, path)
            return GroundTruth.from_sets(sets, n_ref, label, out_of_range=out_of_range)
        try:
            arr = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise UserError(f"could not read ground-truth file {str(path)!r}: {exc}") from None
        if arr.ndim == 2 and (arr.dtype == bool or arr.shape in ((n_ref, n_query), (n_query, n_ref))):
            return GroundTruth.from_matrix(arr, n_query, n_ref, label)
        if arr.ndim == 1 and arr.shape[0] == n_query and np.issubdtype(arr.dtype, np.integer):
            return GroundTruth.from_sets([[int(v)] if v >= 0 else [] for v in arr], n_ref, label,
                                         out_of_range=out_of_range)
        raise UserError(
            f"ground-truth array in {str(path)!r} has shape {arr.shape}; expected a boolean "
            f"({n_ref}, {n_query}) or ({n_query}, {n_ref}) matrix"
        )
    if suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                keys = list(data.keys())
                key = next((k for k in (("GTsoft", "GThard") if soft else ("GThard", "gt", "ground_truth"))
                            if k in keys), keys[0] if len(keys) == 1 else None)
                if key is None:
                    raise UserError(f"{str(path)!r} holds arrays {keys}; expected GThard (and GTsoft)")
                matrix = data[key]
        except UserError:
            raise
        except Exception as exc:
            raise UserError(f"could not read ground-truth file {str(path)!r}: {exc}") from None
        return GroundTruth.from_matrix(matrix, n_query, n_ref, f"{label}:{key}")
    if suffix == ".csv":
        return GroundTruth.from_sets(_read_csv_sets(path, n_query), n_ref, label, out_of_range=out_of_range)
    raise UserError(f"ground-truth file {str(path)!r}: expected .npy, .npz or .csv, got {suffix or 'no suffix'}")


def _read_csv_sets(path: Path, n_query: int) -> list[list[int]]:
    sets: list[list[int]] = [[] for _ in range(n_query)]
    with open(path, newline="") as fh:
        for line_no, row in enumerate(csv.reader(fh), start=1):
            cells = [c for cell in row for c in cell.replace(";", " ").split()]
            if not cells or cells[0].startswith("#"):
                continue
            try:
                values = [int(c) for c in cells]
            except ValueError:
                if line_no == 1:
                    continue  # header
                raise UserError(f"{path}:{line_no}: expected integers query_index,ref_index..., got {row}") \
                    from None
            q = values[0]
            if not 0 <= q < n_query:
                raise UserError(f"{path}:{line_no}: query {q} out of range 0..{n_query - 1}")
            sets[q].extend(values[1:])
    return sets
