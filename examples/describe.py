"""A stand-in for an outside VPR network (NetVLAD, LoST-X, your own): 32x16 mean-removed thumbnails.

Two ways to call it, matching vprbench's two descriptor wrappers:

    python examples/describe.py REF_DIR QUERY_DIR          # writes ref.npy and query.npy here
    python examples/describe.py --list IMAGES_TXT OUT.npy  # for external-command: {images} {out}

Rows are in natural order of the file names, as vprbench lists a traverse (2.png before 10.png).
"""

import re
import sys
from pathlib import Path

import cv2
import numpy as np

SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp")


def natural(path: Path) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", path.name)]


def describe(paths: list[Path]) -> np.ndarray:
    rows = []
    for path in paths:
        grey = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        thumb = cv2.resize(grey, (32, 16), interpolation=cv2.INTER_AREA).astype(np.float32)
        rows.append((thumb - thumb.mean()).ravel())  # 512-D, mean removed
    return np.stack(rows)


def folder_images(folder: str) -> list[Path]:
    return sorted((p for p in Path(folder).iterdir() if p.suffix.lower() in SUFFIXES), key=natural)


if __name__ == "__main__":
    if sys.argv[1] == "--list":
        paths = [
            Path(line) for line in Path(sys.argv[2]).read_text(encoding="utf-8").split("\n") if line.strip()
        ]
        np.save(sys.argv[3], describe(paths))
    else:
        np.save("ref.npy", describe(folder_images(sys.argv[1])))
        np.save("query.npy", describe(folder_images(sys.argv[2])))
