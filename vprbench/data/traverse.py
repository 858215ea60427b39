"""The data model: a :class:`Traverse` of images and a :class:`DatasetPair` with its ground truth."""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from vprbench.core.errors import UserError
from vprbench.groundtruth.groundtruth import GroundTruth

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp")

Loader = Callable[[int], np.ndarray]


def natural_key(text: str) -> list:
    """Sort key that orders ``2.png`` before ``10.png``."""
    # ASCII digits only: "Image1²2.jpg" and other Unicode digits sort as text, never crash int()
    return [
        int(part) if part.isascii() and part.isdigit() else part.lower()
        for part in re.split(r"([0-9]+)", text)
    ]


def list_images(folder: str | Path, role: str = "traverse", strict: bool = False) -> list[Path]:
    """Image files of a folder in natural order; other files are skipped with a warning.

    ``strict`` refuses a folder with non-image files instead of skipping them.
    """
    folder = Path(folder)
    if not folder.exists():
        raise UserError(f"{role} folder {str(folder)!r} does not exist; give a folder of images")
    if not folder.is_dir():
        raise UserError(f"{role} {str(folder)!r} is a file; expected a folder of images")
    files = [p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")]
    images = [p for p in files if p.suffix.lower() in IMAGE_SUFFIXES]
    others = sorted(p.name for p in files if p.suffix.lower() not in IMAGE_SUFFIXES)
    if others:
        if strict:
            raise UserError(
                f"{role} folder {str(folder)!r} holds non-image files ({', '.join(others[:3])}"
                f"{', ...' if len(others) > 3 else ''}); remove them or drop the strict option"
            )
        warnings.warn(
            f"{role} folder {folder}: skipped {len(others)} non-image file(s): {', '.join(others[:3])}"
            f"{' ...' if len(others) > 3 else ''}"
        )
    if not images:
        raise UserError(
            f"{role} folder {str(folder)!r} holds no images ({', '.join(IMAGE_SUFFIXES)}); "
            "point it at the folder that contains the frames"
        )
    return sorted(images, key=lambda p: (natural_key(p.name), p.name))  # name breaks "a01"/"a1" ties


def read_image(path: str | Path) -> np.ndarray:
    """Decode one image file to a uint8 array (BGR or grey); a file that won't decode is a user error."""
    import cv2

    data = np.fromfile(str(path), dtype=np.uint8) if Path(path).is_file() else None
    if data is None:
        raise UserError(f"image {str(path)!r} does not exist")
    if data.size >= 2 and data[0] == 0xFF and data[1] == 0xD8:  # a JPEG: libjpeg may call it damaged
        image = _decode_jpeg(data, path)
    else:
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise UserError(
            f"could not decode image {str(path)!r}: expected a readable image file; replace or remove it"
        )
    if image.dtype != np.uint8:  # 16-bit PNG/TIFF: scale to 8 bits
        image = (image.astype(np.float64) * (255.0 / np.iinfo(image.dtype).max)).round().astype(np.uint8)
    if image.ndim == 3 and image.shape[2] == 4:
        image = image[:, :, :3]
    return image


def _decode_jpeg(data: np.ndarray, path: str | Path) -> np.ndarray | None:
    """Decode a JPEG; one libjpeg reports as damaged is refused, or (``--damaged-images warn``)
    kept with a warning and recorded in :data:`vprbench.data.damaged.DECODED_DAMAGED`."""
    import warnings

    import cv2

    from vprbench.data.damaged import DECODED_DAMAGED, libjpeg_warnings, policy

    with libjpeg_warnings() as said:
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if not said or image is None:
        return image
    words = "; ".join(dict.fromkeys(said))
    if policy() != "warn":
        raise UserError(
            f"image {str(path)!r} is damaged (libjpeg: {words}); replace it, or pass "
            "--damaged-images warn to decode what it holds"
        )
    DECODED_DAMAGED[str(path)] = words
    warnings.warn(f"image {str(path)!r} is damaged (libjpeg: {words}); decoded what it holds", stacklevel=2)
    return image


@dataclass
class Traverse:
    """One drive along the route: an ordered list of frames, loaded lazily.

    ``frames`` are identifiers (file paths for image folders). ``loader`` overrides how frame i is
    produced (e.g. rendered in memory); ``source_key`` then names the content for caches.
    ``positions`` are metres (N x 2), ``timestamps`` seconds (N). ``descriptors``, where a dataset
    gives descriptors instead of images, is a ``.npy`` path (memory-mapped) or a function returning
    the array: one row per frame of the original traverse (row ``original_index[i]`` for frame i;
    ``external-descriptors`` reads it).
    """

    name: str
    frames: list[str]
    loader: Loader | None = None
    positions: np.ndarray | None = None
    timestamps: np.ndarray | None = None
    source_key: str | None = None
    original_index: np.ndarray | None = field(default=None, repr=False)
    #: (parent traverse, indices) when frames are best decoded as the parent's, then picked
    decode_parent: tuple["Traverse", np.ndarray] | None = field(default=None, repr=False)
    descriptors: str | Callable[[], np.ndarray] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.positions is not None:
            self.positions = np.asarray(self.positions, dtype=np.float64)
            if self.positions.shape != (len(self.frames), 2):
                raise UserError(
                    f"traverse {self.name!r}: positions must be {len(self.frames)} x 2, "
                    f"got {self.positions.shape}"
                )
            if not np.isfinite(self.positions).all():
                bad = int(np.flatnonzero(~np.isfinite(self.positions).all(axis=1))[0])
                raise UserError(f"traverse {self.name!r}: position of frame {bad} is not a number")
        if self.original_index is None:
            self.original_index = np.arange(len(self.frames))

    def __len__(self) -> int:
        return len(self.frames)

    def load(self, index: int) -> np.ndarray:
        """The decoded frame ``index`` (uint8, BGR or grey)."""
        if self.loader is not None:
            return self.loader(index)
        return read_image(self.frames[index])

    @property
    def is_files(self) -> bool:
        return self.loader is None

    def subset(
        self, indices: Sequence[int], name: str | None = None, share_decode: bool = False
    ) -> "Traverse":
        """A traverse of the given frames in the given order (repeats allowed).

        ``share_decode`` decodes the whole parent (once, cached) and picks frames from it: right for
        resamplings that show most frames of the parent, wrong for a short section of a long one.
        """
        idx = np.asarray(indices, dtype=np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= len(self)):
            raise UserError(f"traverse {self.name!r} has {len(self)} frames; index out of range")
        parent_loader = self.loader
        loader = None if parent_loader is None else (lambda i, _l=parent_loader, _x=idx: _l(int(_x[i])))
        return replace(
            self,
            name=name or self.name,
            frames=[self.frames[i] for i in idx],
            loader=loader,
            positions=None if self.positions is None else self.positions[idx],
            timestamps=None if self.timestamps is None else self.timestamps[idx],
            source_key=None if self.source_key is None else f"{self.source_key}|{_digest(idx)}",
            original_index=self.original_index[idx],
            decode_parent=(self, idx) if share_decode else None,
        )

    @classmethod
    def from_folder(
        cls, folder: str | Path, name: str | None = None, role: str = "traverse", strict: bool = False
    ) -> "Traverse":
        """A traverse of every image in ``folder`` in natural order."""
        files = list_images(folder, role=role, strict=strict)
        return cls(name=name or Path(folder).name, frames=[str(p) for p in files])


def _digest(indices: np.ndarray) -> str:
    import hashlib

    return hashlib.sha1(np.ascontiguousarray(indices).tobytes()).hexdigest()[:12]


@dataclass
class DatasetPair:
    """A reference traverse (the map), a query traverse, and which references are correct per query."""

    dataset: str
    reference: Traverse
    query: Traverse
    ground_truth: GroundTruth
    config: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        gt = self.ground_truth
        if gt.n_query != len(self.query) or gt.n_ref != len(self.reference):
            raise UserError(
                f"ground truth is for {gt.n_query} queries x {gt.n_ref} references, but the pair has "
                f"{len(self.query)} queries x {len(self.reference)} references; give the matching file"
            )

    @property
    def label(self) -> str:
        return f"{self.dataset}:{self.reference.name}->{self.query.name}"
