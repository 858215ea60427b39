"""VGG-16 and ResNet backbones in plain torch, with torchvision's module names; local weights only.

torchvision does not import beside the pinned CPU torch on this machine, so the few architectures
are built here in plain torch with torchvision's module names: a ``torchvision.models`` state_dict
(``torch.save(model.state_dict(), FILE)``) loads into them strictly. Nothing is ever downloaded.
torch is imported on first use, so importing this module stays cheap.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from vprbench.core.errors import UserError
from vprbench.core.options import Option

VGG16_PLAN = (64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512, "M")
#: where each feature layer ends in torchvision's ``vgg16().features`` (after its ReLU)
VGG16_CUTS = {"conv3": 16, "conv4": 23, "conv5": 30}
RESNETS = {
    "resnet18": ("basic", (2, 2, 2, 2)),
    "resnet34": ("basic", (3, 4, 6, 3)),
    "resnet50": ("bottleneck", (3, 4, 6, 3)),
    "resnet101": ("bottleneck", (3, 4, 23, 3)),
    "resnet152": ("bottleneck", (3, 8, 36, 3)),
}
RESNET_LAYERS = ("layer2", "layer3", "layer4")
ARCHS = ("vgg16",) + tuple(RESNETS)
#: classifier heads of torchvision checkpoints: present in the file, not used here
HEAD_PREFIXES = {"vgg16": ("classifier.",), **{a: ("fc.",) for a in RESNETS}}
POOLS = ("gem", "max", "avg", "mpf")
MEAN, STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)


#: every layer name a backbone can be cut after ('' = the architecture's default)
LAYERS = ("",) + tuple(VGG16_CUTS) + RESNET_LAYERS

#: the options of a method built on a backbone (``load_backbone`` takes them)
BACKBONE_OPTIONS: dict[str, Option] = {
    "arch": Option("vgg16", "backbone architecture", choices=ARCHS),
    "weights": Option("", "local torchvision state_dict of arch (.pth; nothing is downloaded)"),
    "layer": Option("", "cut after this layer ('' = conv5 for vgg16, layer4 for ResNets)", choices=LAYERS),
    "batch": Option(16, "frames per network batch", low=1, high=4096),
    "device": Option("cpu", "torch device, e.g. cpu or cuda:0"),
}


def default_layer(arch: str) -> str:
    """Where a backbone is cut when no layer is named: conv5 (VGG-16) or layer4 (ResNets)."""
    return "conv5" if arch == "vgg16" else "layer4"


def check_layer(arch: str, layer: str = "", owner: str = "cnn") -> str:
    """The layer to cut ``arch`` after (its default for ''); a :class:`UserError` for a bad pair."""
    layer = layer or default_layer(arch)
    if arch not in ARCHS:
        raise UserError(f"{owner}: arch must be one of {', '.join(ARCHS)}, got {arch!r}")
    allowed = tuple(VGG16_CUTS) if arch == "vgg16" else RESNET_LAYERS
    if layer not in allowed:
        raise UserError(f"{owner}: layer for {arch} must be one of {', '.join(allowed)}, got {layer!r}")
    return layer


def build_backbone(arch: str, layer: str = "", owner: str = "cnn"):
    """An untrained backbone with torchvision's parameter names, cut after ``layer``."""
    import torch.nn as nn

    layer = check_layer(arch, layer, owner)
    if arch == "vgg16":
        mods: list[nn.Module] = []
        channels = 3
        for item in VGG16_PLAN:
            if item == "M":
                mods.append(nn.MaxPool2d(2, 2))
            else:
                mods += [nn.Conv2d(channels, int(item), 3, padding=1), nn.ReLU(inplace=True)]
                channels = int(item)
        return _Cut(arch, nn.Sequential(*mods), VGG16_CUTS[layer])
    kind, blocks = RESNETS[arch]
    return _ResNet(kind, blocks, RESNET_LAYERS.index(layer) + 2)


@functools.lru_cache(maxsize=None)
def _modules():
    """The module classes, defined on first use so that importing this file stays cheap."""
    import torch.nn as nn

    class Cut(nn.Module):
        def __init__(self, arch: str, features: nn.Sequential, cut: int) -> None:
            super().__init__()
            self.arch, self.features, self.cut = arch, features, cut

        def forward(self, x):
            for module in list(self.features)[: self.cut]:
                x = module(x)
            return x

        def used(self):
            return list(self.features)[: self.cut]

    class Block(nn.Module):
        def __init__(self, kind: str, inplanes: int, planes: int, stride: int) -> None:
            super().__init__()
            self.kind = kind
            expansion = 1 if kind == "basic" else 4
            if kind == "basic":
                self.conv1 = nn.Conv2d(inplanes, planes, 3, stride, 1, bias=False)
                self.bn1 = nn.BatchNorm2d(planes)
                self.conv2 = nn.Conv2d(planes, planes, 3, 1, 1, bias=False)
                self.bn2 = nn.BatchNorm2d(planes)
            else:  # torchvision's v1.5 bottleneck: the stride sits on the 3x3 conv
                self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
                self.bn1 = nn.BatchNorm2d(planes)
                self.conv2 = nn.Conv2d(planes, planes, 3, stride, 1, bias=False)
                self.bn2 = nn.BatchNorm2d(planes)
                self.conv3 = nn.Conv2d(planes, planes * expansion, 1, bias=False)
                self.bn3 = nn.BatchNorm2d(planes * expansion)
            self.relu = nn.ReLU(inplace=True)
            self.downsample = None
            if stride != 1 or inplanes != planes * expansion:
                self.downsample = nn.Sequential(
                    nn.Conv2d(inplanes, planes * expansion, 1, stride, bias=False),
                    nn.BatchNorm2d(planes * expansion),
                )

        def forward(self, x):
            out = self.relu(self.bn1(self.conv1(x)))
            out = self.bn2(self.conv2(out))
            if self.kind != "basic":
                out = self.bn3(self.conv3(self.relu(out)))
            identity = x if self.downsample is None else self.downsample(x)
            return self.relu(out + identity)

    class ResNet(nn.Module):
        def __init__(self, kind: str, blocks: tuple[int, ...], n_layers: int) -> None:
            super().__init__()
            expansion = 1 if kind == "basic" else 4
            self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
            self.bn1 = nn.BatchNorm2d(64)
            self.relu = nn.ReLU(inplace=True)
            self.maxpool = nn.MaxPool2d(3, 2, 1)
            inplanes = 64
            for i, (planes, n) in enumerate(zip((64, 128, 256, 512), blocks)):
                stages = []
                for b in range(n):
                    stages.append(Block(kind, inplanes, planes, (1 if i == 0 else 2) if b == 0 else 1))
                    inplanes = planes * expansion
                setattr(self, f"layer{i + 1}", nn.Sequential(*stages))
            self.n_layers = n_layers

        def forward(self, x):
            x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
            for i in range(self.n_layers):
                x = getattr(self, f"layer{i + 1}")(x)
            return x

        def used(self):
            return [self.conv1, self.bn1] + [getattr(self, f"layer{i + 1}") for i in range(self.n_layers)]

    return Cut, ResNet


def _Cut(*args):
    return _modules()[0](*args)


def _ResNet(*args):
    return _modules()[1](*args)


def load_weights(model, arch: str, path: str, option: str = "weights") -> None:
    """Load a torchvision-format state_dict strictly (its classifier head may be present and is
    ignored); ``{'state_dict': ...}`` wrappers and ``module.`` prefixes are accepted."""
    if not path:
        raise UserError(
            f"{arch} needs local weights: --set {option}=FILE (a torchvision state_dict "
            "saved with torch.save; nothing is downloaded)"
        )
    if not Path(path).is_file():
        raise UserError(
            f"{option}: weights file {path!r} does not exist; give a local torchvision "
            f"{arch} state_dict (.pth)"
        )
    from vprbench.algorithms.weights_io import mismatch, read_state

    state = read_state(path, option)
    own = model.state_dict()
    problems = mismatch(own, state, ignore=HEAD_PREFIXES[arch])
    if problems:
        raise UserError(
            f"{option}: {path!r} is not a torchvision {arch} state_dict ({problems}); check --set arch="
        )
    model.load_state_dict({k: state[k] for k in own}, strict=True)


def load_backbone(arch: str, layer: str, weights: str, device: str = "cpu", owner: str = "cnn"):
    """The backbone cut after ``layer``, with the local ``weights`` loaded, in eval mode on ``device``."""
    model = build_backbone(arch, layer, owner)
    load_weights(model, arch, weights)
    return model.eval().to(device)


def feature_maps(model, images: np.ndarray, batch: int, device: str) -> Iterator[Any]:
    """Feature maps (B, C, h, w) of BGR uint8 frames, batch by batch, with ImageNet normalisation."""
    import torch

    mean = torch.tensor(MEAN, device=device).view(1, 3, 1, 1)
    std = torch.tensor(STD, device=device).view(1, 3, 1, 1)
    with torch.inference_mode():
        for start in range(0, len(images), batch):
            chunk = np.ascontiguousarray(images[start : start + batch, :, :, ::-1])  # BGR -> RGB
            x = torch.from_numpy(chunk).to(device).permute(0, 3, 1, 2).float().div_(255.0)
            yield model((x - mean) / std)


def pool(maps, kind: str, p: float = 3.0):
    """(B, C, h, w) -> (B, D): GeM, max or average over the map, or MPF's max over the map and its
    four (overlapping) quadrants (D = 5C)."""
    import torch

    if kind == "max":
        return maps.amax(dim=(2, 3))
    if kind == "avg":
        return maps.mean(dim=(2, 3))
    if kind == "gem":  # scaled by the channel maximum so that a large p cannot overflow
        x = maps.clamp(min=1e-6)
        top = x.amax(dim=(2, 3), keepdim=True)
        return (x / top).pow(p).mean(dim=(2, 3)).pow(1.0 / p) * top[:, :, 0, 0]
    h, w = maps.shape[2:]
    hh, hw = (h + 1) // 2, (w + 1) // 2  # MATLAB's ceil(n/2): the quadrants share the middle line
    parts = [
        maps,
        maps[:, :, :hh, :hw],
        maps[:, :, :hh, hw - 1 :],
        maps[:, :, hh - 1 :, :hw],
        maps[:, :, hh - 1 :, hw - 1 :],
    ]
    return torch.stack([m.amax(dim=(2, 3)) for m in parts], dim=1).flatten(1)


def backbone_size(model) -> dict[str, int]:
    """Parameters, weight layers (conv + linear) and neurons (their output channels) actually used."""
    import torch.nn as nn

    params = layers = neurons = 0
    for part in model.used():
        for m in part.modules():
            params += sum(p.numel() for p in m.parameters(recurse=False))
            if isinstance(m, (nn.Conv2d, nn.Linear)):
                layers += 1
                neurons += m.out_channels if isinstance(m, nn.Conv2d) else m.out_features
    return {"params": int(params), "layers": int(layers), "neurons": int(neurons)}


def save_random_weights(arch: str, path: Path, seed: int = 0) -> Path:
    """Write a randomly initialised (seeded) state_dict for ``arch`` with its classifier head, as
    torchvision would: for tests and examples only, such weights are not a trained network."""
    import torch

    torch.manual_seed(seed)
    model = build_backbone(arch)
    state = model.state_dict()
    if arch == "vgg16":
        state.update({"classifier.6.weight": torch.zeros(1000, 4096), "classifier.6.bias": torch.zeros(1000)})
    else:
        width = 512 if RESNETS[arch][0] == "basic" else 2048
        state.update({"fc.weight": torch.randn(1000, width) * 0.01, "fc.bias": torch.zeros(1000)})
    torch.save(state, path)
    return Path(path)
