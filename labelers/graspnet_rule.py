"""GraspNet-1Billion's grasp rule (graspnetAPI 1.2.11 ``eval_utils`` and its vendored dex-net), on our geometry.

graspnetAPI judges a grasp ``(t, R_gn, width, depth)`` — frame of graspnetAPI: x approach, y closing, z height,
``t`` the grasp point — in two steps, both reproduced here as pure numpy functions:

1. **Hand points** (:func:`hand_point_test`, ``eval_utils.collision_detection``): scene points (the object models'
   points voxel-downsampled at 8 mm plus a point grid of the table, cropped to the assigned object's box ± 5 cm)
   are moved into the grasp frame; the hand is four open boxes — two fingers ``x ∈ (−0.02, depth)``,
   ``w/2 < |y| < w/2 + 0.01``, ``|z| < 0.01`` and a bottom plate ``x ∈ (−0.03, −0.02)`` across both fingers. A point
   strictly inside a box is a *collision*; fewer than 10 points between the fingers (``|y| <= w/2``, same x and z)
   is *empty*. Either makes the grasp wrong at every friction.
2. **Force closure** (:func:`fingertip_contacts`, :func:`contact_angle`, :func:`quality_from_angle`; dex-net's
   ``ParallelJawPtGrasp3D.close_fingers`` and ``PointGraspMetrics3D.force_closure``): one contact line at the
   fingertips, ``centre = t + depth · x``; each jaw starts at ``centre ∓ (w/2) · y`` and moves towards the centre
   (at most ``w/2``) until it meets the assigned object's surface (dex-net finds the SDF's zero crossing; we cast
   a ray on the true mesh; a jaw that starts inside the object meets its far side, as dex-net's line search does).
   Both jaws must meet it. The contacts then lie on the closing line, and with ``use_abs_value`` the test is
   unsigned: the grasp is in force closure at μ when the angle α between the line and each contact's normal
   *axis* is at most ``atan μ``. graspnetAPI's score is the smallest μ of ``(0.2, 0.4, …, 1.2)`` that closes the
   grasp (tried from 1.2 down, stopping at the first failure), −1 when none does.

Constants are graspnetAPI's (:data:`GN_HAND`). The frame conversion of our grasps (:func:`to_graspnet`) puts
GraspNet's fingertips at ours and GraspNet's bottom plate at our palm face, as ``export graspnet`` does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspfactory.labelers.gripper import GripperSpec

#: graspnetAPI's evaluator hand and sampling constants, m (``eval_utils.collision_detection``, ``eval_scene``).
GN_HAND = {"HEIGHT": 0.02, "DEPTH_BASE": 0.02, "FINGER_WIDTH": 0.01, "EMPTY_POINTS": 10, "MODEL_VOXEL": 0.008,
           "OUTLIER": 0.05, "MAX_WIDTH": 0.1, "TABLE_GRID": 0.008}
#: graspnetAPI's friction list, in the order ``get_grasp_score`` tries it (largest first).
GN_FC_LIST = (1.2, 1.0, 0.8, 0.6, 0.4, 0.2)
#: Opening added on each side of our predicted (contact) width when a grasp is handed to GraspNet's hand, m.
WIDTH_CLEARANCE = 0.005
#: M such that R_ours = R_gn @ M (GraspNet columns [approach, closing, height] = our [z, x, y]).
M_GN = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def graspnet_depth(gripper: GripperSpec) -> float:
    """graspnetAPI ``depth`` (m) whose finger boxes span our fingers: ``finger_length − DEPTH_BASE`` (the bottom
    plate at our palm face; Franka 0.03, the ``graspnet`` preset 0.04), clipped to GraspNet's depths [0.01, 0.04]."""
    return float(np.clip(float(gripper.finger_length) - GN_HAND["DEPTH_BASE"], 0.01, 0.04))


@dataclass(frozen=True)
class GNGrasps:
    """Grasps in graspnetAPI's parametrisation (same reference frame as the input): t (N, 3) grasp point m;
    R (N, 3, 3) columns [approach, closing, height]; width (N,) m; depth (N,) m."""

    t: np.ndarray
    R: np.ndarray
    width: np.ndarray
    depth: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    @property
    def tip_centre(self) -> np.ndarray:
        """(N, 3) dex-net's grasp centre ``t + depth · approach`` (the fingertips' midpoint)."""
        return self.t + self.depth[:, None] * self.R[:, :, 0]

    def take(self, idx: np.ndarray) -> GNGrasps:
        return GNGrasps(self.t[idx], self.R[idx], self.width[idx], self.depth[idx])


def to_graspnet(position: np.ndarray, R: np.ndarray, width: np.ndarray, gripper: GripperSpec, *,
                clearance: float = WIDTH_CLEARANCE, depth: float | None = None) -> GNGrasps:
    """Our grasps (centre = pads' centre, position (N, 3) m, R (N, 3, 3), width (N,) m between the pads) → graspnetAPI:
    fingertips at ours (``tip_offset`` ahead of the centre), ``depth`` (default :func:`graspnet_depth`) so the
    bottom plate sits at our palm face, width + 2·``clearance`` clipped to [0, 0.1] (graspnetAPI's ``max_width``)."""
    P = np.asarray(position, float).reshape(-1, 3)
    Rm = np.asarray(R, float).reshape(-1, 3, 3)
    d = graspnet_depth(gripper) if depth is None else float(depth)
    z = Rm[:, :, 2]
    tips = P + float(gripper.tip_offset) * z
    w = np.clip(np.asarray(width, float).reshape(-1) + 2.0 * clearance, 0.0, GN_HAND["MAX_WIDTH"])
    return GNGrasps(tips - d * z, Rm @ M_GN.T, w, np.full(len(P), d))


# ------------------------------------------------------------------------------------------ points


def voxel_down_sample(points: np.ndarray, voxel: float = GN_HAND["MODEL_VOXEL"]) -> np.ndarray:
    """(n, 3) float64: Open3D's ``voxel_down_sample`` (the mean of the points of each voxel, voxels anchored half a
    voxel below the cloud's minimum), what graspnetAPI's ``voxel_sample_points`` calls. points (N, 3) m."""
    import open3d as o3d

    P = np.asarray(points, np.float64).reshape(-1, 3)
    if len(P) == 0:
        return P.copy()
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(P)
    return np.asarray(pc.voxel_down_sample(float(voxel)).points)


def table_points(T_world_table: np.ndarray, grid: float = GN_HAND["TABLE_GRID"]) -> np.ndarray:
    """(P, 3) float64 m: graspnetAPI's table (``create_table_points(1.0, 1.0, 0.05, dx=-0.5, dy=-0.5, dz=-0.05,
    grid_size=0.008)``: a 1 m × 1 m × 5 cm lattice below the table frame's z = 0) moved by ``T_world_table``."""
    lx, ly, lz = 1.0, 1.0, 0.05
    xs = np.linspace(0, lx, int(lx / grid)) - 0.5
    ys = np.linspace(0, ly, int(ly / grid)) - 0.5
    zs = np.linspace(0, lz, int(lz / grid)) - 0.05
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="xy")
    P = np.stack([X, Y, Z], axis=-1).reshape(-1, 3)
    T = np.asarray(T_world_table, float)
    return P @ T[:3, :3].T + T[:3, 3]


def workspace_crop(scene_points: np.ndarray, model_points: np.ndarray, outlier: float = GN_HAND["OUTLIER"]
                   ) -> np.ndarray:
    """Scene points strictly inside the model points' axis-aligned box grown by ``outlier`` (graspnetAPI crops the
    scene per object before the hand test). Both (·, 3) m in one frame."""
    S = np.asarray(scene_points, float)
    M = np.asarray(model_points, float)
    lo, hi = M.min(axis=0) - outlier, M.max(axis=0) + outlier
    return S[np.all((S > lo) & (S < hi), axis=1)]


def hand_point_test(points: np.ndarray, g: GNGrasps, chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """GraspNet's hand against points: (collision (N,) bool — a point strictly inside a finger or the bottom plate;
    inner (N,) int64 — points between the fingers). points (P, 3) m, same frame as ``g``. A grasp is *empty* when
    ``inner < GN_HAND["EMPTY_POINTS"]``."""
    h = GN_HAND
    P = np.asarray(points, float).reshape(-1, 3)
    N = len(g)
    col = np.zeros(N, bool)
    inner = np.zeros(N, np.int64)
    if N == 0 or len(P) == 0:
        return col, inner
    for a in range(0, N, chunk):
        sl = slice(a, min(N, a + chunk))
        q = np.einsum("npj,nji->npi", P[None] - g.t[sl, None, :], g.R[sl])  # (n, P, 3) grasp frame
        x, y, z = q[..., 0], q[..., 1], q[..., 2]
        hw = (g.width[sl] / 2)[:, None]
        d = g.depth[sl][:, None]
        m1 = (z > -h["HEIGHT"] / 2) & (z < h["HEIGHT"] / 2)
        m2 = (x > -h["DEPTH_BASE"]) & (x < d)
        m3 = y > -(hw + h["FINGER_WIDTH"])
        m4 = y < -hw
        m5 = y < hw + h["FINGER_WIDTH"]
        m6 = y > hw
        m7 = (x > -(h["DEPTH_BASE"] + h["FINGER_WIDTH"])) & (x < -h["DEPTH_BASE"])
        left = m1 & m2 & m3 & m4
        right = m1 & m2 & m5 & m6
        bottom = m1 & m3 & m5 & m7
        col[sl] = np.any(left | right | bottom, axis=1)
        inner[sl] = np.sum(m1 & m2 & ~m4 & ~m6, axis=1)
    return col, inner


# ------------------------------------------------------------------------------------------ force closure


class MeshCaster:
    """First-hit ray casts on one triangle mesh (Embree through ``embreex``), any face orientation.
    vertices (V, 3) m, faces (F, 3) int, in the frame the rays are given in."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        from graspfactory.labelers.scene import embree_module

        rtcore_scene, TriangleMesh = embree_module()
        v = np.asarray(vertices, float)
        f = np.asarray(faces, np.int64)
        tri = v[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        self.face_normals = n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(scene=self._scene, vertices=v.astype(np.float32), indices=f.astype(np.int32))

    def cast(self, origins: np.ndarray, directions: np.ndarray, max_dist: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """(t (N,) float64 with inf on a miss, unit face normal (N, 3), 0 on a miss) of rays o + t·d, 0 <= t <= max."""
        o = np.ascontiguousarray(np.asarray(origins, np.float32).reshape(-1, 3))
        d = np.ascontiguousarray(np.asarray(directions, np.float32).reshape(-1, 3))
        n = len(o)
        if n == 0:
            return np.zeros(0), np.zeros((0, 3))
        dist = np.ascontiguousarray(np.broadcast_to(np.asarray(max_dist, np.float32), (n,)).copy())
        r = self._scene.run(o, d, dists=dist, output=1)
        prim = np.asarray(r["primID"], np.int64)
        hit = prim >= 0
        t = np.where(hit, np.asarray(r["tfar"], np.float64), np.inf)
        nrm = np.zeros((n, 3))
        nrm[hit] = self.face_normals[prim[hit]]
        return t, nrm


@dataclass(frozen=True)
class TipContacts:
    """dex-net's two jaw contacts on the fingertip line, N grasps: found (N,) bool (both jaws met the surface);
    points (N, 2, 3) m (NaN where not found); normals (N, 2, 3) unit, turned against each jaw's motion."""

    found: np.ndarray
    points: np.ndarray
    normals: np.ndarray


def fingertip_contacts(caster: MeshCaster, g: GNGrasps) -> TipContacts:
    """Close both jaws along the fingertip line (module docstring, step 2) on ``caster``'s mesh (same frame as g)."""
    N = len(g)
    c = g.tip_centre
    y = g.R[:, :, 1]
    hw = g.width / 2
    origins = np.concatenate([c - hw[:, None] * y, c + hw[:, None] * y])
    dirs = np.concatenate([y, -y])
    t, n = caster.cast(origins, dirs, np.concatenate([hw, hw]))
    t = t.reshape(2, N).T
    n = n.reshape(2, N, 3).transpose(1, 0, 2)
    d = dirs.reshape(2, N, 3).transpose(1, 0, 2)
    found = np.isfinite(t).all(axis=1)
    pts = origins.reshape(2, N, 3).transpose(1, 0, 2) + np.where(np.isfinite(t), t, np.nan)[:, :, None] * d
    flip = np.sum(n * d, axis=2) > 0
    n = np.where(flip[:, :, None], -n, n)
    pts[~found] = np.nan
    n[~found] = np.nan
    return TipContacts(found, pts, n)


def contact_angle(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(N,) float64 rad: dex-net's force-closure angle with ``use_abs_value`` — the larger, over both contacts, of
    the angle between the contact line and the contact's normal axis (unsigned); inf where a contact is missing
    or the two coincide. points, normals (N, 2, 3)."""
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    diff = p[:, 1] - p[:, 0]
    L = np.linalg.norm(diff, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = []
        for k in (0, 1):
            nk = n[:, k] / np.linalg.norm(n[:, k], axis=1, keepdims=True)
            proj = np.abs(np.sum(nk * diff, axis=1))
            a.append(np.arccos(np.clip(proj / L, -1.0, 1.0)))
        alpha = np.maximum(a[0], a[1])
    bad = ~np.isfinite(alpha) | ~(L > 0)
    return np.where(bad, np.inf, alpha)


def quality_from_angle(alpha: np.ndarray, fc_list: tuple[float, ...] = GN_FC_LIST) -> np.ndarray:
    """(N,) float64 graspnetAPI score (``get_grasp_score``): trying μ from the largest down, the last μ in force
    closure (``α <= atan μ``) before the first failure; −1 when the largest fails."""
    a = np.asarray(alpha, float)
    out = np.full(len(a), -1.0)
    alive = np.ones(len(a), bool)
    for m in sorted((round(float(v), 2) for v in fc_list), reverse=True):
        ok = alive & (a <= np.arctan(m))
        out[ok] = m
        alive = ok
    return out


def min_friction_gn(alpha: np.ndarray) -> np.ndarray:
    """(N,) float64 μ* = tan α, the least friction closing the grasp by GraspNet's rule (inf where α is)."""
    a = np.asarray(alpha, float)
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(a) & (a < np.pi / 2), np.tan(np.minimum(a, np.pi / 2)), np.inf)


# ------------------------------------------------------------------------------------------ dex-net's SDF contacts


def round_significant(x: np.ndarray, digits: int = 6) -> np.ndarray:
    """x rounded to ``digits`` significant digits (what SDFGen's text output keeps: C++ stream defaults, %g)."""
    x = np.asarray(x, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.floor(np.log10(np.abs(x)))
    e = np.where(np.isfinite(e), e, 0.0)
    scale = 10.0 ** (digits - 1 - e)
    return np.round(x * scale) / scale


@dataclass(frozen=True)
class SdfGrid:
    """A signed-distance grid of one mesh, object frame, as GraspNet's dex-net models hold it (SDFGen's
    ``textured.sdf``): values (nx, ny, nz) float64 m (negative inside) at ``origin + res · (i, j, k)``."""

    values: np.ndarray
    origin: np.ndarray
    res: float

    @property
    def surface_thresh(self) -> float:
        """dex-net's "on the surface" band: |sdf| < res · √2 / 2."""
        return self.res * np.sqrt(2) / 2

    def to_grid(self, p: np.ndarray) -> np.ndarray:
        """Object frame → grid coordinates, from float32 points as dex-net's ``transform_pt_obj_to_grid`` takes them
        (its ``PointCloud(x.astype(np.float32))``): the rounding makes values along a line through a flat face
        slightly non-linear, which decides whether dex-net's zero-crossing fit accepts a contact."""
        return (np.asarray(p, np.float32).astype(np.float64) - self.origin) / self.res

    def to_obj(self, g: np.ndarray) -> np.ndarray:
        """Grid → object frame, from float32 coordinates as dex-net's ``transform_pt_grid_to_obj``."""
        return np.asarray(g, np.float32).astype(np.float64) * self.res + self.origin

    def at(self, g: np.ndarray) -> np.ndarray:
        """(...,) trilinear value at grid coordinates g (..., 3), as dex-net's ``Sdf3D._signed_distance``; outside
        the grid (where dex-net measures the distance to a random sample of its surface points) the distance to the
        grid's border plus the border value."""
        g = np.asarray(g, float)
        dims = np.array(self.values.shape)
        c = np.clip(g, 0, dims - 1)
        lo = np.floor(c).astype(np.int64)
        f = c - lo
        out = np.zeros(g.shape[:-1])
        V = self.values
        for corner in range(8):
            o = np.array([(corner >> 2) & 1, (corner >> 1) & 1, corner & 1])
            idx = lo + o
            ok = np.all(idx < dims, axis=-1)
            w = np.prod(np.where(o == 1, f, 1 - f), axis=-1)
            ii = np.minimum(idx, dims - 1)
            out += np.where(ok, w * V[ii[..., 0], ii[..., 1], ii[..., 2]], 0.0)
        oob = np.any((g < 0) | (g >= dims), axis=-1)
        return np.where(oob, out + np.linalg.norm(g - c, axis=-1) * self.res, out)


def sdf_grid(vertices: np.ndarray, faces: np.ndarray, dim: int = 100, padding: int = 5) -> SdfGrid:
    """The mesh's signed distance on a dex-net-like grid (``dim`` cells across the largest extent less 2 × ``padding``,
    ``padding`` cells round the box), values from Open3D's ``RaycastingScene`` rounded as SDFGen writes them."""
    import open3d as o3d

    v = np.asarray(vertices, float)
    lo, hi = v.min(0), v.max(0)
    res = float(round_significant(float((hi - lo).max()) / (dim - 2 * padding)))
    n = np.ceil((hi - lo) / res).astype(int) + 2 * padding + 1
    origin = round_significant(lo - padding * res)
    m = o3d.t.geometry.TriangleMesh()
    m.vertex.positions = o3d.core.Tensor(v.astype(np.float32))
    m.triangle.indices = o3d.core.Tensor(np.asarray(faces, np.int32))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(m)
    ii, jj, kk = np.meshgrid(np.arange(n[0]), np.arange(n[1]), np.arange(n[2]), indexing="ij")
    pts = origin + res * np.stack([ii, jj, kk], axis=-1).reshape(-1, 3)
    d = scene.compute_signed_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy().astype(np.float64)
    return SdfGrid(round_significant(d).reshape(tuple(n)), origin, res)


def _zero_crossing(x1, y1, x2, y2, x3, y3, eps: float = 1.0):  # noqa: ANN001, ANN202
    """dex-net's ``Sdf3D.find_zero_crossing_quadratic`` (grid coordinates in, grid point or None out) — including its
    refusal of a nearly linear fit (|quadratic coefficient| < 1e-10), which loses contacts on flat faces."""
    v = x2 - x1
    v = v / np.linalg.norm(v)
    nz = v != 0
    t2 = ((x2 - x1)[nz] / v[nz])[0]
    t3 = ((x3 - x1)[nz] / v[nz])[0]
    X = np.array([[0.0, 0.0, 1.0], [t2 ** 2, t2, 1.0], [t3 ** 2, t3, 1.0]])
    try:
        w = np.linalg.solve(X, np.array([y1, y2, y3]))
    except np.linalg.LinAlgError:
        return None
    t_zc = None
    for r in np.roots(w):
        if not np.iscomplex(r) and 0 <= np.real(r) <= 10:
            t_zc = float(np.real(r))
    if abs(w[0]) < 1e-10:
        return None
    if t_zc is None:
        t_zc = -w[1] / (2 * w[0])
    if t_zc < -eps or t_zc > eps:
        return None
    return x1 + t_zc * v


def _surface_normal(sdf: SdfGrid, g: np.ndarray, delta: float = 1.5) -> np.ndarray:
    """dex-net's ``Sdf3D.surface_normal``: a plane fitted to the on-surface points of 27 probes at ``delta`` cells."""
    offs = np.array([[a, b, c] for a in (-delta, 0.0, delta) for b in (-delta, 0.0, delta) for c in (-delta, 0.0, delta)])
    L = np.linalg.norm(offs, axis=1, keepdims=True)
    offs = np.where(L > 0, delta * offs / np.maximum(L, 1e-300), 0.0)
    P = g + offs
    vals = sdf.at(P)
    X = P[np.abs(vals) < sdf.surface_thresh]
    A = X - X.mean(axis=0)
    U, _, _ = np.linalg.svd(A.T)
    n = U[:, 2]
    if sdf.at(g + n * 0.01) < sdf.at(g):
        n = -n
    return n


def _find_contact(sdf: SdfGrid, line: np.ndarray, vals: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """dex-net's ``find_contact`` along one line of action (grid points (S, 3), their values (S,)): (point, normal)
    in the object frame, or None."""
    S = len(line)
    on = np.flatnonzero(np.abs(vals) < sdf.surface_thresh)
    for i in on:
        if i == 0:
            zc = _zero_crossing(line[0], vals[0], line[1], vals[1], line[2], vals[2])
            found = zc is not None and not (abs(vals[1]) < abs(vals[0]))
        elif i == S - 1:
            zc = _zero_crossing(line[i - 2], vals[i - 2], line[i - 1], vals[i - 1], line[i], vals[i])
            found = zc is not None
        else:
            zc = _zero_crossing(line[i - 1], vals[i - 1], line[i], vals[i], line[i + 1], vals[i + 1])
            found = zc is not None and not (abs(vals[i + 1]) < abs(vals[i]))
        if found:
            point = sdf.to_obj(zc)  # dex-net's Contact3D gets the point in the object frame, then back to the grid
            g = sdf.to_grid(point)
            if abs(sdf.at(g)) >= sdf.surface_thresh:  # Contact3D finds no normal off the surface: no contact
                return None
            n = _surface_normal(sdf, g)
            d = line[-1] - line[0]
            if np.dot(d, n) > 0:
                n = -n
            n = np.asarray(n, np.float32).astype(np.float64)
            return point, n / np.linalg.norm(n)
    return None


def sdf_tip_contacts(sdf: SdfGrid, g: GNGrasps, T_world_obj: np.ndarray) -> TipContacts:
    """dex-net's ``close_fingers`` (no approach check) on ``sdf`` for grasps ``g`` given in the world: each jaw
    samples ``int(width / res)`` (at least 3) points from its start to the centre and stops at the first sample on
    the surface whose quadratic zero crossing dex-net accepts. Points and normals are returned in the world."""
    T = np.asarray(T_world_obj, float)
    Rw, tw = T[:3, :3], T[:3, 3]
    N = len(g)
    pts = np.full((N, 2, 3), np.nan)
    nrm = np.full((N, 2, 3), np.nan)
    found = np.zeros(N, bool)
    centre = (g.tip_centre - tw) @ Rw
    axis = g.R[:, :, 1] @ Rw
    for n in range(N):
        w = float(g.width[n])
        S = max(int(w / sdf.res), 3)
        ts = np.linspace(0, w / 2, S)
        ok = True
        for j, sgn in enumerate((1.0, -1.0)):
            start = centre[n] - sgn * (w / 2) * axis[n]
            line = sdf.to_grid(start + sgn * ts[:, None] * axis[n])
            c = _find_contact(sdf, line, sdf.at(line))
            if c is None:
                ok = False
                break
            pts[n, j] = c[0] @ Rw.T + tw
            nrm[n, j] = c[1] @ Rw.T
        found[n] = ok
    pts[~found] = np.nan
    nrm[~found] = np.nan
    return TipContacts(found, pts, nrm)


# ------------------------------------------------------------------------------------------ one scene, as graspnetAPI sees it

#: Largest edge of the model surface ``export graspnet`` writes as a model PLY, m (graspnetAPI's model points).
MODEL_EDGE = 0.003

_MODEL_CACHE: dict[str, np.ndarray] = {}
_SDF_CACHE: dict[str, SdfGrid] = {}


def _key(asset) -> str:  # noqa: ANN001
    return str(getattr(asset, "mesh_hash", "")) or str(id(asset))


def model_surface(vertices: np.ndarray, faces: np.ndarray, edge: float = MODEL_EDGE) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float64 m, faces (F, 3)): the mesh subdivided to edges <= ``edge`` (same shape) — the model
    PLY ``export graspnet`` writes, whose vertices graspnetAPI's evaluator takes as the object's points."""
    import trimesh

    v, f = trimesh.remesh.subdivide_to_size(np.asarray(vertices, float), np.asarray(faces, np.int64), max_edge=edge,
                                            max_iter=12)
    return v, f


def model_points(asset) -> np.ndarray:  # noqa: ANN001
    """(P, 3) float64 m, object frame: :func:`model_surface`'s vertices voxel-downsampled at 8 mm (graspnetAPI's
    ``voxel_sample_points`` of the model PLY). Cached by mesh hash."""
    k = _key(asset)
    if k not in _MODEL_CACHE:
        _MODEL_CACHE[k] = voxel_down_sample(model_surface(asset.vertices, asset.faces)[0], GN_HAND["MODEL_VOXEL"])
    return _MODEL_CACHE[k]


def model_sdf(asset) -> SdfGrid:  # noqa: ANN001
    """The asset's dex-net-like SDF (:func:`sdf_grid`, object frame), cached by mesh hash."""
    k = _key(asset)
    if k not in _SDF_CACHE:
        _SDF_CACHE[k] = _disk_cached_sdf(asset)
    return _SDF_CACHE[k]


def _disk_cached_sdf(asset) -> SdfGrid:  # noqa: ANN001
    """:func:`sdf_grid` of the asset, kept under ``$GRASPFACTORY_CACHE/sdf/`` by mesh hash (about 1M distance queries
    per mesh: seconds, so computed once)."""
    import os

    from graspfactory.factory.assets.decompose import default_cache_dir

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

    def __init__(self, state, contacts: str = "sdf") -> None:  # noqa: ANN001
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


def graspnet_min_friction(state, gripper: GripperSpec, position: np.ndarray, R: np.ndarray, width: np.ndarray,  # noqa: ANN001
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
