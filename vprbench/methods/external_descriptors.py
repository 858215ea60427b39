"""external-descriptors: descriptors another tool wrote (NetVLAD, CosPlace, LoST-X, your own network).

Descriptor files hold one row per image in traverse order (``.npy``, ``.npz`` with one array or
``FILE.npz:KEY``, or ``.csv``/``.txt``), or are hloc's ``global-feats-*.h5`` matched to the frames by
name (:mod:`vprbench.data.hloc_features`); they are loaded without pickle, so a file can never run code.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vprbench.algorithms.descriptors import check_rows, load_array
from vprbench.api import (
    ExternalMethod,
    MatchResult,
    Option,
    Traverse,
    UserError,
    is_hloc_spec,
    load_hloc_descriptors,
    metric_option,
    register_method,
    shared_options,
    simple_descriptors,
)


@register_method
class ExternalDescriptors(ExternalMethod):
    """Descriptors another tool wrote: one row per image, in traverse order, for both traverses.

    ``ref_descriptors`` / ``query_descriptors`` name the files; left empty on a dataset that gives
    descriptors instead of images (``--dataset descriptors``), its memory-mapped ``.npy`` files are
    read. Past 25 M query x reference entries S is not kept: each query's top-K comes from blocked
    float32 products (:mod:`vprbench.algorithms.knn`). S is the cosine similarity
    (``metric=cosine``, default), minus the Euclidean distance (``metric=l2``) or minus the mean
    absolute difference per dimension (``metric=l1``, the kernel of ``sad``); the best match
    is the row maximum and its confidence the score. With ``backend=seqslam`` the difference
    matrix (-S: 1 - cosine up to a constant, or the distance) goes through OpenSeqSLAM's contrast
    enhancement and sequence search instead (``vprbench.api.seqsearch``; options ``ds``, ``vmin``,
    ``vmax``, ``vstep``, ``R``, ``Rwindow``, ... with its defaults), leaving the first and last
    ds/2 queries unmatched. ``params``, ``layers``
    and ``neurons`` only fill the model-size columns of reports. The extract stage times reading
    the files; to time your network too, use ``external-command``.
    """

    name = "external-descriptors"
    about = (
        "descriptors another tool wrote (`--set ref_descriptors=FILE --set query_descriptors=FILE`, "
        "`.npy`/`.npz`/`.csv`), cosine, L2 or L1, optional `--set backend=seqslam`"
    )
    list_order = 140
    summary = "descriptors from .npy/.npz files another tool wrote; cosine or L2, optional SeqSLAM"
    options = {
        "ref_descriptors": Option(
            "", "file of the reference descriptors (.npy, .npz[:KEY], .csv, .txt, hloc's .h5[:FOLDER])"
        ),
        "query_descriptors": Option("", "file of the query descriptors, same format and width"),
        **metric_option(),
        **shared_options(),
    }

    def extract(self, images, traverse: Traverse, role: str) -> np.ndarray:
        key = "ref_descriptors" if role == "reference" else "query_descriptors"
        if not self.config[key] and traverse.descriptors is not None:  # the dataset gives them
            return traverse_descriptors(traverse, role)
        if is_hloc_spec(self.config[key]):  # hloc's global-feats-*.h5, matched to the frames by name
            from vprbench.results.exports import frame_names
            from vprbench.results.run_record import traverse_one

            folder = traverse_one(traverse)["folder"]
            array = load_hloc_descriptors(
                self.config[key], frame_names(traverse), key, Path(folder).name if folder else None
            )
        else:
            array = load_array(self.config[key], key)
        return check_rows(
            array, len(traverse), f"{role} traverse {traverse.name!r}", f"{key} {self.config[key]!r}"
        )

    def descriptors(self, reference_features, query_features):
        """The descriptors as read, one row per frame (written to descriptors/)."""
        return reference_features, query_features

    def match(self, reference_features, query_features) -> MatchResult:
        return self.match_descriptors(reference_features, query_features)

    def topk_block(self, reference_features, query_features, rows: slice, k: int):
        """The top-K of a query block from the descriptors (backend=none only: SeqSLAM needs S)."""
        if self.opts.backend != "none":
            raise UserError(
                f"method {self.label} with backend=seqslam needs the whole score matrix, so its queries "
                "cannot be split into blocks; use backend=none, or drop --blocks/--workers/--scheduler"
            )
        self.check_widths(reference_features, query_features)
        from vprbench.api.descriptor_match import topk_of_rows

        return topk_of_rows(query_features, reference_features, rows, self.config["metric"], k)

    @classmethod
    def conformance_config(cls, workdir: Path, pair: Any) -> dict[str, Any]:
        ref, query = simple_descriptors(pair.reference), simple_descriptors(pair.query)
        np.save(workdir / "ref.npy", ref)
        np.save(workdir / "query.npy", query)
        return {"ref_descriptors": str(workdir / "ref.npy"), "query_descriptors": str(workdir / "query.npy")}


def traverse_descriptors(traverse: Traverse, role: str) -> np.ndarray:
    """The traverse's own descriptors (a ``.npy`` memory-mapped, or the array its function makes;
    a subset's rows copied), checked."""
    source = traverse.descriptors
    where = f"{role} descriptors {source!r}" if isinstance(source, str) else f"{role} descriptors"
    if isinstance(source, str):
        try:
            array = np.load(source, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise UserError(f"{where} could not be read as a .npy array ({exc})") from None
    else:
        array = source()
    rows = np.asarray(traverse.original_index)
    if len(array) and not (rows.size == len(array) and (rows == np.arange(rows.size)).all()):
        array = array[rows] if rows.size and rows.max() < len(array) else array
    return check_rows(array, len(traverse), f"{role} traverse {traverse.name!r}", where)
