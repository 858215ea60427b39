"""The dataset interface: named traverses of one route and the ground truth between them."""

from __future__ import annotations

import math
import os
from numbers import Real
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from vprbench.core.config import config_name
from vprbench.core.errors import UserError
from vprbench.core.options import Option, describe_options, describe_plugin, parse_options, settle_options
from vprbench.data.traverse import DatasetPair, Traverse
from vprbench.groundtruth.groundtruth import GroundTruth

#: a frame tolerance beyond this is refused (far past the length of any traverse)
MAX_FRAME_TOLERANCE = 10**9


def check_tolerance(value, unit: str = "frames") -> float | int:
    """``--tolerance`` as a finite number >= 0; a whole number of frames where the unit is frames."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise UserError(f"--tolerance must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0:
        raise UserError(
            f"--tolerance must be a finite number >= 0 ({unit}), got {v:g}; give e.g. --tolerance 2"
        )
    if unit != "frames":
        return v
    if not v.is_integer():
        raise UserError(
            f"--tolerance {v:g}: frame tolerances are whole frames; give an integer "
            f"such as {math.floor(v)} or {math.ceil(v)}"
        )
    if v > MAX_FRAME_TOLERANCE:
        raise UserError(
            f"--tolerance {v:g} frames is too large; give at most {MAX_FRAME_TOLERANCE} "
            "(any tolerance past the traverse's length already accepts every reference)"
        )
    return int(v)


class Dataset:
    """Base class of every dataset plugin.

    Subclasses set ``name``, ``summary``, ``traverses`` (names), ``default_reference`` and
    ``default_query``, ``default_tolerance`` (frames, or metres where ``tolerance_unit`` says so)
    and implement :meth:`traverse`. ``tolerance_unit`` is "frames", "metres", or "file" for datasets
    whose ground-truth file fixes the correct references. Index-aligned datasets need nothing else;
    others override :meth:`ground_truth`. ``needs`` says in words what must be on disk,
    ``root_folder`` the folder name looked for under ``$VPRBENCH_DATA`` when no ``--root`` is given.
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    traverses: ClassVar[tuple[str, ...]] = ()
    default_reference: ClassVar[str] = ""
    default_query: ClassVar[str] = ""
    default_tolerance: ClassVar[float] = 0
    tolerance_unit: ClassVar[str] = "frames"
    options: ClassVar[dict[str, Option]] = {}
    #: derived from ``options`` (a plugin may instead set only this plain dict)
    default_config: ClassVar[dict[str, Any]] = {}
    needs: ClassVar[str] = "nothing (built in)"
    root_folder: ClassVar[str | None] = None
    #: False for datasets that give descriptor files instead of images (``Traverse.descriptors``)
    has_images: ClassVar[bool] = True
    #: the row of the README's dataset table (``vprbench list --markdown``): the files it reads
    #: (default: ``needs``), its ground truth (default: the tolerance), where the row stands
    layout: ClassVar[str] = ""
    truth_note: ClassVar[str] = ""
    list_order: ClassVar[int] = 1000

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        settle_options(cls)

    def __init__(self, root: str | Path | None = None, **config: Any) -> None:
        self.config = parse_options(f"dataset {self.name!r}", self.options, config)
        self._root = Path(root) if root is not None else None
        self.check_config()

    def check_config(self) -> None:
        """Raise :class:`UserError` for invalid option values."""

    @property
    def label(self) -> str:
        return config_name(self.name, self.config, self.default_config)

    @property
    def root(self) -> Path:
        """``--root``, else ``$VPRBENCH_DATA/<root_folder>``; a missing one says what to put where."""
        root = self._root
        if root is None and self.root_folder and os.environ.get("VPRBENCH_DATA"):
            root = Path(os.environ["VPRBENCH_DATA"]) / self.root_folder
        if root is None:
            raise UserError(
                f"dataset {self.name!r} needs its files: {self.needs}; pass --root DIR "
                f"or set VPRBENCH_DATA to a folder that holds {self.root_folder or 'it'}/"
            )
        if not root.is_dir():
            raise UserError(f"dataset {self.name!r}: root {str(root)!r} is not a folder; {self.needs}")
        return root

    #: True for layouts where any subfolder of the root is a traverse besides the named ones
    any_subfolder: ClassVar[bool] = False

    def check_traverse_name(self, name: str) -> None:
        from vprbench.core.suggest import did_you_mean

        if name in self.traverses:
            return
        if self.any_subfolder:
            root = self.root
            if name and "/" not in name and name not in (".", "..") and (root / name).is_dir():
                return
            folders = sorted(p.name for p in root.iterdir() if p.is_dir())
            raise UserError(
                f"dataset {self.name!r} has no traverse {name!r}{did_you_mean(name, folders)}; "
                f"choose a folder of {root}: "
                f"{', '.join(folders) or '(none)'}"
            )
        if name not in self.traverses:
            raise UserError(
                f"dataset {self.name!r} has no traverse {name!r}{did_you_mean(name, self.traverses)}; "
                f"choose one of: {', '.join(self.traverses)}"
            )

    def traverse(self, name: str) -> Traverse:
        """The named traverse."""
        raise NotImplementedError

    def ground_truth(self, reference: Traverse, query: Traverse, tolerance: float) -> GroundTruth:
        """Default: within ``tolerance`` metres of the query's position where ``tolerance_unit`` is
        metres; otherwise the traverses are aligned by index (through their original frame indices)."""
        if self.tolerance_unit == "metres":
            return GroundTruth.distance_tolerance(query.positions, reference.positions, tolerance)
        if np.unique(reference.original_index).size != len(reference):
            raise UserError("a frame tolerance needs a reference without repeated frames")
        if (
            len(reference) == len(query)
            and (reference.original_index == query.original_index).all()
            and (reference.original_index == np.arange(len(reference))).all()
        ):
            return GroundTruth.frame_tolerance(len(query), len(reference), int(tolerance))
        # resampled or cut traverses: tolerance on original indices, mapped back to positions
        order = np.argsort(reference.original_index, kind="stable")
        ref_sorted = reference.original_index[order]
        lo = np.searchsorted(ref_sorted, query.original_index - tolerance, side="left")
        hi = np.searchsorted(ref_sorted, query.original_index + tolerance, side="right")
        sets = [order[a:b] for a, b in zip(lo, hi)]
        return GroundTruth.from_sets(sets, len(reference), f"frame tolerance {int(tolerance)}")

    def pair(
        self, reference: str | None = None, query: str | None = None, tolerance: float | None = None
    ) -> DatasetPair:
        """The reference-query pair (defaults: the dataset's default pair and tolerance)."""
        reference = reference or self.default_reference
        query = query or self.default_query
        for name in (reference, query):
            self.check_traverse_name(name)
        tol = self.default_tolerance if tolerance is None else tolerance
        if tolerance is not None:
            tol = check_tolerance(tol, self.tolerance_unit)
        ref, qry = self.traverse(reference), self.traverse(query)
        gt = self.ground_truth(ref, qry, tol)
        return DatasetPair(
            self.label,
            ref,
            qry,
            gt,
            config={
                "dataset": self.name,
                "options": dict(self.config),
                "reference": reference,
                "query": query,
                "tolerance": tol,
                "tolerance_unit": self.tolerance_unit,
                "ground_truth": gt.description,
            },
        )

    @classmethod
    def example(cls, workdir: Path) -> dict[str, Any] | None:
        """Keyword arguments (``root`` and options) for a tiny instance the conformance tests build
        under ``workdir`` (e.g. a few images in the dataset's layout); None for datasets that need
        nothing. Datasets that read files override this."""
        return None

    @classmethod
    def describe(cls) -> dict[str, Any]:
        looks_in = f"--root DIR, then $VPRBENCH_DATA/{cls.root_folder}" if cls.root_folder else "built in"
        return describe_plugin(
            cls,
            traverses=list(cls.traverses),
            default_pair=[cls.default_reference, cls.default_query],
            tolerance=cls.default_tolerance,
            tolerance_unit=cls.tolerance_unit,
            **describe_options(cls),
            needs=cls.needs,
            looks_in=looks_in,
        )


def folder_pair(
    reference: str | Path,
    query: str | Path,
    tolerance: int | None = None,
    ground_truth: str | Path | None = None,
    clip_ground_truth: bool = False,
) -> DatasetPair:
    """A pair from two image folders, with an index-aligned frame tolerance or a ground-truth file."""
    ref = Traverse.from_folder(reference, role="reference")
    qry = Traverse.from_folder(query, role="query")
    if ground_truth is not None:
        from vprbench.groundtruth.groundtruth import load_ground_truth

        gt = load_ground_truth(
            ground_truth, len(qry), len(ref), out_of_range="drop" if clip_ground_truth else "error"
        )
    else:
        gt = GroundTruth.frame_tolerance(len(qry), len(ref), 0 if tolerance is None else int(tolerance))
    return DatasetPair(
        "folders",
        ref,
        qry,
        gt,
        config={
            "dataset": "folders",
            "reference": str(reference),
            "query": str(query),
            "tolerance": tolerance,
            "tolerance_unit": "frames",
            "ground_truth_file": None if ground_truth is None else str(ground_truth),
            "ground_truth": gt.description,
        },
    )
