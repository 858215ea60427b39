"""VPR_Tutorial's layout: a reference and a query image folder with GThard/GTsoft boolean matrices."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vprbench.api import Dataset, GroundTruth, Option, Traverse, UserError, register_dataset
from vprbench.datasets._common import STRICT, FolderTraverses, ReferenceQuery, warn_tolerance_ignored

SOFT_MODES = ("off", "ignore", "correct")


@register_dataset
class VPRTutorialFormat(ReferenceQuery, FolderTraverses, Dataset):
    """Two image folders under ROOT and boolean ground-truth matrices, as in VPR_Tutorial.

    Layout: ``ROOT/<reference>/``, ``ROOT/<query>/`` (default names ``reference`` and ``query``;
    any subfolder can be named with ``--reference``/``--query``, e.g. StLucia's ``100909_0845`` and
    ``180809_1545``) and ``ROOT/GT.npz`` holding ``GThard`` and ``GTsoft``, or ``ROOT/GThard.npy``
    and ``ROOT/GTsoft.npy``. The matrices are [references x queries], VPR_Tutorial's orientation
    (a [queries x references] matrix is accepted where the shape tells them apart; a square one
    is read as [references x queries]). ``gt_file`` names another ``.npz`` in ROOT.

    How the soft ground truth enters the metrics (``soft``):

    - ``off`` (default, metric spec v1): a best match is correct when it is in GThard; GTsoft is
      not read.
    - ``ignore``: as VPR_Tutorial does, a best match that is in GTsoft but not in GThard is
      excluded from precision (neither a true nor a false positive); the query still counts in
      the recall denominator and recall@K is unchanged. ``metrics.json`` reports ``n_ignored``.
    - ``correct``: GTsoft is the ground truth (every soft match counts as correct).

    The tolerance is in the matrices, so ``--tolerance`` has no effect. ``strict=true`` refuses
    non-image files in the image folders instead of skipping them with a warning.
    """

    name = "vpr-tutorial-format"
    layout = (
        "`ROOT/<ref>/`, `ROOT/<query>/`, `GT.npz` (GThard, GTsoft, [db × q]) or `GThard.npy`/`GTsoft.npy`"
    )
    truth_note = (
        "GThard; `--set soft=ignore` leaves soft-only matches out of precision (VPR_Tutorial's way), "
        "`soft=correct` counts them correct"
    )
    list_order = 70
    summary = "VPR_Tutorial layout: two image folders + GThard/GTsoft matrices"
    any_subfolder = True
    default_tolerance = 0
    tolerance_unit = "file"
    options = {
        "gt_file": Option("GT.npz", "ground-truth file in the root (GThard/GTsoft)"),
        "soft": Option("off", "how soft ground truth counts", choices=tuple(SOFT_MODES)),
        "strict": STRICT,
    }
    needs = (
        "two image folders (reference/ and query/ unless named) and GT.npz with GThard and "
        "GTsoft [references x queries], or GThard.npy (+ GTsoft.npy)"
    )
    root_folder = "vpr_tutorial"

    def matrices(self, n_query: int, n_ref: int) -> tuple[np.ndarray, np.ndarray | None, str]:
        """(GThard, GTsoft or None, where from), read by the strict readers of groundtruth.gtfiles."""
        from vprbench.api import read_npz_matrix, read_plain_npy

        need_soft = self.config["soft"] != "off"
        npz = self.root / self.config["gt_file"]
        if npz.is_file():
            _, hard = read_npz_matrix(npz, n_query, n_ref, soft=False)
            soft = None
            if need_soft:
                key, soft = read_npz_matrix(npz, n_query, n_ref, soft=True)
                if key != "GTsoft":
                    raise UserError(
                        f"{npz} has no GTsoft, which soft={self.config['soft']} needs; add it or use soft=off"
                    )
            return hard, soft, npz.name
        hard, soft = self.root / "GThard.npy", self.root / "GTsoft.npy"
        if not hard.is_file():
            raise UserError(
                f"vpr-tutorial-format: neither {npz.name} nor GThard.npy in {self.root}; {self.needs}"
            )
        if need_soft and not soft.is_file():
            raise UserError(
                f"vpr-tutorial-format: soft={self.config['soft']} needs GTsoft.npy beside "
                f"{hard.name} in {self.root}; add it or use soft=off"
            )
        matrices = [read_plain_npy(p, n_query, n_ref) for p in ((hard, soft) if need_soft else (hard,))]
        if any(m.ndim != 2 for m in matrices):
            raise UserError(
                f"vpr-tutorial-format: {hard.name}/{soft.name} must be boolean matrices "
                f"(references x queries), not index vectors"
            )
        return matrices[0], matrices[1] if need_soft else None, "GThard.npy"

    def ground_truth(self, reference: Traverse, query: Traverse, tolerance: float) -> GroundTruth:
        warn_tolerance_ignored(self.name, tolerance)
        n_q, n_r = len(query), len(reference)
        hard, soft, source = self.matrices(n_q, n_r)
        mode = self.config["soft"]
        if mode == "correct":
            hard, soft = _as_bool(hard, "GThard"), _as_bool(soft, "GTsoft")
            if hard.shape != soft.shape:
                raise UserError(
                    f"{source}: GThard is {hard.shape} but GTsoft {soft.shape}; they must have the same shape"
                )
            return GroundTruth.from_matrix(hard | soft, n_q, n_r, f"{source}: GTsoft as correct")
        gt = GroundTruth.from_matrix(hard, n_q, n_r, f"{source}: GThard")
        if mode == "ignore":
            ignore = GroundTruth.from_matrix(soft, n_q, n_r, "GTsoft")
            gt = GroundTruth(
                gt.indptr, gt.indices, gt.n_ref, f"{source}: GThard, soft-only ignored", ignore=ignore
            )
        return gt

    @classmethod
    def example(cls, workdir: Path) -> dict[str, Any]:
        """Eight tiny frames per folder, GThard = identity, GTsoft = band of +-2 (as [db x q])."""
        from vprbench.datasets._common import write_pair

        root = workdir / "vpr_tutorial"
        write_pair(root, "reference", "query", [f"{i:03d}.jpg" for i in range(8)])
        idx = np.arange(8)
        np.savez(
            root / "GT.npz", GThard=np.eye(8, dtype=bool), GTsoft=np.abs(idx[:, None] - idx[None, :]) <= 2
        )
        return {"root": root}


def _as_bool(matrix: np.ndarray, source: str) -> np.ndarray:
    m = np.asarray(matrix)
    if m.dtype != bool and not np.isin(m, (0, 1)).all():
        raise UserError(f"{source}: ground-truth matrix must be boolean (0/1), got values of {m.dtype}")
    return m.astype(bool)
