"""``run_labels``: every labeler of a scene, configured by the spec's ``labels:`` section.

Grasps, per candidate (see ``docs/LABELERS.md``):

1. sample candidates (``labels.grasps.sampler``) on the true meshes or on the observed cloud;
2. FCL: the open hand swept along the approach vs objects and table → ``collision`` (decides the
   candidate negative, no trial);
3. ray-cast finger contacts → ``contacts``, contact-derived ``width``, ``object_index``;
   force closure over the μ list → ``min_mu`` (μ* itself past the list, inf = no friction closes it); with
   ``force_closure.rule: graspnet`` μ* is GraspNet-1Billion's instead (:mod:`labelers.graspnet_rule`: one line at
   the fingertips of the contact-centred grasp, dex-net's search on an SDF of the true mesh);
4. a MuJoCo trial (:func:`labelers.physics.grasp_trials`) for every collision-free candidate whose fingers can
   close on an object (``physics``; ``max_trials`` > 0 caps how many, in candidate order) → ``physics``
   outcome; ``width`` = the gap measured where both pads closed on the object, else the contact width;
5. ``success`` = collision-free and (physics SUCCESS where a trial ran, else μ* <= the simulated pair
   friction, or ``success_mu`` where the spec fixes one);
   with ``keep: widest_run`` one row per sampled point is kept (VGN's rule).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from graspfactory.factory.core.frames import matrix_to_quat, quat_to_matrix
from graspfactory.factory.core.payloads import (
    NEVER_MU,
    GraspOutcome,
    GraspTable,
    LabelSet,
    PointLabels,
    SceneRecord,
    SuctionTable,
)
from graspfactory.factory.core.registry import Registry
from graspfactory.labelers.collision import SceneCollider, check_collision, finger_contacts
from graspfactory.labelers.gripper import GripperSpec, preset
from graspfactory.labelers.physics import grasp_trials
from graspfactory.labelers.quality import min_friction, min_mu_over_list
from graspfactory.labelers.samplers import SAMPLERS, Candidates, widest_run_middle
from graspfactory.labelers.scene import SceneGeometry
from graspfactory.labelers.spec import GraspLabelsSpec, LabelsSpec, SamplerSpec, SuctionLabelsSpec
from graspfactory.labelers.suction import suction_scores, visible_surface_points

#: Labelers by name; each is ``fn(ctx: LabelContext, rng) -> table``.
LABELERS: Registry[Callable[..., object]] = Registry("labeler")

#: Cloud points lower than this above the table are not grasp reference points (VGN crops at 5 mm).
CLOUD_MIN_Z = 0.005


@dataclass
class LabelContext:
    """What the labelers of one scene share: the record, the gripper, the spec, and cached geometry."""

    labels: LabelsSpec
    gripper: GripperSpec
    record: SceneRecord
    geom: SceneGeometry
    _collider: SceneCollider | None = None
    grasps: GraspTable | None = None

    @property
    def collider(self) -> SceneCollider:
        if self._collider is None:
            g = self.labels.grasps
            parts = g.collision.geometry if g is not None and g.collision is not None else "hulls"
            self._collider = SceneCollider(self.geom, parts=parts)
        return self._collider


def source_points(ctx: LabelContext, on: str, n: int, rng: np.random.Generator,
                  objects_only: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference points (n, 3), outward normals, object index — from the meshes or the fused cloud."""
    if on == "mesh":
        return ctx.geom.sample_surface(n, rng, objects_only=objects_only)
    c = ctx.record.cloud
    P = np.asarray(c.points, float)
    N = np.asarray(c.normals, float)
    obj = np.asarray(c.object_index, np.int16)
    keep = np.flatnonzero(P[:, 2] > CLOUD_MIN_Z) if objects_only else np.arange(len(P))
    if len(keep) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int16)
    pick = keep[rng.integers(0, len(keep), size=n)] if len(keep) > n else keep
    return P[pick], N[pick], obj[pick]


def sample_candidates(ctx: LabelContext, s: SamplerSpec, rng: np.random.Generator) -> Candidates:
    """Candidates of the registered sampler ``s.type`` (:data:`labelers.samplers.SAMPLERS`) on ``s.surface``."""
    kind = SAMPLERS.get(s.type)
    pts, nrm, obj = source_points(ctx, s.surface, kind.pool(s), rng)
    cast = ctx.geom.cast if s.surface == "mesh" else None
    return kind(pts, nrm, rng, object_index=obj, **kind.arguments(s, ctx.gripper, len(pts), cast))


def closing_volume_hits(collider: SceneCollider, g: GripperSpec, position: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(N,) bool: the box the closing pads sweep (x within the open pads, the pads' y extent, z from finger root to
    tip, grasp frame) meets an object's convex part."""
    half = np.array([[g.max_opening / 2, g.finger_width / 2, g.finger_length / 2]])
    centre = np.array([[0.0, 0.0, g.tip_offset - g.finger_length / 2]])
    return collider.check(np.asarray(position, float), np.asarray(R, float), half, centre, table=False)


def success_friction(ctx: LabelContext, spec: GraspLabelsSpec, obj: np.ndarray) -> np.ndarray:
    """(N,) μ at which the analytic label of a grasp on object ``obj`` (−1 none) is judged: ``success_mu``, or
    (``success_mu: pair``, the default) the friction the physics trial simulates for that pair,
    ``max(gripper.friction, object friction)`` — MuJoCo's rule for two geoms of equal priority."""
    fc = spec.force_closure
    if fc is not None and fc.success_mu is not None:
        return np.full(len(obj), float(fc.success_mu))
    fr = np.asarray(ctx.geom.friction, float)
    o = np.asarray(obj, np.int64)
    mu = np.where(o >= 0, fr[np.clip(o, 0, max(len(fr) - 1, 0))] if len(fr) else 0.0, 0.0)
    return np.maximum(mu, max(ctx.gripper.friction, 0.0))


def evaluate_candidates(ctx: LabelContext, spec: GraspLabelsSpec, c: Candidates) -> GraspTable:
    """Collision, contacts, force closure and physics for a batch of candidates (no row selection)."""
    g = ctx.gripper
    N = len(c)
    if spec.collision is not None:
        col = check_collision(ctx.collider, g, c.position, c.R, approach=spec.collision.approach,
                              table=spec.collision.table)
    else:
        col = np.zeros(N, bool)
    free = np.flatnonzero(~col)
    width = np.full(N, g.max_opening)
    contacts = np.full((N, 2, 3), np.nan)
    obj = c.object_index.astype(np.int16).copy()
    valid = np.zeros(N, bool)
    mu_star = np.full(N, np.inf)
    travel = np.full(N, np.nan)
    if len(free):
        fc = finger_contacts(ctx.geom, g, c.position[free], c.R[free])
        width[free] = fc.width
        contacts[free] = fc.points
        has = fc.object_index >= 0
        obj[free[has]] = fc.object_index[has]
        valid[free] = fc.valid
        travel[free] = fc.free_travel
        mu_star[free] = np.where(fc.valid, min_friction(fc.points, fc.normals), np.inf)
        if spec.force_closure is not None and spec.force_closure.rule == "graspnet":
            from graspfactory.labelers.graspnet_rule import graspnet_min_friction

            v = free[fc.valid]
            mu_star[v] = graspnet_min_friction(ctx.record.scene, g, c.position[v], c.R[v], width[v], contacts[v],
                                               obj[v])
    if spec.force_closure is not None:
        min_mu = min_mu_over_list(mu_star, spec.force_closure.mu)
        fc_ok = mu_star <= success_friction(ctx, spec, obj) + 1e-6
    else:
        min_mu = np.full(N, NEVER_MU, np.float32)
        fc_ok = valid
    outcome = np.zeros(N, np.uint8)
    ran = np.zeros(N, bool)
    if spec.physics is not None and len(free):
        # trials only where the pads can reach an object: a closing volume (between the open pads, root to tip)
        # that meets no convex part closes on nothing, which the analytic label already says (no contacts)
        reach = free[closing_volume_hits(ctx.collider, g, c.position[free], c.R[free])]
        res = grasp_trials(ctx.record.scene, g, spec.physics, c.position[reach], c.R[reach], obj[reach],
                           free_travel=travel[reach])
        run = reach[res.outcome != GraspOutcome.NOT_RUN]
        outcome[reach] = res.outcome
        free = reach
        ran[run] = True
        # width: the measured gap where both pads closed on the object, else the contact width — never an
        # opening read after a failure
        closed = res.closed & (res.outcome != GraspOutcome.SIM_UNSTABLE)
        width[free[closed]] = res.width[closed]
    # measured pad gaps can dip a hair below 0 (soft contacts) or above the opening; the column is [0, max]
    width = np.clip(width, 0.0, g.max_opening)
    success = ~col & np.where(ran, outcome == GraspOutcome.SUCCESS, fc_ok)
    return GraspTable(position=c.position, quat_xyzw=matrix_to_quat(c.R), width=width, object_index=obj,
                      collision=col, min_mu=min_mu, physics=outcome, sampler=np.full(N, c.sampler, np.uint8),
                      contacts=contacts, success=success)


def keep_widest_run(table: GraspTable, c: Candidates) -> GraspTable:
    """VGN's rule: per sampled point, the middle of the widest run of successful yaws (else the last yaw)."""
    rows = []
    pi = c.point_index
    starts = np.flatnonzero(np.r_[True, pi[1:] != pi[:-1]])
    ends = np.r_[starts[1:], len(pi)]
    for a, b in zip(starts, ends, strict=True):
        j = widest_run_middle(table.success[a:b])
        rows.append(a + j if j >= 0 else b - 1)
    return table.take(np.asarray(rows, np.int64))


@LABELERS.register("grasps")
def label_grasps(ctx: LabelContext, rng: np.random.Generator) -> GraspTable:
    spec = ctx.labels.grasps
    if spec is None:
        return GraspTable.empty()
    c = sample_candidates(ctx, spec.sampler, rng)
    if len(c) == 0:
        return GraspTable.empty()
    t = evaluate_candidates(ctx, spec, c)
    if spec.sampler.keep == "widest_run":  # only the surface_normal sampler accepts ``keep``
        t = keep_widest_run(t, c)
    return t


def suction_points(ctx: LabelContext, spec: SuctionLabelsSpec, rng: np.random.Generator
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Suction points (n, 3) m world, outward normals, object index, drawn on ``spec.surface``: ``visible`` mesh points
    the scene's cameras see (true normals), ``cloud`` object points of the fused cloud, ``mesh`` the whole surface."""
    if spec.surface == "visible":
        v = ctx.record.views
        hw = tuple(int(x) for x in np.asarray(v.depth).shape[1:3])
        return visible_surface_points(ctx.geom, spec.points, rng, np.asarray(v.T_world_cam), np.asarray(v.K), hw)
    if spec.surface == "cloud":
        p, n, o = source_points(ctx, "cloud", 10 * spec.points, rng, objects_only=True)
        keep = np.flatnonzero(o >= 0)[: spec.points]  # object points only: SuctionNet labels objects
        return p[keep], n[keep], o[keep]
    return source_points(ctx, "mesh", spec.points, rng, objects_only=True)


@LABELERS.register("suction")
def label_suction(ctx: LabelContext, rng: np.random.Generator) -> SuctionTable:
    spec: SuctionLabelsSpec | None = ctx.labels.suction
    if spec is None:
        return SuctionTable.empty()
    p, n, o = suction_points(ctx, spec, rng)
    if len(p) == 0:
        return SuctionTable.empty()
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    s = suction_scores(ctx.geom, p, n, o, spec.cup)
    return SuctionTable(point=p, normal=n, object_index=o, seal=s.seal, wrench=s.wrench, flatness=s.flatness,
                        collision=s.collision, score=s.score)


@LABELERS.register("graspness")
def label_points(ctx: LabelContext, rng: np.random.Generator) -> PointLabels:
    from graspfactory.labelers.graspness import point_labels

    spec = ctx.labels.graspness
    if spec is None:
        return PointLabels.empty()
    approach = ctx.labels.grasps.collision.approach if (ctx.labels.grasps and ctx.labels.grasps.collision) else 0.05
    return point_labels(ctx.geom, ctx.collider, ctx.gripper, ctx.record.cloud,
                        ctx.grasps if ctx.grasps is not None else GraspTable.empty(), spec, rng, approach)


def relabel_grasps(labels: LabelsSpec, gripper: GripperSpec | None, record: SceneRecord) -> GraspTable:
    """The grasps of ``record`` (poses kept: position, orientation, object, sampler) judged again by ``labels.grasps``
    (collision, contacts, force closure, trial) with ``gripper`` (None = ``franka``): a :class:`GraspTable` row for
    row with ``record.labels.grasps``, whose outcome columns (width, collision, min_mu, physics, contacts, success)
    are the new ones. No sampling: the result is deterministic and needs no rng. ``labels.grasps`` None → empty."""
    old = record.labels.grasps
    spec = labels.grasps
    if spec is None or len(old) == 0:
        return GraspTable.empty()
    n = len(old)
    R = quat_to_matrix(np.asarray(old.quat_xyzw, np.float64)).reshape(n, 3, 3)
    c = Candidates(np.asarray(old.position, np.float64), R, np.arange(n), np.full(n, -1),
                   np.asarray(old.object_index, np.int16), 0)
    ctx = LabelContext(labels, gripper or preset("franka"), record, SceneGeometry(record.scene))
    t = evaluate_candidates(ctx, spec, c)
    return GraspTable(position=old.position, quat_xyzw=old.quat_xyzw, width=t.width, object_index=t.object_index,
                      collision=t.collision, min_mu=t.min_mu, physics=t.physics, sampler=old.sampler,
                      contacts=t.contacts, success=t.success)


def run_labels(labels: LabelsSpec, gripper: GripperSpec | None, record: SceneRecord,
               rng: np.random.Generator) -> LabelSet:
    """Label one scene (``gripper`` None = the ``franka`` preset). ``rng`` is the scene's label stream; each labeler gets its own child generator
    (``rng.spawn``), so enabling one labeler never changes another's draws. Deterministic for a given rng."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"run_labels needs a numpy.random.Generator, got {type(rng).__name__}")
    if gripper is None:  # a spec with labels but no gripper: the Franka hand, VGN's gripper
        gripper = preset("franka")
    r_grasp, r_suction, r_points = rng.spawn(3)
    ctx = LabelContext(labels, gripper, record, SceneGeometry(record.scene))
    grasps = label_grasps(ctx, r_grasp)
    ctx.grasps = grasps
    suction = label_suction(ctx, r_suction)
    points = label_points(ctx, r_points) if labels.graspness is not None else PointLabels.empty()
    return LabelSet(grasps=grasps, suction=suction, point_labels=points)
