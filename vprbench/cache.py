"""The on-disk cache of preprocessed traverses, shared by every method.

Entries live under ``$VPRBENCH_CACHE`` (default ``~/.cache/vprbench``), one ``.npy`` per traverse and
preprocessing configuration, keyed by each source file's path, size and modification time plus the
preprocessing key. The cache is an optimisation: a failure to read or write it never fails a run.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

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


def read_entry(key: str, n_frames: int) -> np.ndarray | None:
    """The cached array for ``key`` if it is there, readable and has ``n_frames`` frames."""
    path = cache_dir() / f"{key}.npy"
    if not path.is_file():
        return None
    try:
        cached = np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        return None  # a damaged entry is rebuilt by the caller
    return cached if cached.shape[0] == n_frames else None


def write_entry(key: str, array: np.ndarray) -> None:
    """Store ``array`` under ``key`` (atomically; errors are ignored)."""
    _atomic_save(cache_dir() / f"{key}.npy", array)


def _atomic_save(path: Path, array: np.ndarray) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            np.save(fh, array)
        os.replace(tmp, path)
    except OSError:
        pass  # the cache is an optimisation: a read-only or full disk must not fail the run
