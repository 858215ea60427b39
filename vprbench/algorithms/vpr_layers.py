"""The pooling layers of the learned VPR baselines, in plain torch: GeM, NetVLAD, MixVPR's mixer.

Each layer keeps its authors' parameter names and shapes, so their released state_dicts load
into it strictly: GeM's ``p`` (shape (1,), CosPlace / EigenPlaces ``layers.py``), NetVLAD's
``score_proj.weight`` (K, D, 1) and ``centers`` (D, K) (hloc ``extractors/netvlad.py``), MixVPR's
``mix.N.mix.{0,1,3}``, ``channel_proj`` and ``row_proj`` (amaralibey/MixVPR
``models/aggregators/mixvpr.py``). This module imports torch: import it only where a network is
built.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F


def gem(x: torch.Tensor, p: torch.Tensor | float, eps: float = 1e-6) -> torch.Tensor:
    """Generalised mean over the map: (B, C, h, w) -> (B, C), ``mean(clamp(x, eps)^p)^(1/p)``."""
    return x.clamp(min=eps).pow(p).mean(dim=(-2, -1)).pow(1.0 / p)


class L2Norm(nn.Module):
    """L2-normalise along ``dim`` (no parameters)."""

    def __init__(self, dim: int = 1) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.normalize(x, p=2.0, dim=self.dim)


class GeM(nn.Module):
    """GeM pooling with a learned exponent ``p`` (shape (1,), initialised to 3): (B, C, h, w) ->
    (B, C, 1, 1), as CosPlace's layer (a Flatten follows it there)."""

    def __init__(self, p: float = 3.0, eps: float = 1e-6) -> None:
        super().__init__()
        self.p = nn.Parameter(torch.ones(1) * p)
        self.eps = eps

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return gem(x, self.p, self.eps)[:, :, None, None]


class Flatten(nn.Module):
    """(B, C, 1, 1) -> (B, C)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.flatten(1)


def netvlad_assign(x: torch.Tensor, score_weight: torch.Tensor) -> torch.Tensor:
    """Soft assignment of local features x (B, D, N) to K clusters: softmax over K of the 1x1
    projection ``score_weight`` (K, D, 1), giving (B, K, N)."""
    return F.softmax(F.conv1d(x, score_weight), dim=1)


def netvlad_residuals(x: torch.Tensor, assign: torch.Tensor, centers: torch.Tensor) -> torch.Tensor:
    """Sum over n of ``assign[k, n] * (x[:, n] - centers[:, k])``: (B, D, K), computed as
    ``x @ assign^T - centers * sum_n assign`` so that no (B, D, K, N) tensor is formed."""
    return torch.einsum("bdn,bkn->bdk", x, assign) - centers[None] * assign.sum(dim=-1)[:, None, :]


class NetVLADLayer(nn.Module):
    """NetVLAD over L2-normalised local features (B, D, N) -> (B, D*K), D-major as hloc flattens
    it: soft assignment, residual sums, intra-normalisation (per cluster), then L2."""

    def __init__(self, dim: int = 512, clusters: int = 64) -> None:
        super().__init__()
        self.score_proj = nn.Conv1d(dim, clusters, kernel_size=1, bias=False)
        self.centers = nn.Parameter(torch.empty(dim, clusters))
        nn.init.xavier_uniform_(self.centers)
        self.output_dim = dim * clusters

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        desc = netvlad_residuals(x, netvlad_assign(x, self.score_proj.weight), self.centers)
        desc = F.normalize(desc, dim=1)  # intra-normalisation, as the MATLAB original
        return F.normalize(desc.flatten(1), dim=1)


class FeatureMixer(nn.Module):
    """MixVPR's feature-mixer block over the flattened map (B, C, h*w): x + MLP(LayerNorm(x))."""

    def __init__(self, hw: int, mlp_ratio: float = 1.0) -> None:
        super().__init__()
        hidden = int(hw * mlp_ratio)
        self.mix = nn.Sequential(nn.LayerNorm(hw), nn.Linear(hw, hidden), nn.ReLU(), nn.Linear(hidden, hw))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.mix(x)


class MixVPRAggregator(nn.Module):
    """MixVPR: ``depth`` feature mixers over (B, C, h*w), a channel projection C -> ``out_channels``,
    a row projection h*w -> ``rows`` (no bias), flattened and L2-normalised: (B, out_channels*rows)."""

    def __init__(
        self, channels: int, hw: int, out_channels: int, rows: int, depth: int = 4, mlp_ratio: float = 1.0
    ) -> None:
        super().__init__()
        self.mix = nn.Sequential(*[FeatureMixer(hw, mlp_ratio) for _ in range(depth)])
        self.channel_proj = nn.Linear(channels, out_channels)
        self.row_proj = nn.Linear(hw, rows, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.mix(x.flatten(2))
        x = self.channel_proj(x.permute(0, 2, 1)).permute(0, 2, 1)
        return F.normalize(self.row_proj(x).flatten(1), p=2.0, dim=-1)
