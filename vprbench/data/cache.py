"""The on-disk cache of preprocessed traverses, shared by every method.

Entries live under ``$VPRBENCH_CACHE`` (default ``~/.cache/vprbench``), one file per traverse and
preprocessing configuration, keyed by each source file's path, size and modification time plus the
preprocessing key. An entry is ``MAGIC`` + a BLAKE2b digest of the rest + an ``.npy`` payload; it is
written to a temporary file, fsynced and renamed into place, and its digest is checked on every
read, so a damaged, truncated or empty entry is rebuilt (with a warning), never used. The cache
is kept under ``$VPRBENCH_CACHE_MAX_MB`` (default 4096 MiB) by removing the entries used least
recently. The cache is an optimisation: a failure to read or write it never fails a run.
``vprbench cache info`` and ``vprbench cache clear`` show and empty it.

The cache touches only its own files, recognised by what they hold, never by their names: an entry
is a regular file (no symbolic link) that starts with ``MAGIC`` and whose ``.npy`` header matches its
size; a temporary file is one being written (``tmp*.tmp``, empty or starting with ``MAGIC``); an
external-command entry is a folder holding only its ``descriptors.npy`` (an ``.npy`` array) and
``meta.json`` (a JSON object with ``seconds``). Everything else in ``$VPRBENCH_CACHE`` is foreign and
left alone by reads, writes, the size cap and ``cache clear`` (which say how many such files they
left), among them the plain ``.npy`` entries of vprbench versions before this format: remove those
by hand.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import shutil
import stat
import tempfile
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vprbench.core.errors import UserError
from vprbench.data.traverse import Traverse

if TYPE_CHECKING:
    from vprbench.algorithms.resize import Preprocess


def cache_dir() -> Path:
    """Where preprocessed traverses are cached (``$VPRBENCH_CACHE`` or ``~/.cache/vprbench``)."""
    from vprbench.core.environment import folder

    root = folder("VPRBENCH_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "vprbench"


def traverse_cache_key(traverse: Traverse, prep: "Preprocess") -> str | None:
    """A content key for the traverse under ``prep``; None when the frames cannot be fingerprinted."""
    digest = hashlib.sha1(prep.key.encode())
    if traverse.source_key is not None:
        digest.update(traverse.source_key.encode())
    elif traverse.is_files:
        for frame in traverse.frames:
            try:
                st = os.stat(frame)
            except OSError:
                raise UserError(f"image {frame!r} does not exist") from None
            digest.update(f"{os.path.abspath(frame)}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    else:
        return None
    return digest.hexdigest()


MAGIC = b"VPRBC\x00\x01\x00"  # 8 bytes: format name and version
_DIGEST = 32
_SUFFIX = ".vpc"
_TMP = re.compile(r"^tmp.*\.tmp$")
DEFAULT_MAX_MB = 4096


def max_bytes() -> int:
    """The size cap: ``$VPRBENCH_CACHE_MAX_MB`` MiB (default 4096; 0 = no cap); a value that is not
    a size is a :class:`UserError` (see :mod:`vprbench.core.environment`)."""
    from vprbench.core.environment import size_mb

    return int(size_mb("VPRBENCH_CACHE_MAX_MB", DEFAULT_MAX_MB) * 2**20)


def _head(path: Path, n: int = 65536) -> tuple[bytes, int] | None:
    """The first ``n`` bytes and the size of the regular file ``path`` (never through a link)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            return None
        return os.read(fd, n), st.st_size
    except OSError:
        return None
    finally:
        os.close(fd)


def _npy_fits(head: bytes, size: int, start: int) -> bool:
    """Whether the ``.npy`` header at ``head[start:]`` declares exactly ``size - start`` bytes."""
    buf = io.BytesIO(head[start:])
    try:
        version = np.lib.format.read_magic(buf)
        reader = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
        shape, _, dtype = reader[version](buf)
    except Exception:  # noqa: BLE001 (any unreadable header: not ours)
        return False
    count = int(np.prod(shape, dtype=np.int64))
    return not dtype.hasobject and size - start - buf.tell() == count * dtype.itemsize


def is_entry(path: Path) -> bool:
    """Whether ``path`` is a traverse entry this format wrote (magic, and a header matching its
    size); its digest is checked when it is read."""
    got = _head(path)
    return (
        got is not None and got[0][: len(MAGIC)] == MAGIC and _npy_fits(got[0], got[1], len(MAGIC) + _DIGEST)
    )


def _is_temp(path: Path) -> bool:
    """A temporary file of :func:`write_entry`: its name, and empty or starting with ``MAGIC``."""
    got = _head(path, len(MAGIC)) if _TMP.match(path.name) else None
    return got is not None and (got[1] == 0 or got[0] == MAGIC)


def _is_command_entry(folder: Path) -> bool:
    """An external-command entry: a real folder of ``descriptors.npy``, ``meta.json`` and temporary
    files only, whose meta.json is a JSON object with ``seconds`` (see ``algorithms/command.py``)."""
    if folder.is_symlink() or not folder.is_dir():
        return False
    names = {p.name for p in folder.iterdir()}
    if "meta.json" not in names or not names <= {"meta.json", "descriptors.npy"} | {
        n for n in names if _TMP.match(n) or n.endswith(".tmp")
    }:
        return False
    meta = _head(folder / "meta.json")
    try:
        data = json.loads(meta[0]) if meta is not None else None
    except (ValueError, RecursionError):
        return False
    if not isinstance(data, dict) or "seconds" not in data:
        return False
    npy = _head(folder / "descriptors.npy") if "descriptors.npy" in names else None
    return "descriptors.npy" not in names or (npy is not None and _npy_fits(npy[0], npy[1], 0))


_FOREIGN_SAID: set[str] = set()


def _entry_path(key: str) -> Path:
    return cache_dir() / f"{key}{_SUFFIX}"


def read_entry(key: str, n_frames: int) -> np.ndarray | None:
    """The cached array for ``key`` if it is there, intact and has ``n_frames`` frames.

    A damaged entry (wrong magic, digest or header; truncated; empty) is removed with a warning,
    and the caller rebuilds it."""
    path = _entry_path(key)
    try:
        with open(os.open(path, os.O_RDONLY | os.O_NOFOLLOW), "rb") as fh:
            data = bytearray(os.fstat(fh.fileno()).st_size)
            got = fh.readinto(data)
    except FileNotFoundError:
        return None
    except OSError:
        return None
    try:
        array = _decode(data if got == len(data) else data[:got])
    except ValueError as exc:
        if bytes(data[: len(MAGIC)]) != MAGIC:  # not ours: left alone, never used
            warnings.warn(
                f"cache file {path.name} is not a vprbench cache entry; it is left alone and not used"
            )
            return None
        warnings.warn(f"cache entry {path.name} is damaged ({exc}); it is rebuilt")
        _remove(path)
        return None
    if array.shape[0] != n_frames:
        return None
    try:
        os.utime(path)  # most recently used: kept longest under the size cap
    except OSError:
        pass
    return array


def _decode(data: bytearray) -> np.ndarray:
    """The array of one entry's bytes, checked; ``ValueError`` says what is wrong."""
    if len(data) < len(MAGIC) + _DIGEST or data[: len(MAGIC)] != MAGIC:
        raise ValueError("not a vprbench cache entry" if data else "empty file")
    digest = bytes(data[len(MAGIC) : len(MAGIC) + _DIGEST])
    start = len(MAGIC) + _DIGEST
    if hashlib.blake2b(memoryview(data)[start:], digest_size=_DIGEST).digest() != digest:
        raise ValueError("checksum mismatch")
    head = io.BytesIO(bytes(memoryview(data)[start : start + 65536]))
    try:
        version = np.lib.format.read_magic(head)
        reader = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}[
            version
        ]
        shape, fortran, dtype = reader(head)
    except Exception as exc:
        raise ValueError(f"bad header: {exc}") from None
    if dtype.hasobject or fortran:
        raise ValueError("unexpected array layout")
    count = int(np.prod(shape, dtype=np.int64))
    offset = start + head.tell()
    if len(data) - offset != count * dtype.itemsize:
        raise ValueError("payload size does not match its header")
    return np.frombuffer(data, dtype=dtype, count=count, offset=offset).reshape(shape)


def write_entry(key: str, array: np.ndarray) -> None:
    """Store ``array`` under ``key``: temporary file, digest, fsync, rename; errors are ignored."""
    folder = cache_dir()
    tmp = None
    target = _entry_path(key)
    if os.path.lexists(target) and not is_entry(target):
        return  # a file vprbench did not write has this name: it is never replaced
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix="tmp", suffix=".tmp")
        hasher = hashlib.blake2b(digest_size=_DIGEST)
        with os.fdopen(fd, "wb") as fh:
            fh.write(MAGIC + bytes(_DIGEST))

            class _Hashing:
                def write(self, chunk: Any) -> int:
                    hasher.update(chunk)
                    return fh.write(chunk)

            np.lib.format.write_array(_Hashing(), np.ascontiguousarray(array), allow_pickle=False)
            fh.seek(len(MAGIC))
            fh.write(hasher.digest())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
        tmp = None
        _fsync_dir(folder)
        enforce_cap()
    except OSError:
        pass  # a read-only or full disk must not fail the run
    finally:
        if tmp is not None:
            _remove(Path(tmp))


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _remove(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def _files() -> list[Path]:
    try:
        return sorted(cache_dir().iterdir())
    except OSError:
        return []


def entries() -> list[Path]:
    """The cache's own traverse entries, recognised by their content (:func:`is_entry`)."""
    return [p for p in _files() if is_entry(p)]


def foreign_files() -> list[Path]:
    """What ``$VPRBENCH_CACHE`` holds that the cache did not write (left alone by everything here)."""
    command = cache_dir() / "external-command"
    out = [p for p in _files() if p != command and not is_entry(p) and not _is_temp(p)]
    if command.is_dir() and not command.is_symlink():
        out += [p for p in sorted(command.iterdir()) if not _is_command_entry(p)]
    elif os.path.lexists(command):
        out.append(command)
    return out


def _say_foreign(what: str) -> int:
    """Count the foreign files and warn about them once per process and folder."""
    n = len(foreign_files())
    if n and str(cache_dir()) not in _FOREIGN_SAID:
        _FOREIGN_SAID.add(str(cache_dir()))
        warnings.warn(
            f"the cache folder {cache_dir()} holds {n} file(s) vprbench did not write; {what} left "
            "them alone (`vprbench cache info` lists them)"
        )
    return n


def enforce_cap(limit: int | None = None) -> int:
    """Remove the least recently used entries until the cache fits ``limit`` bytes; return bytes freed.

    Stale temporary files (over an hour old, left by a crash) go too. Only the cache's own files
    count and go; foreign ones are left (and said, once)."""
    limit = max_bytes() if limit is None else limit
    now, freed = time.time(), 0
    for p in _files():
        try:
            if _is_temp(p) and now - p.lstat().st_mtime > 3600:
                freed += p.lstat().st_size
                _remove(p)
        except OSError:
            pass
    if limit <= 0:
        return freed
    stats = []
    for p in entries():
        try:
            st = p.lstat()
        except OSError:
            continue
        stats.append((st.st_mtime, st.st_size, p))
    total = sum(size for _, size, _ in stats)
    if total > limit:
        _say_foreign("the size cap")
    for _, size, p in sorted(stats):
        if total <= limit:
            break
        _remove(p)
        total -= size
        freed += size
    return freed


def _command_entries() -> list[Path]:
    command = cache_dir() / "external-command"
    if not command.is_dir() or command.is_symlink():
        return []
    return [p for p in sorted(command.iterdir()) if _is_command_entry(p)]


def _tree_bytes(folder: Path) -> int:
    return sum(f.lstat().st_size for f in folder.iterdir() if f.is_file() and not f.is_symlink())


def cache_info() -> dict[str, Any]:
    """Where the cache is, how many entries and bytes it holds, its cap and its foreign files."""
    files = entries()
    sizes = [p.lstat().st_size for p in files if p.exists()]
    commands = _command_entries()
    foreign = foreign_files()
    return {
        "folder": str(cache_dir()),
        "entries": len(sizes),
        "bytes": int(sum(sizes)),
        "external_command_entries": len(commands),
        "external_command_bytes": int(sum(_tree_bytes(c) for c in commands)),
        "max_bytes": max_bytes(),
        "foreign_files": [str(p) for p in foreign],
    }


def clear_cache() -> tuple[int, int]:
    """Remove every file the cache wrote (entries, external-command outputs, temporary files) and
    nothing else: (bytes freed, foreign files left)."""
    freed = 0
    for p in entries():
        freed += p.lstat().st_size
        _remove(p)
    freed += enforce_cap(limit=0)
    for entry in _command_entries():
        freed += _tree_bytes(entry)
        shutil.rmtree(entry, ignore_errors=True)
    for p in _files():
        if _is_temp(p):
            freed += p.lstat().st_size
            _remove(p)
    return freed, len(foreign_files())
