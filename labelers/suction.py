"""Suction labels as SuctionNet-1Billion defines them (seal, wrench, collision; score = seal × wrench), plus
SGSIN's flatness, and suction points sampled on the observed surface.

For a suction point p with outward unit normal n (SuctionNet's "direction"; the cup approaches along −n), the
cup frame has z = n and the rim is a circle of radius r around p in the tangent plane.

**Seal** (suctionnetAPI ``get_smoothness_score``; object-level, on the object's own mesh only). The rim is cut
into ``rim_points`` angular bins (SuctionNet: 72) with a vertex at each bin centre; the vertex height is the
highest surface of the object above that rim position (a ray cast down along −n from above the object, the
continuous limit of SuctionNet's "highest dense-model point of the bin"). A bin with no surface fails. With l0
the ideal polygon edge and l_i the real edge lengths (planar chord plus height step),
``deform = min_i l0 / l_i``; ``fit = exp(−1e5 · mean((s_i − mean s)²))`` (their plane fit has zero x/y columns,
so it fits a constant height); ``seal = fit · deform``. The seal also fails (0) when the object rises more than
5 mm above the tangent plane anywhere inside the rim (centre, a ring at r/2, and the rim itself).

**Wrench** (``get_wrench_score``): a unit mass under gravity 9.8 m/s² along world −z acts at the object's
centroid c (the area-weighted centroid of its surface, what the mean of SuctionNet's dense model points
estimates). In SuctionNet's suction frame (x = n, y = (−n_y, n_x, 0)/‖·‖ or (0, 1, 0) when n is vertical,
z = x × y) the torque τ = (c − p) × F gives ``wrench = 1 − min(max(|τ_y|, |τ_z|) / max_torque, 1)`` with
max_torque = k·r·π, k = 15.6 (0.49 N·m for r = 1 cm). Table points score 0.

**Collision** (``collision_detection``): anything of the scene (objects and table) inside the cylinder of
radius r along +n from ``approach_clearance`` (0.01) to ``approach_length`` (0.1) above p. Objects: rays along
+n from the centre, a ring at r/2 and a ring at 0.95 r over that span; the table slab (top z = 0): analytically,
the cylinder's lowest point below z = 0 within the slab's footprint.

**Fewer rays, same labels.** :func:`suction_scores` casts the 21 flatness samples first and the other 60 rim bins
only where the seal is not already 0, and tests the approach table → axis → rings; the oracle
:func:`labelers.oracles.suction_scores_reference` casts every ray of every point and gives bit-identical values
(tested).

**Score** = seal × wrench, 0 in collision (SuctionNet's evaluation zeroes both). The stored ``seal`` and
``wrench`` columns are the raw label values (SuctionNet keeps seal per object and collision per scene apart).

**Flatness** (SGSIN eqs. 15–17; stored, not in the score) over the surface under the cup (every 6th rim bin,
the r/2 ring and the centre): S1 = mean |⟨n, n_k⟩|; S2 = exp(−PD / 1 mm) with PD the mean distance to their least-squares plane;
``flatness = 0.5·S1 + 0.5·S2``.

**Observed surface.** ``visible_surface_points`` draws area-uniform mesh points and keeps those that at least
one of the scene's cameras sees (in the image, facing the camera, the line of sight unobstructed), true mesh
normals kept; with no views, a top-down view stands in (facing up, nothing above).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from graspfactory.labelers.gripper import SuctionCupSpec
from graspfactory.labelers.scene import SceneGeometry, embree_module, table_box

GRAVITY = 9.8  #: SuctionNet's g (m/s²), unit mass
WRENCH_MASS = 1.0  #: kg; SuctionNet's wrench label uses a unit mass for every object
SEAL_FIT_GAIN = 1e5  #: SuctionNet's fit = exp(−1e5 · mean squared residual of the rim heights)
SEAL_PROTRUDE = 0.005  #: m; object surface this far above the tangent plane inside the rim fails the seal
FLAT_LAMBDA = 0.5
FLAT_DIST = 1e-3
_INNER = 8  # vertices of the r/2 ring used for the protrusion and flatness checks


@dataclass(frozen=True)
class SuctionScores:
    """Per-point scores, all (N,): seal, wrench, flatness, score float64 in [0, 1]; collision bool."""

    seal: np.ndarray
    wrench: np.ndarray
    flatness: np.ndarray
    collision: np.ndarray
    score: np.ndarray


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (N, 3) each spanning the plane orthogonal to each unit normal."""
    n = np.asarray(normals, float)
    ref = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    u = np.cross(n, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(n, u)


def suctionnet_axes(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SuctionNet's suction frame y and z axes (N, 3) for directions x = normals (``batch_viewpoint_to_matrix``)."""
    x = np.asarray(normals, float)
    y = np.stack([-x[:, 1], x[:, 0], np.zeros(len(x))], axis=1)
    ny = np.linalg.norm(y, axis=1)
    y[ny < 1e-12] = [0.0, 1.0, 0.0]
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    return y, np.cross(x, y)


_OBJ_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class _ObjectMeshes:
    """Per-object Embree scenes (the seal is computed on an object's own mesh) and surface centroids."""

    def __init__(self, geom: SceneGeometry) -> None:
        rtcore_scene, TriangleMesh = embree_module()
        self.scenes, self.extent = [], np.zeros(geom.num_objects)
        self.centroid = np.zeros((geom.num_objects, 3))
        for k in range(geom.num_objects):
            sel = geom.face_object == k
            f = geom.faces[sel]
            used, inv = np.unique(f, return_inverse=True)
            v = geom.vertices[used]
            sc = rtcore_scene.EmbreeScene()
            TriangleMesh(scene=sc, vertices=v.astype(np.float32), indices=inv.reshape(-1, 3).astype(np.int32))
            self.scenes.append((sc, np.flatnonzero(sel)))
            self.extent[k] = float(np.linalg.norm(v.max(0) - v.min(0))) if len(v) else 0.0
            a = geom.face_area[sel]
            self.centroid[k] = (a[:, None] * geom.vertices[f].mean(axis=1)).sum(0) / max(a.sum(), 1e-300)

    @staticmethod
    def of(geom: SceneGeometry) -> _ObjectMeshes:
        m = _OBJ_CACHE.get(geom)
        if m is None:
            m = _OBJ_CACHE[geom] = _ObjectMeshes(geom)
        return m

    def cast(self, k: int, o: np.ndarray, d: np.ndarray, max_dist: float) -> tuple[np.ndarray, np.ndarray]:
        """(t (n,) float32, inf on a miss; scene face id (n,), −1 on a miss) against object k's mesh alone."""
        sc, faces = self.scenes[k]
        o = np.ascontiguousarray(o, np.float32)
        d = np.ascontiguousarray(d, np.float32)
        r = sc.run(o, d, dists=np.full(len(o), max_dist, np.float32), output=1)
        prim = np.asarray(r["primID"], np.int64)
        t = np.asarray(r["tfar"], np.float32).copy()
        t[prim < 0] = np.inf
        return t, np.where(prim >= 0, faces[np.maximum(prim, 0)], -1)


def object_centroids(geom: SceneGeometry) -> np.ndarray:
    """(K, 3) area-weighted surface centroids of the objects, m, world (SuctionNet's wrench centre)."""
    return _ObjectMeshes.of(geom).centroid


def wrench_scores(points: np.ndarray, normals: np.ndarray, centre: np.ndarray, max_torque: float) -> np.ndarray:
    """SuctionNet's wrench score (N,) for points/normals (N, 3) world and centres (N, 3) of their objects."""
    y, z = suctionnet_axes(normals)
    F = np.array([0.0, 0.0, -WRENCH_MASS * GRAVITY])
    tau = np.cross(np.asarray(centre, float) - np.asarray(points, float), F)
    tmax = np.maximum(np.abs(np.sum(tau * y, axis=1)), np.abs(np.sum(tau * z, axis=1)))
    return 1.0 - np.minimum(tmax / max_torque, 1.0)


def cup_offsets(cup: SuctionCupSpec) -> tuple[np.ndarray, np.ndarray, int]:
    """Planar offsets (cs, sn) (P,) of the rim bin centres (M, SuctionNet's bin layout), the r/2 ring and the centre."""
    M, r = cup.rim_points, cup.radius
    th = 2 * np.pi * np.arange(M) / M - np.pi + np.pi / M
    ph = 2 * np.pi * (np.arange(_INNER) + 0.5) / _INNER
    cs = np.concatenate([r * np.cos(th), 0.5 * r * np.cos(ph), [0.0]])
    sn = np.concatenate([r * np.sin(th), 0.5 * r * np.sin(ph), [0.0]])
    return cs, sn, M


def seal_heights(geom: SceneGeometry, points: np.ndarray, normals: np.ndarray, object_index: np.ndarray,
                 cup: SuctionCupSpec, u: np.ndarray | None = None, v: np.ndarray | None = None,
                 cols: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Heights s (N, P) m of each point's own object above its tangent plane at the cup offsets of
    :func:`cup_offsets` (the highest surface there; −inf where the object has no surface), and the scene face
    id (N, P) of each hit (−1 on a miss). ``cols`` (C,) int restricts the cast to those offsets: the result is
    then (N, C), column for column bit-identical to the full cast."""
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    if u is None or v is None:
        u, v = tangent_frames(n)
    cs, sn, _ = cup_offsets(cup)
    if cols is not None:
        cs, sn = cs[cols], sn[cols]
    cs32, sn32 = cs.astype(np.float32), sn.astype(np.float32)
    P = len(cs)
    N = len(p)
    s = np.full((N, P), -np.inf)
    prim = np.full((N, P), -1, np.int64)
    oi = np.asarray(object_index, np.int64)
    om = _ObjectMeshes.of(geom)
    valid = (oi >= 0) & (oi < geom.num_objects)
    order = np.flatnonzero(valid)
    order = order[np.argsort(oi[order], kind="stable")]  # rows grouped by object: one pass, no per-object scans
    ks, starts = np.unique(oi[order], return_index=True)
    for k, rows in zip(ks, np.split(order, starts[1:]) if len(order) else [], strict=True):
        probe = om.extent[k] + cup.radius
        n32 = n[rows].astype(np.float32)
        base = (p[rows] + probe * n[rows]).astype(np.float32)
        o = base[:, None, :] + cs32[None, :, None] * u[rows, None, :].astype(np.float32) \
            + sn32[None, :, None] * v[rows, None, :].astype(np.float32)
        t, f = om.cast(int(k), o.reshape(-1, 3), np.repeat(-n32, P, axis=0), 2 * probe)
        s[rows] = (probe - t.astype(np.float64)).reshape(len(rows), P)
        prim[rows] = f.reshape(len(rows), P)
    return s, prim


def seal_from_heights(s: np.ndarray, cup: SuctionCupSpec) -> np.ndarray:
    """SuctionNet's seal (N,) from the heights (N, P) of :func:`seal_heights` (the first ``rim_points`` columns
    are the rim): fit · deform, 0 when a bin is empty or the surface inside the rim rises > 5 mm."""
    M, r = cup.rim_points, cup.radius
    rim = s[:, :M]
    ok = np.all(np.isfinite(rim), axis=1) & ~np.any(s > SEAL_PROTRUDE, axis=1)
    rim = np.where(np.isfinite(rim), rim, 0.0)
    l0 = 2 * r * np.sin(np.pi / M)
    ds = rim - np.roll(rim, -1, axis=1)
    deform = l0 / np.sqrt(l0 * l0 + (ds * ds).max(axis=1))
    fit = np.exp(-SEAL_FIT_GAIN * rim.var(axis=1))
    return np.where(ok, fit * deform, 0.0)


def approach_offsets(cup: SuctionCupSpec) -> tuple[np.ndarray, np.ndarray]:
    """Tangent-plane offsets (cs, sn) (21,) m of the approach rays: the axis, 8 at r/2, 12 at 0.95 r."""
    r = cup.radius
    a1 = 2 * np.pi * np.arange(8) / 8
    a2 = 2 * np.pi * (np.arange(12) + 0.5) / 12
    cs = np.concatenate([[0.0], 0.5 * r * np.cos(a1), 0.95 * r * np.cos(a2)])
    sn = np.concatenate([[0.0], 0.5 * r * np.sin(a1), 0.95 * r * np.sin(a2)])
    return cs, sn


def table_collision(geom: SceneGeometry, p: np.ndarray, n: np.ndarray, cup: SuctionCupSpec) -> np.ndarray:
    """(N,) bool: the approach cylinder enters the table slab (top z = 0): its lowest point (end disc with the
    lower axis end) below the top face within the slab's footprint. Exact, no rays."""
    r, c0, L = cup.radius, cup.approach_clearance, cup.approach_length
    tc, th = table_box(geom.state)
    end = np.where(n[:, 2:3] >= 0, c0, L)
    axis_pt = p + end * n
    horiz = np.stack([n[:, 0] * n[:, 2], n[:, 1] * n[:, 2], -(n[:, 0] ** 2 + n[:, 1] ** 2)], axis=1)
    hn = np.linalg.norm(horiz, axis=1, keepdims=True)
    down = np.where(hn > 1e-9, horiz / np.maximum(hn, 1e-12), 0.0)  # the in-plane direction that goes down most
    low = axis_pt + r * down
    inside = (np.abs(low[:, 0] - tc[0]) <= th[0]) & (np.abs(low[:, 1] - tc[1]) <= th[1])
    return inside & (low[:, 2] < -1e-6) & (low[:, 2] > -2 * th[2] - L)


def approach_origins(p: np.ndarray, n: np.ndarray, u: np.ndarray, v: np.ndarray, cs: np.ndarray, sn: np.ndarray,
                      c0: float) -> np.ndarray:
    """Ray origins (N·Q, 3) float64 m world at the tangent offsets (cs, sn) (Q,), ``c0`` along n above p."""
    return (p[:, None, :] + c0 * n[:, None, :] + cs[None, :, None] * u[:, None, :]
            + sn[None, :, None] * v[:, None, :]).reshape(-1, 3)


def approach_collision(geom: SceneGeometry, points: np.ndarray, normals: np.ndarray, cup: SuctionCupSpec,
                       u: np.ndarray | None = None, v: np.ndarray | None = None) -> np.ndarray:
    """(N,) bool: the scene enters the cylinder of radius r along +n from ``approach_clearance`` to
    ``approach_length`` above each point (SuctionNet's suction collision). Staged, same answer as casting every
    ray: the exact table test first, then the axis ray for the rest, then the two rings only for points whose
    axis is free (occlusion queries)."""
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    if u is None or v is None:
        u, v = tangent_frames(n)
    c0, L = cup.approach_clearance, cup.approach_length
    cs, sn = approach_offsets(cup)
    col = table_collision(geom, p, n, cup)
    for cols in (slice(0, 1), slice(1, None)):
        todo = np.flatnonzero(~col)
        if len(todo) == 0:
            break
        q = len(cs[cols])
        o = approach_origins(p[todo], n[todo], u[todo], v[todo], cs[cols], sn[cols], c0)
        hit = geom.occluded(o, np.repeat(n[todo], q, axis=0), L - c0)
        col[todo] = hit.reshape(len(todo), q).any(axis=1)
    return col


def flatness_columns(cup: SuctionCupSpec) -> np.ndarray:
    """Columns of :func:`cup_offsets` the flatness uses (and the seal's first, cheap stage casts): every 6th rim
    bin, the r/2 ring and the centre."""
    cs, _, M = cup_offsets(cup)
    return np.concatenate([np.arange(0, M, max(1, M // 12)), np.arange(M, len(cs))])


def prepare_points(points, normals, object_index):
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    return p, n, np.asarray(object_index, np.int64)


def finish_scores(geom, p, n, oi, cup, seal, s_sub, prim_sub, collision) -> SuctionScores:
    """Wrench, flatness (from the heights/face ids (N, F) at :func:`flatness_columns`) and score."""
    N = len(p)
    on_obj = (oi >= 0) & (oi < geom.num_objects)
    wrench = np.zeros(N)
    if on_obj.any():
        wrench[on_obj] = wrench_scores(p[on_obj], n[on_obj], object_centroids(geom)[oi[on_obj]], cup.max_torque)
    cs, sn, _ = cup_offsets(cup)
    sub = flatness_columns(cup)
    hit = np.isfinite(s_sub)
    hn = geom.face_normals.astype(np.float32)[np.maximum(prim_sub, 0)]
    dots = np.abs(np.einsum("nkj,nj->nk", hn, n.astype(np.float32))) * hit
    flat = _flatness_cup(dots, np.where(hit, s_sub, 0.0), hit, cs[sub], sn[sub])
    score = np.where(collision, 0.0, seal * wrench)
    return SuctionScores(seal, wrench, flat, collision, score)


def suction_scores(geom: SceneGeometry, points: np.ndarray, normals: np.ndarray, object_index: np.ndarray,
                   cup: SuctionCupSpec) -> SuctionScores:
    """Seal, wrench, flatness, collision and score for N suction points. points (N, 3) m world; normals (N, 3)
    outward; object_index (N,) int (−1 table: all scores 0).

    Same values as the oracle :func:`labelers.oracles.suction_scores_reference` (every ray of every point), with less work: the seal first
    casts only the flatness samples (every 6th rim bin, the r/2 ring, the centre: 21 of 81 rays); a point with an
    empty rim bin or a > 5 mm rise among them has seal 0 whatever the other bins hold, so the other 60 rim bins
    are cast only for the rest. The approach test is staged likewise (:func:`approach_collision`)."""
    p, n, oi = prepare_points(points, normals, object_index)
    N = len(p)
    if N == 0:
        z = np.zeros(0)
        return SuctionScores(z, z, z, np.zeros(0, bool), z)
    u, v = tangent_frames(n)
    M = cup.rim_points
    on_obj = (oi >= 0) & (oi < geom.num_objects)
    sub = flatness_columns(cup)
    s_sub, prim_sub = seal_heights(geom, p, n, oi, cup, u, v, cols=sub)
    rim_sub = sub < M
    cheap_fail = ~np.all(np.isfinite(s_sub[:, rim_sub]), axis=1) | np.any(s_sub > SEAL_PROTRUDE, axis=1)
    seal = np.zeros(N)
    go = np.flatnonzero(on_obj & ~cheap_fail)
    if len(go):
        rest = np.setdiff1d(np.arange(M), sub)
        s_rest, _ = seal_heights(geom, p[go], n[go], oi[go], cup, u[go], v[go], cols=rest)
        s = np.full((len(go), len(cup_offsets(cup)[0])), -np.inf)
        s[:, sub], s[:, rest] = s_sub[go], s_rest
        seal[go] = seal_from_heights(s, cup)
    collision = approach_collision(geom, p, n, cup, u, v)
    return finish_scores(geom, p, n, oi, cup, seal, s_sub, prim_sub, collision)


def visible_mask(geom: SceneGeometry, points: np.ndarray, normals: np.ndarray, T_world_cam: np.ndarray,
                 K: np.ndarray, hw: tuple[int, int], offset: float = 2e-4) -> np.ndarray:
    """(N,) bool: seen by at least one camera (in its image, surface facing it, line of sight free).
    T_world_cam (V, 4, 4) OpenCV cameras; K (3, 3) pixels; hw (H, W). With V = 0 a top-down view stands in
    (normal z > 0 and nothing above the point)."""
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    N = len(p)
    out = np.zeros(N, bool)
    if N == 0:
        return out
    T = np.asarray(T_world_cam, float).reshape(-1, 4, 4)
    if len(T) == 0:
        cand = np.flatnonzero(n[:, 2] > 1e-6)
        t, _ = geom.cast_t(p[cand] + offset * n[cand], np.tile([0.0, 0.0, 1.0], (len(cand), 1)), 10.0)
        out[cand[~np.isfinite(t)]] = True
        return out
    H, W = hw
    for Tw in T:
        todo = np.flatnonzero(~out)
        if len(todo) == 0:
            break
        c = Tw[:3, 3]
        d = c - p[todo]
        q = (p[todo] - c) @ Tw[:3, :3]  # camera frame
        with np.errstate(divide="ignore", invalid="ignore"):
            uu = K[0, 0] * q[:, 0] / q[:, 2] + K[0, 2]
            vv = K[1, 1] * q[:, 1] / q[:, 2] + K[1, 2]
        ok = (q[:, 2] > 0) & (uu >= 0) & (uu < W) & (vv >= 0) & (vv < H) & (np.sum(d * n[todo], axis=1) > 0)
        cand = todo[ok]
        if len(cand) == 0:
            continue
        dist = np.linalg.norm(d[ok], axis=1)
        o = p[cand] + offset * n[cand]
        dd = (c - o) / np.linalg.norm(c - o, axis=1, keepdims=True)
        t, _ = geom.cast_t(o, dd, float(dist.max()))
        out[cand[~(t < dist - 2 * offset)]] = True
    return out


def visible_surface_points(geom: SceneGeometry, n: int, rng: np.random.Generator, T_world_cam: np.ndarray,
                           K: np.ndarray, hw: tuple[int, int], max_rounds: int = 6
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` area-uniform object-surface points that the scene's cameras see (see :func:`visible_mask`):
    points (n, 3) float64 m world, true outward normals (n, 3), object index (n,) int16. Fewer when the visible
    surface is tiny (after ``max_rounds`` rounds of oversampling)."""
    ps, ns, os_ = [], [], []
    got, draw = 0, 4 * n
    for _ in range(max_rounds):
        p, nn, o = geom.sample_surface(draw, rng, objects_only=True)
        if len(p) == 0:
            break
        m = visible_mask(geom, p, nn, T_world_cam, K, hw)
        ps.append(p[m]), ns.append(nn[m]), os_.append(o[m])
        got += int(m.sum())
        if got >= n:
            break
        rate = max(m.mean(), 0.02)
        draw = int(min(50 * n, 1.3 * (n - got) / rate + 16))
    if not ps:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int16)
    return np.concatenate(ps)[:n], np.concatenate(ns)[:n], np.concatenate(os_)[:n].astype(np.int16)


def _flatness_cup(dots: np.ndarray, s: np.ndarray, hit: np.ndarray, cs: np.ndarray, sn: np.ndarray) -> np.ndarray:
    """Flatness from the heights s (N, P) over fixed tangent-plane offsets (cs, sn) (P,) and |⟨n, n_k⟩| (N, P).
    The plane s = a·x + b·y + c is a linear least-squares fit (one fixed hat matrix for rows without misses)."""
    N, P = s.shape
    s1 = dots.sum(axis=1) / P
    A = np.column_stack([cs, sn, np.ones(P)])
    full = hit.all(axis=1)
    mpd = np.full(N, np.inf)
    if full.any():
        coef = s[full] @ np.linalg.pinv(A).T  # (n, 3)
        res = s[full] - coef @ A.T
        mpd[full] = np.abs(res).mean(axis=1) / np.sqrt(1 + coef[:, 0] ** 2 + coef[:, 1] ** 2)
    part = ~full & (hit.sum(axis=1) >= 3)
    if part.any():
        w = hit[part].astype(float)
        sv = np.where(hit[part], s[part], 0.0)
        AtA = np.einsum("np,pi,pj->nij", w, A, A) + 1e-12 * np.eye(3)
        Atb = np.einsum("np,pi,np->ni", w, A, sv)
        coef = np.linalg.solve(AtA, Atb[..., None])[..., 0]
        res = (sv - coef @ A.T) * w
        mpd[part] = np.abs(res).sum(axis=1) / w.sum(axis=1) / np.sqrt(1 + coef[:, 0] ** 2 + coef[:, 1] ** 2)
    s2 = np.exp(-mpd / FLAT_DIST)
    out = FLAT_LAMBDA * s1 + (1 - FLAT_LAMBDA) * s2
    return np.where(hit.sum(axis=1) >= 3, out, 0.0)


def flatness_from_neighbours(n: np.ndarray, pts: np.ndarray, nrm: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """SGSIN flatness for N points from K neighbours each: n (N, 3) unit, pts/nrm (N, K, 3), mask (N, K) bool
    (False = no surface there, which counts as a normal at 90°)."""
    cnt = mask.sum(axis=1)
    w = mask.astype(float)
    dots = np.abs(np.einsum("nkj,nj->nk", np.where(mask[..., None], nrm, 0.0), n))
    s1 = (dots * w).sum(axis=1) / mask.shape[1]  # a neighbour with no surface (a ray miss) counts as 0
    q = np.where(mask[..., None], pts, 0.0)
    mean = q.sum(axis=1) / np.maximum(cnt, 1)[:, None]
    d = (q - mean[:, None, :]) * w[..., None]
    C = np.einsum("nki,nkj->nij", d, d)
    _, vecs = np.linalg.eigh(C)
    plane_n = vecs[:, :, 0]
    pd = np.abs(np.einsum("nkj,nj->nk", d, plane_n))
    mpd = (pd * w).sum(axis=1) / np.maximum(cnt, 1)
    s2 = np.exp(-mpd / FLAT_DIST)
    out = FLAT_LAMBDA * s1 + (1 - FLAT_LAMBDA) * s2
    return np.where(cnt >= 3, out, 0.0)


def flatness_knn(points: np.ndarray, normals: np.ndarray, query: np.ndarray, k: int = 16) -> np.ndarray:
    """SGSIN flatness on an observed cloud: the k nearest cloud points of each query row."""
    from scipy.spatial import cKDTree

    P = np.asarray(points, float)
    Nn = np.asarray(normals, float)
    q = np.asarray(query, np.int64)
    _, idx = cKDTree(P).query(P[q], k=min(k, len(P)))
    idx = idx.reshape(len(q), -1)
    return flatness_from_neighbours(Nn[q], P[idx], Nn[idx], np.ones(idx.shape, bool))


# ------------------------------------------------------------------------- SuctionNet's label files (converters)


def seal_labels(geom: SceneGeometry, points: np.ndarray, normals: np.ndarray, object_index: np.ndarray,
                cup: SuctionCupSpec) -> tuple[np.ndarray, np.ndarray]:
    """SuctionNet's object-level seal labels of N points: (seal (N,) float64, protrusion (N,) bool: the object
    rises more than ``SEAL_PROTRUDE`` above the tangent plane inside the rim, SuctionNet's seal-stage collision).
    points (N, 3) m world, normals (N, 3) outward unit, object_index (N,) the object each point lies on."""
    s, _ = seal_heights(geom, points, normals, object_index, cup)
    return seal_from_heights(s, cup), np.any(s > SEAL_PROTRUDE, axis=1)


def object_scene_labels(geom: SceneGeometry, points: np.ndarray, normals: np.ndarray, k: int,
                        cup: SuctionCupSpec) -> tuple[np.ndarray, np.ndarray]:
    """SuctionNet's scene-level labels of N points on object ``k`` at its pose in the scene: (wrench (N,) float64
    about the object's centroid, approach collision (N,) bool with the scene). points (N, 3) m world, normals
    (N, 3) outward unit."""
    if len(points) == 0:
        return np.zeros(0), np.zeros(0, bool)
    centre = np.broadcast_to(object_centroids(geom)[k], np.shape(points))
    return wrench_scores(points, normals, centre, cup.max_torque), approach_collision(geom, points, normals, cup)
