"""``antipodal``: a GPD-like analytic baseline on the observed cloud.

1. seed points are drawn from the cloud (``num_seeds``); the closing direction is the inward normal −n;
2. the partner contact is the nearest cloud point along that ray (within ``pair_radius`` of the line,
   ``min_width`` < distance < ``max_opening``) whose normal faces back (n₂·(−n₁) < 0);
3. the pair is scored by two-finger force closure with friction ``mu`` (:func:`.geometry.antipodal_quality`);
4. ``num_approaches`` approach directions perpendicular to the closing line are tried, those from above
   first; the first whose gripper boxes (opened by ``clearance`` per side) hold no cloud point and stay above
   the table top (``table_z``, world) gives the grasp;
5. verified grasps score 0.5 + 0.5·quality·(0.5 + 0.5·(−a_z)) (a mild preference for top-down approaches).

A single view rarely sees both contact surfaces. With ``infer_unobserved`` a seed without an observed
partner also proposes GPD-style hands: approach along the inward normal, fingertips ``grasp_depth`` past the
surface, ``num_approaches`` closing angles; the hand is centred on the points between the fingers and
opened to their extent + ``clearance`` per side (the reported width), kept when the boxes hold no cloud
point and stay above the table. Their force
closure cannot be checked, so they score 0.5·(1 − |n·x|)·(0.5 + 0.5·(−a_z)) < 0.5: always ranked below
verified antipodal grasps.

Finally the grasps are sorted by score, thinned by ``nms_radius`` on the centres, and the best
``max_grasps`` are returned.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from graspfactory.factory.core.frames import matrix_to_quat
from graspfactory.models.base import GraspPredictions, InputKind, Observation, Predictions
from graspfactory.models.config import ModelConfig, resolve_config

from .common import AnalyticBaseline
from .geometry import antipodal_quality, estimate_normals, gripper_boxes


@dataclass(frozen=True)
class AntipodalConfig(ModelConfig):
    preset: str = "lite"
    num_points: int = 4096  #: cloud points used (random subset)
    num_seeds: int = 300
    max_opening: float = 0.08
    min_width: float = 0.004
    pair_radius: float = 0.004  #: m, distance of the partner point from the closing line
    mu: float = 0.5
    num_approaches: int = 8
    clearance: float = 0.002  #: m, margin of the collision boxes
    nms_radius: float = 0.01
    max_grasps: int = 100
    infer_unobserved: bool = True  #: GPD-style hands where the partner surface is not observed
    grasp_depth: float = 0.02  #: m, fingertips past the surface point (inferred hands)
    min_points_between: int = 5
    table_z: float = 0.0  #: m, world height of the table top; no part of the hand may go below it
    seed: int = 0


ANTIPODAL_PRESETS = {"lite": AntipodalConfig(), "full": AntipodalConfig(preset="full", num_points=20000, num_seeds=1000,
                                                                       num_approaches=12, max_grasps=200)}


def perpendicular_basis(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) float64 that complete the unit axis ``x`` (3,) to an orthonormal frame."""
    ref = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(x, ref)
    u /= np.linalg.norm(u)
    return u, np.cross(x, u)


class AntipodalBaseline(AnalyticBaseline):
    name = "antipodal"
    input_kind = InputKind.CLOUD

    def select(self, pos: np.ndarray, Rs: np.ndarray, w: np.ndarray, s: np.ndarray) -> Predictions:
        """Step 6: the candidates (centres (N, 3) m world, frames (N, 3, 3), widths (N,) m, scores (N,)) in
        descending score, greedily skipping any within ``nms_radius`` of one kept, at most ``max_grasps``."""
        c = self.config
        order = np.argsort(-s, kind="stable")
        chosen: list[int] = []
        for k in order:
            if len(chosen) >= c.max_grasps:
                break
            if chosen and np.min(np.linalg.norm(pos[chosen] - pos[k], axis=1)) < c.nms_radius:
                continue
            chosen.append(int(k))
        ch = np.array(chosen)
        return Predictions(grasps=GraspPredictions(position=pos[ch], quat_xyzw=matrix_to_quat(Rs[ch]), width=w[ch],
                                                   score=s[ch]))

    def seeded_cloud(self, obs: Observation, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, cKDTree,
                                                                               np.ndarray]:
        """Step 1: the observed cloud subsampled to ``num_points`` (world frame, float64), unit normals (estimated
        towards the camera where the cloud has none), its KD-tree, and ``num_seeds`` seed indices, all drawn from
        ``rng`` in that order."""
        c = self.config
        cloud = obs.points("antipodal")
        P = np.asarray(cloud.points, np.float64)
        Nrm = np.asarray(cloud.normals, np.float64)
        if len(P) > c.num_points:
            keep = rng.choice(len(P), c.num_points, replace=False)
            P, Nrm = P[keep], Nrm[keep]
        bad = np.linalg.norm(Nrm, axis=1) < 0.5
        if bad.any():
            cam = None if obs.T_world_cam is None else obs.T_world_cam[:3, 3]
            Nrm = np.where(bad[:, None], estimate_normals(P, towards=cam), Nrm)
        Nrm = Nrm / np.linalg.norm(Nrm, axis=1, keepdims=True)
        seeds = rng.choice(len(P), size=min(c.num_seeds, len(P)), replace=False)
        return P, Nrm, cKDTree(P), seeds

    def predict(self, obs: Observation) -> Predictions:
        """Steps 1–5 of the module docstring, batched over seeds and approaches (one grasp per seed at most, kept
        in seed order, so the result is that of the seed-by-seed loop): partners, quality, the points between the
        fingers and the table test for every (seed, approach) at once; then the cloud collision test of every
        seed's first remaining approach in one batch, its next approach where that collided, and so on."""
        c = self.config
        rng = np.random.default_rng(c.seed)
        P, Nrm, tree, seeds = self.seeded_cloud(obs, rng)
        S = len(seeds)
        res_p, res_R = np.zeros((S, 3)), np.zeros((S, 3, 3))
        res_w, res_s = np.zeros(S), np.zeros(S)
        found = np.zeros(S, bool)
        partner = _partners(P, Nrm, tree, seeds, c)
        has = partner >= 0
        groups: list[_Group] = []
        if has.any():
            groups += _antipodal_hands(self, P, Nrm, seeds[has], partner[has], np.flatnonzero(has))
        if c.infer_unobserved and (~has).any():
            groups += _inferred_hands(self, P, Nrm, tree, seeds[~has], np.flatnonzero(~has))
        for g, f in zip(groups, _first_free_batch(P, tree, groups, 0.2), strict=True):
            if f >= 0:
                res_p[g.slot], res_R[g.slot], res_w[g.slot], res_s[g.slot] = g.centres[f], g.Rs[f], g.width[f], g.score[f]
                found[g.slot] = True
        if not found.any():
            return Predictions()
        pos, Rs, w, s = res_p[found], res_R[found], res_w[found], res_s[found]
        return self.select(pos, Rs, w, s)


def _pairs(centres: np.ndarray, tree: cKDTree, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(owner, point) index pairs, sorted by owner then point, of the cloud points (``tree``) within ``radius``
    of each of ``centres`` (M, 3) — one C call, no per-centre Python lists."""
    if len(centres) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    m = cKDTree(centres).sparse_distance_matrix(tree, radius, output_type="ndarray")
    owner, point = m["i"].astype(np.int64), m["j"].astype(np.int64)
    o = np.argsort(owner * len(tree.data) + point)
    return owner[o], point[o]


def _partners(P: np.ndarray, Nrm: np.ndarray, tree: cKDTree, seeds: np.ndarray, c: AntipodalConfig) -> np.ndarray:
    """(S,) index of each seed's partner contact (step 2: the nearest point along −n, within ``max_opening`` of
    the seed and ``pair_radius`` of the line, whose normal faces back), −1 where there is none. Candidates are
    the points within the sphere about the middle of the searched segment of the line (it holds the cylinder)."""
    x = -Nrm[seeds]
    half = 0.5 * c.max_opening
    owner, flat = _pairs(P[seeds] + half * x, tree, float(np.hypot(half, c.pair_radius)) + 1e-9)
    d = P[flat] - P[seeds][owner]
    xo = x[owner]
    t = np.einsum("ij,ij->i", d, xo)
    perp = np.linalg.norm(d - t[:, None] * xo, axis=1)
    ok = (t > c.min_width) & (t < c.max_opening) & (perp < c.pair_radius) & (np.einsum("ij,ij->i", Nrm[flat], xo) > 0)
    ok &= np.einsum("ij,ij->i", d, d) <= c.max_opening ** 2  # inside the seed's ball of radius max_opening
    out = np.full(len(seeds), -1, np.int64)
    if ok.any():
        o, tt, ff = owner[ok], t[ok], flat[ok]
        first = np.lexsort((ff, tt, o))  # per owner: smallest t, ties by point index
        o_sorted = o[first]
        lead = np.r_[True, o_sorted[1:] != o_sorted[:-1]]
        out[o_sorted[lead]] = ff[first[lead]]
    return out


def _hand_min_z(R: np.ndarray, centre: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Lowest world z of the gripper boxes (:func:`.geometry.hand_min_z`) for many grasps at once:
    R (..., 3, 3), centre (..., 3) world, width (...) m → (...)."""
    r = R[..., 2, :]  # world z of the grasp-frame axes
    out = None
    for h, cb, sx in _box_parts():
        cx = cb[0] + sx * width / 2.0  # the finger boxes move with the opening
        # the palm grows with the opening (half length max(length, width + 2 t) / 2)
        hx = np.maximum(h[0], width / 2.0 + _FINGER_T) if sx == 0 else h[0]
        z = centre[..., 2] + cx * r[..., 0] + cb[1] * r[..., 1] + cb[2] * r[..., 2] \
            - (hx * np.abs(r[..., 0]) + h[1] * np.abs(r[..., 1]) + h[2] * np.abs(r[..., 2]))
        out = z if out is None else np.minimum(out, z)
    return out


def _box_parts() -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(half extents, centre at zero opening, ±1 for the fingers / 0 for the palm) of the gripper boxes."""
    return _BOX_PARTS


def _init_box_parts() -> tuple[list[tuple[np.ndarray, np.ndarray, float]], float]:
    """The gripper boxes at zero opening (finger centres at ∓t/2) and the finger thickness t."""
    b0 = gripper_boxes(0.0)
    t = 2 * abs(float(b0[2][1][0]))
    return [(b0[0][0], b0[0][1], 0.0), (b0[1][0], b0[1][1], -1.0), (b0[2][0], b0[2][1], 1.0)], t


_BOX_PARTS, _FINGER_T = _init_box_parts()


@dataclass(frozen=True)
class _Group:
    """The approaches left for one seed after the cheap tests, in the order the reference loop tries them:
    centres (T, 3) m world, Rs (T, 3, 3), opening tested for collision (T,), the centre of the cloud
    neighbourhood the loop tests (3,), the width (T,) and score (T,) reported when that approach is chosen."""

    slot: int
    centres: np.ndarray
    Rs: np.ndarray
    open_width: np.ndarray
    ref: np.ndarray
    width: np.ndarray
    score: np.ndarray


def _box_geometry(width: np.ndarray, part: int) -> tuple[np.ndarray, np.ndarray]:
    """(half extents (K, 3), centre (K, 3)) in the grasp frame of gripper box ``part`` (0 palm, 1 left finger,
    2 right finger, as :func:`.geometry.gripper_boxes`) at the openings ``width`` (K,)."""
    h, cb, sx = _BOX_PARTS[part]
    K = len(width)
    H = np.tile(h, (K, 1))
    Cb = np.tile(cb, (K, 1))
    if part == 0:
        H[:, 0] = np.maximum(h[0], width / 2.0 + _FINGER_T)
    else:
        Cb[:, 0] = cb[0] + sx * width / 2.0
    return H, Cb


def _collides_batch(P: np.ndarray, tree: cKDTree, centres: np.ndarray, Rs: np.ndarray, width: np.ndarray,
                    refs: np.ndarray, radius: float) -> np.ndarray:
    """(K,) bool: a cloud point within ``radius`` of ``refs[k]`` lies inside a gripper box of candidate k (centre
    (K, 3), R (K, 3, 3), opening (K,)) — :func:`.geometry.collides_with_cloud` on the reference loop's neighbourhood,
    for K candidates at once. Each box is tested on the points of spheres that cover it (the palm, long in x, by
    three), fingers first; a candidate that hit stops being tested."""
    K = len(centres)
    hit = np.zeros(K, bool)
    r2 = radius * radius
    for part in (1, 2, 0):
        live = np.flatnonzero(~hit)
        if not len(live):
            break
        H, Cb = _box_geometry(width[live], part)
        subs = (-2.0 / 3.0, 0.0, 2.0 / 3.0) if part == 0 else (0.0,)
        sub_h = H.copy()
        if part == 0:
            sub_h[:, 0] /= 3.0
        rad = float(np.linalg.norm(sub_h, axis=1).max()) + 1e-9
        owners, points = [], []
        for f in subs:
            off = Cb.copy()
            off[:, 0] += f * H[:, 0]
            sph = centres[live] + np.einsum("kij,kj->ki", Rs[live], off)
            m = cKDTree(sph).sparse_distance_matrix(tree, rad, output_type="ndarray")
            owners.append(m["i"].astype(np.int64))
            points.append(m["j"].astype(np.int64))
        o, j = np.concatenate(owners), np.concatenate(points)
        if not len(o):
            continue
        D = P[j] - refs[live][o]
        near = np.einsum("ij,ij->i", D, D) <= r2
        o, j = o[near], j[near]
        local = np.einsum("ni,nij->nj", P[j] - centres[live][o], Rs[live][o])
        inside = np.all(np.abs(local - Cb[o]) <= H[o], axis=1)
        hit[live[np.unique(o[inside])]] = True
    return hit


def _first_free_batch(P: np.ndarray, tree: cKDTree, groups: list[_Group], radius: float) -> np.ndarray:
    """(G,) index of each group's first approach whose gripper boxes hold no cloud point (of the points within
    ``radius`` of its ``ref``), −1 when all collide: every group's current approach is tested in one batch, the
    groups whose approach collided move on to their next one."""
    G = len(groups)
    out = np.full(G, -1, np.int64)
    if G == 0:
        return out
    ptr = np.zeros(G, np.int64)
    n = np.array([len(g.centres) for g in groups], np.int64)
    live = np.flatnonzero(n > 0)
    while len(live):
        C = np.stack([groups[g].centres[ptr[g]] for g in live])
        R = np.stack([groups[g].Rs[ptr[g]] for g in live])
        W = np.array([groups[g].open_width[ptr[g]] for g in live])
        ref = np.stack([groups[g].ref for g in live])
        hit = _collides_batch(P, tree, C, R, W, ref, radius)
        out[live[~hit]] = ptr[live[~hit]]
        ptr[live[hit]] += 1
        live = live[hit & (ptr[live] < n[live])]
    return out


def _antipodal_hands(self: AntipodalBaseline, P: np.ndarray, Nrm: np.ndarray, si: np.ndarray, sj: np.ndarray,
                     slot: np.ndarray) -> list[_Group]:
    """Steps 3–5 for the seeds ``si`` with an observed partner ``sj``: per pair in force closure, its approaches
    (from above first) that stay above the table."""
    c = self.config
    _, q = antipodal_quality(P[si], Nrm[si], P[sj], Nrm[sj], c.mu)
    ang = np.linspace(0, 2 * np.pi, c.num_approaches, endpoint=False)
    groups = []
    for k in np.flatnonzero(q > 0):
        i, j = si[k], sj[k]
        centre = 0.5 * (P[i] + P[j])
        closing = (P[j] - P[i]) / np.linalg.norm(P[j] - P[i])
        width = float(np.linalg.norm(P[j] - P[i]))
        u, v = perpendicular_basis(closing)
        apps = np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v
        apps = apps[np.argsort(apps[:, 2])]  # most downward (from above) first
        apps = apps[: np.searchsorted(apps[:, 2] > 0.2, True)]  # never from below the table
        if not len(apps):
            continue
        Rs = np.stack([np.broadcast_to(closing, apps.shape), np.cross(apps, closing), apps], axis=2)
        wc = width + 2 * c.clearance
        cand = np.flatnonzero(_hand_min_z(Rs, np.broadcast_to(centre, apps.shape), np.full(len(apps), wc)) >= c.table_z)
        if not len(cand):
            continue
        T = len(cand)
        groups.append(_Group(int(slot[k]), np.tile(centre, (T, 1)), Rs[cand], np.full(T, wc), centre,
                             np.full(T, width), 0.5 + 0.5 * q[k] * (0.5 + 0.5 * -apps[cand, 2])))
    return groups


def _inferred_hands(self: AntipodalBaseline, P: np.ndarray, Nrm: np.ndarray, tree: cKDTree, seeds: np.ndarray,
                    slot: np.ndarray) -> list[_Group]:
    """GPD-style hands at ``seeds`` approaching along −n (see the module docstring): per seed, the closing angles
    with enough points between the fingers, a width that fits and a hand above the table (found for every
    (seed, angle) at once)."""
    c = self.config
    A = -Nrm[seeds]
    up = A[:, 2] <= 0.2
    seeds, slot, A = seeds[up], slot[up], A[up]
    M = len(seeds)
    if M == 0:
        return []
    boxes = gripper_boxes(c.max_opening)
    fh, fc = boxes[1]  # a finger box: half extents, centre (grasp frame)
    z_lo, z_hi = fc[2] - fh[2], fc[2] + fh[2]
    C0 = P[seeds] + (c.grasp_depth - z_hi) * A  # fingertips (z = z_hi) grasp_depth past the surface
    ref = np.array([0.0, 0.0, 1.0])
    U = np.cross(A, np.where((np.abs(A[:, 2]) < 0.9)[:, None], ref, np.array([1.0, 0.0, 0.0])))
    U /= np.linalg.norm(U, axis=1, keepdims=True)
    V = np.cross(A, U)
    # the band: points between the finger roots and tips, within the fingers' sweep of the axis (a point between
    # the fingers at any angle lies within hypot(opening / 2, finger half width) of it)
    rad = float(np.hypot(c.max_opening / 2, fh[1])) + 1e-9
    mid = C0 + 0.5 * (z_lo + z_hi) * A
    reach = float(np.hypot(rad, 0.5 * (z_hi - z_lo))) + 1e-9
    owner, flat = _pairs(mid, tree, reach)
    D = P[flat] - C0[owner]
    L = np.stack([np.einsum("ij,ij->i", D, U[owner]), np.einsum("ij,ij->i", D, V[owner]),
                  np.einsum("ij,ij->i", D, A[owner])], axis=1)
    band = (L[:, 2] >= z_lo) & (L[:, 2] <= z_hi) & (np.hypot(L[:, 0], L[:, 1]) < rad)
    L, owner = L[band], owner[band]
    th = np.linspace(0, np.pi, c.num_approaches, endpoint=False)
    ct, st = np.cos(th), np.sin(th)
    lx = ct[None, :] * L[:, :1] + st[None, :] * L[:, 1:2]  # (pairs, T)
    ly = -st[None, :] * L[:, :1] + ct[None, :] * L[:, 1:2]
    between = (np.abs(ly) <= fh[1]) & (np.abs(lx) < c.max_opening / 2)
    T = len(th)
    count = np.zeros(M * T, np.int64)
    lo = np.full(M * T, np.inf)
    hi = np.full(M * T, -np.inf)
    ti, pi = np.nonzero(between.T)  # angle-major, then pair (pairs are sorted by owner): keys come sorted
    if len(pi):
        key = ti * M + owner[pi]
        vals = lx[pi, ti]
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        uk = key[starts]
        count[uk] = np.diff(np.r_[starts, len(key)])
        lo[uk] = np.minimum.reduceat(vals, starts)
        hi[uk] = np.maximum.reduceat(vals, starts)
    count, lo, hi = count.reshape(T, M).T, lo.reshape(T, M).T, hi.reshape(T, M).T
    width = hi - lo
    with np.errstate(invalid="ignore"):
        ok = (count >= c.min_points_between) & ~(width + 2 * c.clearance > c.max_opening) & ~(width < c.min_width)
    X = ct[None, :, None] * U[:, None, :] + st[None, :, None] * V[:, None, :]  # (M, T, 3) closing axes
    Rs = np.stack([X, np.cross(np.broadcast_to(A[:, None, :], X.shape), X), np.broadcast_to(A[:, None, :], X.shape)],
                  axis=3)
    shift = np.where(ok, 0.5 * (lo + hi), 0.0)
    centres = C0[:, None, :] + shift[..., None] * X
    wc = np.where(ok, width, 0.0) + 2 * c.clearance
    ok &= _hand_min_z(Rs, centres, wc) >= c.table_z
    score = 0.5 * (1.0 - np.abs(np.einsum("mj,mtj->mt", Nrm[seeds], X))) * (0.5 + 0.5 * -A[:, 2:3])
    groups = []
    for m in np.flatnonzero(ok.any(axis=1)):
        cand = np.flatnonzero(ok[m])
        # the extent is a lower bound: open wider
        groups.append(_Group(int(slot[m]), centres[m, cand], Rs[m, cand], wc[m, cand], C0[m],
                             np.minimum(wc[m, cand], c.max_opening), score[m, cand]))
    return groups


def build_antipodal(config: str | dict[str, Any] | AntipodalConfig = "lite") -> AntipodalBaseline:
    return AntipodalBaseline(resolve_config(AntipodalConfig, config, ANTIPODAL_PRESETS))
