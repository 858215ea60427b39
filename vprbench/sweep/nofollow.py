"""File access inside a sweep folder that never follows a symbolic link.

A sweep folder may have been handed over, or changed, by someone else; a link planted in it (a cell
folder, a figure, ``sweep.json``, the lock) must not make a resumed sweep read, write or delete
anything outside it. Every open here is relative to a folder descriptor and uses ``O_NOFOLLOW``
(``openat``-style), and :func:`refuse_links` checks the whole layout before a sweep starts.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

from vprbench.core.errors import UserError

_DIR = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)


def _planted(path: Path, root: Path) -> UserError:
    return UserError(
        f"sweep folder {str(root)!r} holds a symbolic link, {str(path)!r}; a sweep never follows a "
        "link inside its folder: remove it (or choose another --output), then run again"
    )


def open_dir(name: str | os.PathLike, dir_fd: int | None = None) -> int:
    """A descriptor of the folder ``name`` (relative to ``dir_fd``); ``OSError`` on a link."""
    return os.open(name, _DIR, dir_fd=dir_fd)


def refuse_links(root: Path) -> None:
    """One line naming the first symbolic link in the sweep folder's layout: its entries, the
    entries of ``cells/`` and ``figures/`` and the files of every cell folder."""
    levels = [root]
    for sub in ("cells", "figures"):
        if (root / sub).is_dir() and not (root / sub).is_symlink():
            levels.append(root / sub)
    cells = root / "cells"
    for folder in levels:
        try:
            entries = list(os.scandir(folder))
        except OSError:
            continue
        for entry in entries:
            if entry.is_symlink():
                raise _planted(Path(entry.path), root)
            if folder == cells and entry.is_dir(follow_symlinks=False):
                for inner in os.scandir(entry.path):
                    if inner.is_symlink():
                        raise _planted(Path(inner.path), root)


def read_at(dir_fd: int, name: str, limit: int = 64 * 2**20) -> bytes | None:
    """The bytes of the regular file ``name`` in ``dir_fd``; None when it is absent, a link, not a
    regular file or larger than ``limit``."""
    try:
        fd = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0), dir_fd=dir_fd)
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_size > limit:
            return None
        with os.fdopen(fd, "rb", closefd=False) as fh:
            return fh.read(limit + 1)[:limit]
    except OSError:
        return None
    finally:
        os.close(fd)


def write_at(dir_fd: int, name: str, data: bytes) -> None:
    """Write ``name`` in ``dir_fd`` atomically: a new hidden temporary file (``O_EXCL|O_NOFOLLOW``),
    synced, renamed over ``name`` inside the same folder (a link there is replaced, never followed)."""
    tmp = f".{name}.{secrets.token_hex(4)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o666, dir_fd=dir_fd)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, name, src_dir_fd=dir_fd, dst_dir_fd=dir_fd)
    except BaseException:
        try:
            os.unlink(tmp, dir_fd=dir_fd)
        except OSError:
            pass
        raise


def open_lock(dir_fd: int, name: str = ".lock") -> int:
    """The lock file ``name`` in ``dir_fd``, created if needed, never through a link."""
    return os.open(
        name, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0), 0o666, dir_fd=dir_fd
    )
