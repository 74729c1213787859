"""PointNet++ point operations in pure PyTorch (no CUDA extension).

All tensors are channel-last and batched: ``xyz (B, N, 3)`` float32 metres, ``features (B, N, C)``.
Index tensors are ``int64``. None of these functions is differentiable in the indices; grouping and
interpolation are differentiable in the features.
"""

from __future__ import annotations

import torch

#: rows of query points processed at once by :func:`ball_query` / :func:`knn` (bounds cdist memory)
QUERY_CHUNK = 1024


@torch.no_grad()
def farthest_point_sample(xyz: torch.Tensor, npoint: int, start: torch.Tensor | int | None = 0,
                          valid: torch.Tensor | None = None) -> torch.Tensor:
    """Farthest point sampling.

    xyz : (B, N, 3).  npoint : number of samples S; once every (valid) point is taken, the remaining
    slots repeat already chosen indices.  start : first index per batch element (int or (B,) long);
    ``None`` = the first valid point.  valid : optional (B, N) bool mask; invalid points are never
    chosen (unless ``start`` names one). Returns (B, S) int64.
    Each new sample is the point whose squared distance to the chosen set is largest (ties → smallest
    index), as in the reference CUDA kernel.
    """
    B, N, _ = xyz.shape
    dev = xyz.device
    out = torch.zeros(B, npoint, dtype=torch.long, device=dev)
    dist = torch.full((B, N), float("inf"), dtype=xyz.dtype, device=dev)
    if valid is not None:
        dist = torch.where(valid, dist, torch.full_like(dist, -1.0))
    if start is None:
        cur = (torch.argmax(valid.long(), dim=1) if valid is not None
               else torch.zeros(B, dtype=torch.long, device=dev))
    elif isinstance(start, int):
        cur = torch.full((B,), start, dtype=torch.long, device=dev)
    else:
        cur = start.to(dev).long()
    ar = torch.arange(B, device=dev)
    buf = torch.empty_like(xyz)
    d = torch.empty_like(dist)
    for i in range(npoint):
        out[:, i] = cur
        torch.sub(xyz, xyz[ar, cur].unsqueeze(1), out=buf)
        buf.mul_(buf)
        torch.sum(buf, dim=-1, out=d)
        torch.minimum(dist, d, out=dist)  # invalid points stay negative
        cur = torch.argmax(dist, dim=1)
    return out


def index_points(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Gather rows: points (B, N, C), idx (B, *S) int64 → (B, *S, C)."""
    B = points.shape[0]
    flat = idx.reshape(B, -1)
    out = torch.gather(points, 1, flat.unsqueeze(-1).expand(-1, -1, points.shape[-1]))
    return out.reshape(*idx.shape, points.shape[-1])


@torch.no_grad()
def knn(k: int, xyz: torch.Tensor, new_xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """k nearest neighbours of each query. xyz (B, N, 3), new_xyz (B, S, 3) → (dist² (B, S, k), idx (B, S, k)),
    sorted by increasing distance (ties by index order of ``topk``)."""
    k = min(k, xyz.shape[1])
    ds, ix = [], []
    for s0 in range(0, new_xyz.shape[1], QUERY_CHUNK):
        d = torch.cdist(new_xyz[:, s0:s0 + QUERY_CHUNK], xyz) ** 2
        v, i = torch.topk(d, k, dim=-1, largest=False, sorted=True)
        ds.append(v)
        ix.append(i)
    return torch.cat(ds, 1), torch.cat(ix, 1)


@torch.no_grad()
def ball_query(radius: float, nsample: int, xyz: torch.Tensor, new_xyz: torch.Tensor) -> torch.Tensor:
    """Neighbours within ``radius`` of each query: the (up to) ``nsample`` nearest ones.

    xyz (B, N, 3), new_xyz (B, S, 3) → idx (B, S, nsample) int64. Slots beyond the number of points
    inside the ball repeat the nearest point (the query itself when it belongs to ``xyz``), so every
    row is filled. This is kNN-in-ball semantics: where the ball holds more than ``nsample`` points the
    nearest are kept (the CUDA kernel keeps the first in index order, an arbitrary subset).
    """
    d2, idx = knn(nsample, xyz, new_xyz)
    if idx.shape[-1] < nsample:  # fewer points than nsample: pad with the nearest
        pad = idx[..., :1].expand(*idx.shape[:-1], nsample - idx.shape[-1])
        idx = torch.cat([idx, pad], -1)
        d2 = torch.cat([d2, torch.full_like(pad, float("inf"), dtype=d2.dtype)], -1)
    outside = d2 > radius * radius
    return torch.where(outside, idx[..., :1].expand_as(idx), idx)


@torch.no_grad()
def three_nn(unknown: torch.Tensor, known: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Three nearest ``known`` points of each ``unknown`` point and inverse-distance weights.

    unknown (B, N, 3), known (B, S, 3) → (weights (B, N, 3) summing to 1, idx (B, N, 3)).
    With fewer than 3 known points the available ones are used (weights of repeats are 0).
    """
    d2, idx = knn(3, known, unknown)
    if idx.shape[-1] < 3:
        pad = 3 - idx.shape[-1]
        idx = torch.cat([idx, idx[..., :1].expand(*idx.shape[:-1], pad)], -1)
        d2 = torch.cat([d2, torch.full((*d2.shape[:-1], pad), float("inf"), dtype=d2.dtype, device=d2.device)], -1)
    w = 1.0 / (torch.sqrt(d2.clamp_min(0)) + 1e-8)
    w = w / w.sum(-1, keepdim=True)
    return w, idx


def three_interpolate(features: torch.Tensor, idx: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """features (B, S, C) at known points → (B, N, C) by the weights from :func:`three_nn`."""
    return (index_points(features, idx) * weight.unsqueeze(-1)).sum(-2)
