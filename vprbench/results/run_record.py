"""Where a run's frames came from, recorded in config.json (``traverses``) so they can be shown later.

For each of ``reference`` and ``query``: the traverse ``name``, a common ``folder`` (absolute) and the
frame ``files`` relative to it, in traverse order. A traverse whose frames are rendered in memory (e.g.
``--dataset synthetic``) has ``folder`` and ``files`` null and a ``frames`` note saying so.
"""

from __future__ import annotations

import os

from vprbench.data.traverse import DatasetPair, Traverse


def _is_file_traverse(trav: Traverse) -> bool:
    """Frames are image files: always without a loader; with one (e.g. a Bayer demosaic) when the
    first and the last frame name existing files."""
    if trav.is_files:
        return True
    return bool(trav.frames) and all(os.path.isfile(trav.frames[i]) for i in (0, -1))


def traverse_one(trav: Traverse) -> dict:
    """The record of one traverse (see the module docstring)."""
    if not trav.frames or not _is_file_traverse(trav):
        return {
            "name": trav.name,
            "folder": None,
            "files": None,
            "frames": "rendered in memory by the dataset (no image files)",
        }
    paths = [os.path.abspath(f) for f in trav.frames]
    folder = os.path.commonpath([os.path.dirname(p) for p in dict.fromkeys(paths)])
    start = len(folder.rstrip(os.sep)) + 1
    files = [p[start:].replace(os.sep, "/") for p in paths]
    how = "image files" if trav.is_files else "image files, decoded by the dataset's own loader"
    return {"name": trav.name, "folder": folder, "files": files, "frames": how}


def traverse_record(pair: DatasetPair) -> dict:
    """``{"reference": ..., "query": ...}``: each traverse's name, folder and files (or null)."""
    return {"reference": traverse_one(pair.reference), "query": traverse_one(pair.query)}


_PATH_KEYS = ("reference", "query", "ground_truth_file")


def absolute_paths(config: dict) -> dict:
    """The absolute form of every path of a pair's configuration given relative to the working
    directory (its folders, ``ground_truth_file``, the dataset option ``root``), keyed as there."""
    found = {key: config.get(key) for key in _PATH_KEYS}
    found["root"] = (config.get("options") or {}).get("root")
    return {
        key: os.path.abspath(value)
        for key, value in found.items()
        if isinstance(value, str) and value and not os.path.isabs(value) and os.path.exists(value)
    }


def damaged_record(pair: DatasetPair) -> dict:
    """``{"damaged_images": {path: libjpeg's words}}`` for the pair's frames decoded with
    ``--damaged-images warn``; empty when there are none."""
    from vprbench.data.damaged import damaged_among

    found = damaged_among([str(f) for t in (pair.reference, pair.query) for f in t.frames])
    return {"damaged_images": found} if found else {}
