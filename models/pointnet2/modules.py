"""PointNet++ layers (channel-last): shared MLPs, multi-scale set abstraction, feature propagation.

Shapes: ``xyz (B, N, 3)`` float32 m, ``features (B, N, C)`` or ``None``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from .ops import ball_query, farthest_point_sample, index_points, three_interpolate, three_nn


class SharedMLP(nn.Module):
    """Point-wise Linear → BatchNorm → ReLU layers on the last axis of a (..., C) tensor."""

    def __init__(self, channels: Sequence[int], bn: bool = True, last_act: bool = True) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        n = len(channels) - 1
        for i in range(n):
            act = last_act or i < n - 1
            layers.append(nn.Linear(channels[i], channels[i + 1], bias=not (bn and act)))
            if act:
                if bn:
                    layers.append(_BNLast(channels[i + 1]))
                layers.append(nn.ReLU(inplace=True))
        self.net = nn.Sequential(*layers)
        self.out_channels = channels[-1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class _BNLast(nn.BatchNorm1d):
    """BatchNorm over the last axis of a tensor of any rank (statistics over all other axes)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        shape = x.shape
        return super().forward(x.reshape(-1, shape[-1])).reshape(shape)


class SetAbstractionMSG(nn.Module):
    """Multi-scale-grouping set abstraction.

    ``npoint`` centroids by FPS; for each scale a ball query (radius, nsample), relative xyz concatenated
    with the grouped features, a shared MLP, and a max over the neighbours; the scales are concatenated.
    npoint = None groups all points around the origin (the last, global layer).
    """

    def __init__(self, npoint: int | None, radii: Sequence[float], nsamples: Sequence[int], in_channels: int,
                 mlps: Sequence[Sequence[int]]) -> None:
        super().__init__()
        if npoint is not None and not (len(radii) == len(nsamples) == len(mlps)):
            raise ValueError("SetAbstractionMSG: radii, nsamples and mlps need the same length")
        self.npoint, self.radii, self.nsamples = npoint, list(radii), list(nsamples)
        self.mlps = nn.ModuleList(SharedMLP([in_channels + 3, *m]) for m in mlps)
        self.out_channels = sum(m[-1] for m in mlps)

    def forward(self, xyz: torch.Tensor, features: torch.Tensor | None,
                fps_idx: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """→ (new_xyz (B, S, 3), new_features (B, S, C_out), fps_idx (B, S) indices into ``xyz``)."""
        B, N, _ = xyz.shape
        if self.npoint is None:
            grouped = xyz.unsqueeze(1)  # (B, 1, N, 3), relative to the origin
            if features is not None:
                grouped = torch.cat([grouped, features.unsqueeze(1)], -1)
            new = torch.cat([m(grouped).max(2).values for m in self.mlps], -1)
            idx = torch.zeros(B, 1, dtype=torch.long, device=xyz.device)
            return xyz.new_zeros(B, 1, 3), new, idx
        if fps_idx is None:
            fps_idx = farthest_point_sample(xyz, self.npoint)
        new_xyz = index_points(xyz, fps_idx)
        outs = []
        for r, k, mlp in zip(self.radii, self.nsamples, self.mlps, strict=True):
            idx = ball_query(r, k, xyz, new_xyz)  # (B, S, k)
            g = index_points(xyz, idx) - new_xyz.unsqueeze(2)
            if features is not None:
                g = torch.cat([g, index_points(features, idx)], -1)
            outs.append(mlp(g).max(2).values)
        return new_xyz, torch.cat(outs, -1), fps_idx


class FeaturePropagation(nn.Module):
    """Inverse-distance 3-NN interpolation from coarse to fine points, skip concatenation, shared MLP."""

    def __init__(self, in_channels: int, skip_channels: int, mlp: Sequence[int]) -> None:
        super().__init__()
        self.mlp = SharedMLP([in_channels + skip_channels, *mlp])
        self.out_channels = mlp[-1]

    def forward(self, xyz_fine: torch.Tensor, xyz_coarse: torch.Tensor, feat_fine: torch.Tensor | None,
                feat_coarse: torch.Tensor) -> torch.Tensor:
        if xyz_coarse.shape[1] == 1:
            up = feat_coarse.expand(-1, xyz_fine.shape[1], -1)
        else:
            w, idx = three_nn(xyz_fine, xyz_coarse)
            up = three_interpolate(feat_coarse, idx, w)
        if feat_fine is not None:
            up = torch.cat([up, feat_fine], -1)
        return self.mlp(up)
