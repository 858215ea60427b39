"""Decoding and preprocessing frames.

A traverse is loaded once per preprocessing configuration (size, grey, interpolation) into one
uint8 array, kept in the on-disk cache of :mod:`vprbench.data.cache` so a second run skips decoding.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import Callable

import numpy as np

from vprbench.algorithms.resize import Preprocess
from vprbench.data.cache import read_entry, traverse_cache_key, write_entry
from vprbench.data.traverse import Traverse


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
    n = len(traverse)
    shape = (prep.height, prep.width) if prep.grey else (prep.height, prep.width, 3)
    out = np.empty((n,) + shape, dtype=np.uint8)

    def work(start: int, stop: int) -> None:
        for i in range(start, stop):
            out[i] = prep.apply(traverse.load(i))
            if progress:
                progress(1)

    workers = workers or min(4, os.cpu_count() or 1)
    if workers > 1 and n > 16:
        # a task is a run of frames: a task per frame cost the pool's bookkeeping (13 us of CPU a
        # frame, under the GIL) on frames that decode or render in 0.1-0.3 ms
        run = max(1, min(64, n // (8 * workers)))
        with ThreadPoolExecutor(workers) as pool:
            list(pool.map(lambda start: work(start, min(start + run, n)), range(0, n, run)))
    else:
        work(0, n)
    if key:
        from vprbench.data.damaged import damaged_among

        if not damaged_among([str(f) for f in traverse.frames]):  # a damaged frame is never cached
            write_entry(key, out)
    return out
