"""Your own drives: a reference and a query folder of images with a positions CSV."""

from __future__ import annotations

import csv
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from vprbench.api import Dataset, Option, Traverse, UserError, register_dataset
from vprbench.datasets._common import STRICT, OwnGrid, ReferenceQuery

X_NAMES = ("x", "easting", "east", "utm_east", "utm_easting")
Y_NAMES = ("y", "northing", "north", "utm_north", "utm_northing")
LAT_NAMES = ("lat", "latitude")
LON_NAMES = ("lon", "lng", "long", "longitude")


@register_dataset
class Folders(ReferenceQuery, OwnGrid, Dataset):
    """Two image folders under ROOT and where each image was taken, from a positions CSV.

    Layout: ``ROOT/reference/`` and ``ROOT/query/`` (any subfolders can be named with
    ``--reference``/``--query``) and the positions either in each folder
    (``ROOT/<folder>/positions.csv``, ``name`` = the image's file name) or in one file for both
    (``ROOT/positions.csv``, ``name`` = the path under ROOT, e.g. ``query/0001.jpg``). The CSV has a
    header and one row per image: ``name,x,y`` in metres (also ``easting,northing``) or
    ``name,lat,lon`` in WGS84 degrees, converted to UTM metres in the zone of the first traverse
    read so that both traverses share one grid. A reference is correct within 25 m (``--tolerance``).

    Every image needs a row (a missing one, a NaN or an empty cell is refused with its line);
    rows for images that are not in the folder are ignored with a warning. ``positions`` names the
    CSV file; ``strict=true`` refuses non-image files instead of skipping them. Index-aligned
    folders without positions need no dataset: ``--reference DIR --query DIR --tolerance K``.
    """

    name = "folders"
    layout = (
        "`ROOT/reference/`, `ROOT/query/` + `positions.csv` (`name,x,y` metres or `name,lat,lon`) in "
        "each, or one `ROOT/positions.csv` naming `folder/file`"
    )
    list_order = 90
    summary = "your own reference/query folders with a positions CSV (name,x,y or name,lat,lon)"
    any_subfolder = True
    default_tolerance = 25.0
    tolerance_unit = "metres"
    options = {
        "positions": Option("positions.csv", "name of the positions file in each folder or the root"),
        "strict": STRICT,
    }
    needs = (
        "reference/ and query/ image folders with positions.csv (name,x,y metres or "
        "name,lat,lon) in each folder or one ROOT/positions.csv naming folder/file"
    )
    root_folder = "folders"

    def traverse(self, name: str) -> Traverse:
        from vprbench.datasets._common import list_image_tree

        self.check_traverse_name(name)
        folder = self.root / name
        csv_name = self.config["positions"]
        inside, shared = folder / csv_name, self.root / csv_name
        if inside.is_file():
            csv_path, prefix = inside, ""
        elif shared.is_file():
            csv_path, prefix = shared, f"{name}/"
        else:
            raise UserError(
                f"folders: no positions for {name}/: expected {inside} or {shared} "
                "(a CSV name,x,y or name,lat,lon)"
            )
        files = list_image_tree(
            folder, role=f"folders {name}", strict=self.config["strict"], recursive=False, allowed=(csv_name,)
        )
        table = read_positions(csv_path, self.setup_grid())
        positions = np.empty((len(files), 2))
        for i, path in enumerate(files):
            key = prefix + path.name
            if key not in table:
                raise UserError(
                    f"{csv_path}: no row for image {key!r} ({len(files)} images, "
                    f"{len(table)} rows); add a row per image"
                )
            positions[i] = table.pop(key)
        if prefix:
            table = {k: v for k, v in table.items() if k.startswith(prefix)}
        if table:
            extra = sorted(table)
            warnings.warn(
                f"{csv_path}: ignored {len(extra)} row(s) for images not in {folder}: "
                f"{', '.join(extra[:3])}{' ...' if len(extra) > 3 else ''}"
            )
        return Traverse(name=name, frames=[str(p) for p in files], positions=positions)

    @classmethod
    def example(cls, workdir: Path) -> dict[str, Any]:
        """Eight tiny frames per folder 5 m apart; reference in metres, query in lat/lon."""
        from vprbench.datasets._common import latlon_to_utm, write_pair

        root = workdir / "folders"
        names = [f"{i:04d}.png" for i in range(8)]
        write_pair(root, "reference", "query", names)
        lat = 51.7520 + np.arange(8) * 5 / 111_200.0  # about 5 m per frame northwards
        lon = np.full(8, -1.2577)
        metres = latlon_to_utm(lat, lon, zone=30)
        with open(root / "reference" / "positions.csv", "w", newline="") as fh:
            out = csv.writer(fh)
            out.writerow(["name", "x", "y"])
            out.writerows([n, f"{e:.3f}", f"{no:.3f}"] for n, (e, no) in zip(names, metres))
        with open(root / "positions.csv", "w", newline="") as fh:
            out = csv.writer(fh)
            out.writerow(["name", "lat", "lon"])
            out.writerows([f"query/{n}", f"{a:.8f}", f"{o:.8f}"] for n, a, o in zip(names, lat, lon))
        return {"root": root}


def _column(header: list[str], names: tuple[str, ...]) -> int | None:
    lowered = [h.strip().lower() for h in header]
    return next((lowered.index(n) for n in names if n in lowered), None)


def read_positions(path: Path, grid) -> dict[str, np.ndarray]:
    """``name -> (x, y)`` metres from a CSV with ``name,x,y`` or ``name,lat,lon`` columns."""
    from vprbench.datasets._common import read_csv_rows

    rows = read_csv_rows(path)
    if not rows:
        raise UserError(f"{path} is empty; expected a header name,x,y or name,lat,lon and a row per image")
    header = rows[0]
    i_name = _column(header, ("name", "file", "filename", "image"))
    i_x, i_y = _column(header, X_NAMES), _column(header, Y_NAMES)
    i_lat, i_lon = _column(header, LAT_NAMES), _column(header, LON_NAMES)
    geographic = i_x is None or i_y is None
    if i_name is None or (geographic and (i_lat is None or i_lon is None)):
        raise UserError(
            f"{path}: header {','.join(header)!r} lacks the columns name,x,y (metres) or "
            "name,lat,lon (degrees)"
        )
    cols = (i_lat, i_lon) if geographic else (i_x, i_y)
    names, values = [], []
    for line_no, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        try:
            a, b = (float(row[c]) for c in cols)
        except (ValueError, IndexError):
            raise UserError(
                f"{path}:{line_no}: expected numbers in columns "
                f"{header[cols[0]]},{header[cols[1]]}, got {row}"
            ) from None
        if not (np.isfinite(a) and np.isfinite(b)):
            raise UserError(
                f"{path}:{line_no}: the position of {row[i_name]!r} is not a number ({a}, {b}); "
                "fill it in or remove the image"
            )
        names.append(row[i_name].strip())
        values.append((a, b))
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise UserError(f"{path}: image {dup!r} has more than one row; keep one")
    arr = np.array(values, dtype=np.float64).reshape(-1, 2)
    if geographic and len(arr):
        arr = grid.to_metres(arr[:, 0], arr[:, 1], str(path))
    return dict(zip(names, arr))
