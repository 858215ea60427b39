"""The run-output contract and the rules for writing it safely.

A run folder holds config.json, metrics.json, matches.csv, ground_truth.npz, similarity.npy and
unmatched.npy, pr_curve.csv/png, pr_curve_multi.csv, retrievals.npz, pairs.txt, descriptors/ (for
methods that have descriptors; :mod:`vprbench.results.exports`) and, written last, the marker
``.vprbench-result`` that says vprbench wrote it and that it is complete.

Folders are built under a hidden temporary name beside the target (``.NAME.tmp-HOST-PID-RANDOM``)
and moved into place at the end with a rename that never replaces anything, so an interrupted run
never leaves a half-written result that looks complete, and of two runs into one place exactly one
wins. ``--force`` replaces only a folder that carries the marker, never one that holds or lies in an
input; the old folder is moved aside (``.NAME.old-...``) before the new one goes in and removed after.
Leftovers of a killed run (its process is gone) are removed by the next run into the same place.
Every location is checked before any computation starts.
"""

from __future__ import annotations

import contextvars
import json
import math
import os
import shutil
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterable, Iterator

import numpy as np

from vprbench.core.errors import UserError
from vprbench.core.output_checks import (
    _check_name,
    _enclosing_result,
    _real,
    check_not_input,
    check_output,
    check_parent_writable,
    result_id,
)
from vprbench.core.output_consts import (
    MARKER,
    InputPath,
)
from vprbench.core.result_marker import read_marker, write_marker
from vprbench.core.safe_io import (
    _fsync_dir,
    _fsync_tree,
    _is_write_error,
    _make_parents,
    _place_folder,
    _remove_empty,
    _suppress_os,
    _temp_path,
    _write_error,
    remove_stale,
    rename_noreplace,
    signals_deferred,
)

# ---- folders ---------------------------------------------------------------------------------------


def _taken(shown: str) -> UserError:
    return UserError(
        f"output folder {shown!r} was written by another run while this one worked; "
        "that result is kept and this one was discarded: run again with another --output"
    )


_UNSET: Any = object()


class FreeName:
    """The place of a result whose name vprbench chose (no ``--output``): if another run took that
    name while this one worked, the result goes to the next free ``NAME-2``, ``NAME-3``, ...
    instead of being discarded; :attr:`path` is where it went."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)


def _free_names(path: Path) -> Iterator[Path]:
    yield path
    n = 1
    while True:
        n += 1
        yield path.with_name(f"{path.name}-{n}")


def first_free(path: Path) -> Path:
    """``path`` or, where it is taken, the first free ``path-2``, ``path-3``, ..."""
    return next(p for p in _free_names(path) if not os.path.lexists(p))


def _install_free(tmp: Path, path: Path, where: FreeName) -> None:
    """Put ``tmp`` at ``path`` or, when that was taken meanwhile, at the next free ``path-N``."""
    for candidate in _free_names(path):
        try:
            _place_folder(tmp, candidate)
            break
        except FileExistsError:
            continue
    _fsync_dir(path.parent)
    where.path = where.path.with_name(candidate.name)


def _install(tmp: Path, path: Path, force: bool, shown: str, expected: str | None) -> None:
    """Put the finished ``tmp`` at ``path``. With ``force`` the result that was there when the run
    began (``expected``, its marker id) is moved aside first and removed after; any other folder
    there means another run got there first, and this one raises :class:`UserError`."""
    taken = _taken(shown)
    old = None
    if os.path.lexists(path) and not (os.path.isdir(path) and not any(os.scandir(path))):
        if not force or expected is None or result_id(path) != expected:
            raise taken
        old = _temp_path(path, "old")
        try:
            os.rename(path, old)
        except FileNotFoundError:
            old = None  # someone else removed it meanwhile
        if old is not None and result_id(old) != expected:  # swapped for another in between
            with _suppress_os():
                rename_noreplace(old, path)
            raise taken
    try:
        _place_folder(tmp, path)
    except FileExistsError:
        if old is not None:  # the other run replaced the old result too, as both were asked to
            shutil.rmtree(old, ignore_errors=True)
        raise taken from None
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    _fsync_dir(path.parent)


@contextmanager
def atomic_folder(
    path: str | os.PathLike,
    force: bool = False,
    kind: str = "run",
    inputs: Iterable[InputPath] = (),
    seen: str | None = _UNSET,
    pending: tuple[str, ...] = (),
    free: FreeName | None = None,
    checked: bool = False,
) -> Iterator[Path]:
    """Yield a temporary folder that becomes ``path`` only if the block finishes.

    The files are synced, the marker is written last, and the folder moves into place with a rename
    that never replaces: another run that got there first wins and this one ends with a
    :class:`UserError`. On any error or interrupt the temporary folder is removed; an I/O error
    while writing (disk full, read-only) becomes a one-line :class:`UserError`. ``seen`` is
    :func:`result_id` of ``path`` when the caller checked it before its work (None: nothing there):
    a different result there now was written by another run meanwhile. ``pending`` goes into the
    marker: files (figures) drawn into the finished folder afterwards. With ``free`` (a name
    vprbench chose) a name taken meanwhile moves the result to the next free one instead.
    ``checked``: the caller ran :func:`check_output` on ``path`` with these ``inputs`` before its work
    (a command checks each output once); otherwise it runs here. Either way a result written there
    meanwhile (``seen``) or a name taken before the rename is refused.
    """
    inputs = list(inputs)
    if free is not None and not force:
        path = free.path = free.path.with_name(first_free(Path(os.path.abspath(path))).name)
    shown = os.fspath(path)
    if (
        free is None
        and seen is not _UNSET
        and os.path.isdir(path)
        and any(os.scandir(path))
        and result_id(path) != seen
    ):
        raise _taken(shown)
    if not checked:
        check_output(path, force, inputs)
    path = Path(os.path.abspath(path))
    expected = result_id(path)  # the result --force may replace: this one, no other
    created: list[Path] = []
    try:
        created = _make_parents(path.parent)
        tmp = _temp_path(path, "tmp")
        os.mkdir(tmp)
    except OSError as exc:
        _remove_empty(created)
        raise _write_error(shown, exc) from None
    try:
        yield tmp
        with signals_deferred():
            _fsync_tree(tmp)
            write_marker(tmp, kind, pending)
            _fsync_dir(tmp)
            if free is not None and not force:
                _install_free(tmp, path, free)
            else:
                _install(tmp, path, force, shown, expected)
    except BaseException as exc:
        with signals_deferred():
            shutil.rmtree(tmp, ignore_errors=True)
            if not os.path.lexists(path):
                _remove_empty(created)
        if _is_write_error(exc, tmp):
            raise _write_error(shown, exc) from None
        raise


# ---- single files (model files, reports) -----------------------------------------------------------


@dataclass
class WritePolicy:
    """What the command line allows files written during a run (e.g. a method's ``save_model``):
    ``force``, the inputs they must keep away from, the result folders they must not enter, and the
    files written so far (a run may rewrite those, e.g. a model saved after every timed repeat)."""

    force: bool = False
    inputs: tuple = ()
    outputs: tuple = ()
    written: set = field(default_factory=set)


_POLICY: contextvars.ContextVar[WritePolicy | None] = contextvars.ContextVar(
    "vprbench_write_policy", default=None
)


def _policy() -> WritePolicy:
    """The active policy; outside any (library use, no command line) files vprbench recognises as
    its own may be replaced, others never."""
    return _POLICY.get() or WritePolicy(force=True)


@contextmanager
def write_policy(
    force: bool = False, inputs: Iterable[InputPath] = (), outputs: Iterable[str | os.PathLike] = ()
) -> Iterator[WritePolicy]:
    """Set the rules :func:`write_file_atomic` follows inside the block (the CLI sets them per run:
    ``--force``, the inputs, the output folder)."""
    policy = WritePolicy(force, tuple(inputs), tuple(outputs))
    token = _POLICY.set(policy)
    try:
        yield policy
    finally:
        _POLICY.reset(token)


def check_new_file(
    path: str | os.PathLike,
    force: bool | None = None,
    inputs: Iterable[InputPath] = (),
    recognise: Callable[[Path], bool] | None = None,
    what: str = "file",
    outputs: Iterable[str | os.PathLike] = (),
    into_result: bool = False,
) -> None:
    """Everything that can be checked about a file vprbench is to write, before any computation.

    The file is new, or was written earlier in this run, or (with ``force``) is one that
    ``recognise`` says vprbench wrote. It is not, or inside, an input, an ``outputs`` folder (which
    is written as a whole at the end) or a result folder, unless ``into_result`` says it adds to a
    finished result without changing it (inspect's pictures); its folder can be written.
    """
    policy = _policy()
    force = policy.force if force is None else force
    raw = os.fspath(path)
    path = Path(raw)
    _check_name(path, raw, what, "file")
    if raw.endswith(("/", os.sep)) or (os.path.isdir(path) and not os.path.islink(path)):
        raise UserError(f"{what} {raw!r} is a folder; give a file path")
    if os.path.islink(path):
        raise UserError(f"{what} {raw!r} is a symbolic link; give a new file path")
    check_not_input(path, [*inputs, *policy.inputs], what)
    for out in [*outputs, *policy.outputs]:
        if _real(path).is_relative_to(_real(out)):
            raise UserError(
                f"{what} {raw!r} lies inside --output {os.fspath(out)!r}, which is written as "
                "a whole when the run ends: choose a path outside it"
            )
    outer = None if into_result else _enclosing_result(path)
    if outer is not None:
        raise UserError(
            f"{what} {raw!r} lies inside the vprbench result folder {str(outer)!r}; results "
            "are never changed after they are written: choose a path outside it"
        )
    if os.path.lexists(path) and str(_real(path)) not in policy.written:
        if not os.path.isfile(path):
            raise UserError(f"{what} {raw!r} exists and is not a regular file; choose another path")
        if not force:
            raise UserError(
                f"{what} {raw!r} exists; choose another path or pass --force to replace it "
                "(only files vprbench wrote are replaced)"
            )
        if recognise is None or not recognise(path):
            raise UserError(
                f"{what} {raw!r} exists and was not written by vprbench; it is never "
                "replaced, even with --force: choose another path"
            )
    check_parent_writable(path, what)
    remove_stale(path)


def write_file_atomic(
    path: str | os.PathLike,
    write: Callable[[BinaryIO], Any],
    force: bool | None = None,
    inputs: Iterable[InputPath] = (),
    recognise: Callable[[Path], bool] | None = None,
    what: str = "file",
    into_result: bool = False,
) -> Path:
    """Write one file through ``write(fh)`` (a binary file object) without ever losing one.

    The rules are :func:`check_new_file`'s (``force`` defaults to the current :func:`write_policy`).
    The data go to a hidden temporary file beside ``path``, are synced, and are renamed into place:
    without replacing anything when ``path`` is new, replacing it when it is allowed. On any error
    the temporary file is removed; I/O errors become a one-line :class:`UserError`.
    """
    policy = _policy()
    force = policy.force if force is None else force
    shown = os.fspath(path)
    path = Path(path)
    check_new_file(path, force, inputs, recognise, what, into_result=into_result)
    tmp = _temp_path(path, "tmp")
    created: list[Path] = []
    try:
        created = _make_parents(path.parent)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as exc:
        _remove_empty(created)
        raise _write_error(shown, exc, what) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        with signals_deferred():
            if os.path.lexists(path):
                check_new_file(path, force, inputs, recognise, what, into_result=into_result)  # still allowed
                os.replace(tmp, path)
            else:
                try:
                    rename_noreplace(tmp, path)
                except FileExistsError:
                    raise UserError(
                        f"{what} {str(path)!r} was created by something else while this "
                        "run worked; it was kept and this file discarded: choose another "
                        "path"
                    ) from None
            _fsync_dir(path.parent)
        policy.written.add(str(_real(path)))
    except BaseException as exc:
        with signals_deferred():
            with _suppress_os():
                os.unlink(tmp)
            if not os.path.lexists(path):
                _remove_empty(created)
        if isinstance(exc, OSError):
            raise _write_error(shown, exc, what) from None
        raise
    return path


def write_text_atomic(path: str | os.PathLike, text: str, **kwargs: Any) -> Path:
    """:func:`write_file_atomic` for text (UTF-8)."""
    return write_file_atomic(path, lambda fh: fh.write(text.encode("utf-8")), **kwargs)


# ---- the run contract ------------------------------------------------------------------------------


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(_json_safe(data), indent=2, sort_keys=False) + "\n")


def clear_pending(folder: str | os.PathLike, name: str) -> None:
    """Rewrite the marker of the finished result ``folder`` (atomically, same id) without ``name``
    in its ``pending`` list: the marker stays the folder's last file and says it is complete."""
    data = read_marker(folder)
    if data is None or name not in data.get("pending", []):
        return
    rest = [n for n in data["pending"] if n != name]
    data = {k: v for k, v in data.items() if k != "pending"} | ({"pending": rest} if rest else {})
    text = (json.dumps(data) + "\n").encode("utf-8")
    write_file_atomic(
        Path(folder) / MARKER,
        lambda fh: fh.write(text),
        force=True,
        recognise=lambda path: read_marker(path.parent) is not None,
        what="result marker",
        into_result=True,
    )
