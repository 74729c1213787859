"""Step 2 of GraspNet's rule as dex-net finds the contacts: the object's signed distance grid (:func:`sdf_grid`) and the
jaws' zero crossings on it (:func:`sdf_tip_contacts`, ``ParallelJawPtGrasp3D.close_fingers``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspfactory.labelers.graspnet_rule.closure import TipContacts
from graspfactory.labelers.graspnet_rule.grasps import GNGrasps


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
