"""Decoding and preprocessing frames, with an on-disk cache shared by every method.

A traverse is loaded once per preprocessing configuration (size, grey, interpolation) into one
uint8 array. The array is cached under ``$VPRBENCH_CACHE`` (default ``~/.cache/vprbench``), keyed by
each source file's path, size and modification time plus the preprocessing config, so a second run
over the same traverse skips decoding.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import UserError
from .traverse import Traverse

INTERPOLATIONS = ("area", "lanczos", "linear", "cubic", "nearest")


@dataclass(frozen=True)
class Preprocess:
    """How a method wants its frames: ``width`` x ``height`` pixels, grey or BGR, resize filter."""

    width: int = 64
    height: int = 32
    grey: bool = True
    interpolation: str = "area"

    def __post_init__(self) -> None:
        if self.interpolation not in INTERPOLATIONS:
            raise UserError(
                f"interpolation must be one of {', '.join(INTERPOLATIONS)}, got {self.interpolation!r}"
            )
        if self.width < 1 or self.height < 1:
            raise UserError(f"image size must be positive, got {self.width}x{self.height}")

    @property
    def key(self) -> str:
        return "prep[" + ",".join(f"{k}={v}" for k, v in sorted(asdict(self).items())) + "]"

    def apply(self, image: np.ndarray) -> np.ndarray:
        """Grey conversion (ITU-R 601 weights), then resize to width x height."""
        import cv2

        if self.grey and image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        elif not self.grey and image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        flag = {
            "area": cv2.INTER_AREA, "lanczos": cv2.INTER_LANCZOS4, "linear": cv2.INTER_LINEAR,
            "cubic": cv2.INTER_CUBIC, "nearest": cv2.INTER_NEAREST,
        }[self.interpolation]
        if image.shape[1] != self.width or image.shape[0] != self.height:
            image = cv2.resize(image, (self.width, self.height), interpolation=flag)
        return image


def cache_dir() -> Path:
    """Where preprocessed traverses are cached (``$VPRBENCH_CACHE`` or ``~/.cache/vprbench``)."""
    root = os.environ.get("VPRBENCH_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "vprbench"


def traverse_cache_key(traverse: Traverse, prep: Preprocess) -> str | None:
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


def load_traverse(
    traverse: Traverse,
    prep: Preprocess,
    use_cache: bool = True,
    progress: Callable[[int], None] | None = None,
    workers: int | None = None,
) -> np.ndarray:
    """All frames of ``traverse`` preprocessed: uint8 (N, H, W) grey or (N, H, W, 3) BGR."""
    if traverse.decode_parent is not None:
        parent, index = traverse.decode_parent
        return load_traverse(parent, prep, use_cache, progress, workers)[index]
    key = traverse_cache_key(traverse, prep) if use_cache else None
    path = cache_dir() / f"{key}.npy" if key else None
    if path is not None and path.is_file():
        try:
            cached = np.load(path, allow_pickle=False)
            if cached.shape[0] == len(traverse):
                if progress:
                    progress(len(traverse))
                return cached
        except (OSError, ValueError):
            pass  # a damaged cache entry is rebuilt below
    shape = (prep.height, prep.width) if prep.grey else (prep.height, prep.width, 3)
    out = np.empty((len(traverse),) + shape, dtype=np.uint8)

    def work(i: int) -> None:
        out[i] = prep.apply(traverse.load(i))
        if progress:
            progress(1)

    workers = workers or min(4, os.cpu_count() or 1)
    if workers > 1 and len(traverse) > 16:
        with ThreadPoolExecutor(workers) as pool:
            list(pool.map(work, range(len(traverse))))
    else:
        for i in range(len(traverse)):
            work(i)
    if path is not None:
        _atomic_save(path, out)
    return out


def _atomic_save(path: Path, array: np.ndarray) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            np.save(fh, array)
        os.replace(tmp, path)
    except OSError:
        pass  # the cache is an optimisation: a read-only or full disk must not fail the run
