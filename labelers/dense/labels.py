"""Labelling with the dense kernel: the label points of an object (:func:`object_points`), the cells of one point
(:func:`label_cells`: collision, μ level, width), an object's whole label (:func:`dense_object_labels`) and a
settled scene's collision masks (:func:`scene_collision_masks`). See :mod:`labelers.dense` for what each holds."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from graspfactory.factory.core.payloads import ObjectAsset, SceneState
from graspfactory.labelers.collision import finger_contacts
from graspfactory.labelers.dense.config import (
    DEFAULT_CONFIG,
    INVALID,
    DenseConfig,
    DenseObjectLabels,
    cell_rotations,
    grid_frames,
)
from graspfactory.labelers.dense.kernel import TableFrames, hand_hits, table_hits_of
from graspfactory.labelers.dense.obstacles import HandBoxes, Obstacles, subdivide
from graspfactory.labelers.gripper import GripperSpec
from graspfactory.labelers.quality import min_friction, min_mu_over_list
from graspfactory.labelers.scene import SceneGeometry, table_box

Part = tuple[np.ndarray, np.ndarray]


def object_points(vertices: np.ndarray, faces: np.ndarray, voxel: float) -> np.ndarray:
    """Label points on a surface: (Np, 3) float64 m, the mesh's frame. The mesh is subdivided to edges <= voxel/2
    and one vertex is kept per occupied ``voxel`` cube — the one nearest the mean of that cube's vertices (a point
    on the surface, as a voxel-mean sample would be near it). Deterministic, sorted by voxel."""
    v = subdivide(vertices, faces, 0.5 * voxel)
    keys = np.floor(v / voxel).astype(np.int64)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = inv.max() + 1
    mean = np.zeros((n, 3))
    np.add.at(mean, inv, v)
    mean /= np.bincount(inv, minlength=n)[:, None]
    d = np.linalg.norm(v - mean[inv], axis=1)
    order = np.lexsort((d, inv))  # by voxel, nearest first
    first = order[np.r_[True, inv[order][1:] != inv[order][:-1]]]
    return v[first]


def asset_parts(asset: ObjectAsset) -> list[Part]:
    """The convex parts of an asset (object frame; the true mesh where it has none)."""
    return [(np.asarray(v, float), np.asarray(f, np.int64)) for v, f in asset.hulls] if len(asset.hulls) else \
        [(np.asarray(asset.vertices, float), np.asarray(asset.faces, np.int64))]


def single_object_geometry(asset: ObjectAsset) -> SceneGeometry:
    """The asset alone at the identity pose, convex parts, with the labelers' table slab moved 1 km away."""
    far = np.array([1000.0, 1000.0, 0.0])
    st = SceneState(assets=(asset,), T_world_obj=np.eye(4)[None], workspace_min=far, workspace_max=far,
                    table_size=np.array([1e-3, 1e-3]))
    return SceneGeometry(st, parts="hulls")


def label_cells(geom: SceneGeometry, obstacles: Obstacles, gripper: GripperSpec, p: np.ndarray, R0: np.ndarray,
                angles: Sequence[float], depths: Sequence[float], cfg: DenseConfig = DEFAULT_CONFIG) -> dict[str, np.ndarray]:
    """Label the cells (view v, angle a, depth k) of one reference point.

    geom : the object's geometry over its convex parts (contacts); obstacles : its convex parts for collision,
    same frame; p : (3,) m, reference point; R0 : (V, 3, 3) angle-0 grasp frames (our axes); angles : (A,) rad
    about the approach; depths : (D,) m, fingertips past ``p``. Returns ``collision`` (V, A, D) bool, ``scores``
    (V, A, D) float32 (μ level, −1 invalid), ``width`` (V, A, D) float32 m, ``mu_star`` (V, A, D) float64 (inf where
    not computed or no closure). The collision is :func:`kernel.hand_hits`; the rest :func:`score_cells`."""
    coll = hand_hits(p, R0, angles, depths, HandBoxes.of(gripper, cfg.approach), obstacles)
    return score_cells(geom, gripper, p, R0, angles, depths, cfg, coll)


def score_cells(geom: SceneGeometry, gripper: GripperSpec, p: np.ndarray, R0: np.ndarray, angles: Sequence[float],
                depths: Sequence[float], cfg: DenseConfig, collision: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`label_cells` given the cells' ``collision`` (V, A, D) bool: the μ level and width of the cells to score
    (the free ones, or every one with ``cfg.score_colliding``) from the pads' contacts; same arguments and result."""
    R0 = np.asarray(R0, float)
    ang = np.asarray(angles, float)
    dep = np.asarray(depths, float)
    V, A, D = len(R0), len(ang), len(dep)
    coll = collision
    tv, ta, tk = np.nonzero(np.ones((V, A, D), bool) if cfg.score_colliding else ~coll)
    scores = np.full((V, A, D), INVALID, np.float32)
    width = np.zeros((V, A, D), np.float32)
    mu_star = np.full((V, A, D), np.inf)
    if len(tv):
        Rt = cell_rotations(R0, ang)[tv, ta]
        centre = np.asarray(p, float) + (dep[tk] - gripper.tip_offset)[:, None] * Rt[:, :, 2]
        fc = finger_contacts(geom, gripper, centre, Rt, rows=cfg.pad_rows, levels=cfg.pad_levels)
        ok = fc.valid & np.isfinite(fc.free_travel)
        ms = np.full(len(tv), np.inf)
        if ok.any():
            ms[ok] = min_friction(fc.points[ok], fc.normals[ok])
        lv = min_mu_over_list(ms, cfg.mu_levels, beyond=False).astype(np.float64)
        good = ok & np.isfinite(lv)
        w = np.minimum(gripper.max_opening - 2.0 * np.nan_to_num(fc.free_travel) + 2.0 * cfg.width_clearance,
                       gripper.max_opening)
        scores[tv, ta, tk] = np.where(good, lv, INVALID)
        width[tv, ta, tk] = np.where(good, np.maximum(w, 0.0), 0.0)
        mu_star[tv, ta, tk] = ms
    return {"collision": coll, "scores": scores, "width": width, "mu_star": mu_star}


#: Labels the cells of one point: ``cells(geom, obstacles, gripper, p, R0, angles, depths, cfg)`` → :func:`label_cells`'s dict.
CellLabeller = Callable[..., dict[str, np.ndarray]]


def dense_object_labels(asset: ObjectAsset, gripper: GripperSpec, cfg: DenseConfig = DEFAULT_CONFIG, *,
                        points: np.ndarray | None = None,
                        progress: Callable[[int], None] | None = None) -> DenseObjectLabels:
    """GraspNet-style dense labels of one object (see :mod:`labelers.dense`), object frame.

    points : (Np, 3) m reference points to use instead of :func:`object_points` of the true mesh at ``cfg.voxel``.
    progress : called with the number of points done after each point (e.g. a tqdm bar's ``update``).
    Deterministic (no random draws)."""
    return label_object(asset, gripper, cfg, label_cells, points=points, progress=progress)


def label_object(asset: ObjectAsset, gripper: GripperSpec, cfg: DenseConfig, cells: CellLabeller, *,
                 points: np.ndarray | None = None,
                 progress: Callable[[int], None] | None = None) -> DenseObjectLabels:
    """:func:`dense_object_labels` with the cells of each point labelled by ``cells`` (:data:`CellLabeller`;
    :func:`label_cells`, or an oracle's equivalent): the points, the object's geometry and obstacles, the loop."""
    t0 = time.perf_counter()
    pts = object_points(asset.vertices, asset.faces, cfg.voxel) if points is None else np.asarray(points, float)
    geom = single_object_geometry(asset)
    obstacles = Obstacles.from_parts(asset_parts(asset), cfg.sample_spacing)
    angles = cfg.angle_values
    R0 = grid_frames(cfg.views, np.zeros(1))
    V, A, D = cfg.views, cfg.angles, len(cfg.depths)
    Np = len(pts)
    scores = np.empty((Np, V, A, D), np.float32)
    width = np.empty((Np, V, A, D), np.float32)
    coll = np.empty((Np, V, A, D), bool)
    for i in range(Np):
        out = cells(geom, obstacles, gripper, pts[i], R0, angles, cfg.depths, cfg)
        scores[i], width[i], coll[i] = out["scores"], out["width"], out["collision"]
        if progress is not None:
            progress(1)
    return DenseObjectLabels(points=pts.astype(np.float32), width=width, collision=coll, scores=scores,
                             angles=angles.astype(np.float32), depths=np.asarray(cfg.depths, np.float32),
                             tip_offset=float(gripper.tip_offset), gripper=gripper.name, config=cfg,
                             seconds=time.perf_counter() - t0)


def other_parts(state: SceneState, k: int) -> list[Part]:
    """The convex parts (vertices (Vi, 3) m, faces (Fi, 3)) of every object of ``state`` but ``k``, at their settled
    poses, moved into object k's frame."""
    Tinv = np.linalg.inv(np.asarray(state.T_world_obj[k], float))
    parts = []
    for j, a in enumerate(state.assets):
        if j == k:
            continue
        Tkj = Tinv @ np.asarray(state.T_world_obj[j], float)
        parts.extend((v @ Tkj[:3, :3].T + Tkj[:3, 3], f) for v, f in asset_parts(a))
    return parts


def world_cell_frames(T: np.ndarray, lab: DenseObjectLabels) -> np.ndarray:
    """(V·A, 3, 3) float64: the cells' grasp frames of ``lab`` in the world, its object at pose T (4, 4)."""
    _, V, A, _ = lab.shape
    R0 = grid_frames(V, np.zeros(1))
    return (T[:3, :3][None, None] @ cell_rotations(R0, np.asarray(lab.angles, float))).reshape(V * A, 3, 3)


def scene_collision_masks(labels: Sequence[DenseObjectLabels], state: SceneState, gripper: GripperSpec,
                          cfg: DenseConfig | None = None, *, table: bool = True,
                          progress: Callable[[int], None] | None = None) -> list[np.ndarray]:
    """GraspNet's ``collision_labels``: per object k of a settled scene (``state.assets`` order), (Np_k, V, A, D)
    bool — the cell's hand meets another object's convex parts at its pose, or the table (``table``; the half-space
    below its top within its extent), or the object itself (``labels[k].collision``). labels[k] : the dense labels
    of ``state.assets[k]`` (its object frame, moved by ``state.T_world_obj[k]``); cfg : the collision settings
    (default: ``labels[k].config``); progress : called with 1 per point done. The other objects are tested only
    on the cells neither the object itself nor the table blocks (``hand_hits(known=...)``), and only when some
    other object's part lies within the hand's reach of the point (the oracle
    :func:`labelers.oracles.scene_collision_masks_reference` tests every cell)."""
    tc, th = table_box(state)
    out = []
    for o in scene_objects(labels, state, gripper, cfg):
        mask = o.lab.collision.copy()
        tframes = TableFrames.of(world_cell_frames(o.T, o.lab), o.dep, o.boxes) if table and len(mask) else None
        for i in range(len(mask)):
            p = o.lab.points[i].astype(np.float64)
            if tframes is not None:
                mask[i] |= table_hits_of(o.T[:3, :3] @ p + o.T[:3, 3], tframes, tc, th).reshape(mask.shape[1:])
            if o.others:
                mask[i] = hand_hits(p, o.R0, o.ang, o.dep, o.boxes, o.obstacles, known=mask[i])
            if progress is not None:
                progress(1)
        out.append(mask)
    return out


@dataclass(frozen=True)
class SceneObject:
    """What the scene collision test needs of object k: its labels ``lab``, pose ``T`` (4, 4) world, whether other
    objects exist (``others``) and their convex parts as ``obstacles``, the hand ``boxes``, the grid's base frames
    ``R0`` (V, 3, 3), angles ``ang`` (A,) rad and depths ``dep`` (D,) m."""

    lab: DenseObjectLabels
    T: np.ndarray
    others: bool
    obstacles: Obstacles
    boxes: HandBoxes
    R0: np.ndarray
    ang: np.ndarray
    dep: np.ndarray


def scene_objects(labels: Sequence[DenseObjectLabels], state: SceneState, gripper: GripperSpec,
                  cfg: DenseConfig | None = None) -> list[SceneObject]:
    """One :class:`SceneObject` per object of ``state`` (``labels[k]`` its dense labels; ``cfg`` the collision
    settings, default each label's own): the set-up :func:`scene_collision_masks` and its oracle share."""
    if len(labels) != len(state.assets):
        raise ValueError(f"scene_collision_masks: {len(labels)} label sets for {len(state.assets)} objects")
    out = []
    for k, lab in enumerate(labels):
        c = lab.config if cfg is None else cfg
        parts = other_parts(state, k)
        out.append(SceneObject(lab, np.asarray(state.T_world_obj[k], float), bool(parts),
                               Obstacles.from_parts(parts, c.sample_spacing), HandBoxes.of(gripper, c.approach),
                               grid_frames(lab.shape[1], np.zeros(1)), np.asarray(lab.angles, float),
                               np.asarray(lab.depths, float)))
    return out
