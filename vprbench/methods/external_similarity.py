"""external-similarity: a score matrix another tool computed, scored by vprbench's evaluator."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vprbench.algorithms.descriptors import SIMILARITY_LIMIT, check_rows, descriptor_similarity, load_array
from vprbench.api import (
    ExternalMethod,
    MatchResult,
    Option,
    Traverse,
    UserError,
    is_object_npy,
    read_precomputed,
    register_method,
    shared_options,
    simple_descriptors,
)


@register_method
class ExternalSimilarity(ExternalMethod):
    """A precomputed score matrix, n_query x n_ref (``similarity=FILE``; ``.npy``/``.npz``/``.csv``, or
    VPR-Bench's ``precomputed_data_corrected.npy``, read without pickle: :mod:`vprbench.data.precomputed`).

    Higher is more similar unless ``higher_is_better=false`` (distances), which negates it. A
    reference-by-query matrix (VPR_Tutorial's layout) is refused unless ``transpose=true``. The
    best match is the row maximum; ``backend=seqslam`` runs the sequence search on -S instead.
    """

    name = "external-similarity"
    about = (
        "a score matrix another tool wrote (`--set similarity=FILE`, n_query x n_ref; "
        "`higher_is_better=false` for distances, `transpose=true` for ref x query)"
    )
    temporal = "–"
    list_order = 150
    summary = "a precomputed n_query x n_ref score matrix from a file"
    streams_scores = False  # S is read whole from its file
    options = {
        "similarity": Option("", "file of the n_query x n_ref scores (.npy, .npz[:KEY], .csv, .txt)"),
        "higher_is_better": Option(True, "true for similarities; false for distances (negated)"),
        "transpose": Option(False, "the file is n_ref x n_query (VPR_Tutorial's layout)"),
        **shared_options(),
    }

    def setup(self) -> None:
        super().setup()
        self._n_ref: int | None = None  # the reference's size, to check the matrix against

    def extract(self, images, traverse: Traverse, role: str) -> Any:
        if role == "reference":
            self._n_ref = len(traverse)
            return self._n_ref
        spec, n_ref, n_query = self.config["similarity"], self._n_ref, len(traverse)
        if is_object_npy(spec):  # VPR-Bench's precomputed_data_corrected.npy, read without pickle
            matrix = read_precomputed(spec, n_query, n_ref)
            return matrix if self.config["higher_is_better"] else -matrix
        matrix = load_array(spec, "similarity")
        if self.config["transpose"]:
            matrix = matrix.T
        elif matrix.ndim == 2 and matrix.shape == (n_ref, n_query) and n_ref != n_query:
            raise UserError(
                f"similarity {spec!r} is {n_ref} x {n_query} (reference x query); expected "
                f"{n_query} x {n_ref} (query x reference): pass --set transpose=true"
            )
        if matrix.ndim == 2 and matrix.shape[0] == n_query and matrix.shape[1] != n_ref:
            raise UserError(
                f"similarity {spec!r} has {matrix.shape[1]} columns but the reference has "
                f"{n_ref} images; expected shape {n_query} x {n_ref}"
            )
        matrix = check_rows(
            matrix, n_query, f"query traverse {traverse.name!r}", f"similarity {spec!r}", SIMILARITY_LIMIT
        )
        return matrix if self.config["higher_is_better"] else -matrix

    def match(self, reference_features, query_features) -> MatchResult:
        return self.finish(np.asarray(query_features, dtype=np.float64))

    @classmethod
    def conformance_config(cls, workdir: Path, pair: Any) -> dict[str, Any]:
        ref, query = simple_descriptors(pair.reference), simple_descriptors(pair.query)
        np.save(workdir / "similarity.npy", descriptor_similarity(query, ref).astype(np.float32))
        return {"similarity": str(workdir / "similarity.npy")}
