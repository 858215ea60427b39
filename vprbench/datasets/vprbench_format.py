"""VPR-Bench's dataset layout: ``ref/``, ``query/`` and ``ground_truth_new.npy``."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from vprbench.api import (
    Dataset,
    GroundTruth,
    Option,
    Traverse,
    UserError,
    load_ground_truth,
    register_dataset,
    vprbench_reference_sets,
)
from vprbench.datasets._common import STRICT, FolderTraverses, warn_tolerance_ignored

GT_FILE = "ground_truth_new.npy"


@register_dataset
class VPRBenchFormat(FolderTraverses, Dataset):
    """A dataset folder as VPR-Bench ships it: ``ROOT/ref/``, ``ROOT/query/``, ``ROOT/ground_truth_new.npy``.

    Images are sorted naturally (VPR-Bench's ``0000000.jpg``, ... sort the same way). The ground
    truth is VPR-Bench's pickled object array of rows ``[query_index, [reference indices]]``, so the
    tolerance is baked into the file and ``--tolerance`` has no effect. It is read with vprbench's
    restricted unpickler: plain ints and lists only, a pickle that would run code is refused.

    VPR-Bench pads its tolerance band past the ends of the traverse (Gardens Point's last query
    lists references 200 and 201 of 0..199): such indices are dropped with a warning. A query whose
    every reference is missing, or a row naming a query that does not exist, means the file is not
    this folder's and is refused. ``gt_file`` names another file in ROOT; ``strict=true`` refuses
    non-image files in the image folders instead of skipping them.
    """

    name = "vprbench-format"
    layout = "VPR-Bench: `ROOT/ref/`, `ROOT/query/`, `ROOT/ground_truth_new.npy`"
    truth_note = "the file (restricted unpickler; indices past the ends dropped with a warning)"
    list_order = 60
    summary = "VPR-Bench layout: ref/, query/, ground_truth_new.npy"
    traverses = ("ref", "query")
    default_reference = "ref"
    default_query = "query"
    default_tolerance = 0
    tolerance_unit = "file"
    options = {
        "gt_file": Option(GT_FILE, "ground-truth file in the root"),
        "strict": STRICT,
    }
    needs = f"a VPR-Bench dataset folder: ref/ and query/ of images and {GT_FILE}"
    root_folder = "vprbench"

    def ground_truth(self, reference: Traverse, query: Traverse, tolerance: float) -> GroundTruth:
        warn_tolerance_ignored(self.name, tolerance)
        path = self.root / self.config["gt_file"]
        if not path.is_file():
            raise UserError(f"vprbench-format: no ground-truth file {path.name} in {self.root}; {self.needs}")
        return load_vprbench_ground_truth(path, len(query), len(reference))

    @classmethod
    def example(cls, workdir: Path) -> dict[str, Any]:
        """Eight tiny frames in ref/ and query/ and a VPR-Bench ground truth padded past the end."""
        from vprbench.datasets._common import write_pair

        root = workdir / "vprbench_format"
        write_pair(root, "ref", "query", [f"{i:07d}.jpg" for i in range(8)])
        write_vprbench_ground_truth(root / GT_FILE, [list(range(max(q - 1, 0), q + 2)) for q in range(8)])
        return {"root": root}


def load_vprbench_ground_truth(path: Path, n_query: int, n_ref: int) -> GroundTruth:
    """VPR-Bench rows, indices past the ends dropped with a warning; a query left with none refused."""
    gt = load_ground_truth(path, n_query, n_ref, out_of_range="drop")  # refuses code, bad rows
    raw = vprbench_reference_sets(path, n_query)
    if raw is None:
        return gt  # a boolean matrix or CSV: its shape was checked, nothing can be out of range
    kept = np.diff(gt.indptr)
    emptied = [q for q, refs in enumerate(raw) if refs and kept[q] == 0]
    if emptied:
        q = emptied[0]
        raise UserError(
            f"{path.name}: every reference of query {q} ({min(raw[q])}..{max(raw[q])}) lies outside the "
            f"reference traverse (0..{n_ref - 1}): the file refers to images that do not exist; "
            "give the ground truth of this folder"
        )
    dropped = sum(len(refs) for refs in raw) - int(kept.sum())
    if dropped:
        warnings.warn(
            f"{path.name}: dropped {dropped} reference index(es) past the ends of the "
            f"{n_ref}-image reference traverse (VPR-Bench pads its tolerance band)"
        )
    return gt


def write_vprbench_ground_truth(path: Path, sets: list[list[int]]) -> None:
    """Write rows ``[query_index, [references]]`` as VPR-Bench does (a pickled object array)."""
    rows = np.empty((len(sets), 2), dtype=object)
    for q, refs in enumerate(sets):
        rows[q, 0], rows[q, 1] = q, [int(r) for r in refs]
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, rows, allow_pickle=True)
