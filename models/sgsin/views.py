"""GraspNet-style grasp parameterisation used by SGSIN: approach views × in-plane angles × depths.

* views: ``num_views`` approach directions on a Fibonacci lattice over the sphere (GraspNet
  ``generate_grasp_views``); here a view *is* the approach direction (+z of the project grasp frame).
* angle k ∈ [0, A): closing direction turned by θ = k·π/A about the approach from a reference axis
  (a parallel-jaw grasp is symmetric under θ → θ + π).
* depth l ∈ [0, D): GraspNet's fingertip depth d = (l + 1)·depth_step past the seed point along the
  approach; in the project frame the grasp centre is ``seed + (d − tip_offset)·a``, the pads' centre
  lying ``tip_offset`` behind the fingertips.
"""

from __future__ import annotations

import math

import numpy as np
import torch


def fibonacci_views(n: int = 300) -> np.ndarray:
    """(n, 3) float64 unit vectors, nearly uniform on the sphere."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _reference_x(a: torch.Tensor) -> torch.Tensor:
    """Deterministic unit axis ⟂ a: world x projected off a (world y where a ∥ x)."""
    ex = torch.tensor([1.0, 0.0, 0.0], dtype=a.dtype, device=a.device).expand_as(a)
    ey = torch.tensor([0.0, 1.0, 0.0], dtype=a.dtype, device=a.device).expand_as(a)
    ref = torch.where((a[..., :1].abs() > 0.9), ey, ex)
    x = ref - (ref * a).sum(-1, keepdim=True) * a
    return x / x.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def view_frames(a: torch.Tensor, angle: torch.Tensor | float = 0.0) -> torch.Tensor:
    """Rotations (..., 3, 3) with columns (x = closing, y = z × x, z = a) for unit approaches a (..., 3)
    and in-plane angles (...) rad."""
    x0 = _reference_x(a)
    y0 = torch.cross(a, x0, dim=-1)
    ang = torch.as_tensor(angle, dtype=a.dtype, device=a.device)
    c, s = torch.cos(ang).unsqueeze(-1), torch.sin(ang).unsqueeze(-1)
    x = c * x0 + s * y0
    y = torch.cross(a, x, dim=-1)
    return torch.stack([x, y, a], dim=-1)


def inplane_angle(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Angle (rad, in [0, π)) of closing directions x (..., 3) about approaches a (..., 3) in the
    :func:`view_frames` convention (mod π: the grasp symmetry)."""
    at = torch.as_tensor(np.asarray(a, np.float64))
    x0 = _reference_x(at).numpy()
    y0 = np.cross(a, x0)
    th = np.arctan2(np.sum(x * y0, -1), np.sum(x * x0, -1))
    return np.mod(th, math.pi)
