"""Voxel hashing, a pure-torch submanifold sparse 3-D convolution, and grid pooling.

Active voxels are given by integer coordinates ``grid (V, 3)`` int64 and a sample index ``batch (V,)``.
A submanifold convolution computes outputs at the active voxels only, from active neighbours only —
what ``spconv.SubMConv3d`` does. Neighbours are found by sorting linear keys once per level and looking
up every kernel offset with ``torch.searchsorted``; the convolution is then one gather and one GEMM.
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import nn


def linear_keys(grid: torch.Tensor, batch: torch.Tensor, pad: int) -> tuple[torch.Tensor, int]:
    """Unique int64 key per (batch, x, y, z) on a grid padded by ``pad``; returns (keys (V,), side D)."""
    D = int(grid.max().item()) + 2 * pad + 1 if grid.numel() else 1
    g = grid.long() + pad
    return ((batch.long() * D + g[:, 0]) * D + g[:, 1]) * D + g[:, 2], D


def kernel_offsets(kernel_size: int, device: torch.device | None = None) -> torch.Tensor:
    """(k³, 3) int64 offsets (dx, dy, dz), dz fastest — the (kx, ky, kz) layout of a dense Conv3d weight."""
    r = kernel_size // 2
    return torch.tensor(list(itertools.product(range(-r, r + 1), repeat=3)), dtype=torch.long, device=device)


@torch.no_grad()
def neighbour_map(grid: torch.Tensor, batch: torch.Tensor, kernel_size: int = 3) -> torch.Tensor:
    """(V, k³) int64: row of the active voxel at each kernel offset, −1 where inactive."""
    r = kernel_size // 2
    keys, D = linear_keys(grid, batch, r)
    order = torch.argsort(keys)
    sk = keys[order]
    off = kernel_offsets(kernel_size, grid.device)
    okey = (off[:, 0] * D + off[:, 1]) * D + off[:, 2]  # key delta of each offset (same sample)
    q = keys.unsqueeze(1) + okey.unsqueeze(0)  # (V, k³)
    pos = torch.searchsorted(sk, q.reshape(-1)).clamp_max(max(len(sk) - 1, 0)).reshape(q.shape)
    hit = sk[pos] == q if len(sk) else torch.zeros_like(q, dtype=torch.bool)
    return torch.where(hit, order[pos], torch.full_like(pos, -1))


class SubMConv3d(nn.Module):
    """Submanifold sparse 3-D convolution. weight (k³, C_in, C_out) in :func:`kernel_offsets` order."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3, bias: bool = True) -> None:
        super().__init__()
        if kernel_size % 2 != 1:
            raise ValueError("SubMConv3d: kernel_size must be odd")
        self.kernel_size = kernel_size
        k3 = kernel_size ** 3
        self.weight = nn.Parameter(torch.empty(k3, in_channels, out_channels))
        bound = 1.0 / math.sqrt(in_channels * k3)
        nn.init.uniform_(self.weight, -bound, bound)
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None

    def forward(self, feats: torch.Tensor, nbr: torch.Tensor) -> torch.Tensor:
        """feats (V, C_in), nbr (V, k³) from :func:`neighbour_map` → (V, C_out)."""
        V, C = feats.shape
        padded = torch.cat([feats, feats.new_zeros(1, C)], 0)
        flat = torch.where(nbr < 0, torch.full_like(nbr, V), nbr).reshape(-1)
        g = padded.index_select(0, flat).reshape(V, -1)  # (V, k³·C_in); index_select beats advanced indexing
        out = g @ self.weight.reshape(-1, self.weight.shape[-1])
        return out + self.bias if self.bias is not None else out


@torch.no_grad()
def voxelize(grid: torch.Tensor, batch: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Merge equal (batch, grid) rows. → (unique grid (U, 3), unique batch (U,), inverse (V,) into U)."""
    keys, D = linear_keys(grid, batch, 0)
    uk, inv = torch.unique(keys, return_inverse=True)
    z = uk % D
    y = (uk // D) % D
    x = (uk // (D * D)) % D
    b = uk // (D * D * D)
    return torch.stack([x, y, z], 1), b, inv


def scatter_reduce_rows(src: torch.Tensor, index: torch.Tensor, n: int, reduce: str) -> torch.Tensor:
    """Reduce rows of src (V, C) into n rows by index (V,): ``mean`` or ``amax``."""
    out = src.new_zeros(n, src.shape[1])
    return out.scatter_reduce(0, index.unsqueeze(1).expand_as(src), src, reduce=reduce, include_self=False)
