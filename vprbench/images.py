"""Decoding and preprocessing frames.

A traverse is loaded once per preprocessing configuration (size, grey, interpolation) into one
uint8 array, kept in the on-disk cache of :mod:`vprbench.cache` so a second run skips decoding.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

from .algorithms.resize import matlab_imresize, matlab_rgb2gray
from .cache import read_entry, traverse_cache_key, write_entry
from .errors import UserError
from .traverse import Traverse

#: MATLAB's rgb2gray + imresize(..., 'lanczos3'), OpenSeqSLAM's front end (vprbench.algorithms.resize)
MATLAB_LANCZOS3 = "matlab-lanczos3"
#: the resize filters: MATLAB's, then OpenCV's
INTERPOLATIONS = (MATLAB_LANCZOS3, "area", "lanczos", "linear", "cubic", "nearest")


@dataclass(frozen=True)
class Preprocess:
    """How a method wants its frames: ``width`` x ``height`` pixels, grey or BGR, resize filter.

    ``interpolation="matlab-lanczos3"`` is MATLAB's front end as OpenSeqSLAM runs it: grey by
    ``rgb2gray`` (0.2989/0.5870/0.1140, rounded) and ``imresize(..., 'lanczos3')`` (antialiased
    when shrinking, mirrored edges). The OpenCV filters (``area``, ``lanczos`` = INTER_LANCZOS4,
    which does not antialias, ``linear``, ``cubic``, ``nearest``) go with OpenCV's grey
    (0.299/0.587/0.114): the grey weights follow the interpolation, so one option picks a whole
    front end. Frames already ``width`` x ``height`` are not resized.
    """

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
        """Grey conversion, then resize to width x height (see the class doc)."""
        import cv2

        matlab = self.interpolation == MATLAB_LANCZOS3
        if self.grey and image.ndim == 3:
            image = matlab_rgb2gray(image) if matlab else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        elif not self.grey and image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        if image.shape[1] == self.width and image.shape[0] == self.height:
            return image
        if matlab:
            return matlab_imresize(image, self.width, self.height)
        flag = {
            "area": cv2.INTER_AREA,
            "lanczos": cv2.INTER_LANCZOS4,
            "linear": cv2.INTER_LINEAR,
            "cubic": cv2.INTER_CUBIC,
            "nearest": cv2.INTER_NEAREST,
        }[self.interpolation]
        return cv2.resize(image, (self.width, self.height), interpolation=flag)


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
        from .damaged import damaged_among

        if not damaged_among([str(f) for f in traverse.frames]):  # a damaged frame is never cached
            write_entry(key, out)
    return out
