"""Depth noise models, seeded (no global RNG): ``none`` and ``structured_light``.

``structured_light`` imitates an active-stereo / structured-light sensor:

1. edges: pixels at a depth discontinuity (a 4-neighbour differs by more than ``edge_threshold`` m,
   or is missing) take the depth of a pixel shifted by N(0, ``edge_jitter_px``) pixels (so the
   boundary wobbles between foreground and background), and are dropped with probability
   ``edge_dropout``;
2. Gaussian noise with std ``depth_std`` · z² (``depth_std`` is the std at 1 m, m);
3. random dropout of a ``dropout`` fraction of the pixels.

All operations are vectorised; the same generator state gives the same image.
"""

from __future__ import annotations

import numpy as np

__all__ = ["edge_mask", "structured_light_noise", "apply_noise"]


def edge_mask(depth: np.ndarray, threshold: float) -> np.ndarray:
    """(H, W) bool: valid pixels with a 4-neighbour that is missing or differs by more than ``threshold`` m."""
    d = np.asarray(depth, dtype=np.float32)
    valid = d > 0
    pad = np.pad(d, 1, mode="edge")
    e = np.zeros(d.shape, dtype=bool)
    for dy, dx in ((0, 1), (2, 1), (1, 0), (1, 2)):
        nb = pad[dy : dy + d.shape[0], dx : dx + d.shape[1]]
        e |= (nb <= 0) | (np.abs(nb - d) > threshold)
    return e & valid


def structured_light_noise(
    depth: np.ndarray,
    rng: np.random.Generator,
    *,
    depth_std: float = 0.001,
    dropout: float = 0.005,
    edge_threshold: float = 0.01,
    edge_dropout: float = 0.3,
    edge_jitter_px: float = 0.5,
) -> np.ndarray:
    """Noisy copy of a (H, W) float32 z-depth image (m, 0 = no return)."""
    d = np.asarray(depth, dtype=np.float32)
    h, w = d.shape
    out = d.copy()
    edges = edge_mask(d, edge_threshold)
    rows, cols = np.nonzero(edges)
    if len(rows):
        if edge_jitter_px > 0:
            dr = np.rint(rng.normal(0.0, edge_jitter_px, len(rows))).astype(np.int64)
            dc = np.rint(rng.normal(0.0, edge_jitter_px, len(rows))).astype(np.int64)
            out[rows, cols] = d[np.clip(rows + dr, 0, h - 1), np.clip(cols + dc, 0, w - 1)]
        if edge_dropout > 0:
            drop = rng.random(len(rows)) < edge_dropout
            out[rows[drop], cols[drop]] = 0.0
    valid = out > 0
    if depth_std > 0:
        out = np.where(valid, out + (depth_std * out * out) * rng.standard_normal((h, w)).astype(np.float32), 0.0)
        out[out < 0] = 0.0
    if dropout > 0:
        out[rng.random((h, w)) < dropout] = 0.0
    return out.astype(np.float32)


def apply_noise(depth: np.ndarray, noise, rng: np.random.Generator) -> np.ndarray:
    """Apply a ``factory.spec.NoiseSpec`` (type ``none`` or ``structured_light``) to (V, H, W) or (H, W) depth."""
    t = getattr(noise, "type", "none")
    if t == "none":
        return np.asarray(depth, dtype=np.float32)
    if t != "structured_light":
        raise ValueError(f"unknown camera.noise.type {t!r}; known: none, structured_light")
    kw = dict(depth_std=noise.depth_std, dropout=noise.dropout, edge_threshold=noise.edge_threshold,
              edge_dropout=noise.edge_dropout, edge_jitter_px=noise.edge_jitter_px)
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim == 2:
        return structured_light_noise(d, rng, **kw)
    return np.stack([structured_light_noise(x, rng, **kw) for x in d])
