"""World-frame geometry of one scene for the labelers: true meshes, a batched ray caster, surface samples.

The scene mesh is the union of every object's watertight mesh moved to ``T_world_obj`` plus the table
as a solid slab (top face z = 0, ``table_size`` in x and y centred on the workspace centre,
``TABLE_THICKNESS`` deep). Each face knows its object index k (−1 for the table). Ray casts use
Embree through ``embreex`` (the pure-numpy trimesh caster is about 100× slower).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from types import ModuleType

import numpy as np

from graspfactory.factory.core.payloads import SceneState

#: Depth of the table slab below z = 0 used for ray casts and collision, m.
TABLE_THICKNESS = 0.05


def embree_module() -> tuple[ModuleType, type]:
    """(embreex.rtcore_scene, TriangleMesh), imported on first use (a clear error where embreex is missing)."""
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
    except ImportError as e:  # pragma: no cover
        raise ImportError("labelers need embreex for ray casts: pip install embreex") from e
    return rtcore_scene, TriangleMesh


def table_box(state: SceneState) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), half extents (3,)) of the table slab, m, world."""
    c = 0.5 * (np.asarray(state.workspace_min, float) + np.asarray(state.workspace_max, float))
    ts = np.asarray(state.table_size, float)
    return np.array([c[0], c[1], -TABLE_THICKNESS / 2]), np.array([ts[0] / 2, ts[1] / 2, TABLE_THICKNESS / 2])


def _box_mesh(centre: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    v = centre + s * half
    # outward-wound faces of the 8-corner box (index = 4i + 2j + k with i, j, k in {0, 1})
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], np.int32)
    return v, f


def _object_parts(a, parts: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(vertices, faces) per part of asset ``a``, object frame; convex parts re-wound so every face normal points
    away from its part's centroid (a hull's face order is not guaranteed outward)."""
    if parts == "mesh" or not len(a.hulls):
        return [(np.asarray(a.vertices, float), np.asarray(a.faces, np.int64))]
    out = []
    for hv, hf in a.hulls:
        v = np.asarray(hv, float)
        f = np.asarray(hf, np.int64).copy()
        tri = v[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        inward = np.sum(n * (tri.mean(axis=1) - v.mean(axis=0)), axis=1) < 0
        f[inward] = f[inward][:, ::-1]
        out.append((v, f))
    return out


@dataclass(frozen=True)
class RayHits:
    """First hits of a batch of rays. t : (N,) float64 distance (inf = miss); point (N, 3); normal (N, 3)
    unit outward face normal (0 on a miss); obj (N,) int16 object index (−1 table, −2 miss)."""

    t: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    obj: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return np.isfinite(self.t)


class SceneGeometry:
    """True geometry of a :class:`SceneState` in the world frame (see module docstring)."""

    def __init__(self, state: SceneState, parts: str = "mesh") -> None:
        """``parts``: ``"mesh"`` — each object's true (watertight) mesh; ``"hulls"`` — the union of its convex
        parts (``ObjectAsset.hulls``, the shapes FCL and MuJoCo collide; the true mesh where an asset has none),
        each part's faces wound outward."""
        if parts not in ("mesh", "hulls"):
            raise ValueError(f"SceneGeometry parts: got {parts!r}; allowed: mesh, hulls")
        self.state = state
        self.parts = parts
        K = len(state.assets)
        verts, faces, fobj = [], [], []
        off = 0
        self.object_vertices: list[np.ndarray] = []
        for k, a in enumerate(state.assets):
            T = np.asarray(state.T_world_obj[k], float)
            for pv, pf in _object_parts(a, parts):
                v = np.asarray(pv, float) @ T[:3, :3].T + T[:3, 3]
                verts.append(v)
                faces.append(np.asarray(pf, np.int64) + off)
                fobj.append(np.full(len(pf), k, np.int16))
                off += len(v)
            self.object_vertices.append(np.asarray(a.vertices, float) @ T[:3, :3].T + T[:3, 3])
        tc, th = table_box(state)
        tv, tf = _box_mesh(tc, th)
        verts.append(tv)
        faces.append(tf.astype(np.int64) + off)
        fobj.append(np.full(len(tf), -1, np.int16))
        self.vertices = np.concatenate(verts)
        self.faces = np.concatenate(faces)
        self.face_object = np.concatenate(fobj)
        tri = self.vertices[self.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area2 = np.linalg.norm(n, axis=1)
        self.face_area = 0.5 * area2
        self.face_normals = n / np.maximum(area2, 1e-300)[:, None]
        self.num_objects = K
        self.table_centre, self.table_half = tc, th
        self.com = np.array([np.asarray(state.T_world_obj[k], float)[:3, 3] for k in range(K)]).reshape(K, 3)
        self.mass = np.array([a.mass for a in state.assets], float)
        self.friction = np.array([a.friction for a in state.assets], float)

    @cached_property
    def convex(self) -> SceneGeometry:
        """The same scene over the objects' convex parts (``parts="hulls"``): the surfaces finger contacts are
        cast on, so analytic contacts see what FCL and MuJoCo collide."""
        if self.parts == "hulls":
            return self
        return SceneGeometry(self.state, parts="hulls")

    # ------------------------------------------------------------------------------ rays
    @cached_property
    def _rt(self):
        rtcore_scene, TriangleMesh = embree_module()
        scene = rtcore_scene.EmbreeScene()
        TriangleMesh(scene=scene, vertices=self.vertices.astype(np.float32), indices=self.faces.astype(np.int32))
        return scene

    def occluded(self, o: np.ndarray, d: np.ndarray, max_dist: float) -> np.ndarray:
        """(n,) bool: any scene surface on the ray o + t·d, 0 <= t <= max_dist, o and d (n, 3) m world (Embree's
        occlusion query: the same triangles and bounds as :meth:`cast_t`'s first hit, without finding the nearest)."""
        if len(o) == 0:
            return np.zeros(0, bool)
        o = np.ascontiguousarray(o, np.float32).reshape(-1, 3)
        d = np.ascontiguousarray(d, np.float32).reshape(-1, 3)
        g = self._rt.run(o, d, dists=np.full(len(o), max_dist, np.float32), query="OCCLUDED")
        return np.asarray(g) >= 0

    def cast_t(self, origins: np.ndarray, directions: np.ndarray, max_dist: float) -> tuple[np.ndarray, np.ndarray]:
        """Lean first-hit query: (t (N,) float32 with inf on a miss, triangle id (N,) int32 with -1 on a miss).
        origins/directions (N, 3) float32 C-contiguous preferred; 0 <= t <= max_dist."""
        o = np.ascontiguousarray(origins, dtype=np.float32).reshape(-1, 3)
        d = np.ascontiguousarray(directions, dtype=np.float32).reshape(-1, 3)
        if len(o) == 0:
            return np.zeros(0, np.float32), np.zeros(0, np.int32)
        dists = np.full(len(o), max_dist, np.float32)
        r = self._rt.run(o, d, dists=dists, output=1)
        prim = np.asarray(r["primID"], np.int32)
        t = np.asarray(r["tfar"], np.float32)
        t[prim < 0] = np.inf
        return t, prim

    def cast(self, origins: np.ndarray, directions: np.ndarray, max_dist: float | np.ndarray = np.inf) -> RayHits:
        """First hits of rays ``origins + t * directions`` (directions unit, world), 0 <= t <= max_dist."""
        o = np.ascontiguousarray(np.asarray(origins, np.float32).reshape(-1, 3))
        d = np.ascontiguousarray(np.asarray(directions, np.float32).reshape(-1, 3))
        n = len(o)
        if n == 0:
            return RayHits(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int16))
        dists = None
        if np.any(np.isfinite(max_dist)):
            dists = np.ascontiguousarray(np.broadcast_to(np.asarray(max_dist, np.float32), (n,)).copy())
            dists[~np.isfinite(dists)] = 1e30
        r = self._rt.run(o, d, dists=dists, output=1) if dists is not None else self._rt.run(o, d, output=1)
        prim = np.asarray(r["primID"], np.int64)
        hit = prim >= 0
        t = np.where(hit, np.asarray(r["tfar"], np.float64), np.inf)
        normal = np.zeros((n, 3))
        normal[hit] = self.face_normals[prim[hit]]
        obj = np.full(n, -2, np.int16)
        obj[hit] = self.face_object[prim[hit]]
        point = o.astype(np.float64) + np.where(hit, t, 0.0)[:, None] * d.astype(np.float64)
        return RayHits(t, point, normal, obj)

    # ------------------------------------------------------------------------------ surface samples
    def sample_surface(self, n: int, rng: np.random.Generator, *, objects_only: bool = True,
                       objects: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Area-uniform surface points. Returns points (n, 3) float64 m world, outward normals (n, 3),
        object index (n,) int16. ``objects_only`` excludes the table; ``objects`` restricts to those k."""
        w = self.face_area.copy()
        if objects_only:
            w[self.face_object < 0] = 0.0
        if objects is not None:
            w[~np.isin(self.face_object, np.asarray(objects))] = 0.0
        if n <= 0 or w.sum() <= 0:
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int16)
        f = rng.choice(len(w), size=n, p=w / w.sum())
        r1, r2 = rng.random(n), rng.random(n)
        s = np.sqrt(r1)
        tri = self.vertices[self.faces[f]]
        p = (1 - s)[:, None] * tri[:, 0] + (s * (1 - r2))[:, None] * tri[:, 1] + (s * r2)[:, None] * tri[:, 2]
        return p, self.face_normals[f].copy(), self.face_object[f].copy()

    @cached_property
    def dense_samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A fixed dense surface sample (objects and the table near them), about one point per 2 mm²,
        capped at 60k points, used for neighbourhood queries (flatness). Deterministic (seeded by face count)."""
        rng = np.random.default_rng(len(self.faces))
        area = float(self.face_area[self.face_object >= 0].sum())
        n = int(np.clip(area / 2e-6, 2000, 60000))
        return self.sample_surface(n, rng, objects_only=True)

    @cached_property
    def dense_tree(self):
        from scipy.spatial import cKDTree

        return cKDTree(self.dense_samples[0])
