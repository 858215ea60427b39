"""Checks of an output location before any work: not an input, not inside another result, a
parent that can be written, enough free space, and a folder that is new, empty or (``--force``) ours."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterable

from vprbench.core.errors import UserError
from vprbench.core.output_consts import MARKER, MAX_NAME_BYTES, InputPath
from vprbench.core.result_marker import (
    SWEEP_NAMES,
    check_marker_version,
    is_result,
    is_sweep_folder,
    read_marker,
)
from vprbench.core.safe_io import _real, _why, remove_stale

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
    """The nearest existing ancestor of ``path`` that is a vprbench result or sweep folder, if any."""
    for parent in _real(path).parents:
        if os.path.isdir(parent) and (read_marker(parent) is not None or is_sweep_folder(parent)):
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
    check_location(path, inputs, what)
    if not _is_empty(path, raw, what):
        check_marker_version(path)  # a newer vprbench's result is named as such, not as foreign
        if not is_result(path):
            what_it_is = "a sweep folder" if is_sweep_folder(path) else f"no {MARKER} marker"
            raise UserError(
                f"{what} {raw!r} holds files that vprbench did not write here ({what_it_is}); "
                "vprbench never replaces such a folder, even with --force: choose another --output"
            )
        if not force:
            raise UserError(
                f"output folder {raw!r} already holds results; choose another --output "
                "or pass --force to replace them"
            )
    remove_stale(path)


def check_location(path: str | os.PathLike, inputs: Iterable[InputPath] = (), what: str = "--output") -> None:
    """The rules every output folder of every command obeys (``run``, ``compare``, ``sweep``,
    ``compare --seeds``, ``inspect --output``): a usable name that is not the current folder nor a
    symbolic link; not, inside or around an input; not inside another result or sweep folder; not a
    file; a parent that can be written."""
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
    if os.path.lexists(path) and not path.is_dir():
        raise UserError(f"{what} {raw!r} is a file; give a folder path for the results")
    check_parent_writable(path, what)


def _is_empty(path: Path, raw: str, what: str) -> bool:
    """Whether the folder ``path`` is new or empty (one line when it cannot be read)."""
    if not os.path.lexists(path):
        return True
    try:
        return not any(os.scandir(path))
    except OSError as exc:
        raise UserError(f"{what} {raw!r} cannot be read ({_why(exc)}); choose another --output") from None


def _is_hidden_temp(name: str) -> bool:
    return name.startswith(".") and (".tmp-" in name or ".old-" in name or name.endswith(".tmp"))


def check_sweep_output(
    path: str | os.PathLike, inputs: Iterable[InputPath] = (), what: str = "--output"
) -> None:
    """:func:`check_location`, and the folder is new, empty, or a sweep folder vprbench wrote
    (resumed) holding nothing else; never a run or compare result, nor a folder with other files."""
    raw = os.fspath(path)
    path = Path(raw)
    check_location(path, inputs, what)
    if _is_empty(path, raw, what):
        return
    if is_result(path):
        raise UserError(
            f"{what} {raw!r} is a vprbench {read_marker(path)['kind']} folder, not a sweep folder; "
            "it is never replaced by a sweep: choose another --output"
        )
    if not is_sweep_folder(path) and not _sweep_started(path):
        raise UserError(
            f"{what} {raw!r} holds files that vprbench did not write and is not a sweep folder (no "
            "sweep.json of a vprbench sweep); a sweep never writes into it: choose an empty or new --output"
        )
    foreign = sorted(
        e.name for e in os.scandir(path) if e.name not in SWEEP_NAMES and not _is_hidden_temp(e.name)
    )
    if foreign:
        raise UserError(
            f"{what} {raw!r} is a sweep folder but also holds {len(foreign)} file(s) vprbench did not "
            f"write ({', '.join(foreign[:3])}); move them out, then run again to resume"
        )


def result_id(path: str | os.PathLike) -> str | None:
    """The id in the marker of the result at ``path`` (None: no result there)."""
    marker = read_marker(path) if is_result(path) else None
    return None if marker is None else str(marker.get("id", marker.get("created")))


def _sweep_started(path: Path) -> bool:
    """A sweep killed before its plan was written: only ``.lock`` and a ``cells/`` folder holding
    nothing but hidden temporary folders (real folders, no symbolic links)."""
    names = {e.name for e in os.scandir(path) if not _is_hidden_temp(e.name)}
    cells = path / "cells"
    if not names <= {".lock", "cells"} or os.path.islink(cells):
        return False
    if not cells.is_dir():
        return "cells" not in names
    return all(_is_hidden_temp(e.name) and not e.is_symlink() for e in os.scandir(cells))
