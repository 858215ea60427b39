"""``ground_truth.npz`` in a run folder: the pair's correct references per query, in CSR form.

Keys: ``indptr`` (n_query + 1), ``indices`` (sorted per query), ``n_ref`` (scalar), and, when the
ground truth has an ignore set (VPR_Tutorial's soft-only matches), ``ignore_indptr`` and
``ignore_indices``. The correct references of query q are ``indices[indptr[q]:indptr[q + 1]]``.
With ``similarity.npy`` (and ``unmatched.npy``) it is enough to recompute every metric outside
vprbench.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vprbench.core.errors import UserError
from vprbench.groundtruth.groundtruth import GroundTruth

NAME = "ground_truth.npz"


def write_truth(gt: GroundTruth, path: Path) -> None:
    """Save ``gt`` (int32 indices when they fit) to ``path``."""
    small = gt.n_ref < 2**31 and gt.indptr[-1] < 2**31
    kind = np.int32 if small else np.int64
    arrays = {
        "indptr": gt.indptr.astype(kind),
        "indices": gt.indices.astype(kind),
        "n_ref": np.int64(gt.n_ref),
    }
    if gt.ignore is not None:
        arrays["ignore_indptr"] = gt.ignore.indptr.astype(kind)
        arrays["ignore_indices"] = gt.ignore.indices.astype(kind)
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def _csr(data, prefix: str, n_ref: int, path: Path) -> tuple[np.ndarray, np.ndarray]:
    indptr = np.asarray(data[f"{prefix}indptr"], dtype=np.int64)
    indices = np.asarray(data[f"{prefix}indices"], dtype=np.int64)
    ok = (
        indptr.ndim == 1
        and indptr.size >= 1
        and indptr[0] == 0
        and (np.diff(indptr) >= 0).all()
        and indices.ndim == 1
        and indptr[-1] == indices.size
        and ((indices >= 0) & (indices < n_ref)).all()
    )
    if not ok:
        raise UserError(
            f"{str(path)!r} is not a ground truth vprbench wrote (bad CSR arrays); re-run to rebuild it"
        )
    return indptr, indices


def read_truth(path: str | Path, description: str = "") -> GroundTruth:
    """The :class:`GroundTruth` saved at ``path`` (a UserError if it is missing or malformed)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            if not {"indptr", "indices", "n_ref"} <= set(data.files):
                raise UserError(f"{str(path)!r} lacks indptr/indices/n_ref; re-run to rebuild it")
            n_ref = int(data["n_ref"])
            indptr, indices = _csr(data, "", n_ref, path)
            ignore = None
            if "ignore_indptr" in data.files:
                i_ptr, i_idx = _csr(data, "ignore_", n_ref, path)
                ignore = GroundTruth(i_ptr, i_idx, n_ref, "ignore set")
    except FileNotFoundError:
        raise UserError(f"{str(path)!r} does not exist; re-run with this vprbench to write it") from None
    except (OSError, ValueError, KeyError) as exc:
        raise UserError(f"cannot read {str(path)!r} ({' '.join(str(exc).split())[:100]}); re-run") from None
    return GroundTruth(indptr, indices, n_ref, description or f"saved in {path.name}", ignore=ignore)
