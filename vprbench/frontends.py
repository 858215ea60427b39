"""Front ends shared by several methods."""

from __future__ import annotations

from typing import Any

import numpy as np

from .images import Preprocess, patch_normalise

#: the options of :class:`PatchNormalised`, with OpenSeqSLAM's values
PATCH_NORMALISED_DEFAULTS: dict[str, Any] = {"width": 64, "height": 32, "patch": 8, "interpolation": "area"}


class PatchNormalised:
    """Mixin for methods on patch-normalised grey thumbnails (SAD, SeqSLAM, the prior control).

    Reads ``width``, ``height``, ``interpolation`` and ``patch`` from ``self.config``: frames are
    grey, resized, then patch-normalised as OpenSeqSLAM does (see :func:`patch_normalise`).
    """

    config: dict[str, Any]

    def preprocess(self) -> Preprocess:
        c = self.config
        return Preprocess(width=c["width"], height=c["height"], grey=True, interpolation=c["interpolation"])

    def extract(self, images: np.ndarray, traverse: Any, role: str) -> np.ndarray:
        return patch_normalise(images, self.config["patch"])
