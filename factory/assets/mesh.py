"""Mesh preparation: load, repair or reject, centre at the centre of mass, mass properties, hashes.

All functions are pure; meshes are (vertices (V, 3) float64, faces (F, 3) int32) pairs or trimesh objects.
"""

from __future__ import annotations

import hashlib
import logging
import pathlib
from dataclasses import dataclass

import numpy as np

from graspfactory.factory.assets.checks import sliver_reason

log = logging.getLogger(__name__)

__all__ = ["MeshRejected", "PreparedMesh", "load_mesh_file", "prepare_mesh", "mesh_hash", "normalised_mesh",
           "mass_properties"]


class MeshRejected(ValueError):
    """A mesh cannot be used; ``str(e)`` is the reason recorded in ``ObjectLibrary.rejected``."""


@dataclass(frozen=True, eq=False)
class PreparedMesh:
    """A watertight, outward-wound mesh centred at its centre of mass (uniform density).

    vertices : (V, 3) float64, m, object frame.  faces : (F, 3) int32.
    volume : m³.  inertia_unit : (3, 3) float64, inertia about the COM for density 1 kg/m³ (kg·m²).
    convex : whether the mesh equals its convex hull (within tolerance).  repaired : what repair did ("" = nothing).
    """

    vertices: np.ndarray
    faces: np.ndarray
    volume: float
    inertia_unit: np.ndarray
    convex: bool
    repaired: str = ""


def _trimesh():
    import trimesh

    return trimesh


def load_mesh_file(path: str | pathlib.Path):
    """Load one mesh file (OBJ/STL/PLY/GLB/...) as a single ``trimesh.Trimesh`` (scenes are concatenated).

    Raises MeshRejected when the file cannot be read or holds no triangles.
    """
    trimesh = _trimesh()
    try:
        m = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:  # trimesh raises many kinds; the reason is what matters
        raise MeshRejected(f"cannot load {pathlib.Path(path).name}: {type(e).__name__}: {e}") from None
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise MeshRejected(f"{pathlib.Path(path).name} holds no triangles")
    return m


def prepare_mesh(mesh, scale: float | np.ndarray = 1.0) -> PreparedMesh:
    """Scale, clean and check a mesh; centre it at its centre of mass.

    Repair steps: merge duplicate vertices (ignoring UVs/normals), drop degenerate and duplicate faces, fill
    small holes, fix winding and make the volume positive. A mesh that is still not watertight, has no
    volume, or is a sliver (thinner than ``checks.MIN_THICKNESS_RATIO`` of its extent: it would tunnel through
    the table) raises :class:`MeshRejected` with the reason.
    """
    trimesh = _trimesh()
    if len(mesh.faces) == 0:
        raise MeshRejected("empty mesh (no faces)")
    m = trimesh.Trimesh(vertices=np.asarray(mesh.vertices, dtype=np.float64) * np.asarray(scale, dtype=np.float64),
                        faces=np.asarray(mesh.faces), process=False)
    if not np.all(np.isfinite(m.vertices)):
        raise MeshRejected("vertices contain NaN or inf")
    notes: list[str] = []
    m.merge_vertices(merge_tex=True, merge_norm=True)
    nf = len(m.faces)
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    if len(m.faces) != nf:
        notes.append(f"removed {nf - len(m.faces)} degenerate/duplicate faces")
    if len(m.faces) < 4:
        raise MeshRejected(f"only {len(m.faces)} faces left after cleaning")
    if not m.is_watertight:
        before = _bad_edges(m)
        trimesh.repair.fill_holes(m)
        if m.is_watertight:
            notes.append(f"filled holes ({before[0]} open edges)")
        else:
            open_, nonman = _bad_edges(m)
            raise MeshRejected(f"not watertight after repair: {open_} open edges (before repair {before[0]}), "
                               f"{nonman} non-manifold edges (shared by more than two faces)")
    if not m.is_winding_consistent:
        trimesh.repair.fix_winding(m)
        notes.append("fixed winding")
        if not m.is_winding_consistent:
            raise MeshRejected("inconsistent face winding that repair could not fix")
    if m.volume < 0:
        m.invert()
        notes.append("inverted faces")
    ext = float(np.max(m.extents))
    if not m.volume > 1e-12 * max(ext, 1e-9) ** 3 or m.volume <= 0:
        raise MeshRejected(f"no enclosed volume (volume {m.volume:.3g} m^3)")
    sliver = sliver_reason(np.asarray(m.vertices, dtype=np.float64))
    if sliver:
        raise MeshRejected(sliver)
    com = np.asarray(m.center_mass, dtype=np.float64)
    v = np.asarray(m.vertices, dtype=np.float64) - com
    f = np.asarray(m.faces, dtype=np.int32)
    vol, inertia = mass_properties(v, f)
    hull_vol = float(m.convex_hull.volume)
    convex = bool(hull_vol <= vol * (1 + 1e-6) + 1e-15)
    return PreparedMesh(v, f, vol, inertia, convex, "; ".join(notes))


def _bad_edges(m) -> tuple[int, int]:
    """(edges used by one face, edges used by more than two faces)."""
    _, counts = np.unique(np.asarray(m.edges_sorted), axis=0, return_counts=True)
    return int((counts == 1).sum()), int((counts > 2).sum())


def mass_properties(vertices: np.ndarray, faces: np.ndarray) -> tuple[float, np.ndarray]:
    """Volume (m³) and inertia tensor about the centroid for density 1 (kg·m², object axes) of a closed mesh.

    Signed-tetrahedron integration (exact for polyhedra); the mesh need not be centred.
    """
    v = np.asarray(vertices, dtype=np.float64)
    tri = v[np.asarray(faces)]  # (F, 3, 3)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    det = np.einsum("ij,ij->i", a, np.cross(b, c))  # 6 × signed volume of tet (0, a, b, c)
    vol = det.sum() / 6.0
    com = (det[:, None] * (a + b + c)).sum(0) / (24.0 * vol)
    # second moments ∫ x_i x_j dV over each tet with vertex 0 at the origin
    s = a + b + c
    cov = (det[:, None, None] * (np.einsum("fi,fj->fij", a, a) + np.einsum("fi,fj->fij", b, b)
                                 + np.einsum("fi,fj->fij", c, c) + np.einsum("fi,fj->fij", s, s))).sum(0) / 120.0
    cov = cov - vol * np.outer(com, com)  # about the centroid
    inertia = np.trace(cov) * np.eye(3) - cov
    return float(vol), inertia


def mesh_hash(vertices: np.ndarray, faces: np.ndarray) -> str:
    """sha256 hex of the float64 vertex bytes and int32 face bytes (exact content)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int32).tobytes())
    return h.hexdigest()


def normalised_mesh(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, str]:
    """Centre on the bounding-box centre, scale to unit largest extent, round to 1e-6.

    Returns (vertices_n, faces, centre (3,), extent, hash): ``vertices = vertices_n * extent + centre`` up to
    rounding. The hash is the same for a mesh at any scale or offset, so it keys the CoACD cache.
    """
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(0), v.max(0)
    centre = 0.5 * (lo + hi)
    extent = float(np.max(hi - lo))
    vn = np.round((v - centre) / extent, 6) + 0.0  # + 0.0 turns -0.0 into 0.0
    f = np.ascontiguousarray(faces, dtype=np.int32)
    return vn, f, centre, extent, mesh_hash(vn, f)
