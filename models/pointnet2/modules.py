"""PointNet++ layers (channel-last): shared MLPs, multi-scale set abstraction, feature propagation.

Shapes: ``xyz (B, N, 3)`` float32 m, ``features (B, N, C)`` or ``None``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from .ops import ball_query_multi, farthest_point_sample, index_points, three_interpolate, three_nn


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
                    layers.append(BatchNormLast(channels[i + 1]))
                layers.append(nn.ReLU(inplace=True))
        self.net = nn.Sequential(*layers)
        self.out_channels = channels[-1]

    def fused_layers(self) -> list[tuple[torch.Tensor, torch.Tensor | None, bool]]:
        """Inference form of the layers: (weight, bias, relu) per Linear with its BatchNorm folded in
        (W' = γ/σ · W, b' = β + γ/σ · (b − μ), running statistics)."""
        layers = list(self.net)
        out, i = [], 0
        while i < len(layers):
            w, b = layers[i].weight, layers[i].bias
            i += 1
            if i < len(layers) and isinstance(layers[i], BatchNormLast):
                bn = layers[i]
                scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
                w = w * scale[:, None]
                b = bn.bias - bn.running_mean * scale + (0.0 if b is None else b * scale)
                i += 1
            act = i < len(layers) and isinstance(layers[i], nn.ReLU)
            i += int(act)
            out.append((w, b, act))
        return out

    @staticmethod
    def _run(x: torch.Tensor, layers: list, max_dim: int | None, first_done: bool = True) -> torch.Tensor:
        """Inference: the fused ``layers`` on x (..., C), the first one already applied (its pre-activation
        output is x) unless ``first_done`` is False; with ``max_dim`` the max over that axis of the output.
        Each layer is one matmul with its ReLU fused (``models.fused_ops``), in x's dtype; the last ReLU runs
        after the max (ReLU commutes with max) on the smaller tensor."""
        from graspfactory.models.fused_ops import linear_act

        n = len(layers)
        for j, (w, b, act) in enumerate(layers):
            last = j == n - 1
            relu = act and not (last and max_dim is not None)
            if j == 0 and first_done:
                if relu:
                    x = torch.relu_(x)
                continue
            x = linear_act(x, w.to(x.dtype), None if b is None else b.to(x.dtype), "relu" if relu else "none")
        if max_dim is not None:
            x = x.amax(max_dim)
            if layers[-1][2]:
                x = torch.relu_(x)
        return x

    def forward(self, x: torch.Tensor, max_dim: int | None = None) -> torch.Tensor:
        """x (..., C_in) → (..., C_out); with ``max_dim`` the max over that axis of the output.

        In eval mode without autograd (inference) the layers run in their :meth:`fused_layers` form: one
        matmul + ReLU each, in the autocast dtype when autocast is on (bf16 activations between layers), the
        last ReLU after the max. Same result as the layer-by-layer path up to float rounding."""
        if self.training or torch.is_grad_enabled():
            y = self.net(x)
            return y if max_dim is None else y.max(max_dim).values
        return self._run(x.to(_compute_dtype(x)), self.fused_layers(), max_dim, first_done=False)

    def forward_grouped(self, xyz: torch.Tensor, new_xyz: torch.Tensor, features: torch.Tensor | None,
                        idx: torch.Tensor) -> torch.Tensor:
        """max over the k neighbours of the MLP of [xyz_j − c, f_j]: xyz (B, N, 3), new_xyz (B, S, 3) = c,
        features (B, N, C) or None, idx (B, S, k) → (B, S, C_out).

        Inference (eval, no autograd): the first (linear) layer is applied per point before grouping,
        W'·[x_j − c; f_j] + b' = (W'·[x_j; f_j])_j − (W'_x·c − b'), so each neighbour is a row gather of
        C₁ channels instead of 3 + C and no first-layer matmul over S·k rows; then the centres run in chunks
        of :data:`GROUP_CHUNK_ROWS` neighbour rows (gather, offset, fused matmul + ReLU layers, max over the
        neighbours), so the (S, k, C) intermediates stay cache-sized instead of up to S·k·C values each."""
        if self.training or torch.is_grad_enabled():
            g = index_points(xyz, idx) - new_xyz.unsqueeze(2)
            if features is not None:
                g = torch.cat([g, index_points(features, idx)], -1)
            return self(g, max_dim=2)
        layers = self.fused_layers()
        w, b, _ = layers[0]
        dt = _compute_dtype(xyz if features is None else features)
        per_point = xyz if features is None else torch.cat([xyz, features.to(xyz.dtype)], -1)
        q = nn.functional.linear(per_point.float(), w.float()).to(dt)  # (B, N, C1), fp32 matmul on the coordinates
        off = nn.functional.linear(new_xyz.float(), w[:, :3].float()) - (0.0 if b is None else b.float())
        off = off.to(dt)  # (B, S, C1)
        B, N, C1 = q.shape
        S, k = idx.shape[1:]
        flat = idx if B == 1 else idx + torch.arange(B, device=idx.device).view(B, 1, 1) * N
        flat, q, off = flat.reshape(B * S, k), q.reshape(B * N, C1), off.reshape(B * S, C1)
        layers = [(w.to(dt), None if b is None else b.to(dt), act) for w, b, act in layers]
        step = max(1, GROUP_CHUNK_ROWS // k)
        out = []
        for s0 in range(0, B * S, step):
            g = q.index_select(0, flat[s0:s0 + step].reshape(-1)).view(-1, k, C1)
            g.sub_(off[s0:s0 + step].unsqueeze(1))
            out.append(self._run(g, layers, 1))
        return torch.cat(out, 0).view(B, S, -1)


#: neighbour rows (centres × k) of one chunk of the inference path of :meth:`SharedMLP.forward_grouped`
GROUP_CHUNK_ROWS = 8192


def _compute_dtype(x: torch.Tensor) -> torch.dtype:
    """The autocast dtype of x's device when autocast is on there, else x's own floating dtype."""
    dev = x.device.type
    if torch.is_autocast_enabled(dev):
        return torch.get_autocast_dtype(dev)
    return x.dtype if x.is_floating_point() else torch.float32


class BatchNormLast(nn.BatchNorm1d):
    """BatchNorm over the last axis of a tensor of any rank: x (..., C) float, normalised per channel C with
    statistics over all other axes; same shape and dtype out. The channel-last layout of the point MLPs here
    (``SharedMLP``) and of the heads that reuse it (``models.sgsin``, ``models.contact_graspnet``), where
    ``nn.BatchNorm1d`` wants (N, C) or (N, C, L)."""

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
            new = torch.cat([m(grouped, max_dim=2) for m in self.mlps], -1)
            idx = torch.zeros(B, 1, dtype=torch.long, device=xyz.device)
            return xyz.new_zeros(B, 1, 3), new, idx
        if fps_idx is None:
            fps_idx = farthest_point_sample(xyz, self.npoint)  # from index 0, as the CUDA kernel and the torch path
        new_xyz = index_points(xyz, fps_idx)
        outs = []
        groups = ball_query_multi(self.radii, self.nsamples, xyz, new_xyz)  # one kNN search for every scale
        for idx, mlp in zip(groups, self.mlps, strict=True):  # idx (B, S, k)
            outs.append(mlp.forward_grouped(xyz, new_xyz, features, idx))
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
