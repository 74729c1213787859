"""Space-filling-curve serialization of integer voxel coordinates (PTv3 ``serialization``), pure torch.

Codes for ``grid (V, 3)`` int64 coordinates in [0, 2^depth):

* ``z``       Morton / Z-order: bit i of x, y, z goes to bit 3i+2, 3i+1, 3i of the code.
* ``z-trans`` Morton with x and y swapped.
* ``hilbert`` 3-D Hilbert index (Skilling's transpose algorithm, "Programming the Hilbert curve", 2004).
* ``hilbert-trans`` Hilbert with x and y swapped.

:func:`encode` prefixes the batch index above the 3·depth code bits so that samples never interleave.
"""

from __future__ import annotations

import torch

ORDERS = ("z", "z-trans", "hilbert", "hilbert-trans")


def morton_code(grid: torch.Tensor, depth: int) -> torch.Tensor:
    """(V, 3) int64 → (V,) int64 Morton codes (x most significant within each 3-bit group)."""
    g = grid.long()
    code = torch.zeros(g.shape[0], dtype=torch.long, device=g.device)
    for i in range(depth):
        for ax in range(3):
            code |= ((g[:, ax] >> i) & 1) << (3 * i + 2 - ax)
    return code


def hilbert_code(grid: torch.Tensor, depth: int) -> torch.Tensor:
    """(V, 3) int64 → (V,) int64 index along the 3-D Hilbert curve of order ``depth``."""
    X = [grid[:, ax].long().clone() for ax in range(3)]
    M = 1 << (depth - 1)
    # inverse undo of the excess work
    Q = M
    while Q > 1:
        P = Q - 1
        for i in range(3):
            hit = (X[i] & Q) != 0
            t = (X[0] ^ X[i]) & P
            x0_hit = X[0] ^ P
            x0_miss = X[0] ^ t
            xi_miss = X[i] ^ t
            if i == 0:
                X[0] = torch.where(hit, x0_hit, X[0])  # the swap of X[0] with itself is a no-op
            else:
                X[0], X[i] = torch.where(hit, x0_hit, x0_miss), torch.where(hit, X[i], xi_miss)
        Q >>= 1
    # Gray encode
    for i in range(1, 3):
        X[i] = X[i] ^ X[i - 1]
    t = torch.zeros_like(X[0])
    Q = M
    while Q > 1:
        t = torch.where((X[2] & Q) != 0, t ^ (Q - 1), t)
        Q >>= 1
    for i in range(3):
        X[i] = X[i] ^ t
    # interleave the transposed form, X[0] most significant
    code = torch.zeros_like(X[0])
    for b in range(depth - 1, -1, -1):
        for i in range(3):
            code = (code << 1) | ((X[i] >> b) & 1)
    return code


def curve_code(grid: torch.Tensor, depth: int, order: str) -> torch.Tensor:
    if order not in ORDERS:
        raise ValueError(f"unknown serialization order {order!r}; known: {', '.join(ORDERS)}")
    g = grid[:, [1, 0, 2]] if order.endswith("-trans") else grid
    return morton_code(g, depth) if order.startswith("z") else hilbert_code(g, depth)


def encode(grid: torch.Tensor, batch: torch.Tensor, depth: int, order: str) -> torch.Tensor:
    """Batch-prefixed code: ``batch << 3·depth | curve_code``. grid (V, 3), batch (V,) → (V,) int64."""
    if 3 * depth + max(1, int(batch.max().item() if batch.numel() else 0).bit_length()) > 63:
        raise ValueError(f"serialization depth {depth} too large for int64 codes with this batch size")
    return (batch.long() << (3 * depth)) | curve_code(grid, depth, order)


def depth_for(grid: torch.Tensor) -> int:
    """Smallest depth with 2^depth > max coordinate (at least 1)."""
    m = int(grid.max().item()) if grid.numel() else 0
    return max(1, m.bit_length())
