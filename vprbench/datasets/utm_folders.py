"""UTM-named image folders: the VG benchmark / VPR-methods-evaluation layout."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from vprbench.api import Dataset, Option, Traverse, UserError, register_dataset
from vprbench.datasets._common import STRICT

#: a plain ASCII decimal number (no "1_0", "inf", "nan", spaces or Unicode digits)
_NUMBER = re.compile(r"[+-]?[0-9]+(\.[0-9]*)?([eE][+-]?[0-9]{1,3})?")


def parse_utm_name(name: str) -> tuple[float, float]:
    """(easting, northing) from ``@UTM_east@UTM_north@...@.jpg``; a UserError otherwise."""
    fields = name.split("@")
    try:
        if len(fields) < 3 or fields[0] != "" or not all(_NUMBER.fullmatch(f) for f in fields[1:3]):
            raise ValueError
        east, north = float(fields[1]), float(fields[2])
    except ValueError:
        raise UserError(
            f"image name {name!r} is not @UTM_east@UTM_north@...@.jpg (e.g. "
            "@0543256.96@4178749.25@10@S@...@.jpg); rename it or move it out of the folder"
        ) from None
    if not (np.isfinite(east) and np.isfinite(north)):
        raise UserError(
            f"image name {name!r}: UTM coordinates must be numbers, got {fields[1]!r}, {fields[2]!r}"
        )
    return east, north


@register_dataset
class UTMFolders(Dataset):
    """``ROOT/database/`` and ``ROOT/queries/`` of images named ``@UTM_east@UTM_north@...@.jpg``.

    The layout of the deep-visual-geo-localization benchmark and gmberton's VPR-methods-evaluation
    (Pitts30k, Tokyo 24/7, SF-XL, Nordland from VPR-datasets-downloader, ...). ROOT may also be a
    dataset folder holding ``images/test/database`` (choose the split with ``split``). Images are
    found in subfolders too, sorted naturally by relative path. Positions are the UTM easting and
    northing (metres) in the second and third ``@`` fields; a reference is correct within 25 m
    (``--tolerance``). Images at the same position (e.g. Pittsburgh's 24 views per place) are fine;
    one file name in two subfolders, or a name that does not parse, is refused.
    ``strict=true`` refuses non-image files instead of skipping them with a warning.
    """

    name = "utm-folders"
    layout = (
        "`ROOT/database/`, `ROOT/queries/` (or `ROOT/images/test/...`) of `@east@north@...@.jpg` (VG "
        "benchmark, VPR-methods-evaluation)"
    )
    list_order = 80
    summary = "@UTM_east@UTM_north@...@.jpg images in database/ and queries/ (VG benchmark)"
    traverses = ("database", "queries")
    default_reference = "database"
    default_query = "queries"
    default_tolerance = 25.0
    tolerance_unit = "metres"
    options = {
        "split": Option("test", "images/<split>/ subfolder used when the traverses are not at the root"),
        "strict": STRICT,
    }
    needs = "database/ and queries/ of @UTM_east@UTM_north@...@.jpg images (or images/<split>/...)"
    root_folder = "utm"

    def folder(self, name: str) -> Path:
        root = self.root
        if not (root / name).is_dir() and (root / "images" / self.config["split"] / name).is_dir():
            return root / "images" / self.config["split"] / name
        return root / name

    def traverse(self, name: str) -> Traverse:
        from vprbench.datasets._common import list_image_tree

        self.check_traverse_name(name)
        folder = self.folder(name)
        files = list_image_tree(folder, role=f"utm-folders {name}", strict=self.config["strict"])
        seen: dict[str, Path] = {}
        for path in files:
            if path.name in seen:
                raise UserError(
                    f"utm-folders {name}: {path.name!r} appears twice "
                    f"({seen[path.name].relative_to(folder)} and {path.relative_to(folder)}); "
                    "remove the duplicate"
                )
            seen[path.name] = path
        positions = np.array([parse_utm_name(p.name) for p in files], dtype=np.float64)
        return Traverse(name=name, frames=[str(p) for p in files], positions=positions)

    @classmethod
    def example(cls, workdir: Path) -> dict[str, Any]:
        """Eight database and eight query images 10 m apart along a street (query 2 m off)."""
        from vprbench.datasets._common import write_images

        root = workdir / "utm_folders"
        e0, n0 = 543256.0, 4178749.0
        write_images(root / "database", [f"@{e0 + 10 * i:.2f}@{n0:.2f}@10@S@@@@@@@@.jpg" for i in range(8)])
        write_images(
            root / "queries",
            [f"@{e0 + 10 * i + 2:.2f}@{n0 + 1:.2f}@10@S@@@@@@@@.jpg" for i in range(8)],
            variant=1,
        )
        return {"root": root}
