"""A pair given by descriptor files and ground truth alone: no images (e.g. 10^6 descriptors computed
elsewhere)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vprbench.api import Dataset, GroundTruth, Option, Traverse, UserError, register_dataset
from vprbench.datasets._common import ReferenceQuery

GT_NAMES = ("ground_truth.npz", "ground_truth.npy", "ground_truth.csv")


@register_dataset
class Descriptors(ReferenceQuery, Dataset):
    """Descriptor files of a reference and a query traverse, and their ground truth; no image folders.

    ``ROOT/reference.npy`` and ``ROOT/query.npy`` (options ``reference_file``, ``query_file``: names
    under ROOT or absolute paths) hold one real-valued descriptor row per image, in traverse order,
    both of the same width; they are memory-mapped, never read whole. The ground truth is either
    positions (``reference_positions`` / ``query_positions``, default
    ``ROOT/reference_positions.npy`` and ``ROOT/query_positions.npy``: N x 2 metres, ``.npy``, or
    ``.csv``/``.txt`` of two numeric columns, an optional header line), a reference being correct
    within ``--tolerance`` metres (25 m, by a KD-tree), or a ground-truth file (``ground_truth``,
    default ``ROOT/ground_truth.npz|.npy|.csv`` where present and no positions are: the formats
    of ``--ground-truth``). Match with ``--method external-descriptors``, which reads the files
    when its ``ref_descriptors`` / ``query_descriptors`` options are left empty; methods that read
    images are refused.
    """

    name = "descriptors"
    layout = (
        "no images: `ROOT/reference.npy`, `ROOT/query.npy` (one descriptor row per image, memory-mapped) "
        "+ `ROOT/{reference,query}_positions.npy` (N × 2 metres, or `.csv`) or "
        "`ROOT/ground_truth.{npz,npy,csv}`; run with `--method external-descriptors` (see [Descriptor "
        "pairs at scale](#descriptor-pairs-at-scale))"
    )
    truth_note = "25 m (KD-tree), or the file"
    list_order = 100
    summary = "reference/query descriptor .npy files + positions or a ground-truth file; no images"
    default_tolerance = 25.0
    tolerance_unit = "metres"
    options = {
        "reference_file": Option("reference.npy", "reference descriptors (.npy, N x D), under ROOT"),
        "query_file": Option("query.npy", "query descriptors (.npy, M x D), under ROOT"),
        "reference_positions": Option("reference_positions.npy", "reference positions (N x 2 metres)"),
        "query_positions": Option("query_positions.npy", "query positions (M x 2 metres)"),
        "ground_truth": Option("", "ground-truth file instead of positions ('' = ROOT/ground_truth.*)"),
    }
    needs = "reference.npy and query.npy descriptors, with *_positions.npy or a ground_truth file"
    root_folder = "descriptors"
    has_images = False

    def path(self, option: str) -> Path:
        value = Path(self.config[option])
        return value if value.is_absolute() else self.root / value

    def traverse(self, name: str) -> Traverse:
        self.check_traverse_name(name)
        path = self.path(f"{name}_file")
        n = descriptor_rows(path, name)
        if name == "query":
            d_ref, d_query = descriptor_width(self.path("reference_file")), descriptor_width(path)
            if d_ref != d_query:
                raise UserError(
                    f"descriptors: the reference descriptors are {d_ref} wide, the query ones {d_query}; "
                    "write both with the same network and settings"
                )
        positions = None
        positions_path = self.path(f"{name}_positions")
        if positions_path.is_file():
            positions = read_positions_array(positions_path, n, name)
        return Traverse(
            name=name,
            frames=[f"{name}/{i}" for i in range(n)],
            loader=no_images,
            positions=positions,
            source_key=f"descriptors:{path.resolve()}",
            descriptors=str(path),
        )

    def pair(self, reference=None, query=None, tolerance=None):
        """The pair; where a ground-truth file gives the ground truth, no tolerance is recorded."""
        self._gt_file: Path | None = None
        pair = super().pair(reference, query, tolerance)
        if self._gt_file is not None:
            pair.config = pair.config | {
                "tolerance": None,
                "tolerance_unit": "file",
                "ground_truth_file": str(self._gt_file),
            }
        return pair

    def ground_truth(self, reference: Traverse, query: Traverse, tolerance: float) -> GroundTruth:
        from vprbench.api import load_ground_truth

        gt_file = self.path("ground_truth") if self.config["ground_truth"] else None
        if gt_file is None and (reference.positions is None or query.positions is None):
            gt_file = next((self.root / n for n in GT_NAMES if (self.root / n).is_file()), None)
        if gt_file is not None:
            if not gt_file.is_file():
                raise UserError(f"descriptors: ground-truth file {str(gt_file)!r} does not exist")
            self._gt_file = gt_file
            return load_ground_truth(gt_file, len(query), len(reference))
        if reference.positions is None or query.positions is None:
            missing = self.path("reference_positions" if reference.positions is None else "query_positions")
            raise UserError(
                f"descriptors: no ground truth: {str(missing)!r} does not exist and ROOT holds no "
                f"{'/'.join(GT_NAMES)}; give positions (N x 2 metres) or --set dataset.ground_truth=FILE"
            )
        return GroundTruth.distance_tolerance(query.positions, reference.positions, tolerance)

    @classmethod
    def example(cls, workdir: Path) -> dict[str, Any]:
        """Forty references 1 m apart and twenty queries near every second one."""
        rng = np.random.default_rng(0)
        root = workdir / "descriptors"
        root.mkdir(parents=True, exist_ok=True)
        places = rng.standard_normal((40, 16)).astype(np.float32)
        np.save(root / "reference.npy", places)
        np.save(root / "query.npy", places[::2] + 0.3 * rng.standard_normal((20, 16)).astype(np.float32))
        np.save(root / "reference_positions.npy", np.stack([np.arange(40.0), np.zeros(40)], axis=1))
        np.save(root / "query_positions.npy", np.stack([np.arange(0.0, 40, 2) + 0.5, np.zeros(20)], axis=1))
        return {"root": root}


def no_images(index: int) -> np.ndarray:
    """The loader of a traverse without images: refuses any method that decodes frames."""
    raise UserError(
        "this pair has descriptors, not images: use --method external-descriptors "
        "(it reads the dataset's descriptors)"
    )


def _header(path: Path, role: str) -> np.ndarray:
    """The file memory-mapped (nothing read but its header), or a one-line error."""
    if not path.is_file():
        raise UserError(
            f"descriptors: {role} descriptors {str(path)!r} do not exist; give a .npy of one row per "
            f"image (--set dataset.{role}_file=FILE)"
        )
    try:
        return np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise UserError(
            f"descriptors: {role} descriptors {str(path)!r} are not a numeric .npy array ({exc}); save "
            "them with numpy.save from a float array"
        ) from None


def descriptor_rows(path: Path, role: str) -> int:
    """Rows of a descriptor file after checking it is a 2-D real array with at least one row."""
    array = _header(path, role)
    if not np.issubdtype(array.dtype, np.number) or np.issubdtype(array.dtype, np.complexfloating):
        raise UserError(
            f"descriptors: {role} descriptors {str(path)!r} hold {array.dtype} values; expected real "
            "numbers (float32 best), one row per image"
        )
    if array.ndim != 2 or array.shape[0] < 1 or array.shape[1] < 1:
        raise UserError(
            f"descriptors: {role} descriptors {str(path)!r} have shape {array.shape}; expected (N, D) "
            "with N, D >= 1: one row per image"
        )
    return int(array.shape[0])


def descriptor_width(path: Path) -> int:
    return int(_header(path, "").shape[1])


def read_positions_array(path: Path, n: int, role: str) -> np.ndarray:
    """N x 2 metres from ``.npy`` or a two-column ``.csv``/``.txt`` (an optional header line)."""
    try:
        if path.suffix.lower() == ".npy":
            arr = np.load(path, allow_pickle=False)
        else:
            with open(path) as fh:
                first = fh.readline()
            skip = 0 if _numeric_line(first) else 1
            arr = np.loadtxt(path, delimiter="," if "," in first else None, skiprows=skip, ndmin=2)
    except (OSError, ValueError) as exc:
        raise UserError(f"descriptors: {role} positions {str(path)!r} could not be read ({exc})") from None
    if arr.ndim != 2 or arr.shape != (n, 2) or not np.issubdtype(arr.dtype, np.number):
        raise UserError(
            f"descriptors: {role} positions {str(path)!r} have shape {arr.shape} ({arr.dtype}); "
            f"expected ({n}, 2) numbers: x, y in metres, one row per descriptor"
        )
    arr = np.asarray(arr, dtype=np.float64)
    if not np.isfinite(arr).all():
        bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise UserError(f"descriptors: {role} positions {str(path)!r}: row {bad} is not a number; fix it")
    return arr


def _numeric_line(line: str) -> bool:
    try:
        [float(v) for v in line.replace(",", " ").split()]
    except ValueError:
        return False
    return True
