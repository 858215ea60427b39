"""OpenSeqSLAM's patch normalisation (the front end of the methods built on it is
:class:`vprbench.api.patchnorm.PatchNormalised`)."""

from __future__ import annotations

import numpy as np

#: images per chunk, so long traverses need bounded float64 temporaries
_PATCH_BLOCK = 1024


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
