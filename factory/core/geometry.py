"""Point-cloud geometry: back-projection of depth, normals, cropping, voxel downsampling. Pure numpy
(Open3D only for the KD-tree normal estimation, imported lazily).

Conventions: world frame +z up, metres; camera frame OpenCV (+z forward, +y down); depth images are
z-depth in metres with 0 = no return; pixel (row v, column u) has its centre at (u, v).
"""

from __future__ import annotations

import numpy as np

from graspfactory.factory.core.arrays import F64

__all__ = [
    "depth_to_points",
    "depth_to_point_map",
    "normals_from_point_map",
    "estimate_normals",
    "orient_normals",
    "crop_mask",
    "voxel_downsample_indices",
    "subsample_indices",
]


def depth_to_point_map(depth: np.ndarray, K: np.ndarray) -> F64:
    """(H, W) z-depth, m → (H, W, 3) float64 camera-frame points (zeros where depth is 0)."""
    depth = np.asarray(depth, dtype=np.float64)
    h, w = depth.shape
    u = (np.arange(w, dtype=np.float64) - K[0, 2]) / K[0, 0]
    v = (np.arange(h, dtype=np.float64) - K[1, 2]) / K[1, 1]
    out = np.empty((h, w, 3), dtype=np.float64)
    out[..., 0] = depth * u[None, :]
    out[..., 1] = depth * v[:, None]
    out[..., 2] = depth
    return out


def depth_to_points(
    depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray | None = None, stride: int = 1
) -> tuple[F64, np.ndarray]:
    """Back-project the valid pixels of a depth image.

    depth : (H, W) float, m, z-depth; 0 (or non-finite) = no return. K : (3, 3).
    T_world_cam : (4, 4) or None (then points stay in the camera frame). stride : take every
    ``stride``-th row and column.
    Returns ``points`` (N, 3) float64 (world if ``T_world_cam`` is given, else camera frame) and
    ``pixels`` (N, 2) int64 (row, column) of each point, in row-major order.
    """
    depth = np.asarray(depth)
    rows, cols = np.nonzero(np.isfinite(depth[::stride, ::stride]) & (depth[::stride, ::stride] > 0))
    rows = rows * stride
    cols = cols * stride
    z = depth[rows, cols].astype(np.float64)
    x = (cols - K[0, 2]) / K[0, 0] * z
    y = (rows - K[1, 2]) / K[1, 1] * z
    pts = np.stack([x, y, z], axis=1)
    if T_world_cam is not None:
        pts = pts @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    return pts, np.stack([rows, cols], axis=1).astype(np.int64)


def normals_from_point_map(points: np.ndarray, max_jump: float = 0.01) -> F64:
    """Normals of an organised (H, W, 3) camera-frame point map by central differences.

    The normal at a pixel is the cross product of the horizontal and vertical differences, oriented
    towards the camera (n · p < 0). Where a neighbour is missing (z = 0) or farther than ``max_jump``
    (m) in depth, the one-sided difference is used; where neither side is usable the normal is NaN.
    Returns (H, W, 3) float64 unit normals, camera frame.
    """
    p = np.asarray(points, dtype=np.float64)
    z = p[..., 2]
    valid = z > 0

    def diff(axis: int) -> np.ndarray:
        fwd = np.roll(p, -1, axis=axis) - p
        bwd = p - np.roll(p, 1, axis=axis)
        zf = np.roll(z, -1, axis=axis)
        zb = np.roll(z, 1, axis=axis)
        ok_f = (zf > 0) & (np.abs(zf - z) < max_jump)
        ok_b = (zb > 0) & (np.abs(zb - z) < max_jump)
        # no wrap-around at the image borders
        idx = [slice(None)] * 2
        idx[axis] = -1
        ok_f[tuple(idx)] = False
        idx[axis] = 0
        ok_b[tuple(idx)] = False
        d = np.where((ok_f & ok_b)[..., None], 0.5 * (fwd + bwd), np.where(ok_f[..., None], fwd, bwd))
        d[~(ok_f | ok_b)] = np.nan
        return d

    n = np.cross(diff(1), diff(0))
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / norm
    flip = np.sum(n * p, axis=-1) > 0
    n[flip] *= -1.0
    n[~valid] = np.nan
    return n


def orient_normals(points: np.ndarray, normals: np.ndarray, viewpoints: np.ndarray) -> F64:
    """Flip normals (N, 3) so that they point towards ``viewpoints`` ((3,) or (N, 3), world). Returns a copy."""
    n = np.array(normals, dtype=np.float64, copy=True)
    vp = np.asarray(viewpoints, dtype=np.float64)
    flip = np.sum(n * (vp - np.asarray(points, dtype=np.float64)), axis=1) < 0
    n[flip] *= -1.0
    return n


def estimate_normals(
    points: np.ndarray, radius: float, max_nn: int = 30, viewpoints: np.ndarray | None = None
) -> F64:
    """Unit normals (N, 3) float64 of an unorganised cloud by PCA over a radius / k-NN neighbourhood
    (Open3D hybrid KD-tree search). Oriented towards ``viewpoints`` ((3,) or (N, 3)) when given.
    Points with too few neighbours get the viewpoint direction (or +z) as normal.
    """
    try:
        import open3d as o3d
    except ImportError as e:  # pragma: no cover - depends on the install
        raise ImportError("normal estimation needs open3d: pip install open3d (and apt-get install libusb-1.0-0)") from e
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros((0, 3))
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=float(radius), max_nn=int(max_nn)))
    n = np.asarray(pc.normals, dtype=np.float64)
    bad = ~np.isfinite(n).all(axis=1) | (np.linalg.norm(n, axis=1) < 0.5)
    if viewpoints is not None:
        n = orient_normals(pts, n, viewpoints)
        if bad.any():
            d = np.broadcast_to(np.asarray(viewpoints, dtype=np.float64), pts.shape)[bad] - pts[bad]
            n[bad] = d / np.linalg.norm(d, axis=1, keepdims=True)
    elif bad.any():
        n[bad] = (0.0, 0.0, 1.0)
    return n


def crop_mask(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N,) bool: points (N, 3) inside the closed box [lo, hi]."""
    p = np.asarray(points)
    return np.all((p >= np.asarray(lo)) & (p <= np.asarray(hi)), axis=1)


def voxel_downsample_indices(points: np.ndarray, voxel: float, origin: np.ndarray | None = None) -> np.ndarray:
    """Indices (M,) int64, sorted, of one point per occupied voxel of size ``voxel`` (m): the point
    closest to its voxel's centre. Deterministic and independent of the input order's ties beyond
    the first index. ``voxel <= 0`` keeps every point.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if voxel <= 0 or len(p) == 0:
        return np.arange(len(p), dtype=np.int64)
    o = p.min(axis=0) if origin is None else np.asarray(origin, dtype=np.float64)
    q = (p - o) / voxel
    ijk = np.floor(q).astype(np.int64)
    ijk -= ijk.min(axis=0)
    dims = ijk.max(axis=0) + 1
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    dist = np.sum((q - np.floor(q) - 0.5) ** 2, axis=1)
    order = np.lexsort((np.arange(len(p)), dist, key))
    first = np.ones(len(order), dtype=bool)
    first[1:] = key[order[1:]] != key[order[:-1]]
    return np.sort(order[first])


def subsample_indices(n: int, max_points: int | None, rng: np.random.Generator) -> np.ndarray:
    """Sorted indices (≤ max_points,) int64 of a uniform random subset of ``range(n)`` (all when n ≤ max_points)."""
    if max_points is None or max_points <= 0 or n <= max_points:
        return np.arange(n, dtype=np.int64)
    return np.sort(rng.choice(n, size=int(max_points), replace=False)).astype(np.int64)
