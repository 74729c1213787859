"""Step 1 of GraspNet's rule: the hand-points test (``eval_utils.collision_detection``) on the scene points graspnetAPI
builds (model points voxel-downsampled, the table lattice, the crop around the object).
"""

from __future__ import annotations

import numpy as np

from graspfactory.labelers.graspnet_rule.grasps import GN_HAND, GNGrasps


def voxel_down_sample(points: np.ndarray, voxel: float = GN_HAND["MODEL_VOXEL"]) -> np.ndarray:
    """(n, 3) float64: Open3D's ``voxel_down_sample`` (the mean of the points of each voxel, voxels anchored half a
    voxel below the cloud's minimum), what graspnetAPI's ``voxel_sample_points`` calls. points (N, 3) m."""
    import open3d as o3d

    P = np.asarray(points, np.float64).reshape(-1, 3)
    if len(P) == 0:
        return P.copy()
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(P)
    return np.asarray(pc.voxel_down_sample(float(voxel)).points)


def table_points(T_world_table: np.ndarray, grid: float = GN_HAND["TABLE_GRID"]) -> np.ndarray:
    """(P, 3) float64 m: graspnetAPI's table (``create_table_points(1.0, 1.0, 0.05, dx=-0.5, dy=-0.5, dz=-0.05,
    grid_size=0.008)``: a 1 m × 1 m × 5 cm lattice below the table frame's z = 0) moved by ``T_world_table``."""
    lx, ly, lz = 1.0, 1.0, 0.05
    xs = np.linspace(0, lx, int(lx / grid)) - 0.5
    ys = np.linspace(0, ly, int(ly / grid)) - 0.5
    zs = np.linspace(0, lz, int(lz / grid)) - 0.05
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="xy")
    P = np.stack([X, Y, Z], axis=-1).reshape(-1, 3)
    T = np.asarray(T_world_table, float)
    return P @ T[:3, :3].T + T[:3, 3]


def workspace_crop(scene_points: np.ndarray, model_points: np.ndarray, outlier: float = GN_HAND["OUTLIER"]
                   ) -> np.ndarray:
    """Scene points strictly inside the model points' axis-aligned box grown by ``outlier`` (graspnetAPI crops the
    scene per object before the hand test). Both (·, 3) m in one frame."""
    S = np.asarray(scene_points, float)
    M = np.asarray(model_points, float)
    lo, hi = M.min(axis=0) - outlier, M.max(axis=0) + outlier
    return S[np.all((S > lo) & (S < hi), axis=1)]


def hand_point_test(points: np.ndarray, g: GNGrasps, chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """GraspNet's hand against points: (collision (N,) bool — a point strictly inside a finger or the bottom plate;
    inner (N,) int64 — points between the fingers). points (P, 3) m, same frame as ``g``. A grasp is *empty* when
    ``inner < GN_HAND["EMPTY_POINTS"]``."""
    h = GN_HAND
    P = np.asarray(points, float).reshape(-1, 3)
    N = len(g)
    col = np.zeros(N, bool)
    inner = np.zeros(N, np.int64)
    if N == 0 or len(P) == 0:
        return col, inner
    for a in range(0, N, chunk):
        sl = slice(a, min(N, a + chunk))
        q = np.einsum("npj,nji->npi", P[None] - g.t[sl, None, :], g.R[sl])  # (n, P, 3) grasp frame
        x, y, z = q[..., 0], q[..., 1], q[..., 2]
        hw = (g.width[sl] / 2)[:, None]
        d = g.depth[sl][:, None]
        m1 = (z > -h["HEIGHT"] / 2) & (z < h["HEIGHT"] / 2)
        m2 = (x > -h["DEPTH_BASE"]) & (x < d)
        m3 = y > -(hw + h["FINGER_WIDTH"])
        m4 = y < -hw
        m5 = y < hw + h["FINGER_WIDTH"]
        m6 = y > hw
        m7 = (x > -(h["DEPTH_BASE"] + h["FINGER_WIDTH"])) & (x < -h["DEPTH_BASE"])
        left = m1 & m2 & m3 & m4
        right = m1 & m2 & m5 & m6
        bottom = m1 & m3 & m5 & m7
        col[sl] = np.any(left | right | bottom, axis=1)
        inner[sl] = np.sum(m1 & m2 & ~m4 & ~m6, axis=1)
    return col, inner
