"""The dense labels' acceleration structures: what a hand is tested against (:class:`Obstacles`: surface samples of
convex parts, the voxels deep inside each part (:class:`PartGrid`), the samples grouped in cubes (:class:`Clusters`))
and the hand itself (:class:`HandBoxes`). All in metres, in the frame of the object the labels are of."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from graspfactory.labelers.collision import swept_boxes
from graspfactory.labelers.gripper import GripperSpec

#: Edge of the cubes the obstacle samples are grouped in for :func:`kernel.hand_hits`' culling, m.
CLUSTER_EDGE = 0.008


def subdivide(vertices: np.ndarray, faces: np.ndarray, edge: float) -> np.ndarray:
    """(n, 3) float64 m: the vertices of the mesh (vertices (V, 3), faces (F, 3)) subdivided to edges <= ``edge`` m."""
    import trimesh

    v, _ = trimesh.remesh.subdivide_to_size(np.asarray(vertices, float), np.asarray(faces, np.int64),
                                            max_edge=edge, max_iter=16)
    return np.asarray(v, float)


#: A part's surface sample within this of another part (on the faces where parts meet, or inside it) is dropped, m.
INTERFACE_TOL = 5e-4


def _planes(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals (F, 3) and offsets (F,) of a convex part's faces (inside: n·x <= offset)."""
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ln = np.linalg.norm(n, axis=1)
    keep = ln > 1e-12
    n = n[keep] / ln[keep, None]
    c = tri[keep].mean(axis=1)
    n = np.where((np.sum(n * (c - v.mean(axis=0)), axis=1) < 0)[:, None], -n, n)
    return n, np.sum(n * c, axis=1)


@dataclass(frozen=True, eq=False)
class PartGrid:
    """Voxels certainly inside one convex part: ``occ[i, j, k]`` for the cube at ``origin + (i, j, k)·h``."""

    origin: np.ndarray
    h: float
    occ: np.ndarray

    @staticmethod
    def of(v: np.ndarray, f: np.ndarray, h: float) -> PartGrid:
        n, b = _planes(v, f)
        lo = v.min(axis=0)
        shape = np.maximum(np.ceil((v.max(axis=0) - lo) / h).astype(int), 1)
        idx = np.indices(shape).reshape(3, -1).T
        centres = lo + (idx + 0.5) * h
        occ = np.zeros(len(centres), bool)
        margin = -0.5 * np.sqrt(3.0) * h  # the whole voxel inside: its centre deeper than its half diagonal
        for i in range(0, len(centres), 4096):
            occ[i:i + 4096] = np.max(centres[i:i + 4096] @ n.T - b, axis=1) < margin
        return PartGrid(lo, h, occ.reshape(shape))

    def contains(self, x: np.ndarray) -> np.ndarray:
        i = np.floor((x - self.origin) / self.h).astype(np.int64)
        ok = np.all((i >= 0) & (i < np.array(self.occ.shape)), axis=1)
        out = np.zeros(len(x), bool)
        out[ok] = self.occ[i[ok, 0], i[ok, 1], i[ok, 2]]
        return out


@dataclass(frozen=True, eq=False)
class Clusters:
    """Samples grouped by cube: cube i holds ``samples[order[starts[i]:starts[i] + counts[i]]]``, all within
    ``radii[i]`` (float32 m, + 1e-6) of ``centres[i]`` (float32 m, the cube's centre)."""

    order: np.ndarray
    starts: np.ndarray
    counts: np.ndarray
    centres: np.ndarray
    radii: np.ndarray

    @staticmethod
    def of(samples: np.ndarray, edge: float) -> Clusters:
        X = np.asarray(samples, np.float32)
        if not len(X):
            z = np.zeros(0, np.int64)
            return Clusters(z, z, z, np.zeros((0, 3), np.float32), np.zeros(0, np.float32))
        key = np.floor(X.astype(np.float64) / edge).astype(np.int64)
        uk, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        inv = inv.reshape(-1)
        order = np.argsort(inv, kind="stable")
        starts = np.cumsum(counts) - counts
        centres = ((uk + 0.5) * edge).astype(np.float32)
        d = np.linalg.norm(X - centres[inv], axis=1)
        radii = np.zeros(len(uk), np.float32)
        np.maximum.at(radii, inv, d.astype(np.float32))
        return Clusters(order, starts, counts, centres, radii + np.float32(1e-6))


@dataclass(frozen=True, eq=False)
class Obstacles:
    """What a hand is tested against, in one frame: surface samples of convex parts and their deep insides.

    samples : (M, 3) float32 m, vertices of the parts' surfaces subdivided to edges <= spacing, without those on or
        inside another part (where CoACD parts meet: a box holding one also meets the outer surface, which its
        samples show, or lies inside the object, which ``grids`` show).
    grids : per part, the voxels (edge ``spacing``) certainly inside it.
    """

    samples: np.ndarray
    grids: tuple[PartGrid, ...]

    @staticmethod
    def from_parts(parts: Sequence[tuple[np.ndarray, np.ndarray]], spacing: float,
                   T: np.ndarray | None = None) -> Obstacles:
        """Obstacles of convex parts (vertices (Vi, 3), faces (Fi, 3)), moved by ``T`` (4, 4) when given."""
        vs, samples, grids = [], [], []
        for v, f in parts:
            v = np.asarray(v, float)
            if T is not None:
                v = v @ T[:3, :3].T + T[:3, 3]
            f = np.asarray(f, np.int64)
            vs.append(v)
            samples.append(subdivide(v, f, spacing))
            grids.append(PartGrid.of(v, f, spacing))
        if not samples:
            return Obstacles(np.zeros((0, 3), np.float32), ())
        if len(vs) > 1:  # drop the samples on or inside another part (the faces where parts meet)
            planes = [_planes(v, np.asarray(f, np.int64)) for v, (_, f) in zip(vs, parts, strict=True)]
            lo = [v.min(axis=0) - INTERFACE_TOL for v in vs]
            hi = [v.max(axis=0) + INTERFACE_TOL for v in vs]
            for i in range(len(samples)):
                sm = samples[i]
                inner = np.zeros(len(sm), bool)
                for j, (n, b) in enumerate(planes):
                    if j == i or np.any(lo[j] > hi[i]) or np.any(hi[j] < lo[i]):
                        continue
                    cand = np.flatnonzero(np.all((sm > lo[j]) & (sm < hi[j]), axis=1) & ~inner)
                    for c0 in range(0, len(cand), 2048):
                        c = cand[c0:c0 + 2048]
                        inner[c] = np.max(sm[c] @ n.T - b, axis=1) < INTERFACE_TOL
                samples[i] = sm[~inner]
        return Obstacles(np.concatenate(samples).astype(np.float32), tuple(grids))

    @cached_property
    def clusters(self) -> Clusters:
        """The samples grouped in cubes of edge :data:`CLUSTER_EDGE` (built once, for :func:`kernel.hand_hits`)."""
        return Clusters.of(self.samples, CLUSTER_EDGE)

    def contains(self, x: np.ndarray) -> np.ndarray:
        """(N,) bool: points x (N, 3) deep inside some part (in a voxel wholly inside it; points nearer than about
        1.7 × spacing to a part's surface read False — a box centred there meets the surface, which the samples
        show)."""
        out = np.zeros(len(x), bool)
        if len(x) == 0:
            return out
        lo, hi = x.min(axis=0), x.max(axis=0)
        for g in self.grids:
            if np.any(hi < g.origin) or np.any(lo > g.origin + g.h * np.array(g.occ.shape)):
                continue  # no query point in this part's box
            out |= g.contains(x)
        return out


@dataclass(frozen=True)
class HandBoxes:
    """The hand's boxes for the dense test, grasp frame with the origin at the *reference point* of a depth-0 cell.

    half : (B, 3) half extents; centre : (B, 3) centres for a cell of depth 0 (add ``depth`` to z), m.
    """

    half: np.ndarray
    centre: np.ndarray

    @staticmethod
    def of(gripper: GripperSpec, approach: float = 0.0) -> HandBoxes:
        h, c = swept_boxes(gripper, gripper.max_opening, approach)
        c = c.copy()
        c[:, 2] -= gripper.tip_offset  # centre = point + (depth − tip_offset)·z
        return HandBoxes(h, c)

    @property
    def reach(self) -> float:
        """Largest distance of a box point from the reference point at the largest GraspNet depth (0.04 m) +
        margin, m: samples farther than this from the point cannot be inside a box."""
        corner = np.abs(self.centre) + self.half
        corner[:, 2] = np.maximum(np.abs(self.centre[:, 2] - self.half[:, 2]), np.abs(self.centre[:, 2] + self.half[:, 2]))
        return float(np.linalg.norm(corner, axis=1).max())
