"""Checks of an output location before any work: not an input, not inside another result, a
parent that can be written, enough free space, and a folder that is new, empty or (``--force``) ours."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterable

from .errors import UserError
from .output_consts import MARKER, MAX_NAME_BYTES, SIMILARITY_LIMIT, InputPath
from .result_marker import is_result, read_marker
from .safe_io import _real, _why, remove_stale

# ---- paths and inputs ------------------------------------------------------------------------------


def _inputs(inputs: Iterable[InputPath]) -> list[tuple[str, str, Path]]:
    """(label, as given, resolved) for every input that is given."""
    out = []
    for item in inputs:
        label, value = item if isinstance(item, tuple) else ("input", item)
        if value is None or os.fspath(value) == "":
            continue
        out.append((label, os.fspath(value), _real(value)))
    return out


def check_not_input(path: str | os.PathLike, inputs: Iterable[InputPath], what: str = "--output") -> None:
    """Refuse ``path`` when it is, lies inside, or contains an input (symbolic links resolved)."""
    target = _real(path)
    for label, given, src in _inputs(inputs):
        if target == src:
            how = "is"
        elif target.is_relative_to(src):
            how = "lies inside"
        elif src.is_relative_to(target):
            how = "contains"
        else:
            continue
        raise UserError(
            f"{what} {os.fspath(path)!r} {how} the input {label} {given!r}; results are "
            "never written into, over or around inputs: choose a path outside every input"
        )


def _check_name(path: Path, raw: str, what: str, kind: str) -> None:
    if not raw.strip():
        raise UserError(f"{what} is empty; give a {kind} path such as runs/my-run")
    last = raw.replace(os.sep, "/").rstrip("/").rsplit("/", 1)[-1]
    if last in ("", ".", ".."):
        raise UserError(
            f"{what} {raw!r} names an existing folder itself, not a new {kind}; "
            f"give a new name such as {os.path.join(raw, 'my-run')!r}"
        )
    if len(os.fsencode(path.name)) > MAX_NAME_BYTES:
        raise UserError(
            f"{what}: the name {path.name[:40]!r}... is {len(os.fsencode(path.name))} bytes; "
            f"give a name of at most {MAX_NAME_BYTES} bytes"
        )
    cwd = _real(os.getcwd())
    target = _real(path)
    if cwd == target or cwd.is_relative_to(target):
        raise UserError(
            f"{what} {raw!r} is or contains the current folder; give a new {kind} inside it, "
            "such as runs/my-run"
        )


def _nearest_existing(path: Path) -> Path:
    here = Path(os.path.abspath(path))
    while not os.path.lexists(here) and here != here.parent:
        here = here.parent
    return here


def check_parent_writable(path: str | os.PathLike, what: str = "--output") -> None:
    """The folder ``path`` would be created in can be written: its nearest existing ancestor is a
    folder, and a temporary folder can be made and removed there (a cheap probe)."""
    path = Path(path)
    base = _nearest_existing(path.parent)
    if not base.is_dir():
        kind = "a broken symbolic link" if os.path.islink(base) else "a file"
        raise UserError(
            f"{what} {str(path)!r}: {str(base)!r} is {kind}, not a folder; choose a path under a folder"
        )
    try:
        probe = tempfile.mkdtemp(prefix=".vprbench-probe-", dir=base)
        os.rmdir(probe)
    except OSError as exc:
        raise UserError(
            f"{what} {str(path)!r} cannot be written: {_why(exc)} in {str(base)!r}; choose another location"
        ) from None


def run_size_estimate(n_query: int, n_ref: int) -> int:
    """Roughly how many bytes one run folder takes (similarity.npy dominates when it is written)."""
    matrix = 4 * n_query * n_ref if n_query * n_ref <= SIMILARITY_LIMIT else 0
    return matrix + 100 * n_query + 256 * 1024


def check_free_space(path: str | os.PathLike, needed: int, what: str = "--output") -> None:
    """Refuse up front when the file system ``path`` goes to has clearly too little space."""
    base = _nearest_existing(Path(path).parent)
    try:
        free = shutil.disk_usage(base).free
    except OSError:
        return
    if free < needed:
        raise UserError(
            f"{what} {os.fspath(path)!r}: the results need about {_size(needed)} but only "
            f"{_size(free)} of space is free in {str(base)!r}; free some space or choose "
            "another location"
        )


def _size(n: int) -> str:
    return f"{n / 2**20:.1f} MiB" if n >= 2**20 else f"{n / 1024:.0f} KiB"


def _enclosing_result(path: Path) -> Path | None:
    """The nearest existing ancestor of ``path`` that is a vprbench result folder (one with the
    marker, or a sweep folder: sweep.json beside cells/), if any."""
    for parent in _real(path).parents:
        if os.path.isdir(parent) and (
            read_marker(parent) is not None
            or ((parent / "sweep.json").is_file() and (parent / "cells").is_dir())
        ):
            return parent
    return None


# ---- folders ---------------------------------------------------------------------------------------


def check_output(
    path: str | os.PathLike, force: bool = False, inputs: Iterable[InputPath] = (), what: str = "--output"
) -> None:
    """Everything that can be checked about a result folder before any computation.

    The path is a new or empty folder, or (with ``force``) a result folder vprbench wrote; it is
    not, inside, or around an input, nor inside another result folder, nor the current folder;
    its parent can be written. Leftovers of killed runs into it are removed.
    """
    raw = os.fspath(path)
    path = Path(raw)
    _check_name(path, raw, what, "folder")
    if os.path.islink(path):
        raise UserError(f"{what} {raw!r} is a symbolic link; give the folder itself or a new path")
    check_not_input(path, inputs, what)
    outer = _enclosing_result(path)
    if outer is not None:
        raise UserError(
            f"{what} {raw!r} lies inside the vprbench result folder {str(outer)!r}; results "
            "are never changed after they are written: choose a path outside it"
        )
    if os.path.lexists(path):
        if not path.is_dir():
            raise UserError(f"{what} {raw!r} is a file; give a folder path for the results")
        try:
            empty = not any(os.scandir(path))
        except OSError as exc:
            raise UserError(f"{what} {raw!r} cannot be read ({_why(exc)}); choose another --output") from None
        if not empty:
            if not is_result(path):
                raise UserError(
                    f"{what} {raw!r} holds files that vprbench did not write (it has no {MARKER} marker); "
                    "vprbench never replaces such a folder, even with --force: choose another --output"
                )
            if not force:
                raise UserError(
                    f"output folder {raw!r} already holds results; choose another --output "
                    "or pass --force to replace them"
                )
    check_parent_writable(path, what)
    remove_stale(path)


def result_id(path: str | os.PathLike) -> str | None:
    """The id in the marker of the result at ``path`` (None: no result there)."""
    marker = read_marker(path) if is_result(path) else None
    return None if marker is None else str(marker.get("id", marker.get("created")))
