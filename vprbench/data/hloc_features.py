"""hloc's global features (``global-feats-*.h5``, written by ``hloc.extract_features`` with a global
descriptor such as NetVLAD or OpenIBL) as descriptors of a traverse, matched to its frames by name.

An hloc file holds one HDF5 group per image, named by the image's path relative to hloc's image
folder (``db/0001.jpg`` nests as ``db`` / ``0001.jpg``), with the dataset ``global_descriptor``
(D,) inside, often float16. vprbench names a frame by its path relative to its traverse folder
(``Image000.jpg``), so the file's names are matched either as they are or under one folder prefix
(``FILE.h5:PREFIX``, or found when exactly one prefix holds every frame). A frame the file lacks,
or an image under the prefix that is not a frame, is one error line that names it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from vprbench.core.errors import UserError

KEY = "global_descriptor"
SUFFIXES = (".h5", ".hdf5")


def is_hloc_spec(spec: str) -> bool:
    """Whether a descriptor option names an HDF5 file (``FILE.h5`` or ``FILE.h5:PREFIX``)."""
    return re.search(r"\.(h5|hdf5)(:|$)", spec, re.IGNORECASE) is not None


def _names(h5) -> dict[str, object]:
    """Every group holding a ``global_descriptor`` dataset, by its path without the leading slash."""
    import h5py

    found: dict[str, object] = {}

    def visit(name: str, obj) -> None:
        if isinstance(obj, h5py.Dataset) and name.rsplit("/", 1)[-1] == KEY:
            found[name.rsplit("/", 1)[0] if "/" in name else ""] = obj

    h5.visititems(visit)
    return found


def _prefix(names: dict, frames: list[str], given: str | None, folder: str | None, label: str) -> str:
    """The folder prefix under which the file names the frames ('' for none)."""
    if given is not None:
        return given.strip("/") + "/" if given.strip("/") else ""
    if all(f in names for f in frames):
        return ""
    first = frames[0]
    candidates = [n[: -len(first)] for n in names if n.endswith("/" + first)]
    fits = [p for p in candidates if all(p + f in names for f in frames)]
    if len(fits) > 1 and folder is not None:
        fits = [p for p in fits if p.rstrip("/").rsplit("/", 1)[-1] == folder] or fits
    if len(fits) == 1:
        return fits[0]
    if len(fits) > 1:
        raise UserError(
            f"{label} names this traverse's frames under several folders ({', '.join(sorted(fits)[:3])}); "
            f"say which with FILE.h5:FOLDER"
        )
    pool = candidates or [""]
    missing = next(f for f in frames if pool[0] + f not in names)
    raise UserError(
        f"{label} has no image {pool[0] + missing!r} (frame {frames.index(missing)} of the traverse; "
        f"{len(names)} images in the file); give hloc's file of this traverse, or FILE.h5:FOLDER"
    )


def load_hloc_descriptors(spec: str, frames: list[str], option: str, folder: str | None = None) -> np.ndarray:
    """(n_frames, D) float32 descriptors in frame order from an hloc ``global-feats`` file."""
    try:
        import h5py
    except ImportError:
        raise UserError(
            f"{option}: reading hloc's .h5 files needs h5py; install it (pip install h5py) or "
            "convert the descriptors to .npy"
        ) from None
    path, given = spec, None
    found = re.search(r"\.(h5|hdf5):", spec, re.IGNORECASE)
    if found:
        path, given = spec[: found.end() - 1], spec[found.end() :]
    label = f"{option} {path!r}"
    if not Path(path).is_file():
        raise UserError(f"{label} does not exist; give hloc's global-feats-*.h5 file")
    try:
        with h5py.File(path, "r") as h5:
            names = _names(h5)
            if not names:
                raise UserError(f"{label} holds no '{KEY}' datasets; give hloc's global-feats-*.h5 file")
            prefix = _prefix(names, frames, given, folder, label)
            wanted = {prefix + f for f in frames}
            extra = sorted(n for n in names if n.startswith(prefix) and n not in wanted)
            if extra:
                raise UserError(
                    f"{label} holds {len(extra)} image(s) under {prefix or 'its top level'!r} that are not "
                    f"frames of the traverse, e.g. {extra[0]!r}; give the file of this traverse only"
                )
            missing = next((f for f in frames if prefix + f not in names), None)
            if missing is not None:
                raise UserError(
                    f"{label} has no image {prefix + missing!r} (frame {frames.index(missing)}); "
                    "give hloc's file of this traverse"
                )
            rows = [np.asarray(names[prefix + f][()]) for f in frames]
    except OSError as exc:
        raise UserError(f"{label} is not a readable HDF5 file ({' '.join(str(exc).split())[:120]})") from None
    shapes = {r.shape for r in rows}
    if len(shapes) != 1 or len(next(iter(shapes))) != 1:
        raise UserError(
            f"{label}: the '{KEY}' datasets have shapes {sorted(shapes)[:3]}; expected one (D,) each"
        )
    if any(r.dtype.kind not in "fiu" for r in rows):
        raise UserError(f"{label}: a '{KEY}' dataset holds {rows[0].dtype} values; expected numbers")
    return np.stack(rows).astype(np.float32)
