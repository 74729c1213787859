"""Grasp candidate samplers: pure, seeded functions, arrays in and arrays out.

Every sampler returns a :class:`Candidates` batch of grasp frames (see :mod:`factory.core.frames`:
origin = grasp centre, +z approach, +x closing) in the world frame. They take surface points and
outward normals, so they run on true meshes (points from :meth:`SceneGeometry.sample_surface`, for
labels) and on observed clouds (``PointCloud.points/normals``, for analytic baselines) alike.

Depth convention: a candidate's *depth* is how far the fingertips reach past the reference point
along the approach axis: ``tip = point + depth * z`` and ``centre = tip - tip_offset * z``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from graspfactory.factory.core.frames import frame_from_axes
from graspfactory.factory.core.payloads import Sampler
from graspfactory.factory.core.registry import Registry

if TYPE_CHECKING:
    from graspfactory.labelers.gripper import GripperSpec


class SamplerSettings(Protocol):
    """What a sampler registration reads of the spec (``labelers.spec.SamplerSpec``, which imports this module for
    the registry, so it is named here by its fields)."""

    type: str
    surface: str
    points: int
    yaws: int
    depth: tuple[float, float]
    keep: str
    pairs: int
    mu: float
    rolls: int
    views: int
    angles: int
    depths: tuple[float, ...]


@dataclass(frozen=True)
class Candidates:
    """A batch of N grasp candidates, world frame.

    position : (N, 3) float64 m, grasp centre.   R : (N, 3, 3) float64, columns (x closing, y, z approach).
    point_index : (N,) int64, row of the input point the candidate came from.
    yaw_index : (N,) int64, index of the yaw / in-plane angle (−1 where not applicable).
    object_index : (N,) int16, object of the input point (−1 unknown).
    sampler : Sampler enum value.
    """

    position: np.ndarray
    R: np.ndarray
    point_index: np.ndarray
    yaw_index: np.ndarray
    object_index: np.ndarray
    sampler: int

    def __len__(self) -> int:
        return int(self.position.shape[0])

    def take(self, idx: np.ndarray) -> Candidates:
        return Candidates(self.position[idx], self.R[idx], self.point_index[idx], self.yaw_index[idx],
                          self.object_index[idx], self.sampler)


@dataclass(frozen=True)
class SamplerType:
    """A registered grasp sampler: the function, and what the ``labels.grasps.sampler`` spec reads for it.

    fn : ``fn(points, normals, rng, *, object_index, **arguments) -> Candidates`` (calling the entry calls it).
    keys : the spec keys of this type besides ``type`` (``labelers.spec.SamplerSpec`` fields); the spec parser
        accepts exactly these, ``SamplerSpec.to_dict`` writes exactly these.
    defaults : ``SamplerSpec`` fields whose default is different for this type.
    pool : ``pool(spec) -> int``, how many reference points ``run_labels`` draws for a spec.
    arguments : ``arguments(spec, gripper, n, cast) -> dict``, the keyword arguments of ``fn`` for a spec, when
        ``n`` reference points were drawn; ``cast`` is the true-mesh ray caster (None on a cloud).
    """

    fn: Callable[..., Candidates]
    keys: tuple[str, ...]
    pool: Callable[[SamplerSettings], int]
    arguments: Callable[[SamplerSettings, GripperSpec, int, Callable | None], dict[str, Any]]
    defaults: Mapping[str, Any] = field(default_factory=dict)

    def __call__(self, *args: Any, **kwargs: Any) -> Candidates:
        return self.fn(*args, **kwargs)


#: Grasp samplers by the spec's ``labels.grasps.sampler.type``. Adding one is one :func:`sampler` registration.
SAMPLERS: Registry[SamplerType] = Registry("grasp sampler")


def sampler(name: str, *, keys: tuple[str, ...], pool: Callable[[SamplerSettings], int],
            arguments: Callable[[SamplerSettings, GripperSpec, int, Callable | None], dict[str, Any]],
            defaults: Mapping[str, Any] | None = None) -> Callable[[Callable[..., Candidates]], Callable[..., Candidates]]:
    """Decorator: register ``fn`` in :data:`SAMPLERS` under ``name`` (see :class:`SamplerType`); returns ``fn``."""

    def deco(fn: Callable[..., Candidates]) -> Callable[..., Candidates]:
        SAMPLERS.add(name, SamplerType(fn, tuple(keys), pool, arguments, dict(defaults or {})))
        return fn

    return deco


def _reference_closing(z: np.ndarray) -> np.ndarray:
    """VGN's yaw-0 closing axis: VGN builds x from world x (world y where the approach is parallel to x within
    VGN's ``isclose(|x·z|, 1, 1e-4)``), y = z × x, and the Panda fingers close along that y. Our closing axis is
    x, so the reference is z × (world x or y): our yaw θ is VGN's yaw θ (same hand pose, same fingers)."""
    ref = np.tile(np.array([1.0, 0.0, 0.0]), (len(z), 1))
    near = np.isclose(np.abs(z[:, 0]), 1.0, rtol=1e-4)
    ref[near] = [0.0, 1.0, 0.0]
    return np.cross(z, ref)


def rotate_about_z(R: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotate frames R (N, 3, 3) about their own z axis by angles (N,) rad."""
    c, s = np.cos(angles), np.sin(angles)
    Rz = np.zeros((len(angles), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    return R @ Rz


@sampler("surface_normal", keys=("surface", "points", "yaws", "depth", "keep"), pool=lambda s: max(4 * s.points, 256),
         arguments=lambda s, g, n, cast: dict(n_points=s.points, yaws=s.yaws, depth=s.depth, tip_offset=g.tip_offset))
def sample_surface_normal(points: np.ndarray, normals: np.ndarray, rng: np.random.Generator, *,
                          n_points: int = 120, yaws: int = 6, depth: tuple[float, float] = (-0.005, 0.055),
                          tip_offset: float = 0.0, object_index: np.ndarray | None = None,
                          min_normal_z: float = -0.1) -> Candidates:
    """VGN-style: pick ``n_points`` surface points whose normal has z > ``min_normal_z``, approach along
    the inward normal, fingertip depth ~ U(depth), and ``yaws`` angles over [0, π] inclusive
    (``np.linspace(0, π, yaws)``, as VGN, so 0 and π are both tried). Yaw 0 closes along VGN's yaw-0 finger
    axis (:func:`_reference_closing`), so yaw j here is VGN's yaw j. VGN's recipe samples the fused cloud
    (``surface: cloud`` in the vgn specs). Rows are point-major:
    row = i * yaws + j. points/normals : (M, 3) world, normals outward unit."""
    points = np.asarray(points, float)
    normals = np.asarray(normals, float)
    ok = np.flatnonzero(normals[:, 2] > min_normal_z) if len(points) else np.zeros(0, int)
    if len(ok) == 0 or n_points <= 0:
        return _empty(Sampler.SURFACE_NORMAL)
    pick = ok[rng.integers(0, len(ok), size=n_points)]
    d = rng.uniform(depth[0], depth[1], size=n_points)
    z = -normals[pick]
    R0 = frame_from_axes(z, _reference_closing(z))
    angles = np.linspace(0.0, np.pi, yaws) if yaws > 1 else np.zeros(1)
    R = rotate_about_z(np.repeat(R0, yaws, axis=0), np.tile(angles, n_points))
    centre = points[pick] + (d - tip_offset)[:, None] * z
    obj = _obj(object_index, pick)
    return Candidates(np.repeat(centre, yaws, axis=0), R, np.repeat(pick, yaws), np.tile(np.arange(yaws), n_points),
                      np.repeat(obj, yaws), int(Sampler.SURFACE_NORMAL))


def cone_directions(axis: np.ndarray, half_angle: float, rng: np.random.Generator) -> np.ndarray:
    """Unit directions uniform in the solid cone of ``half_angle`` rad around unit ``axis`` (N, 3)."""
    n = len(axis)
    cos_t = rng.uniform(np.cos(half_angle), 1.0, size=n)
    phi = rng.uniform(0, 2 * np.pi, size=n)
    sin_t = np.sqrt(1 - cos_t**2)
    a = np.asarray(axis, float)
    ref = np.where(np.abs(a[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    u = np.cross(a, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(a, u)
    return cos_t[:, None] * a + (sin_t * np.cos(phi))[:, None] * u + (sin_t * np.sin(phi))[:, None] * v


def antipodal_pairs(p1: np.ndarray, n1: np.ndarray, cast: Callable, rng: np.random.Generator, *, mu: float = 0.5,
                    max_width: float = 0.08, offset: float = 1e-5) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                              np.ndarray]:
    """Antipodal pairs on a mesh: from each surface point p1 (outward normal n1) cast a ray inward inside
    the friction cone and take its exit point p2 (normal n2). Keep pairs whose contact line lies inside
    both cones of half-angle atan(mu) and whose width is <= max_width.

    cast : ``cast(origins, dirs, max_dist) -> RayHits`` (e.g. ``SceneGeometry.cast``); the ray starts just
    inside the surface, so its first hit is the far side of the same solid.
    Returns (keep index into p1 (M,), p2 (M, 3), n2 (M, 3), width (M,)).
    """
    half = float(np.arctan(mu))
    d = cone_directions(-np.asarray(n1, float), half, rng)
    h = cast(p1 + offset * d, d, max_width + offset)
    p2, n2 = h.point, h.normal
    line = p2 - p1
    w = np.linalg.norm(line, axis=1)
    u = line / np.maximum(w, 1e-12)[:, None]
    cos_half = np.cos(half)
    ok = h.hit & (w > 1e-4) & (w <= max_width)
    ok &= (np.sum(u * -n1, axis=1) >= cos_half) & (np.sum(-u * -n2, axis=1) >= cos_half)
    keep = np.flatnonzero(ok)
    return keep, p2[keep], n2[keep], w[keep]


@sampler("antipodal", keys=("surface", "pairs", "mu", "rolls", "depth"), defaults={"depth": (0.0, 0.02)},
         pool=lambda s: max(8 * s.pairs, 512),
         arguments=lambda s, g, n, cast: dict(cast=cast, n_pairs=s.pairs, mu=s.mu, rolls=s.rolls, depth=s.depth,
                                              tip_offset=g.tip_offset, max_width=g.max_opening))
def sample_antipodal(points: np.ndarray, normals: np.ndarray, rng: np.random.Generator, *, cast: Callable | None = None,
                     n_pairs: int = 200, mu: float = 0.5, rolls: int = 4, depth: tuple[float, float] = (0.0, 0.02),
                     tip_offset: float = 0.0, max_width: float = 0.08, object_index: np.ndarray | None = None,
                     max_tries: int = 8) -> Candidates:
    """Antipodal pairs (inside the friction cone of ``mu``), each turned into ``rolls`` grasps that share the
    closing line (x = p1 → p2) and differ by approach direction about it (random start, evenly spaced).
    The centre sits on the contact line's midpoint shifted so the fingertips reach ``depth`` past it.

    With ``cast`` (a mesh ray caster) pairs come from rays through the solid; without it (an observed
    cloud) p2 is searched among the cloud points (KD-tree within ``max_width``)."""
    points = np.asarray(points, float)
    normals = np.asarray(normals, float)
    if len(points) == 0 or n_pairs <= 0:
        return _empty(Sampler.ANTIPODAL)
    got_i, got_p2 = [], []
    n_have = 0
    for _ in range(max_tries):
        idx = rng.integers(0, len(points), size=max(2 * (n_pairs - n_have), 16))
        if cast is not None:
            keep, p2, _, _ = antipodal_pairs(points[idx], normals[idx], cast, rng, mu=mu, max_width=max_width)
        else:
            keep, p2 = _cloud_pairs(points, normals, idx, mu, max_width, rng)
        got_i.append(idx[keep])
        got_p2.append(p2)
        n_have += len(keep)
        if n_have >= n_pairs:
            break
    i1 = np.concatenate(got_i)[:n_pairs]
    p2 = np.concatenate(got_p2)[:n_pairs]
    if len(i1) == 0:
        return _empty(Sampler.ANTIPODAL)
    p1 = points[i1]
    x = p2 - p1
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    mid = 0.5 * (p1 + p2)
    m = len(i1)
    # an approach direction orthogonal to x, then `rolls` turns about x
    ref = np.where(np.abs(x[:, 2:3]) < 0.9, [[0, 0, -1.0]], [[1.0, 0, 0]])
    z0 = ref - np.sum(ref * x, axis=1, keepdims=True) * x
    z0 /= np.linalg.norm(z0, axis=1, keepdims=True)
    y0 = np.cross(z0, x)
    start = rng.uniform(0, 2 * np.pi, size=m)
    ang = (start[:, None] + np.arange(rolls)[None, :] * (2 * np.pi / rolls)).ravel()
    xr = np.repeat(x, rolls, axis=0)
    z = np.repeat(z0, rolls, axis=0) * np.cos(ang)[:, None] + np.repeat(y0, rolls, axis=0) * np.sin(ang)[:, None]
    R = np.stack([xr, np.cross(z, xr), z], axis=-1)
    d = rng.uniform(depth[0], depth[1], size=m * rolls)
    centre = np.repeat(mid, rolls, axis=0) + (d - tip_offset)[:, None] * z
    obj = _obj(object_index, i1)
    return Candidates(centre, R, np.repeat(i1, rolls), np.tile(np.arange(rolls), m), np.repeat(obj, rolls),
                      int(Sampler.ANTIPODAL))


def _cloud_pairs(points, normals, idx, mu, max_width, rng):
    from scipy.spatial import cKDTree

    tree = cKDTree(points)
    cos_half = np.cos(np.arctan(mu))
    keep, p2s = [], []
    nbrs = tree.query_ball_point(points[idx], r=max_width)
    for j, (i, nb) in enumerate(zip(idx, nbrs, strict=True)):
        nb = np.asarray(nb)
        if len(nb) < 2:
            continue
        line = points[nb] - points[i]
        w = np.linalg.norm(line, axis=1)
        u = line / np.maximum(w, 1e-12)[:, None]
        ok = (w > 2e-3) & (u @ -normals[i] >= cos_half) & (np.sum(u * normals[nb], axis=1) >= cos_half)
        if ok.any():
            cand = nb[ok]
            keep.append(j)
            p2s.append(points[cand[rng.integers(0, len(cand))]])
    return np.asarray(keep, int), (np.asarray(p2s) if p2s else np.zeros((0, 3)))


def fibonacci_views(n: int) -> np.ndarray:
    """(n, 3) unit vectors on GraspNet's Fibonacci lattice: z_i = (2i+1)/n − 1, φ = (√5 − 1)/2."""
    i = np.arange(n)
    phi = (np.sqrt(5) - 1) / 2
    zz = (2 * i + 1) / n - 1
    r = np.sqrt(np.clip(1 - zz**2, 0, 1))
    return np.stack([r * np.cos(2 * np.pi * i * phi), r * np.sin(2 * np.pi * i * phi), zz], axis=1)


def graspnet_frames(views: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Grasp frames (V·A, 3, 3), view-major, for approach = −view and GraspNet's in-plane convention
    (closing axis starts at the horizontal (−a_y, a_x, 0), or world y when degenerate, then turns by angle
    about the approach). Columns in our frame: x closing (GraspNet y), y (GraspNet z), z approach (GraspNet x)."""
    a = -np.asarray(views, float)
    c = np.stack([-a[:, 1], a[:, 0], np.zeros(len(a))], axis=1)
    bad = np.linalg.norm(c, axis=1) < 1e-9
    c[bad] = [0.0, 1.0, 0.0]
    R0 = frame_from_axes(a, c)
    V, A = len(a), len(angles)
    return rotate_about_z(np.repeat(R0, A, axis=0), np.tile(np.asarray(angles, float), V))


@sampler("grid", keys=("surface", "points", "views", "angles", "depths"), defaults={"points": 64}, pool=lambda s: s.points,
         arguments=lambda s, g, n, cast: dict(n_points=n, views=s.views, angles=s.angles, depths=s.depths,
                                              tip_offset=g.tip_offset, point_index=np.arange(n)))
def sample_grid(points: np.ndarray, normals: np.ndarray | None, rng: np.random.Generator, *, n_points: int = 64,
                views: int = 60, angles: int = 12, depths: tuple[float, ...] = (0.01, 0.02, 0.03, 0.04),
                tip_offset: float = 0.0, object_index: np.ndarray | None = None,
                point_index: np.ndarray | None = None) -> Candidates:
    """GraspNet-style grid around points: ``views`` Fibonacci views × ``angles`` in-plane angles over [0, π)
    × ``depths``. Rows are point-major, then view, angle, depth. ``point_index`` picks the points explicitly
    (otherwise ``n_points`` are drawn without replacement when possible)."""
    points = np.asarray(points, float)
    if point_index is None:
        if len(points) == 0 or n_points <= 0:
            return _empty(Sampler.GRID)
        point_index = rng.choice(len(points), size=n_points, replace=len(points) < n_points)
    pi = np.asarray(point_index, np.int64)
    Rva = graspnet_frames(fibonacci_views(views), np.arange(angles) * np.pi / angles)  # (V*A, 3, 3)
    D = len(depths)
    G = len(Rva) * D
    R = np.tile(np.repeat(Rva, D, axis=0), (len(pi), 1, 1))
    dep = np.tile(np.asarray(depths, float), len(Rva) * len(pi))
    p = np.repeat(points[pi], G, axis=0)
    centre = p + (dep - tip_offset)[:, None] * R[:, :, 2]
    yaw = np.tile(np.repeat(np.tile(np.arange(angles), views), D), len(pi))
    obj = _obj(object_index, pi)
    return Candidates(centre, R, np.repeat(pi, G), yaw, np.repeat(obj, G), int(Sampler.GRID))


def _obj(object_index: np.ndarray | None, pick: np.ndarray) -> np.ndarray:
    if object_index is None:
        return np.full(len(pick), -1, np.int16)
    return np.asarray(object_index, np.int16)[pick]


def _empty(s: Sampler) -> Candidates:
    return Candidates(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64),
                      np.zeros(0, np.int16), int(s))


def widest_run_middle(success: np.ndarray) -> int:
    """VGN's rule: index of the middle of the widest run of consecutive ``True`` (no wrap-around);
    −1 when none. success : (k,) bool."""
    s = np.asarray(success, bool)
    best, best_len, i = -1, 0, 0
    while i < len(s):
        if s[i]:
            j = i
            while j < len(s) and s[j]:
                j += 1
            if j - i > best_len:
                best, best_len = i, j - i
            i = j
        else:
            i += 1
    return -1 if best < 0 else best + (best_len - 1) // 2
