"""CNN descriptors from local torchvision-format weights: VGG-16 (conv5) and ResNet backbones.

torchvision does not import beside the pinned CPU torch on this machine, so the few architectures
are built here in plain torch with torchvision's module names: a ``torchvision.models`` state_dict
(``torch.save(model.state_dict(), FILE)``) loads into them strictly. Nothing is ever downloaded.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from vprbench.errors import UserError
from vprbench.images import Preprocess
from vprbench.method import MatchResult, Method
from vprbench.registry import register_method

VGG16_PLAN = (64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512, "M")
#: where each feature layer ends in torchvision's ``vgg16().features`` (after its ReLU)
VGG16_CUTS = {"conv3": 16, "conv4": 23, "conv5": 30}
RESNETS = {"resnet18": ("basic", (2, 2, 2, 2)), "resnet34": ("basic", (3, 4, 6, 3)),
           "resnet50": ("bottleneck", (3, 4, 6, 3)), "resnet101": ("bottleneck", (3, 4, 23, 3)),
           "resnet152": ("bottleneck", (3, 8, 36, 3))}
RESNET_LAYERS = ("layer2", "layer3", "layer4")
ARCHS = ("vgg16",) + tuple(RESNETS)
#: classifier heads of torchvision checkpoints: present in the file, not used here
HEAD_PREFIXES = {"vgg16": ("classifier.",), **{a: ("fc.",) for a in RESNETS}}
POOLS = ("gem", "max", "avg", "mpf")
MEAN, STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)


def default_layer(arch: str) -> str:
    return "conv5" if arch == "vgg16" else "layer4"


def build_backbone(arch: str, layer: str = ""):
    """An untrained backbone with torchvision's parameter names, cut after ``layer``."""
    import torch.nn as nn

    layer = layer or default_layer(arch)
    if arch == "vgg16":
        if layer not in VGG16_CUTS:
            raise UserError(f"cnn: layer for vgg16 must be one of {', '.join(VGG16_CUTS)}, got {layer!r}")
        mods: list[nn.Module] = []
        channels = 3
        for item in VGG16_PLAN:
            if item == "M":
                mods.append(nn.MaxPool2d(2, 2))
            else:
                mods += [nn.Conv2d(channels, int(item), 3, padding=1), nn.ReLU(inplace=True)]
                channels = int(item)
        return _Cut(arch, nn.Sequential(*mods), VGG16_CUTS[layer])
    if arch not in RESNETS:
        raise UserError(f"cnn: arch must be one of {', '.join(ARCHS)}, got {arch!r}")
    if layer not in RESNET_LAYERS:
        raise UserError(f"cnn: layer for {arch} must be one of {', '.join(RESNET_LAYERS)}, got {layer!r}")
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
            for module in list(self.features)[:self.cut]:
                x = module(x)
            return x

        def used(self):
            return list(self.features)[:self.cut]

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
                    nn.BatchNorm2d(planes * expansion))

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
    import torch

    if not path:
        raise UserError(f"{arch} needs local weights: --set {option}=FILE (a torchvision state_dict "
                        "saved with torch.save; nothing is downloaded)")
    if not Path(path).is_file():
        raise UserError(f"{option}: weights file {path!r} does not exist; give a local torchvision "
                        f"{arch} state_dict (.pth)")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle errors, truncated files, non-torch files
        raise UserError(f"{option}: could not read {path!r} as a torch state_dict ({type(exc).__name__}: "
                        f"{str(exc).splitlines()[0][:200]})") from None
    for wrapper in ("state_dict", "model"):
        if isinstance(state, dict) and isinstance(state.get(wrapper), dict):
            state = state[wrapper]
    if not isinstance(state, dict):
        raise UserError(f"{option}: {path!r} holds a {type(state).__name__}, expected a state_dict")
    state = {(k[7:] if k.startswith("module.") else k): v for k, v in state.items()}
    own = model.state_dict()
    heads = HEAD_PREFIXES[arch]
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own and not k.startswith(heads)]
    wrong = [k for k in own if k in state and tuple(state[k].shape) != tuple(own[k].shape)]
    if missing or unexpected or wrong:
        parts = []
        for label, keys in (("missing", missing), ("unexpected", unexpected), ("wrong shape", wrong)):
            if keys:
                parts.append(f"{label}: {', '.join(keys[:3])}{' ...' if len(keys) > 3 else ''} ({len(keys)})")
        raise UserError(f"{option}: {path!r} is not a torchvision {arch} state_dict ({'; '.join(parts)}); "
                        "check --set arch=")
    model.load_state_dict({k: state[k] for k in own}, strict=True)


def feature_maps(model, images: np.ndarray, batch: int, device: str) -> Iterator[Any]:
    """Feature maps (B, C, h, w) of BGR uint8 frames, batch by batch, with ImageNet normalisation."""
    import torch

    mean = torch.tensor(MEAN, device=device).view(1, 3, 1, 1)
    std = torch.tensor(STD, device=device).view(1, 3, 1, 1)
    with torch.inference_mode():
        for start in range(0, len(images), batch):
            chunk = np.ascontiguousarray(images[start:start + batch, :, :, ::-1])  # BGR -> RGB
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
    parts = [maps, maps[:, :, :hh, :hw], maps[:, :, :hh, hw - 1:], maps[:, :, hh - 1:, :hw],
             maps[:, :, hh - 1:, hw - 1:]]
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
    summary = "VGG-16/ResNet pooled features from a local torchvision state_dict (cosine NN)"
    default_config = {"arch": "vgg16", "weights": "", "layer": "", "pool": "gem", "gem_p": 3.0,
                      "width": 224, "height": 224, "metric": "cosine", "batch": 16, "device": "cpu"}
    in_default_compare = False

    def check_config(self) -> None:
        c = self.config
        if c["arch"] not in ARCHS:
            raise UserError(f"cnn: arch must be one of {', '.join(ARCHS)}, got {c['arch']!r}")
        if c["pool"] not in POOLS:
            raise UserError(f"cnn: pool must be one of {', '.join(POOLS)}, got {c['pool']!r}")
        if c["metric"] not in ("cosine", "l2"):
            raise UserError(f"cnn: metric must be cosine or l2, got {c['metric']!r}")
        if c["width"] < 32 or c["height"] < 32 or c["batch"] < 1 or c["gem_p"] <= 0:
            raise UserError("cnn: width and height must be >= 32 pixels, batch >= 1 and gem_p > 0")
        if c["weights"] and not Path(c["weights"]).is_file():  # an empty one fails when it runs
            raise UserError(f"cnn: weights file {c['weights']!r} (option 'weights') does not exist; "
                            f"give a local torchvision {c['arch']} state_dict (.pth)")
        build_backbone(c["arch"], c["layer"])  # validates the layer name
        self._model = None

    def model(self):
        if self._model is None:
            c = self.config
            model = build_backbone(c["arch"], c["layer"])
            load_weights(model, c["arch"], c["weights"])
            self._model = model.eval().to(c["device"])
        return self._model

    def preprocess(self) -> Preprocess:
        if not self.config["weights"]:  # before any frame is decoded
            load_weights(None, self.config["arch"], "")
        return Preprocess(width=self.config["width"], height=self.config["height"], grey=False)

    def extract(self, images, traverse, role) -> np.ndarray:
        import torch

        c = self.config
        with self.timer("network"):
            feats = [torch.nn.functional.normalize(pool(m, c["pool"], c["gem_p"]), dim=1).cpu()
                     for m in feature_maps(self.model(), images, c["batch"], c["device"])]
        return torch.cat(feats).numpy().astype(np.float32)

    def match(self, reference_features, query_features) -> MatchResult:
        from vprbench.methods.external import descriptor_similarity

        with self.timer("difference"):
            scores = descriptor_similarity(query_features, reference_features, self.config["metric"])
        return MatchResult.from_scores(scores)

    def model_size(self, n_ref: int) -> dict[str, int]:
        return backbone_size(build_backbone(self.config["arch"], self.config["layer"]))

    @classmethod
    def conformance_config(cls, workdir: Path, pair: Any) -> dict[str, Any]:
        """Randomly initialised resnet18 weights (seeded) at 64 x 64: for tests only."""
        path = workdir / "resnet18-random.pth"
        save_random_weights("resnet18", path)
        return {"arch": "resnet18", "weights": str(path), "width": 64, "height": 64}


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
