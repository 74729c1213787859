"""The antipodal baseline's first implementation — one seed, one approach at a time in Python — kept as the reference
path of ``bench_throughput.py --antipodal`` (speed ratio) and of the test that the vectorised
``models.baselines.antipodal`` returns the same grasps. Not a model of its own: it is not registered."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from graspfactory.models.base import Observation, Predictions
from graspfactory.models.baselines.antipodal import AntipodalBaseline, AntipodalConfig, perpendicular_basis
from graspfactory.models.baselines.geometry import (
    antipodal_quality,
    collides_with_cloud,
    gripper_boxes,
    hand_min_z,
)


class ReferenceAntipodal(AntipodalBaseline):
    """The per-seed loop of the first implementation (kept as the reference path)."""

    def predict(self, obs: Observation) -> Predictions:
        c = self.config
        rng = np.random.default_rng(c.seed)
        P, Nrm, tree, seeds = self.seeded_cloud(obs, rng)
        out_p, out_R, out_w, out_s = [], [], [], []
        for i in seeds:
            x = -Nrm[i]
            ball = np.asarray(tree.query_ball_point(P[i], c.max_opening), dtype=np.int64)
            d = P[ball] - P[i]
            t = d @ x
            perp = np.linalg.norm(d - t[:, None] * x, axis=1)
            ok = (t > c.min_width) & (t < c.max_opening) & (perp < c.pair_radius) & (Nrm[ball] @ x > 0)
            if not ok.any():
                if c.infer_unobserved:
                    self._inferred(P, Nrm, tree, i, out_p, out_R, out_w, out_s)
                continue
            j = ball[np.flatnonzero(ok)[np.argmin(t[ok])]]
            _, q = antipodal_quality(P[i], Nrm[i], P[j], Nrm[j], c.mu)
            if q <= 0:
                continue
            centre = 0.5 * (P[i] + P[j])
            closing = (P[j] - P[i]) / np.linalg.norm(P[j] - P[i])
            width = float(np.linalg.norm(P[j] - P[i]))
            u, v = perpendicular_basis(closing)
            ang = np.linspace(0, 2 * np.pi, c.num_approaches, endpoint=False)
            apps = np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v
            apps = apps[np.argsort(apps[:, 2])]  # most downward (from above) first
            near = P[tree.query_ball_point(centre, 0.2)]
            for a in apps:
                if a[2] > 0.2:  # never from below the table
                    break
                R = np.stack([closing, np.cross(a, closing), a], axis=1)
                local = (near - centre) @ R
                if hand_min_z(R, centre, width + 2 * c.clearance) < c.table_z:
                    continue
                if not collides_with_cloud(local, width + 2 * c.clearance):
                    out_p.append(centre)
                    out_R.append(R)
                    out_w.append(width)
                    out_s.append(0.5 + 0.5 * q * (0.5 + 0.5 * float(-a[2])))
                    break
        if not out_p:
            return Predictions()
        pos, Rs, w, s = np.array(out_p), np.array(out_R), np.array(out_w), np.array(out_s)
        return self.select(pos, Rs, w, s)


def _inferred_hands(self: ReferenceAntipodal, P: np.ndarray, Nrm: np.ndarray, tree: cKDTree, i: int,
                    out_p: list, out_R: list, out_w: list, out_s: list) -> None:
    """GPD-style hands at seed i approaching along −n (see the module docstring); appends the first
    collision-free one."""
    c = self.config

    a = -Nrm[i]
    if a[2] > 0.2:
        return
    boxes = gripper_boxes(c.max_opening)
    fh, fc = boxes[1]  # a finger box: half extents, centre (grasp frame)
    z_lo, z_hi = fc[2] - fh[2], fc[2] + fh[2]
    centre0 = P[i] + (c.grasp_depth - (z_hi)) * a  # fingertips (z = z_hi) grasp_depth past the surface
    # 0.2 m covers every gripper box corner (palm corners ≈ 0.15 m from the centre, + the re-centring shift)
    near = P[tree.query_ball_point(centre0, 0.2)]
    u, v = perpendicular_basis(a)
    L = (near - centre0) @ np.stack([u, v, a], axis=1)  # (n, 3) in the (u, v, a) frame
    band = (L[:, 2] >= z_lo) & (L[:, 2] <= z_hi) & (np.hypot(L[:, 0], L[:, 1]) < c.max_opening / 2 + fh[1])
    Lb = L[band]
    for th in np.linspace(0, np.pi, c.num_approaches, endpoint=False):
        ct, st = np.cos(th), np.sin(th)
        x = ct * u + st * v
        R = np.stack([x, np.cross(a, x), a], axis=1)
        lx, ly = ct * Lb[:, 0] + st * Lb[:, 1], -st * Lb[:, 0] + ct * Lb[:, 1]
        between = (np.abs(ly) <= fh[1]) & (np.abs(lx) < c.max_opening / 2)
        if between.sum() < c.min_points_between:
            continue
        lo, hi = lx[between].min(), lx[between].max()
        width = float(hi - lo)
        if width + 2 * c.clearance > c.max_opening or width < c.min_width:
            continue
        centre = centre0 + 0.5 * (lo + hi) * x
        if hand_min_z(R, centre, width + 2 * c.clearance) < c.table_z:
            continue
        if collides_with_cloud((near - centre) @ R, width + 2 * c.clearance):
            continue
        out_p.append(centre)
        out_R.append(R)
        out_w.append(min(width + 2 * c.clearance, c.max_opening))  # the extent is a lower bound: open wider
        out_s.append(0.5 * (1.0 - abs(float(Nrm[i] @ x))) * (0.5 + 0.5 * float(-a[2])))
        return


ReferenceAntipodal._inferred = _inferred_hands  # type: ignore[attr-defined]


def build_reference(config: AntipodalConfig | None = None) -> ReferenceAntipodal:
    return ReferenceAntipodal(config or AntipodalConfig())
