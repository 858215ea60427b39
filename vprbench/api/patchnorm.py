"""The front end of the methods on patch-normalised grey thumbnails (SAD, SeqSLAM, the prior control)."""

from __future__ import annotations

from typing import Any

import numpy as np

from vprbench.algorithms.patchnorm import patch_normalise
from vprbench.algorithms.resize import INTERPOLATIONS, MATLAB_LANCZOS3, Preprocess
from vprbench.core.options import Option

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


class PatchNormalised:
    """Mixin for methods on patch-normalised grey thumbnails (put it before ``Method`` in the bases).

    Reads ``width``, ``height``, ``interpolation`` and ``patch`` from ``self.config``: frames are
    grey, resized, then patch-normalised as OpenSeqSLAM does (see
    :func:`vprbench.algorithms.patchnorm.patch_normalise`). The default
    ``interpolation=matlab-lanczos3`` is OpenSeqSLAM's front end (MATLAB rgb2gray and antialiased
    imresize); OpenCV's filters stay available (``--set interpolation=area``, ...).
    """

    config: dict[str, Any]

    def preprocess(self) -> Preprocess:
        c = self.config
        return Preprocess(width=c["width"], height=c["height"], grey=True, interpolation=c["interpolation"])

    def extract(self, images: np.ndarray, traverse: Any, role: str) -> np.ndarray:
        return patch_normalise(images, self.config["patch"])
