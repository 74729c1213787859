"""SGSIN training targets from a scene's GraspTable, SuctionTable and PointLabels (numpy).

A successful grasp (position p, frame R, width w, min μ) is *anchored* at a cloud point s when its
approach line passes within ``assign_radius`` of s and the GraspNet fingertip depth
d = (p − s)·a + tip_offset lies in (depth_step/2, (D + 1/2)·depth_step): then it has a view bin (nearest
view to a), an angle bin (closing angle about a, mod π) and a depth bin (nearest (l + 1)·depth_step).
Its quality is GraspNet's 1.1 − μ clipped to [0.1, 1] (1 when the table has no finite μ, e.g. physics).

* graspness per point: ``PointLabels.graspness`` when the table is aligned with the cloud and not all
  zero; else the best quality of the grasps anchored at the point.
* view targets per seed: max over anchored grasps of quality · exp(−(angle(view, a)/σ)²) — GSNet's
  per-view graspness, smoothed over neighbouring views because a sampled table is sparse.
* the training view of a seed is its best target view; the angle × depth score and width targets are
  taken from anchored grasps whose approach lies within 2σ of that view.
* suction seal / wrench / flatness per point: the nearest SuctionTable row within ``suction_radius``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from graspfactory.factory.core.frames import matrix_to_quat, quat_to_matrix
from graspfactory.factory.core.payloads import SceneRecord

from .views import inplane_angle


@dataclass(frozen=True)
class Anchors:
    """Grasp ↔ point matches: one row per (point, grasp) pair."""

    point: np.ndarray  #: (K,) int64 point index
    grasp: np.ndarray  #: (K,) int64 GraspTable row
    approach: np.ndarray  #: (K, 3) float64
    angle_bin: np.ndarray  #: (K,) int64
    depth_bin: np.ndarray  #: (K,) int64
    quality: np.ndarray  #: (K,) float64
    width: np.ndarray  #: (K,) float64


def grasp_quality(min_mu: np.ndarray) -> np.ndarray:
    mu = np.asarray(min_mu, np.float64)
    return np.where(np.isfinite(mu), np.clip(1.1 - mu, 0.1, 1.0), 1.0)


def anchor_grasps(points: np.ndarray, record: SceneRecord, *, num_angles: int, num_depths: int, depth_step: float,
                  tip_offset: float, assign_radius: float) -> Anchors:
    g = record.labels.grasps
    rows = np.flatnonzero(g.success)
    empty = Anchors(*(np.zeros(0, np.int64),) * 2, np.zeros((0, 3)), *(np.zeros(0, np.int64),) * 2,
                    np.zeros(0), np.zeros(0))
    if rows.size == 0 or len(points) == 0:
        return empty
    R = quat_to_matrix(g.quat_xyzw[rows])
    a, x = R[:, :, 2], R[:, :, 0]
    p = g.position[rows].astype(np.float64)
    q = grasp_quality(g.min_mu[rows])
    ang = np.rint(inplane_angle(a, x) / (math.pi / num_angles)).astype(np.int64) % num_angles
    tree = cKDTree(points)
    reach = math.hypot(assign_radius, (num_depths + 1) * depth_step + tip_offset)
    out: list[tuple] = []
    for k, hits in enumerate(tree.query_ball_point(p, reach)):
        if not hits:
            continue
        hits = np.asarray(hits)
        o = p[k] - points[hits]
        h = o @ a[k]
        radial = np.linalg.norm(o - h[:, None] * a[k], axis=1)
        d = h + tip_offset
        ok = (radial < assign_radius) & (d > 0.5 * depth_step) & (d < (num_depths + 0.5) * depth_step)
        if not ok.any():
            continue
        pts = hits[ok]
        dbin = np.clip(np.rint(d[ok] / depth_step).astype(np.int64) - 1, 0, num_depths - 1)
        out.append((pts, np.full(len(pts), rows[k]), np.repeat(a[k][None], len(pts), 0), np.full(len(pts), ang[k]),
                    dbin, np.full(len(pts), q[k]), np.full(len(pts), float(g.width[rows[k]]))))
    if not out:
        return empty
    cols = [np.concatenate(c) for c in zip(*out, strict=True)]
    return Anchors(*cols)


def point_targets(record: SceneRecord, idx: np.ndarray, anchors: Anchors, suction_radius: float) -> dict[str, np.ndarray]:
    """Per sampled point: ``objectness (N,)`` int64, ``graspness (N,)``, ``suction (N, 3)`` (seal, wrench, flatness)."""
    cloud = record.cloud
    pts = np.asarray(cloud.points, np.float64)[idx]
    n = len(idx)
    obj = (np.asarray(cloud.object_index)[idx] >= 0).astype(np.int64)
    pl = record.labels.point_labels
    if len(pl) == len(cloud) and np.any(pl.graspness > 0):
        gness = np.asarray(pl.graspness, np.float32)[idx]
    else:
        gness = np.zeros(n, np.float32)
        if len(anchors.point):
            np.maximum.at(gness, anchors.point, anchors.quality.astype(np.float32))
    suc = np.zeros((n, 3), np.float32)
    st = record.labels.suction
    if len(st):
        d, j = cKDTree(np.asarray(st.point, np.float64)).query(pts, k=1, distance_upper_bound=suction_radius)
        hit = np.isfinite(d)
        good = ~np.asarray(st.collision)[j[hit]]
        vals = np.stack([st.seal, st.wrench, st.flatness], 1)[j[hit]] * good[:, None]
        suc[hit] = vals
    return {"objectness": obj, "graspness": gness, "suction": suc}


def seed_targets(anchors: Anchors, seeds: np.ndarray, views: np.ndarray, num_angles: int, num_depths: int,
                 sigma: float) -> dict[str, np.ndarray]:
    """Per seed (indices into the sampled points): ``view_target (M, V)``, ``view_idx (M,)`` int64,
    ``score_target (M, A, D)``, ``width_target (M, A, D)`` m."""
    M, V = len(seeds), len(views)
    vt = np.zeros((M, V), np.float32)
    vidx = np.zeros(M, np.int64)
    st = np.zeros((M, num_angles, num_depths), np.float32)
    wt = np.zeros((M, num_angles, num_depths), np.float32)
    if len(anchors.point) == 0:
        return {"view_target": vt, "view_idx": vidx, "score_target": st, "width_target": wt}
    order = np.argsort(anchors.point, kind="stable")
    sp = anchors.point[order]
    for m, s in enumerate(seeds):
        lo, hi = np.searchsorted(sp, s), np.searchsorted(sp, s, side="right")
        if lo == hi:
            continue
        r = order[lo:hi]
        cosang = np.clip(anchors.approach[r] @ views.T, -1, 1)  # (k, V)
        ang = np.arccos(cosang)
        vt[m] = (anchors.quality[r, None] * np.exp(-(ang / sigma) ** 2)).max(0)
        v = int(np.argmax(vt[m]))
        vidx[m] = v
        near = ang[:, v] < 2 * sigma
        for k in r[near]:
            a_, d_ = anchors.angle_bin[k], anchors.depth_bin[k]
            if anchors.quality[k] > st[m, a_, d_]:
                st[m, a_, d_] = anchors.quality[k]
                wt[m, a_, d_] = anchors.width[k]
    return {"view_target": vt, "view_idx": vidx, "score_target": st, "width_target": wt}


def rotate_record_z(record: SceneRecord, angle: float, centre: np.ndarray) -> SceneRecord:
    """The record turned by ``angle`` (rad) about the vertical axis through ``centre`` (3,) m world:
    cloud points and normals, grasp poses and contacts, suction points and normals (training augmentation;
    gravity and the table stay where they are). Views, TSDF and scene state are left as they are."""
    c, s = math.cos(angle), math.sin(angle)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    ctr = np.asarray(centre, np.float64)

    def pt(x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, np.float64) - ctr) @ Rz.T + ctr

    def vec(x: np.ndarray) -> np.ndarray:
        return np.asarray(x, np.float64) @ Rz.T

    cloud = dataclasses.replace(record.cloud, points=pt(record.cloud.points), normals=vec(record.cloud.normals))
    g = record.labels.grasps
    grasps = dataclasses.replace(g, position=pt(g.position),
                                 quat_xyzw=matrix_to_quat(Rz @ quat_to_matrix(g.quat_xyzw)) if len(g) else g.quat_xyzw,
                                 contacts=pt(g.contacts.reshape(-1, 3)).reshape(-1, 2, 3))
    st = record.labels.suction
    suction = dataclasses.replace(st, point=pt(st.point), normal=vec(st.normal))
    labels = dataclasses.replace(record.labels, grasps=grasps, suction=suction)
    return dataclasses.replace(record, cloud=cloud, labels=labels)
