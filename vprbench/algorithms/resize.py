"""MATLAB's ``rgb2gray`` and ``imresize(..., 'lanczos3')``, as OpenSeqSLAM's front end uses them.

:func:`matlab_imresize` follows MATLAB's ``imresize`` for one output size: along each axis the
scale is ``s = out / in``; output pixel ``j`` (1-based) samples the input at ``j / s + 0.5 (1 - 1/s)``;
when shrinking the kernel is widened to ``s * lanczos3(s * x)``, ``6 / s`` pixels wide (antialiasing);
the weights of each output pixel are normalised to sum to 1, and samples beyond the edges are
mirrored (symmetric padding). Rows and columns are resized in float64, then the result is rounded
half up once and clipped to 0..255 (uint8). :func:`matlab_rgb2gray` is ``round(0.2989 R + 0.5870 G +
0.1140 B)``, computed exactly (see there).

The weights are dense ``(out, in)`` matrices, built once per ``(in, out)`` size and cached, so one
image costs two small matrix products (OpenCV's GEMM; NumPy's OpenBLAS stalls when the loader's
threads call it at once). Chosen over the PyPI package ``resize-right`` 0.0.2 (``resize(x,
out_shape, interp_method=lanczos3, antialiasing=True, pad_mode='symmetric')``, which gives the
same pixels here) on speed: CPU time per grey image on the 2-core Xeon, one thread, 100 calls
(the machine was loaded, so CPU time, not wall time): 960x540 -> 64x32 (Gardens Point) 1.0 ms
here against 19.1 ms for resize-right; 640x360 -> 64x32 (Nordland) 0.5 ms against 4.1 ms.
Decoding the file takes 1.4 ms (JPEG) and 5.6 ms (PNG), the grey conversion 1.7 and 0.9 ms.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from vprbench.core.errors import UserError

#: MATLAB rgb2gray weights for R, G, B, as documented, and in units of 1e-4
GREY_WEIGHTS = (0.2989, 0.5870, 0.1140)
_GREY_WEIGHTS_E4 = (2989, 5870, 1140)


def lanczos3(x: np.ndarray) -> np.ndarray:
    """MATLAB's lanczos3 kernel: sin(pi x) sin(pi x / 3) / (pi^2 x^2 / 3) for |x| < 3, else 0."""
    x = np.asarray(x, dtype=np.float64)
    eps = np.finfo(np.float64).eps
    f = (np.sin(np.pi * x) * np.sin(np.pi * x / 3) + eps) / (np.pi**2 * x * x / 3 + eps)
    return np.where(np.abs(x) < 3, f, 0.0)


@lru_cache(maxsize=64)
def resize_weights(n_in: int, n_out: int) -> np.ndarray:
    """The ``(n_out, n_in)`` float64 matrix of MATLAB's imresize lanczos3 along one axis."""
    if n_in < 1 or n_out < 1:
        raise ValueError(f"resize_weights: sizes must be positive, got {n_in} -> {n_out}")
    scale = n_out / n_in
    width = 6.0 if scale >= 1 else 6.0 / scale
    x = np.arange(1, n_out + 1, dtype=np.float64)
    u = x / scale + 0.5 * (1 - 1 / scale)
    left = np.floor(u - width / 2)
    taps = int(np.ceil(width)) + 2
    idx = left[:, None] + np.arange(taps)[None, :]  # 1-based input positions
    dist = u[:, None] - idx
    w = scale * lanczos3(scale * dist) if scale < 1 else lanczos3(dist)
    w /= w.sum(axis=1, keepdims=True)
    mirror = np.concatenate([np.arange(n_in), np.arange(n_in - 1, -1, -1)])  # symmetric edges
    cols = mirror[np.mod(idx.astype(np.int64) - 1, 2 * n_in)]
    out = np.zeros((n_out, n_in))
    np.add.at(out, (np.repeat(np.arange(n_out), taps), cols.ravel()), w.ravel())
    out.setflags(write=False)
    return out


def matlab_imresize(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """``imresize(image, [height width], 'lanczos3')`` of a uint8 grey (H, W) or colour (H, W, C) image."""
    import cv2

    if image.ndim == 3:
        return np.dstack([matlab_imresize(image[..., c], width, height) for c in range(image.shape[2])])
    h, w = image.shape
    rows, cols = resize_weights(h, height), _transposed(w, width)
    x = image.astype(np.float64)
    # OpenCV's GEMM: NumPy's OpenBLAS slows to a crawl when the loader's threads call it at once
    if height * w * (h + width) <= width * h * (w + height):  # the cheaper order of the products
        out = cv2.gemm(cv2.gemm(rows, x, 1.0, None, 0.0), cols, 1.0, None, 0.0)
    else:
        out = cv2.gemm(rows, cv2.gemm(x, cols, 1.0, None, 0.0), 1.0, None, 0.0)
    return np.clip(np.floor(out + 0.5), 0, 255).astype(np.uint8)


@lru_cache(maxsize=64)
def _transposed(n_in: int, n_out: int) -> np.ndarray:
    out = np.ascontiguousarray(resize_weights(n_in, n_out).T)
    out.setflags(write=False)
    return out


def matlab_rgb2gray(image: np.ndarray, order: str = "BGR") -> np.ndarray:
    """MATLAB ``rgb2gray`` of a uint8 colour image: round(0.2989 R + 0.5870 G + 0.1140 B), half up.

    ``order`` is the channel order of ``image`` (OpenCV decodes to BGR); grey input is returned as
    is. The weighted sum is exact (integers in float32, through OpenCV); where it is exactly
    halfway, the float64 sum in that order decides, as in a float64 implementation of the formula.
    """
    import cv2

    if image.ndim == 2:
        return image
    weights = np.zeros((1, image.shape[2]), dtype=np.float32)
    for channel, weight in zip("RGB", _GREY_WEIGHTS_E4):
        weights[0, order.index(channel)] = weight
    total = cv2.transform(np.ascontiguousarray(image, dtype=np.float32), weights).astype(np.int32)
    total += 5000
    grey = total // 10000
    ties = np.flatnonzero(grey * 10000 == total)  # exactly halfway before the +5000
    if ties.size:
        r, g, b = (np.take(image[..., order.index(c)], ties).astype(np.float64) for c in "RGB")
        wr, wg, wb = GREY_WEIGHTS
        np.put(grey, ties, np.floor(wr * r + wg * g + wb * b + 0.5).astype(np.int32))
    return np.minimum(grey, 255).astype(np.uint8)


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
