"""Collision of the open hand with the scene, and the contacts its fingers make when they close.

Collision (:func:`check_collision`): the gripper's three convex parts (palm, two fingers; see
``labelers.gripper.collision_parts``: boxes, or Franka's own collision meshes) at the open width, each *swept* back
``approach`` m along −z (a convex part translated along a line sweeps exactly the hull of its two end positions),
against

* the table slab (z ∈ [−0.05, 0], table_size) — an exact-in-z, AABB-in-xy numpy test;
* every object's convex parts (``ObjectAsset.hulls``, the same parts MuJoCo collides) with python-fcl
  box-vs-convex GJK, after a numpy AABB broad phase; the per-pose loop exits at the first hit.

Convex parts make the test solid: an object lying wholly inside a swept box is caught, which a
triangle-mesh (BVH) test would miss. ``SceneCollider(geom, parts="mesh")`` (``collision.geometry: mesh``) tests the
objects' true meshes instead, as FCL BVHs — a decomposition's hulls overfill thin walls and an imported single hull
fills a mug — and adds what a BVH misses: a hand part wholly inside an object (a ray from the part's centre leaves
the object's surface first) and an object wholly inside a hand part (its first vertex inside the part).

Contacts (:func:`finger_contacts`): rays from each pad's inner face towards the other pad on a small
(y, z) grid over the pad. Each finger stops at its first hit; both close symmetrically while the object
slides, so the contact-derived width is ``w − t_left − t_right``. Rays hit the objects' convex parts (the
shapes FCL and MuJoCo collide). The contact pair is taken on the matched pad line of least μ* where one exists
(see :func:`finger_contacts`), else each finger's centroid of its rays within ``patch`` of its first hit.
:func:`pad_contact_classes` says where on each pad that first hit lies (under the face, at its side or root
border, on the tip row only): an analysis of where the analytic and physics labels part.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from graspfactory.labelers.gripper import GripperSpec, collision_parts
from graspfactory.labelers.scene import RayHits, SceneGeometry

if TYPE_CHECKING:  # python-fcl itself is imported on first use (fcl_module)
    import fcl


def fcl_module() -> ModuleType:
    """python-fcl, imported on first use (a clear error where it is missing)."""
    try:
        import fcl
    except ImportError as e:  # pragma: no cover
        raise ImportError("collision checks need python-fcl: pip install python-fcl") from e
    return fcl


def swept_boxes(gripper: GripperSpec, width: float, approach: float) -> tuple[np.ndarray, np.ndarray]:
    """(half extents (3, 3), centres (3, 3)) of palm, left and right finger, grasp frame, swept ``approach``."""
    hs, cs = [], []
    for _, h, c in gripper.boxes(width):
        h = h.copy()
        c = c.copy()
        h[2] += approach / 2
        c[2] -= approach / 2
        hs.append(h)
        cs.append(c)
    return np.array(hs), np.array(cs)


@dataclass(frozen=True)
class SweptParts:
    """The open hand's convex parts swept along the approach, grasp frame, m: ``vertices`` one (V, 3) array per part
    (palm, left, right finger), ``half``/``centre`` (P, 3) their axis-aligned bounding boxes (broad phase)."""

    vertices: tuple[np.ndarray, ...]
    half: np.ndarray
    centre: np.ndarray


def swept_parts(gripper: GripperSpec, width: float, approach: float) -> SweptParts:
    """The convex parts of :func:`labelers.gripper.collision_parts` at ``width``, each swept back ``approach`` m."""
    vs, hs, cs = [], [], []
    for _, v in collision_parts(gripper, width):
        if approach > 0:
            v = np.vstack([v, v - np.array([0.0, 0.0, approach])])
        lo, hi = v.min(axis=0), v.max(axis=0)
        vs.append(v)
        hs.append((hi - lo) / 2)
        cs.append((hi + lo) / 2)
    return SweptParts(tuple(vs), np.array(hs), np.array(cs))


def convex_object(v: np.ndarray) -> fcl.CollisionObject:
    """An FCL convex of the hull of ``v`` (V, 3), outward faces (trimesh's hull)."""
    import trimesh

    fcl = fcl_module()
    h = trimesh.convex.convex_hull(np.asarray(v, float))
    f = np.asarray(h.faces, np.int64)
    flat = np.hstack([np.full((len(f), 1), 3), f]).ravel()
    return fcl.CollisionObject(fcl.Convex(np.asarray(h.vertices, float), len(f), flat), fcl.Transform())


def bvh_object(v: np.ndarray, f: np.ndarray) -> fcl.CollisionObject:
    """An FCL BVH (triangle mesh) of vertices ``v`` (V, 3) world and faces ``f`` (F, 3)."""
    fcl = fcl_module()
    m = fcl.BVHModel()
    m.beginModel(len(v), len(f))
    m.addSubModel(np.asarray(v, float), np.asarray(f, np.int32))
    m.endModel()
    return fcl.CollisionObject(m, fcl.Transform())


#: What :class:`SceneCollider` tests the hand against (``collision.geometry``).
COLLISION_GEOMETRY = ("hulls", "mesh")


class SceneCollider:
    """FCL objects of a scene's convex parts (``parts="hulls"``) or true meshes (``"mesh"``), world frame, built
    once per scene."""

    def __init__(self, geom: SceneGeometry, parts: str = "hulls") -> None:
        if parts not in COLLISION_GEOMETRY:
            raise ValueError(f"SceneCollider parts: got {parts!r}; allowed: {', '.join(COLLISION_GEOMETRY)}")
        fcl = fcl_module()
        self.geom = geom
        self.parts = parts
        self.objs, self.owner, lo, hi = [], [], [], []
        state = geom.state
        for k, a in enumerate(state.assets):
            T = np.asarray(state.T_world_obj[k], float)
            if parts == "mesh":
                v = np.asarray(a.vertices, float) @ T[:3, :3].T + T[:3, 3]
                self.objs.append(bvh_object(v, np.asarray(a.faces)))
                self.owner.append(k)
                lo.append(v.min(0))
                hi.append(v.max(0))
                continue
            hulls = a.hulls if len(a.hulls) else ((a.vertices, a.faces),)
            for hv, hf in hulls:
                v = np.asarray(hv, float) @ T[:3, :3].T + T[:3, 3]
                f = np.asarray(hf, np.int64)
                flat = np.hstack([np.full((len(f), 1), 3), f]).ravel()
                self.objs.append(fcl.CollisionObject(fcl.Convex(v, len(f), flat), fcl.Transform()))
                self.owner.append(k)
                lo.append(v.min(0))
                hi.append(v.max(0))
        self.owner = np.asarray(self.owner, np.int64)
        self.lo = np.asarray(lo).reshape(-1, 3)
        self.hi = np.asarray(hi).reshape(-1, 3)
        self.table_lo = geom.table_centre - geom.table_half
        self.table_hi = geom.table_centre + geom.table_half
        self._box_cache: dict[tuple, object] = {}
        self._req = fcl.CollisionRequest()

    def _box(self, half: np.ndarray):
        key = tuple(np.round(half, 9))
        if key not in self._box_cache:
            fcl = fcl_module()
            self._box_cache[key] = fcl.CollisionObject(fcl.Box(*(2 * half)), fcl.Transform())
        return self._box_cache[key]

    def _convex(self, v: np.ndarray) -> fcl.CollisionObject:
        key = (v.shape, hash(np.round(v, 9).tobytes()))
        if key not in self._box_cache:
            self._box_cache[key] = convex_object(v)
        return self._box_cache[key]

    def check(self, position: np.ndarray, R: np.ndarray, half: np.ndarray, centre: np.ndarray,
              table: bool = True, parts: SweptParts | None = None) -> np.ndarray:
        """(N,) bool: any of the boxes (half (B, 3), centre (B, 3), grasp frame) at poses (position (N, 3),
        R (N, 3, 3)) intersects the table or a convex part. With ``parts`` (:func:`swept_parts`) the hand's convex
        parts are tested instead of the boxes (``half``/``centre`` are then ignored)."""
        fcl = fcl_module()
        N = len(position)
        if N == 0:
            return np.zeros(0, bool)
        if parts is not None:
            # world AABBs of each convex part from its vertices (tight per axis, as the table test needs): (N, P, 3);
            # one batched matrix product per part (R @ v^T, (N, 3, V)) gives both the minimum and the maximum
            turned = [np.matmul(R, np.ascontiguousarray(v.T)) for v in parts.vertices]
            blo = np.stack([t.min(axis=2) for t in turned], axis=1) + position[:, None, :]
            bhi = np.stack([t.max(axis=2) for t in turned], axis=1) + position[:, None, :]
            wc = np.repeat(position[:, None, :], len(parts.vertices), axis=1)
        else:
            # world centres and AABB half extents of each box: (N, B, 3)
            wc = position[:, None, :] + np.einsum("nij,bj->nbi", R, centre)
            ext = np.einsum("nij,bj->nbi", np.abs(R), half)
            blo, bhi = wc - ext, wc + ext
        hit = np.zeros(N, bool)
        if table:
            hit |= np.any(np.all((blo < self.table_hi) & (bhi > self.table_lo), axis=-1), axis=1)
        if len(self.objs) == 0:
            return hit
        # broad phase: box AABB vs hull AABB, (N, B, H)
        ov = np.all((blo[:, :, None, :] <= self.hi[None, None]) & (bhi[:, :, None, :] >= self.lo[None, None]), axis=-1)
        todo = np.flatnonzero(~hit & ov.any(axis=(1, 2)))
        boxes = [self._convex(v) for v in parts.vertices] if parts is not None else [self._box(h) for h in half]
        req = self._req
        collide = fcl.collide
        Result = fcl.CollisionResult
        Transform = fcl.Transform
        objs = self.objs
        tn, tb, th = np.nonzero(ov[todo])  # candidate (pose, box, hull) pairs, pose-major
        cur, cur_b, found = -1, -1, False
        for a, b, h in zip(tn.tolist(), tb.tolist(), th.tolist(), strict=True):
            if a != cur:
                cur, cur_b, found = a, -1, False
            elif found:
                continue
            if b != cur_b:
                n = todo[a]
                boxes[b].setTransform(Transform(R[n], wc[n, b]))
                cur_b = b
            if collide(boxes[b], objs[h], req, Result()):
                found = True
                hit[todo[a]] = True
        if self.parts == "mesh":
            self._contained(hit, ov, position, R, parts, half, centre)
        return hit

    def _contained(self, hit: np.ndarray, ov: np.ndarray, position: np.ndarray, R: np.ndarray,
                   parts: SweptParts | None, half: np.ndarray, centre: np.ndarray) -> None:
        """Mesh mode: mark in ``hit`` the poses (not hit yet, AABBs overlapping, ``ov`` (N, P, K)) where a hand part
        lies wholly inside an object (a ray from the part's centre meets an object's surface from inside first) or an
        object wholly inside a hand part (its first vertex inside the part, grasp frame)."""
        from scipy.spatial import ConvexHull

        n_idx, p_idx, k_idx = np.nonzero(ov & ~hit[:, None, None])
        if len(n_idx) == 0:
            return
        if parts is not None:
            local = [np.asarray(v, float) for v in parts.vertices]
        else:
            signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
            local = [c + signs * h for h, c in zip(half, centre, strict=True)]
        eq = [ConvexHull(v).equations for v in local]  # A x + b <= 0 inside, grasp frame
        mid = np.array([v.mean(axis=0) for v in local])
        # a part inside an object: its centre, world, cast along +z; inside where the first surface faces away
        o = position[n_idx] + np.einsum("nij,nj->ni", R[n_idx], mid[p_idx])
        ray = self.geom.cast(o, np.tile([0.0, 0.0, 1.0], (len(o), 1)))
        inside = ray.hit & (ray.obj >= 0) & (ray.normal[:, 2] > 0)
        # an object inside a part: the object's first vertex in the part's frame
        first = np.array([v[0] for v in self.geom.object_vertices])[self.owner[k_idx]]
        x = np.einsum("nji,nj->ni", R[n_idx], first - position[n_idx])
        for j in range(len(n_idx)):
            if not inside[j]:
                e = eq[p_idx[j]]
                inside[j] = bool(np.all(e[:, :3] @ x[j] + e[:, 3] <= 1e-9))
        hit[n_idx[inside]] = True


def check_collision(collider: SceneCollider, gripper: GripperSpec, position: np.ndarray, R: np.ndarray, *,
                    approach: float = 0.05, width: float | None = None, table: bool = True) -> np.ndarray:
    """(N,) bool: the open hand (``width``, default max opening) collides at the grasp pose or anywhere on the
    straight approach from ``approach`` m back along −z. position (N, 3) m world; R (N, 3, 3). The hand is its
    convex collision parts (:func:`swept_parts`)."""
    parts = swept_parts(gripper, gripper.max_opening if width is None else width, approach)
    return collider.check(np.asarray(position, float), np.asarray(R, float), parts.half, parts.centre, table=table,
                          parts=parts)


# ------------------------------------------------------------------------------------------ contacts


@dataclass(frozen=True)
class FingerContacts:
    """Contacts of closing fingers for N grasps (world frame).

    valid : (N,) bool, both fingers touch the same object.
    width : (N,) float64 m, contact-derived opening (the open width where not valid).
    points : (N, 2, 3) m, left (x < 0 side) and right contact (NaN where that finger touches nothing).
    normals : (N, 2, 3), outward surface normals at the contacts (NaN where none).
    object_index : (N,) int16, object touched (left finger's; −1 table/none). two_objects : (N,) bool.
    free_travel : (N,) float64 m, distance both (coupled) fingers close before the first ray hits an object
        (NaN where no ray hits one).
    """

    valid: np.ndarray
    width: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    object_index: np.ndarray
    two_objects: np.ndarray
    free_travel: np.ndarray | None = None  #: (N,) m, how far the fingers close before the first one touches an object


def pad_grid(gripper: GripperSpec, rows: int = 3, levels: int = 5) -> np.ndarray:
    """(rows·levels, 2) (y, z) ray offsets over a pad (0.9 of its width, root to tip), grasp frame, m."""
    fw = gripper.finger_width
    ys = np.linspace(-0.45 * fw, 0.45 * fw, rows) if rows > 1 else np.zeros(1)
    L = gripper.finger_length
    z_lo = gripper.tip_offset - 0.95 * L
    zs = np.linspace(z_lo, gripper.tip_offset - 0.02 * L, levels) if levels > 1 else np.zeros(1)
    return np.array([(y, z) for y in ys for z in zs])


def _pad_rays(cast_geom: SceneGeometry, gripper: GripperSpec, position: np.ndarray, R: np.ndarray, width: float,
              rows: int, levels: int) -> tuple[RayHits, np.ndarray, np.ndarray]:
    """Rays from both open pads (at ``width``) across the closing gap, on :func:`pad_grid`'s (y, z) grid:
    (hits, t (N, 2, G) m with inf where a ray meets no object (the table is no grasp contact), obj (N, 2, G))."""
    N = len(position)
    g = pad_grid(gripper, rows, levels)
    G = len(g)
    local = np.zeros((2, G, 3))
    local[0, :, 0], local[1, :, 0] = -width / 2, width / 2
    local[:, :, 1], local[:, :, 2] = g[:, 0], g[:, 1]
    origins = position[:, None, None, :] + np.einsum("nij,sgj->nsgi", R, local)  # (N, 2, G, 3)
    dirs = np.stack([R[:, :, 0], -R[:, :, 0]], axis=1)  # (N, 2, 3): left closes along +x, right along −x
    dirs = np.broadcast_to(dirs[:, :, None, :], (N, 2, G, 3))
    h = cast_geom.cast(origins.reshape(-1, 3), dirs.reshape(-1, 3), width)
    t = h.t.reshape(N, 2, G)
    obj = h.obj.reshape(N, 2, G)
    return h, np.where(obj >= 0, t, np.inf), obj


#: per-pad classes of :func:`pad_contact_classes`
PAD_CONTACT_CLASSES = ("none", "interior", "edge", "tip")


def pad_contact_classes(geom: SceneGeometry, gripper: GripperSpec, position: np.ndarray, R: np.ndarray, *,
                        rows: int = 7, levels: int = 13, patch: float = 1e-3) -> np.ndarray:
    """Where each closing pad first meets the object: (N, 2) int8 indices into :data:`PAD_CONTACT_CLASSES`
    (left, right pad), from ``rows × levels`` rays per pad on the convex parts, the rays within ``patch`` m of
    the pad's first hit forming its contact patch.

    * 0 ``none``: the pads do not both meet one object;
    * 1 ``interior``: some ray of the patch lies inside the grid's border — the object's nearest feature is
      under the pad face (a facet, an edge or a vertex pressed by the face: the push is along the pad's normal);
    * 2 ``edge``: the patch lies on the grid's side or root border only (the object reaches past the pad's side);
    * 3 ``tip``: the patch lies on the tip row only — the fingertips alone reach the object.

    An analysis of the physics labels (``benchmarks/perf/labelers_throughput.py`` prints the trial's held rate
    per class pair), not a label."""
    position = np.asarray(position, float)
    R = np.asarray(R, float)
    _, t, obj = _pad_rays(geom.convex, gripper, position, R, gripper.max_opening, rows, levels)
    yi, zi = np.divmod(np.arange(rows * levels), levels)  # pad_grid orders (y, z) row-major over y
    tip = zi == levels - 1
    border = (yi == 0) | (yi == rows - 1) | (zi == 0) | tip
    tmin = t.min(axis=2)  # (N, 2)
    first = np.take_along_axis(obj, t.argmin(axis=2)[:, :, None], axis=2)[:, :, 0]
    ok = np.isfinite(tmin).all(axis=1) & (first[:, 0] == first[:, 1])
    near = (t <= tmin[:, :, None] + patch) & (obj == first[:, :1, None])
    inner = (near & ~border).any(axis=2)
    tip_only = (near & tip).any(axis=2) & ~(near & ~tip).any(axis=2)
    out = np.where(inner, 1, np.where(tip_only, 3, 2)).astype(np.int8)
    out[~ok] = 0
    return out


def finger_contacts(geom: SceneGeometry, gripper: GripperSpec, position: np.ndarray, R: np.ndarray, *,
                    width: float | None = None, rows: int = 3, levels: int = 5, patch: float = 1e-3,
                    parts: str = "hulls", chord_tol: float = np.inf) -> FingerContacts:
    """Close both fingers from opening ``width`` (default max) by ray casting (see module docstring).

    ``parts="hulls"`` (default) casts on the objects' convex parts (``geom.convex``), the shapes FCL and MuJoCo
    collide; ``"mesh"`` on the true meshes. Contact pair: where some pad line (one (y, z) of :func:`pad_grid`)
    crosses one object with both fingers' rays, the pair is the two hits of a matched line — among the lines
    whose chord is within ``chord_tol`` of the longest one (default: every matched line), the one with the
    smallest μ*: flat pads settle onto faces turned against them (a box turned 20° about the approach gets
    μ* = tan 20°, not the pair of its corners), and a squeezed object turns and slides until the pads hold it
    across its most antipodal line (on 10 vgn-pile scenes, 308 converged trials, every line agrees with the
    trial on 0.805 of them, the lines within 2 mm of the longest chord on 0.734; AUC of μ* 0.867 → 0.883);
    otherwise each finger's centroid of its rays within ``patch`` of its first hit."""
    from graspfactory.labelers.quality import min_friction

    if parts not in ("hulls", "mesh"):
        raise ValueError(f"finger_contacts parts: got {parts!r}; allowed: hulls, mesh")
    cast_geom = geom.convex if parts == "hulls" else geom
    position = np.asarray(position, float)
    R = np.asarray(R, float)
    N = len(position)
    w = gripper.max_opening if width is None else float(width)
    h, t, obj = _pad_rays(cast_geom, gripper, position, R, w, rows, levels)
    G = t.shape[2]
    tmin = t.min(axis=2)  # (N, 2)
    near = t <= tmin[:, :, None] + patch
    near &= np.isfinite(t)
    # prefer the pad positions where both fingers touch (the patch the object is squeezed across)
    common = near[:, 0] & near[:, 1]
    use_common = common.any(axis=1)
    near = np.where(use_common[:, None, None], common[:, None, :], near)
    cnt = near.sum(axis=2)
    P = h.point.reshape(N, 2, G, 3)
    Nn = h.normal.reshape(N, 2, G, 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        pts = (P * near[..., None]).sum(axis=2) / cnt[..., None]
        nrm = (Nn * near[..., None]).sum(axis=2)
        nrm = nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)
    idx = np.argmin(t, axis=2)
    o = np.take_along_axis(obj, idx[:, :, None], axis=2)[:, :, 0]
    has = np.isfinite(tmin)
    o = np.where(has, o, -1).astype(np.int16)
    both = has.all(axis=1)
    two = both & (o[:, 0] != o[:, 1])
    valid = both & ~two
    # matched pad lines: both rays of a line hit the object both fingers touch first
    line_ok = np.isfinite(t[:, 0]) & np.isfinite(t[:, 1]) & (obj[:, 0] == obj[:, 1]) & (obj[:, 0] == o[:, :1])
    line_ok &= valid[:, None]
    chord = np.where(line_ok, w - t[:, 0] - t[:, 1], -np.inf)  # (N, G)
    if np.isfinite(chord_tol):
        line_ok &= chord >= chord.max(axis=1, keepdims=True) - chord_tol
    if line_ok.any():
        n_idx, g_idx = np.nonzero(line_ok)
        mu_line = np.full((N, G), np.inf)
        mu_line[n_idx, g_idx] = min_friction(P[n_idx, :, g_idx], Nn[n_idx, :, g_idx])
        best = np.argmin(mu_line, axis=1)
        use = line_ok.any(axis=1) & np.isfinite(mu_line[np.arange(N), best])
        r = np.flatnonzero(use)
        pts[r] = P[r, :, best[r]]
        nrm[r] = Nn[r, :, best[r]]
    width_c = np.where(both, np.maximum(w - tmin.sum(axis=1), 0.0), w)
    pts[~has] = np.nan
    nrm[~has] = np.nan
    oi = np.where(has[:, 0], o[:, 0], o[:, 1]).astype(np.int16)
    travel = np.where(np.isfinite(tmin.min(axis=1)), tmin.min(axis=1), np.nan)  # NaN: no ray hit, unknown
    return FingerContacts(valid, width_c, pts, nrm, oi, two, travel)
