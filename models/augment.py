"""Augmentation and resampling helpers of the model families' ``make_sample``: 90° turns and vertical shifts of
voxel grids (VGN), turns about +z (:func:`rotz`), similarity warps of images (crops, rotations, scaling;
GR-ConvNet, Trans-CNN) and point sampling to N points (Contact-GraspNet, SGSIN)."""

from __future__ import annotations

import numpy as np


def rot90_grid(grid: np.ndarray, k: int) -> np.ndarray:
    """Turn a grid indexed [x, y, z, ...] by k·90° about +z (x → y for k = 1) about its centre."""
    return np.ascontiguousarray(np.rot90(grid, k % 4, axes=(0, 1)))


def rot90_points(points: np.ndarray, k: int, center: np.ndarray) -> np.ndarray:
    """Points (..., 3) turned by k·90° about +z through ``center`` (same turn as :func:`rot90_grid`)."""
    return (points - center) @ rotz(k * np.pi / 2).T + center


def rotz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def shift_grid_z(grid: np.ndarray, dz: int, fill: float) -> np.ndarray:
    """Grid [x, y, z] moved by ``dz`` voxels along +z; vacated voxels hold ``fill``."""
    out = np.full_like(grid, fill)
    if dz == 0:
        return grid.copy()
    if dz > 0:
        out[:, :, dz:] = grid[:, :, :-dz]
    else:
        out[:, :, :dz] = grid[:, :, -dz:]
    return out


def similarity_affine(center_src: np.ndarray, angle: float, scale: float, out_size: int) -> np.ndarray:
    """2×3 affine A mapping source pixels (u, v) to output pixels: ``out = A @ [u, v, 1]``.

    ``center_src`` (u, v) goes to the output centre; the image is scaled by ``scale`` (output px per
    source px) and turned by ``angle`` (rad, counter-clockwise as seen on screen, image y down).
    """
    c, s = np.cos(angle), np.sin(angle)
    # screen counter-clockwise with v pointing down: (du, dv) -> (c du + s dv, -s du + c dv)
    R = scale * np.array([[c, s], [-s, c]])
    oc = np.array([(out_size - 1) / 2.0, (out_size - 1) / 2.0])
    t = oc - R @ np.asarray(center_src, dtype=np.float64)
    return np.concatenate([R, t[:, None]], axis=1)


def warp_image(img: np.ndarray, A: np.ndarray, out_size: int, order: int = 1, cval: float = 0.0) -> np.ndarray:
    """Resample ``img`` (H, W) or (H, W, C) into (out_size, out_size[, C]) through affine ``A`` (src → out)."""
    from scipy.ndimage import map_coordinates

    Ainv = np.linalg.inv(np.vstack([A, [0.0, 0.0, 1.0]]))
    vv, uu = np.mgrid[0:out_size, 0:out_size].astype(np.float64)
    src = Ainv @ np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)])
    coords = np.stack([src[1], src[0]])  # (row, col)
    if img.ndim == 2:
        return map_coordinates(img, coords, order=order, cval=cval, mode="constant").reshape(out_size, out_size)
    chans = [map_coordinates(img[..., c], coords, order=order, cval=cval, mode="constant") for c in range(img.shape[-1])]
    return np.stack(chans, axis=-1).reshape(out_size, out_size, img.shape[-1])


def sample_point_indices(n_available: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` points drawn without replacement (all points plus random repeats when fewer are available)."""
    if n_available <= 0:
        raise ValueError("the scene's point cloud is empty; the model needs at least one point")
    if n_available >= n:
        return np.sort(rng.choice(n_available, size=n, replace=False))
    extra = rng.choice(n_available, size=n - n_available, replace=True)
    return np.concatenate([np.arange(n_available), extra])
