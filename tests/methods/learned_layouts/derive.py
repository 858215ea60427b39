"""Derive the tensor names and shapes of the published weights files of the learned baselines.

Run ``python tests/methods/learned_layouts/derive.py`` to rewrite ``layouts.json`` beside it. This script
imports nothing from vprbench on purpose: it spells out, from the authors' code, what each released
file holds, so that the test comparing it with vprbench's networks can fail.

Facts and where they come from:
- torchvision's module names: ``vgg16().features`` is 13 convs (3x3, bias) with a ReLU after each
  and 5 max-pools (indices below); ResNets are conv1 (7x7, no bias), bn1, layer1..4 of BasicBlock
  (conv1/bn1/conv2/bn2) or Bottleneck (conv1 1x1, conv2 3x3, conv3 1x1 to 4x planes, each with its
  bn) blocks, ``downsample.0`` (1x1 conv) and ``downsample.1`` (bn) in the first block of a layer
  whose stride or width changes; BatchNorm holds weight, bias, running_mean, running_var and a
  0-d num_batches_tracked (torchvision/models/resnet.py, vgg.py).
- CosPlace (gmberton/CosPlace cosplace_model/cosplace_network.py, hubconf.py) and EigenPlaces
  (gmberton/EigenPlaces eigenplaces_model/eigenplaces_network.py, hubconf.py): ``backbone`` =
  ``nn.Sequential(*list(resnet.children())[:-2])`` (0 conv1, 1 bn1, 2 relu, 3 maxpool, 4..7
  layer1..4) or ``nn.Sequential(*list(vgg16.features.children())[:-2])``; ``aggregation`` =
  Sequential(L2Norm, GeM (p: ones(1)), Flatten, Linear(C, dim), L2Norm); the released
  (backbone, dim) pairs are the hubconf tables; files ``<Backbone>_<dim>_<method>.pth``.
- NetVLAD (cvg/Hierarchical-Localization hloc/extractors/netvlad.py): ``backbone`` = VGG-16
  features without the last ReLU and max-pool, ``netvlad.score_proj`` Conv1d(512, 64, 1, bias=False),
  ``netvlad.centers`` (512, 64), ``whiten`` Linear(32768, 4096). The MATLAB struct: ``net.layers{i}``
  for the conv layers i < 29 hold ``weights = {S x S x IN x OUT, OUT}``, ``layers{30}`` (0-based)
  ``{D x K assignment, D x K negated centres}``, ``layers{33}`` ``{1 x 1 x 32768 x 4096, 4096}``.
- MixVPR (amaralibey/MixVPR main.py VPRModel, models/backbones/resnet.py, models/aggregators/
  mixvpr.py, README/demo.py): ``backbone.model`` = torchvision resnet50 with avgpool, fc and
  layer4 set to None; ``aggregator`` = MixVPR(in_channels=1024, in_h=20, in_w=20, out_channels=1024,
  mix_depth=4, mlp_ratio=1, rows 4): ``mix.N.mix`` = Sequential(LayerNorm(400), Linear(400, 400),
  ReLU, Linear(400, 400)), ``channel_proj`` Linear(1024, 1024), ``row_proj`` Linear(400, 4,
  bias=False). The loss and miner hold no tensors.
"""

from __future__ import annotations

import json
from pathlib import Path

VGG_CONVS = [(0, 3, 64), (2, 64, 64), (5, 64, 128), (7, 128, 128), (10, 128, 256), (12, 256, 256)]
VGG_CONVS += [(14, 256, 256), (17, 256, 512), (19, 512, 512), (21, 512, 512), (24, 512, 512)]
VGG_CONVS += [(26, 512, 512), (28, 512, 512)]
RESNETS = {
    "ResNet18": ("basic", [2, 2, 2, 2]),
    "ResNet50": ("bottleneck", [3, 4, 6, 3]),
    "ResNet101": ("bottleneck", [3, 4, 23, 3]),
    "ResNet152": ("bottleneck", [3, 8, 36, 3]),
}
COSPLACE = {
    "VGG16": [64, 128, 256, 512],
    "ResNet18": [32, 64, 128, 256, 512],
    "ResNet50": [32, 64, 128, 256, 512, 1024, 2048],
    "ResNet101": [32, 64, 128, 256, 512, 1024, 2048],
    "ResNet152": [32, 64, 128, 256, 512, 1024, 2048],
}
EIGENPLACES = {"VGG16": [512], "ResNet18": [256, 512], "ResNet50": [128, 256, 512, 1024, 2048]}
EIGENPLACES["ResNet101"] = [128, 256, 512, 1024, 2048]
LAST = {"VGG16": 512, "ResNet18": 512, "ResNet50": 2048, "ResNet101": 2048, "ResNet152": 2048}


def bn(name: str, n: int) -> list:
    return [[f"{name}.{k}", [n]] for k in ("weight", "bias", "running_mean", "running_var")] + [
        [f"{name}.num_batches_tracked", []]
    ]


def vgg_trunk(prefix: str) -> list:
    out = []
    for i, cin, cout in VGG_CONVS:
        out += [[f"{prefix}{i}.weight", [cout, cin, 3, 3]], [f"{prefix}{i}.bias", [cout]]]
    return out


def resnet(stem: str, layer_names: list[str], kind: str, blocks: list[int]) -> list:
    """torchvision ResNet tensors: conv1/bn1 under ``stem``, layer i under ``layer_names[i]``."""
    exp = 1 if kind == "basic" else 4
    out = [[f"{stem}conv1.weight", [64, 3, 7, 7]], *bn(f"{stem}bn1", 64)]
    inplanes = 64
    for li, (layer, planes, n) in enumerate(zip(layer_names, (64, 128, 256, 512), blocks)):
        for b in range(n):
            p = f"{layer}.{b}"
            stride = 2 if (li > 0 and b == 0) else 1
            if kind == "basic":
                out += [[f"{p}.conv1.weight", [planes, inplanes, 3, 3]], *bn(f"{p}.bn1", planes)]
                out += [[f"{p}.conv2.weight", [planes, planes, 3, 3]], *bn(f"{p}.bn2", planes)]
            else:
                out += [[f"{p}.conv1.weight", [planes, inplanes, 1, 1]], *bn(f"{p}.bn1", planes)]
                out += [[f"{p}.conv2.weight", [planes, planes, 3, 3]], *bn(f"{p}.bn2", planes)]
                out += [[f"{p}.conv3.weight", [planes * exp, planes, 1, 1]], *bn(f"{p}.bn3", planes * exp)]
            if b == 0 and (stride != 1 or inplanes != planes * exp):
                out += [[f"{p}.downsample.0.weight", [planes * exp, inplanes, 1, 1]]]
                out += bn(f"{p}.downsample.1", planes * exp)
            inplanes = planes * exp
    return out


def cosplace_trunk(backbone: str) -> list:
    if backbone == "VGG16":
        return vgg_trunk("backbone.")
    kind, blocks = RESNETS[backbone]
    # children of a torchvision ResNet: 0 conv1, 1 bn1, 2 relu, 3 maxpool, 4..7 layer1..4
    rows = resnet("backbone.", [f"backbone.{i}" for i in (4, 5, 6, 7)], kind, blocks)
    stem = {"backbone.conv1": "backbone.0", "backbone.bn1": "backbone.1"}
    out = []
    for name, shape in rows:
        module, tensor = name.rsplit(".", 1)
        out.append([f"{stem.get(module, module)}.{tensor}", shape])
    return out


def main() -> None:
    data: dict = {"cosplace_trunks": {b: cosplace_trunk(b) for b in COSPLACE}, "files": {}}
    for method, table in (("cosplace", COSPLACE), ("eigenplaces", EIGENPLACES)):
        for backbone, dims in table.items():
            for dim in dims:
                head = [["aggregation.1.p", [1]], ["aggregation.3.weight", [dim, LAST[backbone]]]]
                head.append(["aggregation.3.bias", [dim]])
                data["files"][f"{backbone}_{dim}_{method}.pth"] = {"trunk": backbone, "head": head}
    netvlad = vgg_trunk("backbone.") + [["netvlad.score_proj.weight", [64, 512, 1]]]
    netvlad += [["netvlad.centers", [512, 64]]]
    netvlad += [["whiten.weight", [4096, 32768]], ["whiten.bias", [4096]]]
    data["netvlad_torch"] = netvlad
    mat = [[i, [3, 3, cin, cout], [cout]] for i, cin, cout in VGG_CONVS]
    mat += [[30, [512, 64], [512, 64]], [33, [1, 1, 32768, 4096], [4096]]]
    data["netvlad_mat_layers"] = mat
    mix = resnet("backbone.model.", [f"backbone.model.layer{i}" for i in (1, 2, 3)], "bottleneck", [3, 4, 6])
    for d in range(4):
        p = f"aggregator.mix.{d}.mix"
        mix += [[f"{p}.0.weight", [400]], [f"{p}.0.bias", [400]], [f"{p}.1.weight", [400, 400]]]
        mix += [[f"{p}.1.bias", [400]], [f"{p}.3.weight", [400, 400]], [f"{p}.3.bias", [400]]]
    mix += [["aggregator.channel_proj.weight", [1024, 1024]], ["aggregator.channel_proj.bias", [1024]]]
    mix += [["aggregator.row_proj.weight", [4, 400]]]
    data["mixvpr"] = mix
    out = Path(__file__).with_name("layouts.json")
    out.write_text(json.dumps(data, separators=(",", ":")) + "\n")


if __name__ == "__main__":
    main()
