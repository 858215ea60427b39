"""The run-output contract and the rules for writing it safely.

A run folder holds config.json, metrics.json, matches.csv, similarity.npy, pr_curve.csv/png and,
written last, the marker ``.vprbench-result`` that says vprbench wrote it and that it is complete.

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
import ctypes
import ctypes.util
import datetime as _dt
import errno
import functools
import hashlib
import json
import math
import os
import re
import secrets
import shutil
import signal
import socket
import stat
import sys
import tempfile
import threading
import warnings
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterable, Iterator, Union

import numpy as np

from .errors import UserError
from .provenance import provenance
from .runner import RunResult

#: above this many entries S is not written (a note in metrics.json says so)
SIMILARITY_LIMIT = 25_000_000
RUN_FILES = ("config.json", "metrics.json", "matches.csv", "similarity.npy", "pr_curve.csv", "pr_curve.png")
#: written last into every result folder vprbench creates; what --force looks for
MARKER = ".vprbench-result"
MARKER_SCHEMA = 1
RESULT_KINDS = ("run", "compare", "robustness")
#: longest folder or file name accepted (the hidden temporary names add about 40 bytes)
MAX_NAME_BYTES = 200

#: an input as a path, or as (label, path) for the messages
InputPath = Union[str, os.PathLike, tuple[str, Union[str, os.PathLike]]]


# ---- paths and inputs ------------------------------------------------------------------------------

def _real(path: str | os.PathLike) -> Path:
    """Absolute, with every symbolic link that exists resolved."""
    return Path(os.path.realpath(os.path.abspath(os.fspath(path))))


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
        raise UserError(f"{what} {os.fspath(path)!r} {how} the input {label} {given!r}; results are "
                        "never written into, over or around inputs: choose a path outside every input")


def _check_name(path: Path, raw: str, what: str, kind: str) -> None:
    if not raw.strip():
        raise UserError(f"{what} is empty; give a {kind} path such as runs/my-run")
    last = raw.replace(os.sep, "/").rstrip("/").rsplit("/", 1)[-1]
    if last in ("", ".", ".."):
        raise UserError(f"{what} {raw!r} names an existing folder itself, not a new {kind}; "
                        f"give a new name such as {os.path.join(raw, 'my-run')!r}")
    if len(os.fsencode(path.name)) > MAX_NAME_BYTES:
        raise UserError(f"{what}: the name {path.name[:40]!r}... is {len(os.fsencode(path.name))} bytes; "
                        f"give a name of at most {MAX_NAME_BYTES} bytes")
    cwd = _real(os.getcwd())
    target = _real(path)
    if cwd == target or cwd.is_relative_to(target):
        raise UserError(f"{what} {raw!r} is or contains the current folder; give a new {kind} inside it, "
                        "such as runs/my-run")


def _why(exc: OSError) -> str:
    code = exc.errno
    if code == errno.EROFS:
        return "the file system is read-only"
    if code in (errno.EACCES, errno.EPERM):
        return "permission denied"
    if code in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)):
        return "no space left on the device"
    if code == errno.ENAMETOOLONG:
        return "the name is too long"
    if code == errno.ENOTDIR:
        return "a part of the path is a file, not a folder"
    return exc.strerror or str(exc)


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
        raise UserError(f"{what} {str(path)!r}: {str(base)!r} is {kind}, not a folder; "
                        "choose a path under a folder")
    try:
        probe = tempfile.mkdtemp(prefix=".vprbench-probe-", dir=base)
        os.rmdir(probe)
    except OSError as exc:
        raise UserError(f"{what} {str(path)!r} cannot be written: {_why(exc)} in {str(base)!r}; "
                        "choose another location") from None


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
        raise UserError(f"{what} {os.fspath(path)!r}: the results need about {_size(needed)} but only "
                        f"{_size(free)} of space is free in {str(base)!r}; free some space or choose "
                        "another location")


def _size(n: int) -> str:
    return f"{n / 2**20:.1f} MiB" if n >= 2**20 else f"{n / 1024:.0f} KiB"


def _enclosing_result(path: Path) -> Path | None:
    """The nearest existing ancestor of ``path`` that is a vprbench result folder, if any."""
    for parent in _real(path).parents:
        if os.path.isdir(parent) and read_marker(parent) is not None:
            return parent
    return None


# ---- the marker ------------------------------------------------------------------------------------

def read_marker(folder: str | os.PathLike) -> dict | None:
    """The marker of a vprbench result folder, or None when ``folder`` has no valid one."""
    path = Path(folder) / MARKER
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > 65536:
            return None
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    if (isinstance(data, dict) and data.get("written_by") == "vprbench"
            and data.get("schema") == MARKER_SCHEMA and data.get("kind") in RESULT_KINDS):
        return data
    return None


def is_result(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` is a complete result folder written by vprbench."""
    return os.path.isdir(folder) and not os.path.islink(folder) and read_marker(folder) is not None


def write_marker(folder: str | os.PathLike, kind: str) -> None:
    """Write the marker (the last file of every result folder)."""
    from . import __version__

    if kind not in RESULT_KINDS:
        raise ValueError(f"result kind must be one of {RESULT_KINDS}, got {kind!r}")
    data = {"written_by": "vprbench", "schema": MARKER_SCHEMA, "kind": kind, "version": __version__,
            "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "id": secrets.token_hex(8)}
    with open(Path(folder) / MARKER, "w", encoding="utf-8") as fh:
        fh.write(json.dumps(data) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def is_vprbench_npz(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a model file vprbench wrote: an .npz archive whose ``meta`` entry is a
    JSON object saying so (``written_by``), or naming the method, its kind and config."""
    try:
        if not os.path.isfile(path) or not zipfile.is_zipfile(path):
            return False
        with np.load(path, allow_pickle=False) as data:
            if "meta" not in data.files:
                return False
            meta = json.loads(str(data["meta"]))
    except Exception:  # noqa: BLE001 (any unreadable file is simply not ours)
        return False
    return isinstance(meta, dict) and (meta.get("written_by") == "vprbench"
                                       or {"method", "kind", "config"} <= set(meta))


# ---- temporary names and leftovers -----------------------------------------------------------------

@functools.lru_cache(maxsize=1)
def _host_tag() -> str:
    return hashlib.sha1(socket.gethostname().encode("utf-8", "replace")).hexdigest()[:8]


def _temp_path(path: Path, role: str) -> Path:
    """``.NAME.ROLE-HOST-PID-RANDOM`` beside ``path``: the pid says whether its writer still runs."""
    return path.parent / f".{path.name}.{role}-{_host_tag()}-{os.getpid()}-{secrets.token_hex(4)}"


_TEMP_TAIL = re.compile(r"(?P<role>tmp|old)-(?P<host>[0-9a-f]{8})-(?P<pid>[0-9]{1,10})-[0-9a-f]{8}")


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return True
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    if os.path.isfile(f"/proc/{pid}/stat"):  # a zombie has finished
        try:
            with open(f"/proc/{pid}/stat", "rb") as fh:
                return fh.read().rsplit(b")", 1)[1].split()[0] != b"Z"
        except (OSError, IndexError):
            return True
    return True


def leftovers(path: str | os.PathLike) -> list[Path]:
    """Temporary folders or files beside ``path`` left by runs of this machine that are gone."""
    path = Path(os.path.abspath(path))
    prefix = f".{path.name}."
    try:
        names = os.listdir(path.parent)
    except OSError:
        return []
    found = []
    for name in names:
        if not name.startswith(prefix):
            continue
        m = _TEMP_TAIL.fullmatch(name[len(prefix):])
        if m and m["host"] == _host_tag() and not _pid_alive(int(m["pid"])):
            found.append(path.parent / name)
    return sorted(found)


def remove_stale(path: str | os.PathLike) -> None:
    """Clean up after runs into ``path`` that were killed: remove their temporary folders and files;
    a result that a killed ``--force`` run had moved aside goes back where it was if nothing took
    its place, else it is removed (the new result replaced it as asked)."""
    path = Path(os.path.abspath(path))
    removed = restored = 0
    for item in leftovers(path):
        role = _TEMP_TAIL.fullmatch(item.name[len(path.name) + 2:])["role"]
        try:
            if role == "old" and not os.path.lexists(path) and is_result(item):
                rename_noreplace(item, path)
                restored += 1
                continue
            _remove(item)
            removed += 1
        except OSError:
            continue
    if restored:
        warnings.warn(f"put back the result {str(path)!r} that an interrupted --force run had moved aside",
                      stacklevel=2)
    if removed:
        warnings.warn(f"removed {removed} leftover temporary item(s) of an interrupted run beside "
                      f"{str(path)!r}", stacklevel=2)


def _remove(path: Path) -> None:
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path, ignore_errors=True)
    elif os.path.lexists(path):
        os.unlink(path)


# ---- renames that never replace --------------------------------------------------------------------

_AT_FDCWD = -100
_RENAME_NOREPLACE = 1


@functools.lru_cache(maxsize=1)
def _renameat2() -> Callable | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


def rename_noreplace(src: str | os.PathLike, dst: str | os.PathLike) -> None:
    """Rename ``src`` to ``dst``, failing with :class:`FileExistsError` when ``dst`` exists, in
    one step: renameat2(RENAME_NOREPLACE) on Linux; elsewhere (or on file systems without it) the
    target is first created exclusively (``mkdir`` for a folder, a hard link for a file)."""
    src, dst = os.fspath(src), os.fspath(dst)
    fn = _renameat2()
    if fn is not None:
        if fn(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), _RENAME_NOREPLACE) == 0:
            return
        code = ctypes.get_errno()
        if code not in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
            raise OSError(code, os.strerror(code), dst)
    _rename_exclusive(src, dst)


def _rename_exclusive(src: str, dst: str) -> None:
    if os.name == "nt":  # rename never replaces there
        os.rename(src, dst)
        return
    if os.path.isdir(src) and not os.path.islink(src):
        os.mkdir(dst)  # the lock: fails when dst exists
        try:
            os.rename(src, dst)  # replaces only the empty folder just made
        except BaseException:
            with _suppress_os():
                os.rmdir(dst)
            raise
        return
    try:
        os.link(src, dst)
    except FileExistsError:
        raise
    except OSError:  # no hard links here: an exclusive create as the lock
        os.close(os.open(dst, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
        os.replace(src, dst)
        return
    os.unlink(src)


@contextmanager
def _suppress_os() -> Iterator[None]:
    try:
        yield
    except OSError:
        pass


def _place_folder(tmp: Path, path: Path) -> None:
    """Move ``tmp`` to ``path``; an empty folder at ``path`` may be replaced, anything else not."""
    try:
        rename_noreplace(tmp, path)
        return
    except FileExistsError:
        pass
    except OSError as exc:
        if exc.errno != errno.ENOTEMPTY:
            raise
    if os.path.isdir(path) and not os.path.islink(path):
        try:
            os.rmdir(path)  # only if still empty
        except OSError:
            raise FileExistsError(errno.EEXIST, "exists", str(path)) from None
    rename_noreplace(tmp, path)


@contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP back while a few renames must happen together."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    sigs = {signal.SIGINT, signal.SIGTERM} | ({signal.SIGHUP} if hasattr(signal, "SIGHUP") else set())
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _fsync_tree(folder: Path) -> None:
    for root, _dirs, files in os.walk(folder):
        for name in files:
            fd = os.open(os.path.join(root, name), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        _fsync_dir(Path(root))


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.EBADF, errno.ENOTSUP):
            raise
    finally:
        os.close(fd)


# ---- I/O errors as one line ------------------------------------------------------------------------

_WRITE_ERRNOS = {errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC), errno.EROFS, errno.EFBIG, errno.EIO,
                 errno.EACCES, errno.EPERM, errno.ENAMETOOLONG}


def _is_write_error(exc: BaseException, tmp: Path) -> bool:
    if not isinstance(exc, OSError):
        return False
    names = [n for n in (exc.filename, exc.filename2) if isinstance(n, (str, os.PathLike)) and n]
    inside = any(_real(n).is_relative_to(_real(tmp)) for n in names)
    return inside or (not names and exc.errno in _WRITE_ERRNOS)


def _write_error(path: str | os.PathLike, exc: OSError, what: str = "results") -> UserError:
    if exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC), errno.EFBIG):
        todo = "free some space or choose another location"
    elif exc.errno in (errno.EACCES, errno.EPERM):
        todo = "fix the permissions or choose another location"
    else:
        todo = "choose another location"
    return UserError(f"could not write {what} to {os.fspath(path)!r}: {_why(exc)}; nothing was written: "
                     f"{todo}")


def _make_parents(folder: Path) -> list[Path]:
    """``mkdir -p``; returns the folders it created, deepest first (to remove them on failure)."""
    missing = []
    here = Path(os.path.abspath(folder))
    while not os.path.lexists(here) and here != here.parent:
        missing.append(here)
        here = here.parent
    folder.mkdir(parents=True, exist_ok=True)
    return missing


def _remove_empty(folders: list[Path]) -> None:
    for folder in folders:
        try:
            os.rmdir(folder)
        except OSError:
            return


# ---- folders ---------------------------------------------------------------------------------------

def check_output(path: str | os.PathLike, force: bool = False, inputs: Iterable[InputPath] = (),
                 what: str = "--output") -> None:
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
        raise UserError(f"{what} {raw!r} lies inside the vprbench result folder {str(outer)!r}; results "
                        "are never changed after they are written: choose a path outside it")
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
                    "vprbench never replaces such a folder, even with --force: choose another --output")
            if not force:
                raise UserError(f"output folder {raw!r} already holds results; choose another --output "
                                "or pass --force to replace them")
    check_parent_writable(path, what)
    remove_stale(path)


def result_id(path: str | os.PathLike) -> str | None:
    """The id in the marker of the result at ``path`` (None: no result there)."""
    marker = read_marker(path) if is_result(path) else None
    return None if marker is None else str(marker.get("id", marker.get("created")))


def _taken(shown: str) -> UserError:
    return UserError(f"output folder {shown!r} was written by another run while this one worked; "
                     "that result is kept and this one was discarded: run again with another --output")


_UNSET: Any = object()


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
def atomic_folder(path: str | os.PathLike, force: bool = False, kind: str = "run",
                  inputs: Iterable[InputPath] = (), seen: str | None = _UNSET) -> Iterator[Path]:
    """Yield a temporary folder that becomes ``path`` only if the block finishes.

    The files are synced, the marker is written last, and the folder moves into place with a rename
    that never replaces: another run that got there first wins and this one ends with a
    :class:`UserError`. On any error or interrupt the temporary folder is removed; an I/O error
    while writing (disk full, read-only) becomes a one-line :class:`UserError`. ``seen`` is
    :func:`result_id` of ``path`` when the caller checked it before its work (None: nothing there):
    a different result there now was written by another run meanwhile.
    """
    inputs = list(inputs)
    shown = os.fspath(path)
    if seen is not _UNSET and os.path.isdir(path) and any(os.scandir(path)) and result_id(path) != seen:
        raise _taken(shown)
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
            write_marker(tmp, kind)
            _fsync_dir(tmp)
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


_POLICY: contextvars.ContextVar[WritePolicy | None] = contextvars.ContextVar("vprbench_write_policy",
                                                                             default=None)


def _policy() -> WritePolicy:
    """The active policy; outside any (library use, no command line) files vprbench recognises as
    its own may be replaced, others never."""
    return _POLICY.get() or WritePolicy(force=True)


@contextmanager
def write_policy(force: bool = False, inputs: Iterable[InputPath] = (),
                 outputs: Iterable[str | os.PathLike] = ()) -> Iterator[WritePolicy]:
    """Set the rules :func:`write_file_atomic` follows inside the block (the CLI sets them per run:
    ``--force``, the inputs, the output folder)."""
    policy = WritePolicy(force, tuple(inputs), tuple(outputs))
    token = _POLICY.set(policy)
    try:
        yield policy
    finally:
        _POLICY.reset(token)


def check_new_file(path: str | os.PathLike, force: bool | None = None, inputs: Iterable[InputPath] = (),
                   recognise: Callable[[Path], bool] | None = None, what: str = "file",
                   outputs: Iterable[str | os.PathLike] = ()) -> None:
    """Everything that can be checked about a file vprbench is to write, before any computation.

    The file is new, or was written earlier in this run, or (with ``force``) is one that
    ``recognise`` says vprbench wrote. It is not, or inside, an input, an ``outputs`` folder (which
    is written as a whole at the end) or a result folder; its folder can be written.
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
            raise UserError(f"{what} {raw!r} lies inside --output {os.fspath(out)!r}, which is written as "
                            "a whole when the run ends: choose a path outside it")
    outer = _enclosing_result(path)
    if outer is not None:
        raise UserError(f"{what} {raw!r} lies inside the vprbench result folder {str(outer)!r}; results "
                        "are never changed after they are written: choose a path outside it")
    if os.path.lexists(path) and str(_real(path)) not in policy.written:
        if not os.path.isfile(path):
            raise UserError(f"{what} {raw!r} exists and is not a regular file; choose another path")
        if not force:
            raise UserError(f"{what} {raw!r} exists; choose another path or pass --force to replace it "
                            "(only files vprbench wrote are replaced)")
        if recognise is None or not recognise(path):
            raise UserError(f"{what} {raw!r} exists and was not written by vprbench; it is never "
                            "replaced, even with --force: choose another path")
    check_parent_writable(path, what)
    remove_stale(path)


def write_file_atomic(path: str | os.PathLike, write: Callable[[BinaryIO], Any], force: bool | None = None,
                      inputs: Iterable[InputPath] = (), recognise: Callable[[Path], bool] | None = None,
                      what: str = "file") -> Path:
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
    check_new_file(path, force, inputs, recognise, what)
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
                check_new_file(path, force, inputs, recognise, what)  # still allowed to replace
                os.replace(tmp, path)
            else:
                try:
                    rename_noreplace(tmp, path)
                except FileExistsError:
                    raise UserError(f"{what} {str(path)!r} was created by something else while this "
                                    "run worked; it was kept and this file discarded: choose another "
                                    "path") from None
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


def run_config(run: RunResult) -> dict:
    from .schema import SCHEMA_VERSION

    return {
        "schema_version": SCHEMA_VERSION,
        "method": {"name": run.method.name, "label": run.method.label, "config": run.method.config},
        "dataset": run.pair.config | {"label": run.pair.label, "n_reference": len(run.pair.reference),
                                      "n_query": len(run.pair.query)},
        **run.settings,
        "provenance": provenance(),
    }


def run_metrics(run: RunResult, similarity_note: str | None) -> dict:
    from .schema import SCHEMA_VERSION

    data = {"schema_version": SCHEMA_VERSION, "method": run.method.label, "dataset": run.pair.label, **run.metrics,
            "timing": run.timing, "model": run.model}
    if similarity_note:
        data["similarity_note"] = similarity_note
    return data


def write_run_files(run: RunResult, folder: Path) -> None:
    """Write every file of the run contract into ``folder`` (which must exist), the marker last."""
    from .plots import plot_pr_curves

    res = run.result
    n_entries = len(run.pair.query) * len(run.pair.reference)
    note = None
    if res.scores is None:
        note = "similarity.npy not written: the method does not keep its full score matrix"
    elif n_entries > SIMILARITY_LIMIT:
        note = f"similarity.npy not written: {n_entries} entries exceed the limit of {SIMILARITY_LIMIT}"
    else:
        np.save(folder / "similarity.npy", res.scores.astype(np.float32, copy=False))
    write_json(folder / "config.json", run_config(run))
    write_json(folder / "metrics.json", run_metrics(run, note))
    with open(folder / "matches.csv", "w") as fh:
        fh.write("query_index,ref_index,score,correct\n")
        for q, (b, s, c) in enumerate(zip(res.best, res.confidence, run.correct)):
            fh.write(f"{q},{int(b)},{_num(s)},{int(bool(c))}\n")
    with open(folder / "pr_curve.csv", "w") as fh:
        fh.write("threshold,precision,recall\n")
        c = run.curve
        for t, p, r in zip(c.threshold, c.precision, c.recall):
            fh.write(f"{_num(t)},{_num(p)},{_num(r)}\n")
    plot_pr_curves({run.method.label: run.curve}, folder / "pr_curve.png",
                   title=f"{run.pair.label}  (auc_pr {run.metrics['auc_pr']:.3f})")
    write_marker(folder, "run")


def _num(value: float) -> str:
    v = float(value)
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


def write_run(run: RunResult, path: Path, force: bool = False, inputs: Iterable[InputPath] = (),
              seen: str | None = _UNSET) -> Path:
    """Write a run folder atomically (see :func:`atomic_folder`)."""
    with atomic_folder(path, force, "run", inputs, seen) as tmp:
        write_run_files(run, tmp)
    return Path(path)
