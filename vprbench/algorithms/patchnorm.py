"""OpenSeqSLAM's patch normalisation, and the front end of the methods built on it."""

from __future__ import annotations

from typing import Any

import numpy as np

from vprbench.algorithms.resize import INTERPOLATIONS, MATLAB_LANCZOS3, Preprocess
from vprbench.core.options import Option

#: images per chunk, so long traverses need bounded float64 temporaries
_PATCH_BLOCK = 1024

#: the options of :class:`PatchNormalised`, with OpenSeqSLAM's values: 64x32, MATLAB's rgb2gray and
#: imresize lanczos3 (the golden tests check these against OpenSeqSLAM's output), 8x8 patches
PATCH_NORMALISED_OPTIONS: dict[str, Option] = {
    "width": Option(64, "thumbnail width, pixels", low=1, high=4096),
    "height": Option(32, "thumbnail height, pixels", low=1, high=4096),
    "patch": Option(8, "patch normalisation block, pixels", low=2, high=4096),
    "interpolation": Option(
        MATLAB_LANCZOS3,
        "grey conversion and resize filter (matlab-lanczos3 = "
        "OpenSeqSLAM's rgb2gray + imresize; the others are OpenCV's)",
        choices=INTERPOLATIONS,
    ),
}
PATCH_NORMALISED_DEFAULTS: dict[str, Any] = {k: spec.default for k, spec in PATCH_NORMALISED_OPTIONS.items()}


class PatchNormalised:
    """Mixin for methods on patch-normalised grey thumbnails (SAD, SeqSLAM, the prior control).

    Reads ``width``, ``height``, ``interpolation`` and ``patch`` from ``self.config``: frames are
    grey, resized, then patch-normalised as OpenSeqSLAM does (see :func:`patch_normalise`). The
    default ``interpolation=matlab-lanczos3`` is OpenSeqSLAM's front end (MATLAB rgb2gray and
    antialiased imresize); OpenCV's filters stay available (``--set interpolation=area``, ...).
    """

    config: dict[str, Any]

    def preprocess(self) -> Preprocess:
        c = self.config
        return Preprocess(width=c["width"], height=c["height"], grey=True, interpolation=c["interpolation"])

    def extract(self, images: np.ndarray, traverse: Any, role: str) -> np.ndarray:
        return patch_normalise(images, self.config["patch"])


def patch_normalise(images: np.ndarray, patch: int = 8, round_to_uint8: bool = True) -> np.ndarray:
    """OpenSeqSLAM patch normalisation over non-overlapping ``patch`` x ``patch`` blocks.

    Each pixel becomes ``127 + round((p - mean) / std)`` with the patch's sample std (ddof=1);
    a flat patch gives 0 everywhere (as MATLAB's NaN-to-uint8 cast does). Trailing rows/columns that
    do not fill a whole patch are normalised as a smaller patch. With ``round_to_uint8`` the result
    is uint8, clipped to 0..255; otherwise float32 without the offset and rounding. The
    arithmetic is float64, as MATLAB's (float32 rounds about 1 pixel in 10^7 differently).
    """
    images = np.asarray(images)
    squeeze = images.ndim == 2
    if squeeze:
        images = images[None]
    if len(images) > _PATCH_BLOCK:  # bounded float64 temporaries for long traverses
        parts = [
            patch_normalise(images[i : i + _PATCH_BLOCK], patch, round_to_uint8)
            for i in range(0, len(images), _PATCH_BLOCK)
        ]
        return np.concatenate(parts)
    images = images.astype(np.float64)
    n, h, w = images.shape
    out = np.empty_like(images)
    for y in range(0, h, patch):
        for x in range(0, w, patch):
            block = images[:, y : y + patch, x : x + patch]
            flat = block.reshape(n, -1)
            mean = flat.mean(axis=1, keepdims=True)
            std = flat.std(axis=1, ddof=1, keepdims=True) if flat.shape[1] > 1 else np.zeros_like(mean)
            with np.errstate(divide="ignore", invalid="ignore"):
                z = (flat - mean) / std
            flat_patch = (std == 0)[:, 0]
            if round_to_uint8:
                z = 127.0 + np.sign(z) * np.floor(np.abs(z) + 0.5)  # MATLAB round
            z[flat_patch] = 0.0
            out[:, y : y + patch, x : x + patch] = z.reshape(block.shape)
    out = np.clip(out, 0, 255).astype(np.uint8) if round_to_uint8 else out.astype(np.float32)
    return out[0] if squeeze else out
