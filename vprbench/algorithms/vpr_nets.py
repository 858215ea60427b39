"""The learned VPR baselines as plain-torch networks with their authors' state_dict names.

- NetVLAD (Arandjelovic et al., CVPR 2016), as hloc's ``extractors/netvlad.py`` holds it:
  ``backbone.{0..28}`` = torchvision VGG-16 ``features`` without its last ReLU and max-pool,
  ``netvlad.score_proj.weight`` (K, 512, 1), ``netvlad.centers`` (512, K), ``whiten.{weight,bias}``
  (4096, 512 K). Input: RGB 0..255 minus the model's average image (std 1).
- CosPlace (Berton et al., CVPR 2022) and EigenPlaces (Berton et al., ICCV 2023), as
  ``GeoLocalizationNet``: ``backbone.N`` = torchvision ResNet children without avgpool and fc
  (0 conv1, 1 bn1, 4..7 layer1..4) or VGG-16 ``features`` without its last ReLU and max-pool;
  ``aggregation`` = L2Norm, GeM (``aggregation.1.p``), Flatten, Linear (``aggregation.3``), L2Norm.
- MixVPR (Ali-bey et al., WACV 2023): ``backbone.model`` = torchvision ResNet-50 up to layer3,
  ``aggregator`` = :class:`~vprbench.algorithms.vpr_layers.MixVPRAggregator`.

The backbones come from :mod:`vprbench.algorithms.backbones` (torchvision's module names). This
module imports torch: import it only where a network is built.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from vprbench.algorithms import backbones
from vprbench.algorithms.vpr_layers import Flatten as _Flatten
from vprbench.algorithms.vpr_layers import GeM, L2Norm, MixVPRAggregator, NetVLADLayer

IMAGENET = (backbones.MEAN, backbones.STD)
#: channels of the last conv layer of each backbone (CosPlace's CHANNELS_NUM_IN_LAST_CONV)
LAST_CHANNELS = {"vgg16": 512, "resnet18": 512, "resnet34": 512, "resnet50": 2048, "resnet101": 2048}
LAST_CHANNELS["resnet152"] = 2048
#: VGG-16 ``features`` without the final ReLU and max-pool: conv5_3's output before its ReLU
VGG16_TRUNK = 29
#: the average image of hloc's Pitts30k NetVLAD when a torch file does not carry its own
#: (``preprocess.mean``): torchvision's ImageNet mean on the 0..255 scale
NETVLAD_MEAN = tuple(round(255.0 * m, 3) for m in backbones.MEAN)


def _torchvision_trunk(arch: str) -> nn.Sequential:
    """A torchvision backbone as CosPlace wraps it: ``nn.Sequential(*children[:-2])``."""
    if arch == "vgg16":
        return nn.Sequential(*list(backbones.build_backbone("vgg16", "conv5").features)[:VGG16_TRUNK])
    r = backbones.build_backbone(arch, "layer4")
    return nn.Sequential(r.conv1, r.bn1, r.relu, r.maxpool, r.layer1, r.layer2, r.layer3, r.layer4)


class Net(nn.Module):
    """A network with its input normalisation: ``forward`` takes RGB in [0, 1], (B, 3, H, W)."""

    mean: tuple[float, ...] = backbones.MEAN
    std: tuple[float, ...] = backbones.STD

    def normalise(self, x: torch.Tensor) -> torch.Tensor:
        mean = torch.tensor(self.mean, device=x.device, dtype=x.dtype).view(1, 3, 1, 1)
        std = torch.tensor(self.std, device=x.device, dtype=x.dtype).view(1, 3, 1, 1)
        return (x - mean) / std


class GeMFCNet(Net):
    """CosPlace's / EigenPlaces' GeoLocalizationNet: backbone, L2, GeM, FC to ``dim``, L2."""

    def __init__(self, arch: str, dim: int) -> None:
        super().__init__()
        self.backbone = _torchvision_trunk(arch)
        self.aggregation = nn.Sequential(
            L2Norm(), GeM(), _Flatten(), nn.Linear(LAST_CHANNELS[arch], dim), L2Norm()
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.aggregation(self.backbone(self.normalise(x)))


class NetVLADNet(Net):
    """VGG-16 conv5_3, per-location L2, NetVLAD (``clusters``), then PCA-whitening to
    ``whiten_dim`` and L2 (0 = no whitening: the raw 512 K descriptor)."""

    std = (1.0 / 255.0,) * 3

    def __init__(self, clusters: int = 64, whiten_dim: int = 4096, mean=NETVLAD_MEAN) -> None:
        super().__init__()
        self.backbone = _torchvision_trunk("vgg16")
        self.netvlad = NetVLADLayer(512, clusters)
        if whiten_dim:
            self.whiten = nn.Linear(self.netvlad.output_dim, whiten_dim)
        self.set_mean(mean)

    def set_mean(self, mean_255) -> None:
        """The average image (RGB, 0..255 scale) subtracted from the 0..255 input."""
        self.mean = tuple(float(m) / 255.0 for m in mean_255)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        feats = F.normalize(self.backbone(self.normalise(x)).flatten(2), dim=1)
        desc = self.netvlad(feats)
        if hasattr(self, "whiten"):
            desc = F.normalize(self.whiten(desc), dim=1)
        return desc


def resnet_map_side(n: int, stages: int) -> int:
    """Side of a torchvision ResNet feature map for an input side ``n`` after conv1, the max-pool
    and ``stages - 1`` strided stages (layer2..): each halves it as floor((n - 1) / 2) + 1."""
    for _ in range(2 + stages - 1):
        n = (n - 1) // 2 + 1
    return n


class MixVPRNet(Net):
    """ResNet-50 up to layer3 (1024 channels, stride 16) + the MixVPR aggregator. The mixers act
    on the h*w locations, so the input size is part of the architecture (320 x 320 -> 20 x 20)."""

    def __init__(
        self, width: int, height: int, out_channels: int = 1024, rows: int = 4, depth: int = 4, ratio=1.0
    ) -> None:
        super().__init__()
        self.backbone = nn.Module()
        self.backbone.model = backbones.build_backbone("resnet50", "layer3")
        self.backbone.model.layer4 = None  # cropped, as the authors' layers_to_crop=[4]
        hw = resnet_map_side(width, 3) * resnet_map_side(height, 3)
        self.aggregator = MixVPRAggregator(1024, hw, out_channels, rows, depth, ratio)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.aggregator(self.backbone.model(self.normalise(x)))


def net_size(model: nn.Module) -> dict[str, int]:
    """Parameters, weight layers (conv + linear) and neurons (their output channels) of a network."""
    params = layers = neurons = 0
    for m in model.modules():
        params += sum(p.numel() for p in m.parameters(recurse=False))
        if isinstance(m, (nn.Conv1d, nn.Conv2d, nn.Linear)):
            layers += 1
            neurons += m.out_features if isinstance(m, nn.Linear) else m.out_channels
    return {"params": int(params), "layers": int(layers), "neurons": int(neurons)}


def netvlad_state_from_mat(mat) -> tuple[dict[str, torch.Tensor], tuple[float, float, float]]:
    """hloc's reading of a MatConvNet NetVLAD struct (``Pitts30K_struct.mat``, loaded with
    ``scipy.io.loadmat(..., struct_as_record=False, squeeze_me=True)``): the torch state_dict of
    :class:`NetVLADNet` and the RGB average image. Conv weights S x S x IN x OUT become
    OUT x IN x S x S; layer 30 holds NetVLAD's assignment (D x K) and negated centres (D x K),
    layer 33 the whitening (1 x 1 x 512K x OUT, bias OUT)."""
    import numpy as np

    layers = mat["net"].layers
    state: dict[str, torch.Tensor] = {}
    trunk = list(backbones.build_backbone("vgg16", "conv5").features)[:VGG16_TRUNK]
    for i, module in enumerate(trunk):
        if isinstance(module, nn.Conv2d):
            w, b = layers[i].weights[0], layers[i].weights[1]
            state[f"backbone.{i}.weight"] = torch.tensor(np.asarray(w)).float().permute(3, 2, 0, 1)
            state[f"backbone.{i}.bias"] = torch.tensor(np.asarray(b)).float().reshape(-1)
    score, centers = layers[30].weights[0], layers[30].weights[1]
    state["netvlad.score_proj.weight"] = torch.tensor(np.asarray(score)).float().permute(1, 0)[..., None]
    state["netvlad.centers"] = -torch.tensor(np.asarray(centers)).float()
    if len(layers) > 33:
        w, b = np.asarray(layers[33].weights[0]), np.asarray(layers[33].weights[1])
        state["whiten.weight"] = torch.tensor(w.reshape(w.shape[-2], w.shape[-1])).float().permute(1, 0)
        state["whiten.bias"] = torch.tensor(b).float().reshape(-1)
    mean = np.asarray(mat["net"].meta.normalization.averageImage, dtype=np.float64).reshape(-1, 3)[0]
    return state, (float(mean[0]), float(mean[1]), float(mean[2]))
