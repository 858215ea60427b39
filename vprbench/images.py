"""Decoding and preprocessing frames.

A traverse is loaded once per preprocessing configuration (size, grey, interpolation) into one
uint8 array, kept in the on-disk cache of :mod:`vprbench.cache` so a second run skips decoding.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .cache import read_entry, traverse_cache_key, write_entry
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
    cached = read_entry(key, len(traverse)) if key else None
    if cached is not None:
        if progress:
            progress(len(traverse))
        return cached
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
    if key:
        write_entry(key, out)
    return out
