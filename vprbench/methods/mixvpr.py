"""MixVPR (Ali-bey, Chaib-draa, Giguere, WACV 2023): ResNet-50 layer3 + feature mixing, released ckpt."""

from __future__ import annotations

from typing import Any

from vprbench.api import LEARNED_OPTIONS, LearnedMethod, Option, UserError, input_size, register_method


@register_method
class MixVPR(LearnedMethod):
    """MixVPR from its released checkpoint (``resnet50_MixVPR_4096_channels(1024)_rows(4).ckpt``, a
    Lightning ``state_dict``: ``backbone.model.*`` and ``aggregator.*``; linked from
    https://github.com/amaralibey/MixVPR).

    ResNet-50 cut after layer3 (1024 channels at stride 16), ``depth`` feature mixers over the h*w
    locations (LayerNorm, Linear, ReLU, Linear, residual), a channel projection to
    ``out_channels`` and a row projection to ``rows``: an L2-normalised descriptor of
    ``out_channels * rows`` (4096). The mixers' size fixes the input: ``width`` x ``height`` must
    be the training size, 320 x 320 (the authors' demo resizes to it; their issue #7 shows other
    sizes score far lower). RGB, ImageNet mean/std; cosine nearest neighbour.
    """

    name = "mixvpr"
    about = (
        "MixVPR (WACV 2023): ResNet-50 to layer3 + 4 feature mixers + channel/row projections (4 096-d) "
        "from its released Lightning checkpoint, at 320x320; cosine"
    )
    size_note = "53 / 10 880 896 / 19 524"
    list_order = 130
    summary = "MixVPR (WACV 2023): ResNet-50 layer3 + feature mixer from its released .ckpt (cosine NN)"
    paper = "Ali-bey, Chaib-draa, Giguere: MixVPR: Feature Mixing for Visual Place Recognition, WACV 2023"
    options = {
        "out_channels": Option(1024, "channel projection size", low=1, high=8192),
        "rows": Option(4, "row projection size (descriptor = out_channels * rows)", low=1, high=1024),
        "depth": Option(4, "number of feature-mixer blocks", low=1, high=64),
        "mlp_ratio": Option(1.0, "hidden size of each mixer MLP / (h*w)", low=0.01, high=16.0),
        **input_size(320, 320),
        **LEARNED_OPTIONS,
    }

    def check_config(self) -> None:
        super().check_config()
        if self.opts.width % 16 or self.opts.height % 16:
            raise UserError(
                f"mixvpr: width and height must be multiples of 16 (the mixers act on the stride-16 map), "
                f"got {self.opts.width}x{self.opts.height}; the released weights need 320x320"
            )

    def build(self):
        from vprbench.algorithms.vpr_nets import MixVPRNet

        o = self.opts
        return MixVPRNet(o.width, o.height, o.out_channels, o.rows, o.depth, o.mlp_ratio)

    def release_file(self) -> str:
        from vprbench.api import MIXVPR_FILE

        return MIXVPR_FILE

    def expected(self) -> str:
        o = self.opts
        return (
            f"MixVPR ResNet-50/layer3 at {o.width}x{o.height}, {o.depth} mixers, "
            f"{o.out_channels} channels x {o.rows} rows"
        )

    @classmethod
    def tiny_config(cls) -> dict[str, Any]:
        return {"width": 32, "height": 32, "out_channels": 32, "rows": 2, "depth": 2, "batch": 64}
