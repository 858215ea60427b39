"""Helpers shared by the file-based datasets: lat/lon to UTM metres, example images, image trees, the
``strict`` option and folder-per-traverse reading.

Not a dataset family (it registers nothing and has no entry point).
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np

from vprbench.api import IMAGE_SUFFIXES, Option, Traverse, UserError, natural_key

# ---- geodesy: WGS84 -> UTM with the Krueger series (sub-millimetre inside a zone) -------------------

_A = 6378137.0
_F = 1 / 298.257223563
_K0 = 0.9996


def utm_zone(lon_deg: float) -> int:
    """The standard 6-degree UTM zone of a longitude (the Norway/Svalbard exceptions are ignored)."""
    return int(math.floor((float(lon_deg) + 180.0) / 6.0)) % 60 + 1


def latlon_to_utm(lat_deg: np.ndarray, lon_deg: np.ndarray, zone: int, south: bool = False) -> np.ndarray:
    """WGS84 latitude/longitude (degrees) to UTM (easting, northing) metres in the given zone, N x 2.

    Pure numpy, Krueger's series to third order in n (Karney 2011): accurate to well under a
    millimetre within the zone and a few centimetres a zone beyond, which is what a metre
    tolerance needs. ``zone`` and ``south`` are fixed by the caller so that two traverses share one
    grid even when a route crosses a zone edge.
    """
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
    n = _F / (2 - _F)
    big_a = _A / (1 + n) * (1 + n**2 / 4 + n**4 / 64)
    alpha = (n / 2 - 2 * n**2 / 3 + 5 * n**3 / 16, 13 * n**2 / 48 - 3 * n**3 / 5, 61 * n**3 / 240)
    lon0 = math.radians(zone * 6 - 183)
    c = 2 * math.sqrt(n) / (1 + n)
    sin_lat = np.sin(lat)
    t = np.sinh(np.arctanh(sin_lat) - c * np.arctanh(c * sin_lat))
    dlon = lon - lon0
    xi = np.arctan2(t, np.cos(dlon))
    eta = np.arctanh(np.sin(dlon) / np.sqrt(1 + t**2))
    east, north = eta.copy(), xi.copy()
    for j, a_j in enumerate(alpha, start=1):
        east += a_j * np.cos(2 * j * xi) * np.sinh(2 * j * eta)
        north += a_j * np.sin(2 * j * xi) * np.cosh(2 * j * eta)
    east = 500000.0 + _K0 * big_a * east
    north = _K0 * big_a * north + (10000000.0 if south else 0.0)
    return np.stack([east, north], axis=-1)


class UTMGrid:
    """One UTM zone for every traverse of a dataset: chosen from the first lat/lon it converts."""

    def __init__(self) -> None:
        self.zone: int | None = None
        self.south = False

    def to_metres(self, lat: np.ndarray, lon: np.ndarray, where: str) -> np.ndarray:
        lat = np.asarray(lat, dtype=np.float64)
        lon = np.asarray(lon, dtype=np.float64)
        bad = ~(np.isfinite(lat) & np.isfinite(lon))
        if bad.any():
            raise UserError(
                f"{where}: latitude/longitude {int(np.flatnonzero(bad)[0])} is not a number; "
                "fill in or remove that row"
            )
        if (np.abs(lat) > 90).any() or (np.abs(lon) > 180).any():
            raise UserError(
                f"{where}: latitudes must lie in [-90, 90] and longitudes in [-180, 180] "
                "degrees; are the columns swapped or in metres?"
            )
        if self.zone is None:
            self.zone = utm_zone(float(np.median(lon)))
            self.south = bool(np.median(lat) < 0)
        return latlon_to_utm(lat, lon, self.zone, self.south)


class OwnGrid:
    """Mixin of a dataset whose traverses share one :class:`UTMGrid` (made at the first use)."""

    def setup_grid(self) -> UTMGrid:
        if getattr(self, "_grid", None) is None:
            self._grid = UTMGrid()
        return self._grid


# ---- image trees ----------------------------------------------------------------------------------

#: the ``strict`` option of the datasets that list image folders
STRICT = Option(False, "refuse a folder that holds non-image files instead of skipping them with a warning")


class FolderTraverses:
    """Mixin of a dataset whose traverse NAME is the image folder ``ROOT/NAME`` (its ``strict`` option
    refuses non-image files there)."""

    def traverse(self, name: str) -> Traverse:
        self.check_traverse_name(name)
        return Traverse.from_folder(
            self.root / name, name=name, role=f"{self.name} {name}", strict=self.config["strict"]
        )


class ReferenceQuery:
    """Mixin of a dataset of two traverses, ``reference`` and ``query``, which are the default pair."""

    traverses: tuple[str, ...] = ("reference", "query")
    default_reference = "reference"
    default_query = "query"


def warn_tolerance_ignored(dataset: str, tolerance: float) -> None:
    """Warn that ``--tolerance`` has no effect where the ground-truth file fixes the correct references."""
    if tolerance:
        warnings.warn(
            f"{dataset}: --tolerance {tolerance:g} is ignored; the tolerance is in the ground-truth file"
        )


def list_image_tree(
    folder: Path, role: str, strict: bool = False, recursive: bool = True, allowed: tuple[str, ...] = ()
) -> list[Path]:
    """Images under ``folder`` (in subfolders too when ``recursive``), natural order of relative paths.

    Non-image files are skipped with one warning, or refused with ``strict``; files named in
    ``allowed`` (e.g. a positions CSV beside the images) are skipped silently. One ``os.scandir``
    pass per folder, file types from the directory entries (no stat per file): 10^6 images list in
    seconds.
    """
    if not folder.exists():
        raise UserError(f"{role} folder {str(folder)!r} does not exist; give a folder of images")
    if not folder.is_dir():
        raise UserError(f"{role} {str(folder)!r} is a file; expected a folder of images")
    images: list[str] = []
    others: list[str] = []
    suffixes = tuple(IMAGE_SUFFIXES)
    pending = [(str(folder), "")]
    while pending:
        path, prefix = pending.pop()
        with os.scandir(path) as entries:
            for entry in entries:
                if entry.is_dir(follow_symlinks=False):
                    if recursive:
                        pending.append((entry.path, f"{prefix}{entry.name}/"))
                    continue
                name = entry.name
                if name.startswith(".") or name in allowed or not entry.is_file():
                    continue
                (images if name.lower().endswith(suffixes) else others).append(prefix + name)
    if others:
        others.sort()
        listed = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
        if strict:
            raise UserError(
                f"{role} folder {str(folder)!r} holds non-image files ({listed}); "
                "remove them or drop the strict option"
            )
        warnings.warn(f"{role} folder {folder}: skipped {len(others)} non-image file(s): {listed}")
    if not images:
        raise UserError(
            f"{role} folder {str(folder)!r} holds no images ({', '.join(IMAGE_SUFFIXES)}); "
            "point it at the folder that contains the frames"
        )
    images.sort(key=lambda rel: (natural_key(rel), rel))  # the name breaks "a01"/"a1" ties
    return [folder / rel for rel in images]


# ---- example fixtures -----------------------------------------------------------------------------


def place_image(place: int, variant: int = 0, size: tuple[int, int] = (32, 24), seed: int = 0) -> np.ndarray:
    """A tiny BGR image of ``place``: a seeded block pattern; ``variant`` > 0 changes its appearance
    (darker, a little noise) the way a second traverse of the same place would."""
    import cv2

    rng = np.random.default_rng([seed, place])
    blocks = rng.integers(0, 256, size=(6, 8, 3)).astype(np.float32)
    image = cv2.resize(blocks, size, interpolation=cv2.INTER_NEAREST)
    if variant:
        noise = np.random.default_rng([seed, place, variant]).normal(0, 6, image.shape)
        image = image * (1.0 - 0.15 * variant) + noise
    return np.clip(image, 0, 255).astype(np.uint8)


def write_images(
    folder: Path,
    names: Sequence[str],
    places: Sequence[int] | None = None,
    variant: int = 0,
    grey: bool = False,
    size: tuple[int, int] = (32, 24),
) -> list[Path]:
    """Write one tiny image per name (place i for name i unless ``places`` says otherwise)."""
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, name in enumerate(names):
        image = place_image(i if places is None else int(places[i]), variant, size)
        if grey:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(path), image):
            raise OSError(f"could not write {path}")
        paths.append(path)
    return paths


def write_pair(root: Path, reference: str, query: str, names: Sequence[str]) -> None:
    """The same tiny places under ``root/reference`` and ``root/query``, the query's a changed variant."""
    write_images(root / reference, names)
    write_images(root / query, names, variant=1)


def read_csv_rows(path: Path, limit_bytes: int = 512 * 2**20) -> list[list[str]]:
    """The rows of a UTF-8 (or UTF-8 with BOM) CSV file; another encoding or a binary file is one line."""
    import csv
    import io

    try:
        if path.stat().st_size > limit_bytes:
            raise UserError(
                f"{path} is larger than {limit_bytes // 2**20} MiB; is it really a positions file?"
            )
        data = path.read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror or exc}") from None
    if b"\0" in data:
        raise UserError(f"{path} is a binary file; expected a text CSV (UTF-8)")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UserError(
            f"{path} is not UTF-8 text (byte {exc.start} cannot be read); save it as UTF-8, "
            "e.g. iconv -f latin1 -t utf-8"
        ) from None
    try:
        return list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise UserError(f"{path} is not a readable CSV: {exc}") from None
