"""Step 2 of GraspNet's rule on a mesh: the fingertip contacts (rays on the true mesh), the contact angle and the
score graspnetAPI gives it (``PointGraspMetrics3D.force_closure`` with ``use_abs_value``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspfactory.labelers.graspnet_rule.grasps import GN_FC_LIST, GNGrasps
from graspfactory.labelers.scene import embree_module


class MeshCaster:
    """First-hit ray casts on one triangle mesh (Embree through ``embreex``), any face orientation.
    vertices (V, 3) m, faces (F, 3) int, in the frame the rays are given in."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        rtcore_scene, TriangleMesh = embree_module()
        v = np.asarray(vertices, float)
        f = np.asarray(faces, np.int64)
        tri = v[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        self.face_normals = n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(scene=self._scene, vertices=v.astype(np.float32), indices=f.astype(np.int32))

    def cast(self, origins: np.ndarray, directions: np.ndarray, max_dist: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """(t (N,) float64 with inf on a miss, unit face normal (N, 3), 0 on a miss) of rays o + t·d, 0 <= t <= max."""
        o = np.ascontiguousarray(np.asarray(origins, np.float32).reshape(-1, 3))
        d = np.ascontiguousarray(np.asarray(directions, np.float32).reshape(-1, 3))
        n = len(o)
        if n == 0:
            return np.zeros(0), np.zeros((0, 3))
        dist = np.ascontiguousarray(np.broadcast_to(np.asarray(max_dist, np.float32), (n,)).copy())
        r = self._scene.run(o, d, dists=dist, output=1)
        prim = np.asarray(r["primID"], np.int64)
        hit = prim >= 0
        t = np.where(hit, np.asarray(r["tfar"], np.float64), np.inf)
        nrm = np.zeros((n, 3))
        nrm[hit] = self.face_normals[prim[hit]]
        return t, nrm


@dataclass(frozen=True)
class TipContacts:
    """dex-net's two jaw contacts on the fingertip line, N grasps: found (N,) bool (both jaws met the surface);
    points (N, 2, 3) m (NaN where not found); normals (N, 2, 3) unit, turned against each jaw's motion."""

    found: np.ndarray
    points: np.ndarray
    normals: np.ndarray


def fingertip_contacts(caster: MeshCaster, g: GNGrasps) -> TipContacts:
    """Close both jaws along the fingertip line (module docstring, step 2) on ``caster``'s mesh (same frame as g)."""
    N = len(g)
    c = g.tip_centre
    y = g.R[:, :, 1]
    hw = g.width / 2
    origins = np.concatenate([c - hw[:, None] * y, c + hw[:, None] * y])
    dirs = np.concatenate([y, -y])
    t, n = caster.cast(origins, dirs, np.concatenate([hw, hw]))
    t = t.reshape(2, N).T
    n = n.reshape(2, N, 3).transpose(1, 0, 2)
    d = dirs.reshape(2, N, 3).transpose(1, 0, 2)
    found = np.isfinite(t).all(axis=1)
    pts = origins.reshape(2, N, 3).transpose(1, 0, 2) + np.where(np.isfinite(t), t, np.nan)[:, :, None] * d
    flip = np.sum(n * d, axis=2) > 0
    n = np.where(flip[:, :, None], -n, n)
    pts[~found] = np.nan
    n[~found] = np.nan
    return TipContacts(found, pts, n)


def contact_angle(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(N,) float64 rad: dex-net's force-closure angle with ``use_abs_value`` — the larger, over both contacts, of
    the angle between the contact line and the contact's normal axis (unsigned); inf where a contact is missing
    or the two coincide. points, normals (N, 2, 3)."""
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    diff = p[:, 1] - p[:, 0]
    L = np.linalg.norm(diff, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = []
        for k in (0, 1):
            nk = n[:, k] / np.linalg.norm(n[:, k], axis=1, keepdims=True)
            proj = np.abs(np.sum(nk * diff, axis=1))
            a.append(np.arccos(np.clip(proj / L, -1.0, 1.0)))
        alpha = np.maximum(a[0], a[1])
    bad = ~np.isfinite(alpha) | ~(L > 0)
    return np.where(bad, np.inf, alpha)


def quality_from_angle(alpha: np.ndarray, fc_list: tuple[float, ...] = GN_FC_LIST) -> np.ndarray:
    """(N,) float64 graspnetAPI score (``get_grasp_score``): trying μ from the largest down, the last μ in force
    closure (``α <= atan μ``) before the first failure; −1 when the largest fails."""
    a = np.asarray(alpha, float)
    out = np.full(len(a), -1.0)
    alive = np.ones(len(a), bool)
    for m in sorted((round(float(v), 2) for v in fc_list), reverse=True):
        ok = alive & (a <= np.arctan(m))
        out[ok] = m
        alive = ok
    return out


def min_friction_gn(alpha: np.ndarray) -> np.ndarray:
    """(N,) float64 μ* = tan α, the least friction closing the grasp by GraspNet's rule (inf where α is)."""
    a = np.asarray(alpha, float)
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(a) & (a < np.pi / 2), np.tan(np.minimum(a, np.pi / 2)), np.inf)
