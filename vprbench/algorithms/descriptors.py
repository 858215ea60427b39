"""Descriptor arrays from files, checked row by row, and the similarity between two sets of them.

Descriptor files hold one row per image in traverse order (``.npy``, ``.npz`` with one array or
``FILE.npz:KEY``, or ``.csv``/``.txt``); they are loaded without pickle, so a file can never run code.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vprbench.core.errors import UserError


def load_array(spec: str, option: str) -> np.ndarray:
    """A numeric array from ``.npy``, ``.npz`` (one array, or ``FILE.npz:KEY``), ``.csv`` or ``.txt``."""
    if not spec:
        raise UserError(f"option {option!r} is required: give --set {option}=FILE (.npy, .npz or .csv)")
    path, key = spec, None
    if ".npz:" in spec:
        path, key = spec.rsplit(":", 1)
    if not Path(path).is_file():
        raise UserError(f"{option}: file {path!r} does not exist; give the path of a .npy/.npz/.csv file")
    try:
        if Path(path).suffix.lower() in (".csv", ".txt"):
            return np.loadtxt(
                path, delimiter="," if path.lower().endswith(".csv") else None, ndmin=2, dtype=np.float64
            )
        data = np.load(path, allow_pickle=False)
        if isinstance(data, np.lib.npyio.NpzFile):
            with data:
                names = list(data.files)
                if key is None:
                    key = names[0] if len(names) == 1 else ("descriptors" if "descriptors" in names else None)
                if key not in names:
                    raise UserError(
                        f"{option}: {path!r} holds arrays {names}; name one as {path}:KEY "
                        "or save a single array"
                    )
                data = data[key]
        return np.asarray(data)
    except ValueError as exc:
        raise UserError(
            f"{option}: could not read {path!r} as a numeric array ({exc}); "
            "save it with numpy.save from a float array"
        ) from None
    except OSError as exc:
        raise UserError(f"{option}: {path!r} is not a .npy/.npz/.csv file ({exc})") from None


#: the largest descriptor magnitude accepted: every metric's score of two such sets stays finite
#: (and float32) for any width, where values near 1e300 would overflow the distances to inf
DESCRIPTOR_LIMIT = 1e18
#: the largest similarity accepted: float32's, in which S is kept
SIMILARITY_LIMIT = float(np.finfo(np.float32).max)


def check_rows(
    array: np.ndarray, n: int, what: str, where: str, limit: float = DESCRIPTOR_LIMIT
) -> np.ndarray:
    """Float32 (n, D), D >= 1: the right row count and finite values of magnitude at most ``limit``,
    else a one-line user error."""
    if not np.issubdtype(array.dtype, np.number) or np.issubdtype(array.dtype, np.complexfloating):
        raise UserError(f"{where} holds {array.dtype} values; expected real numbers, one row per image")
    if array.ndim != 2:
        raise UserError(
            f"{where} has shape {array.shape}; expected ({n}, D): one row per image of the {what}"
        )
    if array.shape[0] != n:
        raise UserError(
            f"{where} has {array.shape[0]} rows but the {what} has {n} images; "
            "write one row per image, in traverse order"
        )
    bad, peak = _row_checks(array, limit)
    if bad.size:
        rows = ", ".join(map(str, bad[:5])) + (", ..." if bad.size > 5 else "")
        raise UserError(
            f"{where}: {bad.size} row(s) hold NaN or inf (rows {rows}); fix the descriptors of those images"
        )
    if array.shape[1] == 0:
        raise UserError(f"{where} has shape {array.shape}: rows of width 0; expected ({n}, D) with D >= 1")
    big = peak[1]
    if big.size:
        rows = ", ".join(map(str, big[:5])) + (", ..." if big.size > 5 else "")
        raise UserError(
            f"{where}: {big.size} row(s) hold values beyond +-{limit:.3g} (rows {rows}, largest "
            f"{peak[0]:.3g}); scores would overflow: rescale the values (e.g. divide "
            "them all by the largest)"
        )
    return np.ascontiguousarray(array, dtype=np.float32)


def _row_checks(array: np.ndarray, limit: float, rows: int = 65536) -> tuple[np.ndarray, tuple]:
    """(rows holding NaN/inf, (largest magnitude, rows beyond ``limit``)), read ``rows`` rows at a
    time so that a memory-mapped file of 10^6 descriptors is never copied whole."""
    bad, big, largest = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)], 0.0
    for lo in range(0, len(array), rows):
        part = np.asarray(array[lo : lo + rows])
        if not part.size:
            continue
        mag = np.abs(part)
        bad.append(np.flatnonzero(~np.isfinite(mag).all(axis=1)) + lo)
        big.append(np.flatnonzero((mag > limit).any(axis=1)) + lo)
        largest = max(largest, float(mag.max()))
    return np.concatenate(bad), (largest, np.concatenate(big))


def descriptor_similarity(query: np.ndarray, reference: np.ndarray, metric: str = "cosine") -> np.ndarray:
    """S (n_query, n_ref), higher = more similar: cosine similarity, minus the Euclidean distance
    (``l2``), or minus the mean absolute difference per dimension (``l1``, the ``sad`` kernel).

    Cosine and L2 are computed in float64 so that a descriptor compared with itself is never beaten
    by rounding; a zero descriptor has cosine similarity 0 with everything.
    """
    if metric == "l1":
        from vprbench.algorithms.sad import sad_matrix

        return -sad_matrix(query, reference).astype(np.float64)
    q = np.asarray(query, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    if metric == "cosine":
        qn = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
        rn = r / np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-12)
        return qn @ rn.T
    sq = (q * q).sum(1)[:, None] + (r * r).sum(1)[None, :] - 2.0 * (q @ r.T)
    return -np.sqrt(np.maximum(sq, 0.0))
