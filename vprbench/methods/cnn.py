"""CNN descriptors from local torchvision-format weights: VGG-16 (conv5) and ResNet backbones.

The backbones (built in plain torch with torchvision's module names, loaded strictly, nothing ever
downloaded) live in :mod:`vprbench.algorithms.backbones`.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from vprbench.algorithms import backbones
from vprbench.api import (
    MatchResult,
    Method,
    Option,
    Preprocess,
    UserError,
    match_descriptor_sets,
    register_method,
    topk_of_rows,
)


@register_method
class CNN(Method):
    """Pooled CNN features from local weights, nearest neighbour by cosine similarity.

    ``arch``: ``vgg16`` (features cut after ``layer=conv5``, i.e. conv5_3 + ReLU, or conv3/conv4) or
    ``resnet18/34/50/101/152`` (cut after ``layer=layer4``, or layer2/layer3). ``weights``: a local
    torchvision-format state_dict (required; nothing is downloaded; the classifier head may be in
    the file and is not used). Frames are resized to ``width`` x ``height`` (default 224 x 224,
    torchvision's ImageNet size; aspect not kept) with area filtering, converted to RGB and
    normalised with the ImageNet mean/std. ``pool``: ``gem`` (generalised mean, ``gem_p``=3,
    Radenovic et al.; default), ``max`` (MAC), ``avg`` or ``mpf`` (max over the map and its four
    quadrants, as MPF's CNN process); descriptors are L2-normalised. ``metric``: cosine (default) or
    l2. Model size counts the layers up to the cut: parameters, conv layers, and their output
    channels as neurons.
    """

    name = "cnn"
    about = (
        "VGG-16 (conv5) or ResNet-18/50 features, pooled, cosine similarity, from a local "
        "torchvision-format state_dict (`--set weights=FILE`; nothing is downloaded)"
    )
    size_note = "the backbone's"
    list_order = 90
    summary = "VGG-16/ResNet pooled features from a local torchvision state_dict (cosine NN)"
    seeded = False
    in_default_compare = False
    streams_scores = True
    options = {
        **backbones.BACKBONE_OPTIONS,
        "pool": Option("gem", "pooling over the feature map", choices=backbones.POOLS),
        "gem_p": Option(3.0, "GeM exponent (1 = average, large = max)", low=1e-3, high=1e3),
        "width": Option(224, "input width, pixels (aspect not kept)", low=32, high=4096),
        "height": Option(224, "input height, pixels", low=32, high=4096),
        "metric": Option("cosine", "descriptor similarity", choices=("cosine", "l2")),
    }

    def check_config(self) -> None:
        o = self.opts
        if o.weights and not Path(o.weights).is_file():  # an empty one fails in setup
            raise UserError(
                f"cnn: weights file {o.weights!r} (option 'weights') does not exist; "
                f"give a local torchvision {o.arch} state_dict (.pth)"
            )
        backbones.check_layer(o.arch, o.layer)

    @functools.cached_property
    def network(self):
        """The backbone with the local weights, loaded on first use."""
        return backbones.load_backbone(self.opts.arch, self.opts.layer, self.opts.weights, self.opts.device)

    def setup(self) -> None:
        self.network  # noqa: B018 (load the weights, or say they are missing, before any frame is decoded)

    def preprocess(self) -> Preprocess:
        return Preprocess(width=self.opts.width, height=self.opts.height, grey=False, interpolation="area")

    def extract(self, images, traverse, role) -> np.ndarray:
        import torch

        o = self.opts
        with self.timer("network"):
            feats = [
                torch.nn.functional.normalize(backbones.pool(m, o.pool, o.gem_p), dim=1).cpu()
                for m in backbones.feature_maps(self.network, images, o.batch, o.device)
            ]
        return torch.cat(feats).numpy().astype(np.float32)

    def descriptors(self, reference_features, query_features):
        """The CNN features, one row per frame (written to descriptors/)."""
        return reference_features, query_features

    def match(self, reference_features, query_features) -> MatchResult:
        with self.timer("difference"):  # S streamed past KEEP_SCORES_LIMIT
            return match_descriptor_sets(query_features, reference_features, self.opts.metric)

    def topk_block(self, reference_features, query_features, rows: slice, k: int):
        """The top-K of a query block (the streamed search of :meth:`match`)."""
        return topk_of_rows(query_features, reference_features, rows, self.opts.metric, k)

    def model_size(self, n_ref: int) -> dict[str, int]:
        return backbones.backbone_size(backbones.build_backbone(self.opts.arch, self.opts.layer))

    @classmethod
    def conformance_config(cls, workdir: Path, pair: Any) -> dict[str, Any]:
        """Randomly initialised resnet18 weights (seeded) at 64 x 64: for tests only."""
        path = workdir / "resnet18-random.pth"
        backbones.save_random_weights("resnet18", path)
        return {"arch": "resnet18", "weights": str(path), "width": 64, "height": 64}
