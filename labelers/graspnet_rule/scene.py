"""One scene as graspnetAPI sees it (:class:`GraspNetScene`: model points, SDFs, scene points) and the verdict of the
whole rule on it (:func:`judge_grasps`, :func:`graspnet_min_friction`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from graspfactory.labelers.graspnet_rule.closure import (
    MeshCaster,
    TipContacts,
    contact_angle,
    fingertip_contacts,
    min_friction_gn,
    quality_from_angle,
)
from graspfactory.labelers.graspnet_rule.grasps import GN_HAND, WIDTH_CLEARANCE, GNGrasps, to_graspnet
from graspfactory.labelers.graspnet_rule.points import hand_point_test, table_points, voxel_down_sample, workspace_crop
from graspfactory.labelers.graspnet_rule.sdf import SdfGrid, sdf_grid, sdf_tip_contacts
from graspfactory.labelers.gripper import GripperSpec

if TYPE_CHECKING:
    from graspfactory.factory.core.payloads import ObjectAsset, SceneState


#: Largest edge of the model surface ``export graspnet`` writes as a model PLY, m (graspnetAPI's model points).
MODEL_EDGE = 0.003

_MODEL_CACHE: dict[str, np.ndarray] = {}
_SDF_CACHE: dict[str, SdfGrid] = {}


def _key(asset: ObjectAsset) -> str:
    return str(getattr(asset, "mesh_hash", "")) or str(id(asset))


def model_surface(vertices: np.ndarray, faces: np.ndarray, edge: float = MODEL_EDGE) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float64 m, faces (F, 3)): the mesh subdivided to edges <= ``edge`` (same shape) — the model
    PLY ``export graspnet`` writes, whose vertices graspnetAPI's evaluator takes as the object's points."""
    import trimesh

    v, f = trimesh.remesh.subdivide_to_size(np.asarray(vertices, float), np.asarray(faces, np.int64), max_edge=edge,
                                            max_iter=12)
    return v, f


def model_points(asset: ObjectAsset) -> np.ndarray:
    """(P, 3) float64 m, object frame: :func:`model_surface`'s vertices voxel-downsampled at 8 mm (graspnetAPI's
    ``voxel_sample_points`` of the model PLY). Cached by mesh hash."""
    k = _key(asset)
    if k not in _MODEL_CACHE:
        _MODEL_CACHE[k] = voxel_down_sample(model_surface(asset.vertices, asset.faces)[0], GN_HAND["MODEL_VOXEL"])
    return _MODEL_CACHE[k]


def model_sdf(asset: ObjectAsset) -> SdfGrid:
    """The asset's dex-net-like SDF (:func:`sdf_grid`, object frame), cached by mesh hash."""
    k = _key(asset)
    if k not in _SDF_CACHE:
        _SDF_CACHE[k] = _disk_cached_sdf(asset)
    return _SDF_CACHE[k]


def _disk_cached_sdf(asset: ObjectAsset) -> SdfGrid:
    """:func:`sdf_grid` of the asset, kept under ``$GRASPFACTORY_CACHE/sdf/`` by mesh hash (about 1M distance queries
    per mesh: seconds, so computed once)."""
    from graspfactory.factory.assets.decompose import default_cache_dir  # the asset layer, only where a cache is kept

    h = str(getattr(asset, "mesh_hash", ""))
    if not h:
        return sdf_grid(asset.vertices, asset.faces)
    path = default_cache_dir() / "sdf" / f"{h}-d100p5.npz"
    if path.is_file():
        try:
            z = np.load(path)
            return SdfGrid(z["values"].astype(np.float64), z["origin"], float(z["res"]))
        except (OSError, ValueError, KeyError):  # a broken cache file: rebuild it
            pass
    g = sdf_grid(asset.vertices, asset.faces)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez_compressed(tmp, values=g.values, origin=g.origin, res=g.res)
        os.replace(tmp, path)
    except OSError:  # a read-only cache is no error
        pass
    return g


class GraspNetScene:
    """graspnetAPI's view of one scene state, world frame: per object its model points and its SDF (or a caster on
    its true mesh, ``contacts="mesh"``); the scene points (every model point, then the 1 m table lattice centred on
    the workspace, as ``export graspnet`` places the table frame)."""

    def __init__(self, state: SceneState, contacts: str = "sdf") -> None:
        if contacts not in ("sdf", "mesh"):
            raise ValueError(f"GraspNet rule contacts: {contacts!r} is not one of: sdf, mesh")
        self.state, self.contacts = state, contacts
        self.models: list[np.ndarray] = []
        self.casters: list[MeshCaster] = []
        for k, a in enumerate(state.assets):
            T = np.asarray(state.T_world_obj[k], float)
            self.models.append(model_points(a) @ T[:3, :3].T + T[:3, 3])
            if contacts == "mesh":
                self.casters.append(MeshCaster(np.asarray(a.vertices, float) @ T[:3, :3].T + T[:3, 3], a.faces))
        self.seg = np.concatenate([np.full(len(m), k, np.int64) for k, m in enumerate(self.models)]) \
            if self.models else np.zeros(0, np.int64)
        self.model_cloud = np.concatenate(self.models) if self.models else np.zeros((0, 3))
        centre = 0.5 * (np.asarray(state.workspace_min, float) + np.asarray(state.workspace_max, float))
        T_world_table = np.eye(4)
        T_world_table[:2, 3] = centre[:2]
        self.table = table_points(T_world_table)
        self.scene_points = np.concatenate([self.model_cloud, self.table])
        self._tree = None

    def assign(self, t: np.ndarray) -> np.ndarray:
        """(N,) int64 object of the nearest model point to each grasp point t (N, 3) (−1 without objects)."""
        if len(self.model_cloud) == 0:
            return np.full(len(t), -1, np.int64)
        if self._tree is None:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.model_cloud)
        _, idx = self._tree.query(np.asarray(t, float).reshape(-1, 3))
        return self.seg[idx]

    def tip_contacts(self, k: int, g: GNGrasps) -> TipContacts:
        """dex-net's fingertip contacts of grasps g (world) on object k."""
        if self.contacts == "mesh":
            return fingertip_contacts(self.casters[k], g)
        return sdf_tip_contacts(model_sdf(self.state.assets[k]), g, self.state.T_world_obj[k])


@dataclass(frozen=True)
class GraspNetVerdict:
    """Per grasp (N,): collision, empty (GraspNet's point hand), score (graspnetAPI's quality: least listed μ in
    closure, −1 wrong), alpha (friction-cone angle, rad; inf where not judged or no contacts)."""

    collision: np.ndarray
    empty: np.ndarray
    score: np.ndarray
    alpha: np.ndarray

    @property
    def good(self) -> np.ndarray:
        """(N,) bool: graspnetAPI calls the grasp right at some μ of its list."""
        return ~self.collision & ~self.empty & (self.score > 0)


def judge_grasps(scene: GraspNetScene, g: GNGrasps, obj: np.ndarray) -> GraspNetVerdict:
    """GraspNet's rule (module docstring) for grasps ``g`` (world) assigned to objects ``obj`` (N,) (−1: none,
    judged wrong): per object the scene points in its box ± 5 cm against the hand, then dex-net's force closure."""
    N = len(g)
    obj = np.asarray(obj, np.int64)
    col = np.zeros(N, bool)
    empty = np.ones(N, bool)
    q = np.full(N, -1.0)
    alpha = np.full(N, np.inf)
    for k in np.unique(obj[obj >= 0]):
        rows = np.flatnonzero(obj == k)
        gk = g.take(rows)
        c, inner = hand_point_test(workspace_crop(scene.scene_points, scene.models[k]), gk)
        e = inner < GN_HAND["EMPTY_POINTS"]
        col[rows], empty[rows] = c, e
        ok = ~c & ~e
        if ok.any():
            tc = scene.tip_contacts(int(k), gk.take(np.flatnonzero(ok)))
            a = contact_angle(tc.points, tc.normals)
            a[~tc.found] = np.inf
            alpha[rows[ok]] = a
            q[rows[ok]] = quality_from_angle(a)
    return GraspNetVerdict(col, empty, q, alpha)


def graspnet_min_friction(state: SceneState, gripper: GripperSpec, position: np.ndarray, R: np.ndarray, width: np.ndarray,
                          contacts: np.ndarray, object_index: np.ndarray,
                          clearance: float = WIDTH_CLEARANCE) -> np.ndarray:
    """(N,) float64 μ* of labelled grasps by GraspNet's rule, as ``export graspnet`` hands them to graspnetAPI: centred
    on their contacts (along the closing axis), GraspNet's fingertips at ours, width + 2·``clearance``; dex-net's
    fingertip line on the SDF of ``object_index``'s true mesh; μ* = tan α (inf without both contacts or object).
    position (N, 3) m world, R (N, 3, 3), width (N,) m, contacts (N, 2, 3) m (NaN unknown), object_index (N,)."""
    P = np.asarray(position, float).reshape(-1, 3).copy()
    Rm = np.asarray(R, float).reshape(-1, 3, 3)
    c = np.asarray(contacts, float).reshape(-1, 2, 3)
    ok = np.all(np.isfinite(c), axis=(1, 2))
    x = Rm[:, :, 0]
    mid = np.where(ok[:, None], c.mean(axis=1), P)
    P += np.sum((mid - P) * x, axis=1)[:, None] * x
    g = to_graspnet(P, Rm, width, gripper, clearance=clearance)
    obj = np.asarray(object_index, np.int64)
    mu = np.full(len(P), np.inf)
    for k in np.unique(obj[obj >= 0]):
        rows = np.flatnonzero(obj == k)
        tc = sdf_tip_contacts(model_sdf(state.assets[int(k)]), g.take(rows), state.T_world_obj[int(k)])
        a = contact_angle(tc.points, tc.normals)
        a[~tc.found] = np.inf
        mu[rows] = min_friction_gn(a)
    return mu
