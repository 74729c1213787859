"""The dense labels' kernels: which cells' hand boxes meet the obstacles (:func:`hand_hits`, the culled fast path)
or the table (:func:`table_hits`). Frames and units as in :mod:`labelers.dense` (m, our grasp axes)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from graspfactory.labelers.dense.config import cell_rotations
from graspfactory.labelers.dense.obstacles import Clusters, HandBoxes, Obstacles

#: :func:`hand_hits` first tests every this-many-th sample in reach, then only the cells not yet hit.
COARSE_STRIDE = 32


def _box_bounds(boxes: HandBoxes, dep: np.ndarray) -> list[tuple[tuple[float, ...], list[int]]]:
    """Groups of hand boxes sharing one prefilter: ((z_lo, z_hi, rho_min², rho_max², y_max), box indices).

    In a view's angle-0 frame a sample (u, w, z) can lie strictly inside box b at some angle and depth only if
    z_lo < z < z_hi (the box's z extent over the depths), rho_min < √(u² + w²) < rho_max (the box's xy rectangle
    turned about the approach sweeps that annulus) and, at angle a, |y_a| < y_max. Bounds widened by 1e-5 m (float32
    rounding), so the prefilter keeps a superset of what the exact test accepts."""
    hc, hh = boxes.centre, boxes.half
    eps = 1e-5
    groups: dict[tuple[float, ...], list[int]] = {}
    for b in range(len(hh)):
        zlo = hc[b, 2] - hh[b, 2] + dep.min() - eps
        zhi = hc[b, 2] + hh[b, 2] + dep.max() + eps
        xo = max(abs(hc[b, 0] - hh[b, 0]), abs(hc[b, 0] + hh[b, 0]))
        yo = max(abs(hc[b, 1] - hh[b, 1]), abs(hc[b, 1] + hh[b, 1]))
        xi = max(abs(hc[b, 0]) - hh[b, 0], 0.0)
        yi = max(abs(hc[b, 1]) - hh[b, 1], 0.0)
        rmin = max(np.hypot(xi, yi) - eps, 0.0)
        rmax = np.hypot(xo, yo) + eps
        key = tuple(round(float(x), 9) for x in (zlo, zhi, rmin * rmin, rmax * rmax, abs(hc[b, 1]) + hh[b, 1] + eps))
        groups.setdefault(key, []).append(b)
    return list(groups.items())


def _reach(boxes: HandBoxes, dep: np.ndarray) -> float:
    """Largest distance of a point of any hand box from the reference point over the depths ``dep``, m (+1e-5)."""
    hc, hh = boxes.centre, boxes.half
    z = np.maximum(np.abs(hc[:, 2] - hh[:, 2] + dep.min()), np.abs(hc[:, 2] + hh[:, 2] + dep.max()))
    x = np.abs(hc[:, 0]) + hh[:, 0]
    y = np.abs(hc[:, 1]) + hh[:, 1]
    return float(np.sqrt(x * x + y * y + z * z).max()) + 1e-5


def _angle_pairs(u: np.ndarray, w: np.ndarray, ang: np.ndarray, ymax: float) -> tuple[np.ndarray, np.ndarray]:
    """(candidate index, angle index) pairs that can have |y_a| < ymax, y_a = w cos a − u sin a = ρ sin(θ − a).

    For angles k·π/A (the grid's) only the k with |sin(θ − a_k)| < ymax/ρ are kept: a window of ±asin(ymax/ρ)
    (+1e-3 rad) about θ mod π, enumerated without a loop over the angles; any other angle set gets every pair."""
    A, n = len(ang), len(u)
    even = A > 0 and np.allclose(ang, np.arange(A) * np.pi / A, atol=1e-12, rtol=0.0)
    if not even or n == 0:
        return np.repeat(np.arange(n), A), np.tile(np.arange(A), n)
    step = np.pi / A
    u32, w32 = np.asarray(u, np.float32), np.asarray(w, np.float32)
    rho = np.sqrt(u32 * u32 + w32 * w32)
    theta = np.arctan2(w32, u32)
    with np.errstate(divide="ignore"):
        delta = np.arcsin(np.minimum(np.asarray(ymax, np.float32) / rho, np.float32(1.0))) + np.float32(1e-3)
    klo = np.ceil((theta - delta) / step).astype(np.int64)
    cnt = np.floor((theta + delta) / step).astype(np.int64) - klo + 1
    full = (cnt >= A) | (delta >= 0.5 * np.pi)
    klo[full] = 0
    cnt = np.where(full, A, np.maximum(cnt, 0))
    idx = np.repeat(np.arange(n), cnt)
    k = np.arange(len(idx)) - np.repeat(np.cumsum(cnt) - cnt, cnt) + klo[idx]
    return idx, np.mod(k, A)


def _cells_hit(acc: np.ndarray, u: np.ndarray, w: np.ndarray, z: np.ndarray, v: np.ndarray, k: np.ndarray,
               ang: np.ndarray, ds: np.ndarray, boxes: HandBoxes, members: Sequence[int]) -> None:
    """Add to ``acc`` ((V·A·(D+1),) float64, a difference array over the sorted depths of each cell v·A + a) the
    depth runs of cell (v, k) whose box b (of ``members``) holds the sample (u, w, z) (angle-0 view frame, float32).
    The sample is at x = u cos a + w sin a, y = w cos a − u sin a in the turned frame; strictly inside box b at
    depth d when |x − cx| < hx, |y − cy| < hy and z − cz − hz < d < z − cz + hz."""
    hc, hh = boxes.centre, boxes.half
    D = len(ds)
    A = len(ang)
    ca, sa = np.cos(ang).astype(np.float32)[k], np.sin(ang).astype(np.float32)[k]
    yj = w * ca - u * sa
    xj = u * ca + w * sa
    cell = v * A + k
    for b in members:
        sel = (np.abs(xj - hc[b, 0]) < hh[b, 0]) & (np.abs(yj - hc[b, 1]) < hh[b, 1])
        if not sel.any():
            continue
        zs, cs = z[sel], cell[sel]
        lo = np.searchsorted(ds, zs - (hc[b, 2] + hh[b, 2]), side="right")
        hi = np.searchsorted(ds, zs - (hc[b, 2] - hh[b, 2]), side="left")
        ok = hi > lo
        base = cs[ok] * (D + 1)
        acc += np.bincount(base + lo[ok], minlength=len(acc))
        acc -= np.bincount(base + hi[ok], minlength=len(acc))


def _hits_of(acc: np.ndarray, V: int, A: int, order: np.ndarray) -> np.ndarray:
    D = len(order)
    hit = np.zeros((V, A, D), bool)
    hit[:, :, order] = np.cumsum(acc.reshape(V, A, D + 1), axis=2)[:, :, :D] > 0.5
    return hit


def _grid_hits(p: np.ndarray, R0: np.ndarray, ang: np.ndarray, dep: np.ndarray, boxes: HandBoxes,
               obstacles: Obstacles, hit: np.ndarray) -> None:
    """Set ``hit`` (V, A, D) where a box centre of a cell not yet hit lies deep inside a part."""
    fv, fa, fk = np.nonzero(~hit)
    if len(fv) and obstacles.grids:
        Rf = cell_rotations(R0, ang)[fv, fa]  # (n, 3, 3)
        for b in range(len(boxes.half)):
            c = np.broadcast_to(boxes.centre[b], (len(fv), 3)).copy()
            c[:, 2] += dep[fk]
            inside = obstacles.contains(p + np.einsum("nij,nj->ni", Rf, c))
            hit[fv[inside], fa[inside], fk[inside]] = True


def view_projection(R0: np.ndarray) -> np.ndarray:
    """(3, 3V) float32, contiguous: ``rel @ P`` gives a sample's (u | w | z) in every view's angle-0 frame R0 (V, 3, 3)
    (columns 0..V−1 u, V..2V−1 w, 2V..3V−1 z)."""
    return np.ascontiguousarray(R0.astype(np.float32).transpose(1, 2, 0).reshape(3, 3 * len(R0)))


def hand_hits(p: np.ndarray, R0: np.ndarray, angles: np.ndarray, depths: np.ndarray, boxes: HandBoxes,
              obstacles: Obstacles, *, known: np.ndarray | None = None) -> np.ndarray:
    """(V, A, D) bool: the hand boxes of cells (view v, angle a, depth k) at reference point ``p`` meet the obstacles.

    known : (V, A, D) bool, cells already known to be hit by something else (returned True and not tested: the
    scene masks pass the object's own collision and the table).
    p : (3,) m; R0 : (V, 3, 3) angle-0 frames (columns x closing, y, z approach), the obstacles' frame; the cell
    frame is ``R0[v] · Rz(angles[a])``; depths : (D,) m (box centres at ``boxes.centre + (0, 0, depth)``).
    A box meets the obstacles when a sample lies strictly inside it, or its centre lies inside a part.

    The same answer as the oracle :func:`labelers.oracles.hand_hits_reference`, found with less work (float32):

    1. coarse: every ``COARSE_STRIDE``-th sample within the hand's reach (:func:`_reach`), projected once per view
       (u, w, z); per group of boxes (:func:`_box_bounds`: the palm; both fingers) only the (sample, view) pairs in
       the box's z slab and the annulus it sweeps are kept, and of the angles only those whose y slab can hold the
       sample (:func:`_angle_pairs`); the depths whose box holds a sample are a run of the sorted depths (an
       interval on z, no loop over depths);
    2. the box centres deep inside a part (the grids), on the cells still free;
    3. fine, on the cells still free: the samples grouped in ``CLUSTER_EDGE`` cubes (:attr:`Obstacles.clusters`),
       each cube's bounding sphere culled against each box (z slab, annulus and angle window widened by its radius,
       then the box itself at the cell's angle and its free depths) and only the surviving (cube, view, angle)
       triples expanded to the cube's samples, tested exactly as in 1.

    Every hit is a sample strictly inside a box (or a centre inside a part), and a sample inside a box of a cell
    is never culled, so the answer is the reference's (tested cell by cell; a sample within a float32 rounding,
    ~1e-9 m, of a box face could in principle read differently, as the fine pass projects it element-wise where
    the reference uses one matrix product)."""
    R0 = np.asarray(R0, float)
    ang = np.asarray(angles, float)
    dep = np.asarray(depths, float)
    V, A, D = len(R0), len(ang), len(dep)
    p = np.asarray(p, float)
    order = np.argsort(dep)
    ds = dep[order]
    hit = np.zeros((V, A, D), bool) if known is None else np.array(known, bool).reshape(V, A, D)
    if hit.all():
        return hit
    p32 = p.astype(np.float32)
    reach = _reach(boxes, dep)
    rel = obstacles.samples - p32
    inreach = np.flatnonzero(np.einsum("ij,ij->i", rel, rel) < reach * reach)
    if not len(inreach):
        if _grids_within(obstacles, p, reach):
            _grid_hits(p, R0, ang, dep, boxes, obstacles, hit)
        return hit  # no sample in reach: only a box centre deep inside a part can hit
    groups = _box_bounds(boxes, dep)
    P = view_projection(R0)
    hit |= _coarse_hits(rel[inreach[::COARSE_STRIDE]], P, (V, A, D), ang, ds, order, groups, boxes)
    _grid_hits(p, R0, ang, dep, boxes, obstacles, hit)  # on the cells the coarse samples left free
    if hit.all(axis=2).all():
        return hit
    hit |= _fine_hits(rel, p32, reach, P, hit, ang, ds, order, groups, boxes, obstacles.clusters)
    return hit


def _grids_within(obstacles: Obstacles, p: np.ndarray, reach: float) -> bool:
    """Some part's voxel grid box comes within ``reach`` m of the point p (3,) m."""
    return any(np.linalg.norm(np.maximum(np.maximum(g.origin - p, p - (g.origin + g.h * np.array(g.occ.shape))), 0.0))
               < reach for g in obstacles.grids)


def _coarse_hits(sub: np.ndarray, P: np.ndarray, shape: tuple[int, int, int], ang: np.ndarray, ds: np.ndarray,
                 order: np.ndarray, groups: list[tuple[tuple[float, ...], list[int]]], boxes: HandBoxes) -> np.ndarray:
    """Step 1 of :func:`hand_hits`: (V, A, D) bool, the cells whose boxes hold a sample of ``sub`` ((m, 3) float32 m,
    samples relative to the point, a strided subset of those in reach). Per box group only the (sample, view) pairs
    in the group's z slab and annulus, and of the angles those whose y slab can hold the sample, are tested."""
    V, A, D = shape
    acc = np.zeros(V * A * (D + 1))
    if not len(sub):
        return np.zeros(shape, bool)
    UWZ = sub @ P  # (m, 3V): the samples in each view's angle-0 frame
    U, W, Z = UWZ[:, :V], UWZ[:, V:2 * V], UWZ[:, 2 * V:]
    R2 = U * U + W * W
    for (zlo, zhi, r2lo, r2hi, ymax), members in groups:
        m = (Z > zlo) & (Z < zhi) & (R2 < r2hi)
        if r2lo > 0:
            m &= R2 > r2lo
        mi, vi = np.nonzero(m)
        if not len(mi):
            continue
        u, w, z = U[mi, vi], W[mi, vi], Z[mi, vi]
        j, k = _angle_pairs(u, w, ang, ymax)
        _cells_hit(acc, u[j], w[j], z[j], vi[j], k, ang, ds, boxes, members)
    return _hits_of(acc, V, A, order)


def _fine_hits(rel: np.ndarray, p32: np.ndarray, reach: float, P: np.ndarray, hit: np.ndarray, ang: np.ndarray,
               ds: np.ndarray, order: np.ndarray, groups: list[tuple[tuple[float, ...], list[int]]],
               boxes: HandBoxes, cl: Clusters) -> np.ndarray:
    """Step 3 of :func:`hand_hits`: (V, A, D) bool, cells still free in ``hit`` whose boxes hold a sample, found via
    the sample cubes ``cl`` that can reach a box of such a cell (their bounding spheres culled per box group),
    expanded to their samples. rel : (M, 3) float32 m, all samples relative to the point p32 (3,) float32."""
    V, A, D = hit.shape
    free_va = ~hit.all(axis=2)  # (V, A)
    crel = cl.centres - p32
    cd = np.sqrt(np.einsum("ij,ij->i", crel, crel))
    near = np.flatnonzero(cd < reach + cl.radii)
    if not len(near):
        return np.zeros_like(hit)
    views = np.flatnonzero(free_va.any(axis=1))
    Pv = np.ascontiguousarray(P.reshape(3, 3, V)[:, :, views].reshape(3, -1))
    nv = len(views)
    CUWZ = crel[near] @ Pv
    C = (CUWZ[:, :nv], CUWZ[:, nv:2 * nv], CUWZ[:, 2 * nv:])  # cube centres (u, w, z) per free view
    free_cum = np.zeros((V * A, D + 1), np.int64)  # free depths (sorted order) of each cell before index i
    free_cum[:, 1:] = np.cumsum(~hit[:, :, order].reshape(V * A, D), axis=1)
    acc = np.zeros(V * A * (D + 1))
    for bounds, members in groups:
        ci, k, vv = _cube_cells(C, cl.radii[near], bounds, members, views, free_va, free_cum, ang, ds, boxes)
        if not len(ci):
            continue
        u, w, z, vt, kt = _cube_samples(cl, near[ci], k, vv, rel, P, V)
        _cells_hit(acc, u, w, z, vt, kt, ang, ds, boxes, members)
    return _hits_of(acc, V, A, order)


def _cube_cells(C: tuple[np.ndarray, np.ndarray, np.ndarray], radii: np.ndarray, bounds: tuple[float, ...],
                members: Sequence[int], views: np.ndarray, free_va: np.ndarray, free_cum: np.ndarray,
                ang: np.ndarray, ds: np.ndarray, boxes: HandBoxes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (cube, view, angle) triples of one box group that may hold a hit: (cube index into ``radii``, angle index,
    view index), each (n,) int64. C : the cubes' centres (u, w, z), each (nc, nv) float32 m, in the angle-0 frames
    of ``views``; radii : (nc,) float32 m. A cube survives when its sphere meets the group's z slab and annulus, the
    angle's y window, and a box of the group at the cell's angle and one of its free depths (``free_cum``)."""
    CU, CW, CZ = C
    zlo, zhi, r2lo, r2hi, ymax = bounds
    CR = np.sqrt(CU * CU + CW * CW)
    rad = radii[:, None]
    m = (CZ > zlo - rad) & (CZ < zhi + rad) & (CR < np.sqrt(r2hi) + rad)
    if r2lo > 0:
        m &= CR > np.sqrt(r2lo) - rad
    ci, vj = np.nonzero(m)
    if not len(ci):
        return ci, ci, ci
    j, k = _angle_pairs(CU[ci, vj], CW[ci, vj], ang, ymax + radii[ci])
    vv = views[vj[j]]
    keep = free_va[vv, k]
    j, k, vv = j[keep], k[keep], vv[keep]
    # the cube's sphere against each box of the group at the cell's angle and its free depths
    cu, cw, cz = CU[ci[j], vj[j]], CW[ci[j], vj[j]], CZ[ci[j], vj[j]]
    r = radii[ci[j]] + np.float32(1e-5)
    ca, sa = np.cos(ang).astype(np.float32)[k], np.sin(ang).astype(np.float32)[k]
    x, y = cu * ca + cw * sa, cw * ca - cu * sa
    cell = vv * len(ang) + k
    hc, hh = boxes.centre, boxes.half
    ok = np.zeros(len(j), bool)
    for b in members:
        okb = (np.abs(x - hc[b, 0]) < hh[b, 0] + r) & (np.abs(y - hc[b, 1]) < hh[b, 1] + r)
        lo = np.searchsorted(ds, cz - r - (hc[b, 2] + hh[b, 2]), side="left")
        hi = np.searchsorted(ds, cz + r - (hc[b, 2] - hh[b, 2]), side="right")
        ok |= okb & (free_cum[cell, hi] > free_cum[cell, lo])
    return ci[j[ok]], k[ok], vv[ok]


def _cube_samples(cl: Clusters, c: np.ndarray, k: np.ndarray, vv: np.ndarray, rel: np.ndarray, P: np.ndarray,
                  V: int) -> tuple[np.ndarray, ...]:
    """The samples of cubes ``c`` (n,) for the cells (view ``vv``, angle ``k``): (u, w, z) float32 m in the view's
    angle-0 frame and the view and angle index of each, (t,) arrays (the cube's samples repeated per triple)."""
    cnt = cl.counts[c]
    t = np.repeat(np.arange(len(c)), cnt)
    s = cl.order[np.arange(len(t)) - np.repeat(np.cumsum(cnt) - cnt, cnt) + cl.starts[c][t]]
    rs = rel[s]
    vt, kt = vv[t], k[t]
    u = rs[:, 0] * P[0, vt] + rs[:, 1] * P[1, vt] + rs[:, 2] * P[2, vt]
    w = rs[:, 0] * P[0, V + vt] + rs[:, 1] * P[1, V + vt] + rs[:, 2] * P[2, V + vt]
    z = rs[:, 0] * P[0, 2 * V + vt] + rs[:, 1] * P[1, 2 * V + vt] + rs[:, 2] * P[2, 2 * V + vt]
    return u, w, z, vt, kt


def table_hits(p: np.ndarray, R: np.ndarray, depths: np.ndarray, boxes: HandBoxes, table_centre: np.ndarray,
               table_half: np.ndarray) -> np.ndarray:
    """(F, D) bool: a hand box reaches below the table top (world z = 0) within the table's xy extent.

    p : (3,) m world; R : (F, 3, 3) world frames; table_centre / table_half : (3,) the slab (``labelers.scene.
    table_box``). The table counts as the whole half-space below its top: no hand from under the table."""
    return table_hits_of(p, TableFrames.of(R, depths, boxes), table_centre, table_half)


@dataclass(frozen=True, eq=False)
class TableFrames:
    """What :func:`table_hits` needs of the frames, independent of the point: per depth the box centres turned into
    the world, ``rc`` (D, F, B, 3) m, and the boxes' world half extents ``ext`` (F, B, 3) m."""

    rc: np.ndarray
    ext: np.ndarray

    @staticmethod
    def of(R: np.ndarray, depths: np.ndarray, boxes: HandBoxes) -> TableFrames:
        R = np.asarray(R, float)
        ext = np.einsum("fij,bj->fbi", np.abs(R), boxes.half)
        rc = []
        for d in np.asarray(depths, float):
            c = boxes.centre.copy()
            c[:, 2] += d
            rc.append(np.einsum("fij,bj->fbi", R, c))
        return TableFrames(np.stack(rc) if rc else np.zeros((0, *ext.shape)), ext)


def table_hits_of(p: np.ndarray, tf: TableFrames, table_centre: np.ndarray, table_half: np.ndarray) -> np.ndarray:
    """:func:`table_hits` with the frames' part precomputed (:meth:`TableFrames.of`, once per object; the same
    arithmetic)."""
    D, F = tf.rc.shape[0], tf.ext.shape[0]
    ext = tf.ext
    hit = np.zeros((F, D), bool)
    top = table_centre[2] + table_half[2]
    lo_xy, hi_xy = table_centre[:2] - table_half[:2], table_centre[:2] + table_half[:2]
    for k in range(D):
        wc = np.asarray(p, float) + tf.rc[k]  # (F, B, 3)
        below = wc[..., 2] - ext[..., 2] < top
        inxy = np.all((wc[..., :2] - ext[..., :2] < hi_xy) & (wc[..., :2] + ext[..., :2] > lo_xy), axis=-1)
        hit[:, k] = np.any(below & inxy, axis=1)
    return hit
