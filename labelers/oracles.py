"""Oracles: the slow, obviously-right implementations the labelers' fast paths are checked and timed against.

Imported only by the tests and ``benchmarks/perf/`` (``tests/architecture/test_oracles.py`` checks); the product
never calls them and no product function takes a ``reference=`` or ``previous=`` option. One section per area:

* dense labels — :func:`hand_hits_reference` (the first batched hand-vs-points test; :func:`labelers.dense.hand_hits`
  gives the same cells), and :func:`label_cells_reference`, :func:`dense_object_labels_reference`,
  :func:`scene_collision_masks_reference` (the labels and scene masks with every cell tested by it);
* the grasp trial — :class:`PreviousTrialSimulator` (the trial before the hold test, :data:`PREVIOUS` timings,
  :func:`previous_physics_spec` its settings);
* collision and quality — :func:`check_collision_loop` (FCL per grasp and part), :func:`min_mu_loop` (per grasp and
  μ), :func:`wrench_closure_check` (force closure by the wrench-space definition);
* suction — :func:`approach_collision_reference`, :func:`suction_scores_reference` (every ray of every point) and
  :func:`suction_scores_loop` (one point at a time).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull

from graspfactory.factory.core.frames import matrix_to_quat_wxyz
from graspfactory.factory.core.payloads import NEVER_MU, GraspOutcome, ObjectAsset, SceneState
from graspfactory.labelers.collision import SceneCollider, convex_object, fcl_module, swept_parts
from graspfactory.labelers.dense import DenseConfig, DenseObjectLabels, HandBoxes, Obstacles, table_hits
from graspfactory.labelers.dense.config import DEFAULT_CONFIG, cell_rotations
from graspfactory.labelers.dense.labels import label_object, scene_objects, score_cells, world_cell_frames
from graspfactory.labelers.gripper import GripperSpec, SuctionCupSpec
from graspfactory.labelers.physics import GraspSimulator
from graspfactory.labelers.scene import SceneGeometry, table_box
from graspfactory.labelers.spec import PhysicsSpec
from graspfactory.labelers.suction import (
    SuctionScores,
    approach_offsets,
    approach_origins,
    finish_scores,
    flatness_columns,
    prepare_points,
    seal_from_heights,
    seal_heights,
    table_collision,
    tangent_frames,
)

# ------------------------------------------------------------------------------------------ dense labels


def hand_hits_reference(p: np.ndarray, R0: np.ndarray, angles: np.ndarray, depths: np.ndarray, boxes: HandBoxes,
                        obstacles: Obstacles) -> np.ndarray:
    """Oracle of :func:`labelers.dense.hand_hits` (the first, straightforward batched version; same answer, kept
    for the tests and the benchmark ``benchmarks.perf.dense_labels``): (V, A, D) bool, the hand boxes of the cells meet the obstacles.

    p : (3,) m; R0 : (V, 3, 3) angle-0 frames (columns x closing, y, z approach), the obstacles' frame; the cell
    frame is ``R0[v] · Rz(angles[a])``; depths : (D,) m (box centres at ``boxes.centre + (0, 0, depth)``).
    A box meets the obstacles when a sample lies strictly inside it, or its centre lies inside a part.
    Batched over every cell: the samples are projected once per view (u, w, z), kept where some box of some
    depth can reach them (z range, radius about the approach axis), then turned by each angle."""
    R0 = np.asarray(R0, float)
    ang = np.asarray(angles, float)
    dep = np.asarray(depths, float)
    V, A, D = len(R0), len(ang), len(dep)
    hit = np.zeros((V, A, D), bool)
    X = obstacles.samples
    p = np.asarray(p, float)
    hc, hh = boxes.centre, boxes.half
    if len(X):
        rel = (X - p.astype(np.float32))
        reach = boxes.reach + float(np.max(np.abs(dep)))
        rel = rel[np.einsum("ij,ij->i", rel, rel) < reach * reach]
    else:
        rel = X
    if len(rel):
        P = np.ascontiguousarray(R0.astype(np.float32).transpose(1, 2, 0).reshape(3, 3 * V))  # (3, 3V), contiguous
        UWZ = rel @ P  # (M, 3V): the samples in each view's angle-0 frame
        U, W, Z = UWZ[:, :V], UWZ[:, V:2 * V], UWZ[:, 2 * V:]
        zlo = float(np.min(hc[:, 2] - hh[:, 2]) + dep.min())
        zhi = float(np.max(hc[:, 2] + hh[:, 2]) + dep.max())
        rho2 = float(np.max((np.abs(hc[:, 0]) + hh[:, 0]) ** 2 + (np.abs(hc[:, 1]) + hh[:, 1]) ** 2))
        mi, vi = np.nonzero((Z > zlo) & (Z < zhi) & (U * U + W * W < rho2))
        if len(mi):
            u, w, z = U[mi, vi], W[mi, vi], Z[mi, vi]
            ymax = float(np.max(np.abs(hc[:, 1]) + hh[:, 1]))
            order = np.argsort(dep)
            ds = dep[order]
            for a in range(A):
                ca, sa = np.float32(np.cos(ang[a])), np.float32(np.sin(ang[a]))
                y = w * ca - u * sa
                j = np.flatnonzero(np.abs(y) < ymax)
                if not len(j):
                    continue
                yj, xj, zj, vj = y[j], u[j] * ca + w[j] * sa, z[j], vi[j]
                acc = np.zeros(V * (D + 1))
                for b in range(len(hh)):
                    sel = (np.abs(xj - hc[b, 0]) < hh[b, 0]) & (np.abs(yj - hc[b, 1]) < hh[b, 1])
                    if not sel.any():
                        continue
                    zs, vs = zj[sel], vj[sel]
                    # depths whose box b holds z: z − cz − hz < d < z − cz + hz (strict), a run of the sorted depths
                    lo = np.searchsorted(ds, zs - (hc[b, 2] + hh[b, 2]), side="right")
                    hi = np.searchsorted(ds, zs - (hc[b, 2] - hh[b, 2]), side="left")
                    ok = hi > lo
                    base = vs[ok] * (D + 1)
                    acc += np.bincount(base + lo[ok], minlength=len(acc))
                    acc -= np.bincount(base + hi[ok], minlength=len(acc))
                hit[:, a, order] = np.cumsum(acc.reshape(V, D + 1), axis=1)[:, :D] > 0.5
    fv, fa, fk = np.nonzero(~hit)
    if len(fv) and obstacles.grids:
        Rf = cell_rotations(R0, ang)[fv, fa]  # (n, 3, 3)
        for b in range(len(hh)):
            c = np.broadcast_to(hc[b], (len(fv), 3)).copy()
            c[:, 2] += dep[fk]
            inside = obstacles.contains(p + np.einsum("nij,nj->ni", Rf, c))
            hit[fv[inside], fa[inside], fk[inside]] = True
    return hit


def label_cells_reference(geom: SceneGeometry, obstacles: Obstacles, gripper: GripperSpec, p: np.ndarray,
                          R0: np.ndarray, angles: Sequence[float], depths: Sequence[float],
                          cfg: DenseConfig = DEFAULT_CONFIG) -> dict[str, np.ndarray]:
    """:func:`labelers.dense.label_cells` with the collision by :func:`hand_hits_reference` (the same cells)."""
    coll = hand_hits_reference(p, np.asarray(R0, float), np.asarray(angles, float), np.asarray(depths, float),
                               HandBoxes.of(gripper, cfg.approach), obstacles)
    return score_cells(geom, gripper, p, R0, angles, depths, cfg, coll)


def dense_object_labels_reference(asset: ObjectAsset, gripper: GripperSpec, cfg: DenseConfig = DEFAULT_CONFIG, *,
                                  points: np.ndarray | None = None,
                                  progress: Callable[[int], None] | None = None) -> DenseObjectLabels:
    """:func:`labelers.dense.dense_object_labels` with every cell by :func:`label_cells_reference` (the same
    labels, slower)."""
    return label_object(asset, gripper, cfg, label_cells_reference, points=points, progress=progress)


def scene_collision_masks_reference(labels: Sequence[DenseObjectLabels], state: SceneState, gripper: GripperSpec,
                                    cfg: DenseConfig | None = None, *, table: bool = True,
                                    progress: Callable[[int], None] | None = None) -> list[np.ndarray]:
    """:func:`labelers.dense.scene_collision_masks` with every cell of every point tested by
    :func:`hand_hits_reference` and :func:`labelers.dense.table_hits` (the same masks, slower)."""
    tc, th = table_box(state)
    out = []
    for o in scene_objects(labels, state, gripper, cfg):
        Rw = world_cell_frames(o.T, o.lab)
        mask = o.lab.collision.copy()
        for i in range(len(mask)):
            p = o.lab.points[i].astype(np.float64)
            h = hand_hits_reference(p, o.R0, o.ang, o.dep, o.boxes, o.obstacles) if o.others \
                else np.zeros(mask.shape[1:], bool)
            if table:
                h |= table_hits(o.T[:3, :3] @ p + o.T[:3, 3], Rw, o.dep, o.boxes, tc, th).reshape(mask.shape[1:])
            mask[i] |= h
            if progress is not None:
                progress(1)
        out.append(mask)
    return out


# ------------------------------------------------------------------------------------------ the grasp trial

#: Timings of the previous trial (:class:`PreviousTrialSimulator`), s.
PREVIOUS = {"approach_time": 0.1, "close_time": 0.12, "lift_time": 0.15}


def previous_physics_spec(**kw: Any) -> PhysicsSpec:
    """Settings of the previous trial (no noslip, the table's rolling friction); ``kw`` overrides other fields."""
    return PhysicsSpec(noslip=0, table_condim=6, **kw)


class PreviousTrialSimulator(GraspSimulator):
    """:class:`labelers.physics.GraspSimulator` running the trial ``labelers.physics`` ran before the hold test
    (the reference path of ``benchmarks/perf/labelers_throughput.py``): :meth:`trial` is that trial, so
    :meth:`run` runs it for every grasp. ``spec`` defaults to :func:`previous_physics_spec`."""

    def __init__(self, state: SceneState, gripper: GripperSpec, spec: PhysicsSpec | None = None,
                 settle_time: float = 0.1) -> None:
        super().__init__(state, gripper, previous_physics_spec() if spec is None else spec, settle_time)

    def trial(self, position: np.ndarray, R: np.ndarray, target: int = -1,
              free_travel: float | None = None) -> tuple[int, float, int, int]:
        """The trial ``labelers.physics`` ran before the hold test: a 0.1 s dynamic approach, a 0.12 s ramped close, a
        0.15 s lift and 6 hold steps; width read after the lift (``free_travel`` is ignored). Not used for labels: it
        judges a grasp before friction creep shows."""
        mj, m, d, p, g = self.mj, self.model, self.data, self.spec, self.gripper
        position = np.asarray(position, float)
        R = np.asarray(R, float)
        quat = matrix_to_quat_wxyz(R)
        z = R[:, 2]
        pre = position - p.pregrasp * z
        self._isolate(position, R)
        mj.mj_resetData(m, d)
        d.qpos[:] = self.qpos0
        d.qvel[:] = self.qvel0
        d.qpos[self.hand_qadr:self.hand_qadr + 3] = pre
        d.qpos[self.hand_qadr + 3:self.hand_qadr + 7] = quat
        self._set_pose(pre, quat)
        d.ctrl[self.act] = 0.0
        mj.mj_forward(m, d)
        steps = 0
        wmax = g.max_opening
        if self._contacts()[0]:
            return int(GraspOutcome.COLLIDES_ON_APPROACH), wmax, -1, steps
        dt = p.timestep
        # approach
        n_app = max(1, int(round(PREVIOUS['approach_time'] / dt)))
        for i in range(1, n_app + 1):
            self._set_pose(pre + (i / n_app) * p.pregrasp * z, quat)
            mj.mj_step(m, d)
            steps += 1
            if self._contacts()[0]:
                return int(GraspOutcome.COLLIDES_ON_APPROACH), wmax, -1, steps
        # close
        n_close = max(1, int(round(PREVIOUS['close_time'] / dt)))
        n_ramp = max(1, int(0.6 * n_close))  # close at a finite speed (a slammed jaw squeezes objects out)
        for i in range(1, n_close + 1):
            d.ctrl[self.act] = 0.5 * wmax * min(1.0, i / n_ramp)
            mj.mj_step(m, d)
        steps += n_close
        width = self._width()
        _, left, right = self._contacts()
        both = left & right
        if width < 0.1 * wmax or not both:
            moved = 0.0
            if 0 <= target < self.K:
                moved = float(np.linalg.norm(self._obj_pos(d.qpos)[target] - self._obj_pos(self.qpos0)[target]))
            out = GraspOutcome.OBJECT_EJECTED if moved > 0.02 else GraspOutcome.NO_CONTACT
            return int(out), width, -1, steps
        held = target if target in both else min(both)
        # lift
        start = position.copy()
        n_lift = max(1, int(round(PREVIOUS['lift_time'] / dt)))
        for i in range(1, n_lift + 1):
            self._set_pose(start + np.array([0, 0, p.lift * i / n_lift]), quat)
            mj.mj_step(m, d)
        n_hold = max(1, n_lift // 5)
        for _ in range(n_hold):
            mj.mj_step(m, d)
        steps += n_lift + n_hold
        out, held = self._judge(held, lifted_by=p.lift)
        width = self._width()
        if out != GraspOutcome.SUCCESS or not p.shake:
            return int(out), width, held, steps
        self._lift_z = 1.0
        out, held, n_sh = self._shake(start + np.array([0.0, 0.0, p.lift]), quat, held, dt)
        return int(out), self._width(), held, steps + n_sh


# ------------------------------------------------------------------------------------------ collision and quality


def check_collision_loop(collider: SceneCollider, gripper: GripperSpec, position: np.ndarray, R: np.ndarray, *,
                         approach: float = 0.05) -> np.ndarray:
    """Oracle of :func:`labelers.collision.check_collision`: the straightforward per-grasp loop (FCL on every part, no broad phase, no batching)."""
    fcl = fcl_module()
    parts = swept_parts(gripper, gripper.max_opening, approach)
    out = np.zeros(len(position), bool)
    table = fcl.CollisionObject(fcl.Box(*(2 * collider.geom.table_half)), fcl.Transform(collider.geom.table_centre))
    for n in range(len(position)):
        for v in parts.vertices:
            bo = convex_object(v)
            bo.setTransform(fcl.Transform(R[n], position[n]))
            if fcl.collide(bo, table, fcl.CollisionRequest(), fcl.CollisionResult()) or any(
                    fcl.collide(bo, o, fcl.CollisionRequest(), fcl.CollisionResult()) for o in collider.objs):
                out[n] = True
                break
    return out


def min_mu_loop(points: np.ndarray, normals: np.ndarray, mu_list: tuple[float, ...], beyond: bool = True) -> np.ndarray:
    """Oracle of :func:`labelers.quality.min_mu_over_list`: the straightforward per-grasp, per-μ Python loop (GraspNet's order: from the largest μ
    down, stop at the first failure). Same semantics as ``min_mu_over_list(min_friction(...))``."""
    out = np.full(len(points), NEVER_MU, np.float32)
    for i in range(len(points)):
        c1, c2 = points[i]
        n1, n2 = normals[i]
        if np.any(np.isnan(c1)) or np.any(np.isnan(c2)):
            continue
        d = c2 - c1
        L = float(np.linalg.norm(d))
        if L <= 1e-9:
            continue
        d = d / L
        best = NEVER_MU
        for m in sorted(mu_list, reverse=True):
            half = np.arctan(m)
            a1 = np.arccos(np.clip(np.dot(d, -n1), -1, 1))
            a2 = np.arccos(np.clip(np.dot(-d, -n2), -1, 1))
            if a1 <= half + 1e-6 and a2 <= half + 1e-6:
                best = m
            else:
                break
        if best == NEVER_MU and beyond:  # past the list: μ* itself, where some friction closes the grasp
            a = max(np.arccos(np.clip(np.dot(d, -n1), -1, 1)), np.arccos(np.clip(np.dot(-d, -n2), -1, 1)))
            if a < np.pi / 2 - 1e-12:
                best = float(np.tan(a))
        out[i] = best
    return out


def wrench_closure_check(points: np.ndarray, normals: np.ndarray, mu: float, faces: int = 8,
                         torque_scale: float = 10.0) -> bool:
    """Independent check of one grasp by the wrench-space definition: hard-finger contacts with a ``faces``-sided
    polyhedral cone each, plus a soft-finger torsion pair about each normal; force closure iff the origin is
    strictly inside the convex hull of the primitive wrenches. Slow; used by tests to validate
    :func:`min_friction`. points, normals : (2, 3)."""
    centre = points.mean(axis=0)
    W = []
    for c, n in zip(points, normals, strict=True):
        inward = -n / np.linalg.norm(n)
        a = np.cross(inward, [1.0, 0, 0])
        if np.linalg.norm(a) < 1e-6:
            a = np.cross(inward, [0, 1.0, 0])
        a /= np.linalg.norm(a)
        b = np.cross(inward, a)
        r = (c - centre) * torque_scale
        for k in range(faces):
            phi = 2 * np.pi * k / faces
            f = inward + mu * (np.cos(phi) * a + np.sin(phi) * b)
            W.append(np.concatenate([f, np.cross(r, f)]))
        for s in (1.0, -1.0):  # soft finger: torsion about the normal, bounded by the normal force
            W.append(np.concatenate([inward, np.cross(r, inward) + s * 0.05 * inward]))
    W = np.asarray(W)
    try:
        hull = ConvexHull(W)
    except Exception:
        return False
    return bool(np.all(hull.equations[:, -1] < -1e-9))


# ------------------------------------------------------------------------------------------ suction


def approach_collision_reference(geom: SceneGeometry, points: np.ndarray, normals: np.ndarray, cup: SuctionCupSpec,
                                 u: np.ndarray | None = None, v: np.ndarray | None = None) -> np.ndarray:
    """Oracle of :func:`labelers.suction.approach_collision`: every one of the 21 rays of every point (first-hit casts) plus
    the table test."""
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    N = len(p)
    if u is None or v is None:
        u, v = tangent_frames(n)
    c0, L = cup.approach_clearance, cup.approach_length
    cs, sn = approach_offsets(cup)
    Q = len(cs)
    t, _ = geom.cast_t(approach_origins(p, n, u, v, cs, sn, c0), np.repeat(n, Q, axis=0), L - c0)
    return np.isfinite(t).reshape(N, Q).any(axis=1) | table_collision(geom, p, n, cup)


def suction_scores_reference(geom: SceneGeometry, points: np.ndarray, normals: np.ndarray, object_index: np.ndarray,
                             cup: SuctionCupSpec) -> SuctionScores:
    """Oracle of :func:`labelers.suction.suction_scores`: all 81 seal rays and all 21 approach rays of every point (first-hit
    casts), batched; the figure the fast path is checked and timed against."""
    p, n, oi = prepare_points(points, normals, object_index)
    N = len(p)
    if N == 0:
        z = np.zeros(0)
        return SuctionScores(z, z, z, np.zeros(0, bool), z)
    u, v = tangent_frames(n)
    on_obj = (oi >= 0) & (oi < geom.num_objects)
    s, prim = seal_heights(geom, p, n, oi, cup, u, v)
    seal = np.where(on_obj, seal_from_heights(s, cup), 0.0)
    sub = flatness_columns(cup)
    collision = approach_collision_reference(geom, p, n, cup, u, v)
    return finish_scores(geom, p, n, oi, cup, seal, s[:, sub], prim[:, sub], collision)


def suction_scores_loop(geom: SceneGeometry, points: np.ndarray, normals: np.ndarray, object_index: np.ndarray,
                        cup: SuctionCupSpec) -> SuctionScores:
    """Oracle of :func:`labelers.suction.suction_scores`: the scores computed one point at a time (a straightforward per-point loop over
    :func:`suction_scores_reference`: every ray of that point)."""
    outs = [suction_scores_reference(geom, points[i:i + 1], normals[i:i + 1], object_index[i:i + 1], cup)
            for i in range(len(points))]
    cat = lambda f: np.concatenate([getattr(o, f) for o in outs]) if outs else np.zeros(0)  # noqa: E731
    return SuctionScores(cat("seal"), cat("wrench"), cat("flatness"), cat("collision").astype(bool), cat("score"))


__all__ = ["PREVIOUS", "PreviousTrialSimulator", "approach_collision_reference", "check_collision_loop",
           "dense_object_labels_reference", "hand_hits_reference", "label_cells_reference", "min_mu_loop",
           "previous_physics_spec", "scene_collision_masks_reference", "suction_scores_loop",
           "suction_scores_reference", "wrench_closure_check"]
