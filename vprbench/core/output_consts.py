"""Names and limits of the run-output contract."""

from __future__ import annotations

import os
from typing import Union

#: above this many entries S is not written (a note in metrics.json says so)
SIMILARITY_LIMIT = 25_000_000
RUN_FILES = (
    "config.json",
    "metrics.json",
    "matches.csv",
    "ground_truth.npz",
    "similarity.npy",
    "unmatched.npy",
    "pr_curve.csv",
    "pr_curve.png",
    "pr_curve_multi.csv",
    "retrievals.npz",
    "pairs.txt",
)
#: written last into every result folder vprbench creates; what --force looks for
MARKER = ".vprbench-result"
MARKER_SCHEMA = 1
#: "failed-cell": a sweep cell whose method failed (its folder holds only the marker)
RESULT_KINDS = ("run", "compare", "robustness", "failed-cell")
#: longest folder or file name accepted (the hidden temporary names add about 40 bytes)
MAX_NAME_BYTES = 200

#: an input as a path, or as (label, path) for the messages
InputPath = Union[str, os.PathLike, tuple[str, Union[str, os.PathLike]]]
