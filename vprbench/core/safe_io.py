"""Writing that never loses anything: temporary names with their owner's pid, leftovers of killed
runs, renames that never replace, signals held back around them, and I/O errors as one line."""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import functools
import hashlib
import os
import re
import secrets
import shutil
import signal
import socket
import sys
import threading
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

from vprbench.core.errors import UserError
from vprbench.core.result_marker import is_result


def _real(path: str | os.PathLike) -> Path:
    """Absolute, with every symbolic link that exists resolved."""
    return Path(os.path.realpath(os.path.abspath(os.fspath(path))))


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


# ---- temporary names and leftovers -----------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _host_tag() -> str:
    return hashlib.sha1(socket.gethostname().encode("utf-8", "replace")).hexdigest()[:8]


def _temp_path(path: Path, role: str) -> Path:
    """``.NAME.ROLE-HOST-PID-RANDOM`` beside ``path``: the pid says whether its writer still runs."""
    return path.parent / f".{path.name}.{role}-{_host_tag()}-{os.getpid()}-{secrets.token_hex(4)}"


def make_temp_folder(folder: str | os.PathLike, prefix: str) -> Path:
    """A new hidden folder ``PREFIXRANDOM`` in ``folder``, with the permissions the umask gives any
    folder (``tempfile.mkdtemp`` would make it 0700, and so every result built in it)."""
    while True:
        path = Path(folder) / f"{prefix}{secrets.token_hex(6)}"
        try:
            os.mkdir(path, 0o777)
            return path
        except FileExistsError:
            continue


def make_temp_file(folder: str | os.PathLike, prefix: str, suffix: str = ".tmp") -> tuple[int, Path]:
    """A new hidden file ``PREFIXRANDOMSUFFIX`` in ``folder``, open for writing (its descriptor and
    path), with the permissions the umask gives any file (``tempfile.mkstemp`` would make it 0600)."""
    while True:
        path = Path(folder) / f"{prefix}{secrets.token_hex(6)}{suffix}"
        try:
            return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), path
        except FileExistsError:
            continue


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
        m = _TEMP_TAIL.fullmatch(name[len(prefix) :])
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
        role = _TEMP_TAIL.fullmatch(item.name[len(path.name) + 2 :])["role"]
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
        warnings.warn(
            f"put back the result {str(path)!r} that an interrupted --force run had moved aside", stacklevel=2
        )
    if removed:
        warnings.warn(
            f"removed {removed} leftover temporary item(s) of an interrupted run beside {str(path)!r}",
            stacklevel=2,
        )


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

_WRITE_ERRNOS = {
    errno.ENOSPC,
    getattr(errno, "EDQUOT", errno.ENOSPC),
    errno.EROFS,
    errno.EFBIG,
    errno.EIO,
    errno.EACCES,
    errno.EPERM,
    errno.ENAMETOOLONG,
}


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
    return UserError(
        f"could not write {what} to {os.fspath(path)!r}: {_why(exc)}; nothing was written: {todo}"
    )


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
