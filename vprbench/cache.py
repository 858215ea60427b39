"""The on-disk cache of preprocessed traverses, shared by every method.

Entries live under ``$VPRBENCH_CACHE`` (default ``~/.cache/vprbench``), one file per traverse and
preprocessing configuration, keyed by each source file's path, size and modification time plus the
preprocessing key. An entry is ``MAGIC`` + a BLAKE2b digest of the rest + an ``.npy`` payload; it is
written to a temporary file, fsynced and renamed into place, and its digest is checked on every
read, so a damaged, truncated or empty entry is rebuilt (with a warning), never used. The cache
is kept under ``$VPRBENCH_CACHE_MAX_MB`` (default 4096 MiB) by removing the entries used least
recently. The cache is an optimisation: a failure to read or write it never fails a run.
``vprbench cache info`` and ``vprbench cache clear`` show and empty it.
"""

from __future__ import annotations

import hashlib
import io
import os
import re
import shutil
import tempfile
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import UserError
from .traverse import Traverse

if TYPE_CHECKING:
    from .images import Preprocess


def cache_dir() -> Path:
    """Where preprocessed traverses are cached (``$VPRBENCH_CACHE`` or ``~/.cache/vprbench``)."""
    root = os.environ.get("VPRBENCH_CACHE")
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
_ENTRY = re.compile(r"^[0-9a-f]{40}\.(vpc|npy)$")  # .npy: entries of earlier versions
_TMP = re.compile(r"^tmp.*\.tmp$")
DEFAULT_MAX_MB = 4096


def max_bytes() -> int:
    """The size cap: ``$VPRBENCH_CACHE_MAX_MB`` MiB (default 4096; 0 = no cap)."""
    text = os.environ.get("VPRBENCH_CACHE_MAX_MB", "")
    try:
        mb = float(text) if text else DEFAULT_MAX_MB
    except ValueError:
        mb = DEFAULT_MAX_MB
    return int(max(mb, 0) * 2**20)


def _entry_path(key: str) -> Path:
    return cache_dir() / f"{key}{_SUFFIX}"


def read_entry(key: str, n_frames: int) -> np.ndarray | None:
    """The cached array for ``key`` if it is there, intact and has ``n_frames`` frames.

    A damaged entry (wrong magic, digest or header; truncated; empty) is removed with a warning,
    and the caller rebuilds it."""
    path = _entry_path(key)
    try:
        with open(path, "rb") as fh:
            data = bytearray(os.fstat(fh.fileno()).st_size)
            got = fh.readinto(data)
    except FileNotFoundError:
        return None
    except OSError:
        return None
    try:
        array = _decode(data if got == len(data) else data[:got])
    except ValueError as exc:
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
        os.replace(tmp, _entry_path(key))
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


def entries() -> list[Path]:
    """The cache's own files: traverse entries (this and earlier formats)."""
    try:
        return sorted(p for p in cache_dir().iterdir() if p.is_file() and _ENTRY.match(p.name))
    except OSError:
        return []


def enforce_cap(limit: int | None = None) -> int:
    """Remove the least recently used entries until the cache fits ``limit`` bytes; return bytes freed.

    Stale temporary files (over an hour old, left by a crash) go too."""
    limit = max_bytes() if limit is None else limit
    now, freed = time.time(), 0
    try:
        for p in cache_dir().iterdir():
            if _TMP.match(p.name) and p.is_file() and now - p.stat().st_mtime > 3600:
                freed += p.stat().st_size
                _remove(p)
    except OSError:
        pass
    if limit <= 0:
        return freed
    stats = []
    for p in entries():
        try:
            st = p.stat()
        except OSError:
            continue
        stats.append((st.st_mtime, st.st_size, p))
    total = sum(size for _, size, _ in stats)
    for _, size, p in sorted(stats):
        if total <= limit:
            break
        _remove(p)
        total -= size
        freed += size
    return freed


def cache_info() -> dict[str, Any]:
    """Where the cache is, how many entries and bytes it holds, and its cap."""
    files = entries()
    sizes = [p.stat().st_size for p in files if p.exists()]
    command = cache_dir() / "external-command"
    command_bytes = (
        sum(f.stat().st_size for f in command.rglob("*") if f.is_file()) if command.is_dir() else 0
    )
    return {
        "folder": str(cache_dir()),
        "entries": len(sizes),
        "bytes": int(sum(sizes)),
        "external_command_entries": len(list(command.iterdir())) if command.is_dir() else 0,
        "external_command_bytes": int(command_bytes),
        "max_bytes": max_bytes(),
    }


def clear_cache() -> int:
    """Remove every file the cache holds (entries, external-command outputs, temporary files); only
    those, so a ``$VPRBENCH_CACHE`` pointed at a folder with other files keeps them. Returns bytes freed."""
    freed = 0
    for p in entries():
        freed += p.stat().st_size
        _remove(p)
    freed += enforce_cap(limit=0)
    command = cache_dir() / "external-command"
    if command.is_dir():
        for entry in command.iterdir():
            if entry.is_dir() and re.fullmatch(r"[0-9a-f]{40}", entry.name):
                freed += sum(f.stat().st_size for f in entry.rglob("*") if f.is_file())
                shutil.rmtree(entry, ignore_errors=True)
    try:
        for p in cache_dir().iterdir():
            if _TMP.match(p.name) and p.is_file():
                freed += p.stat().st_size
                _remove(p)
    except OSError:
        pass
    return freed
