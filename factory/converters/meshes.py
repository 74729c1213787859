"""Meshes of the public datasets ↔ :class:`ObjectAsset`: reading mesh files, writing OBJ / PLY, building a
prepared asset from a file-frame mesh, and the stable export names of the object instances."""

from __future__ import annotations

import itertools
import logging
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from graspfactory.factory.converters.checked_io import ConversionError, safe_name
from graspfactory.factory.core.payloads import ObjectAsset, SceneRecord

log = logging.getLogger(__name__)


def load_mesh(path: Path, field: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Read a mesh file (obj/ply/stl/off/glb) → (vertices (V, 3) float64, faces (F, 3) int32), file coordinates.

    Scenes with several geometries are concatenated. Raises ConversionError when the file is missing or empty.
    """
    import trimesh

    if not path.is_file():
        raise ConversionError(path, field, "mesh file not found")
    try:
        m = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:
        raise ConversionError(path, field, f"unreadable mesh ({type(e).__name__}: {e})") from None
    v = np.asarray(getattr(m, "vertices", np.zeros((0, 3))), dtype=np.float64)
    f = np.asarray(getattr(m, "faces", np.zeros((0, 3))), dtype=np.int32)
    if len(v) == 0 or len(f) == 0:
        raise ConversionError(path, field, "mesh has no triangles")
    return v, f


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Plain Wavefront OBJ (v / f lines, 1-based), 17 significant digits so reading back is exact."""
    path.parent.mkdir(parents=True, exist_ok=True)
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64) + 1
    with open(path, "w") as fh:
        fh.write("# written by graspfactory\n")
        np.savetxt(fh, v, fmt="v %.17g %.17g %.17g")
        np.savetxt(fh, f, fmt="f %d %d %d")


def write_ply(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Binary little-endian PLY with float64 vertices (``double x, y, z``) and int32 triangle lists."""
    path.parent.mkdir(parents=True, exist_ok=True)
    v = np.ascontiguousarray(vertices, dtype="<f8")
    f = np.asarray(faces, dtype="<i4")
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by graspfactory\n"
        f"element vertex {len(v)}\nproperty double x\nproperty double y\nproperty double z\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    rec = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = f
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(v.tobytes())
        fh.write(rec.tobytes())


def make_asset(asset_id: str, source: str, vertices: np.ndarray, faces: np.ndarray, *, scale: float = 1.0,
               density: float | None = None, mass: float | None = None, com: np.ndarray | None = None,
               inertia: np.ndarray | None = None, friction: float = 0.5, split: str = "train",
               file: str | os.PathLike[str] = "<mesh>", field: str = "mesh", bad_mesh: str = "error") -> tuple[ObjectAsset, np.ndarray]:
    """Build an :class:`ObjectAsset` from a scaled mesh in its file frame.

    vertices : (V, 3) float64, m, the *scaled* mesh in its file frame. The mesh goes through the factory's
    asset preparation (``factory.assets.mesh.prepare_mesh``: merge, clean, fill holes, fix winding, reject
    what stays open), which also centres it at its centre of mass. Returns the asset and ``com`` (3,) float64,
    that centre of mass in the file frame, so that ``T_file_obj = frames.translate(com)`` (``factory.core.frames``).

    ``com`` given (ACRONYM's ``object/com``) is only checked against the computed one (a warning beyond 1 mm);
    given ``mass`` / ``density`` / ``inertia`` are kept, missing ones computed (density 1000 kg/m³ by default).
    bad_mesh : what to do with a mesh that preparation rejects: ``"error"`` (ConversionError naming ``file``
    and ``field``) or ``"hull"`` (use its convex hull, logged).
    """
    import trimesh

    from graspfactory.factory.assets.mesh import MeshRejected, mesh_hash, prepare_mesh

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int32)
    raw = trimesh.Trimesh(v, f, process=False)
    try:
        pm = prepare_mesh(raw)
    except MeshRejected as e:
        if bad_mesh != "hull":
            raise ConversionError(file, field, f"mesh rejected by asset preparation: {e} (make it watertight first, "
                                  "e.g. with Manifold, or convert with --bad-mesh hull)") from None
        log.warning("%s: %s: %s; using its convex hull", file, asset_id, e)
        hull = raw.convex_hull
        pm = prepare_mesh(hull)
        used = np.asarray(hull.vertices)
    else:
        used = v[np.unique(f)]
    # centre of mass in the file frame: preparation only merges / drops vertices, so the bounding boxes match
    com_fit = used.min(axis=0) - pm.vertices.min(axis=0)
    if com is not None and np.linalg.norm(np.asarray(com, np.float64).reshape(3) - com_fit) > 1e-3:
        log.warning("%s: given centre of mass %s differs from the mesh's %s by more than 1 mm; using the mesh's",
                    file, np.asarray(com).tolist(), com_fit.tolist())
    dens = float(density) if density is not None else (float(mass) / pm.volume if mass else 1000.0)
    mass = float(mass) if mass is not None else dens * pm.volume
    inertia = np.asarray(inertia, np.float64).reshape(3, 3) if inertia is not None else pm.inertia_unit * dens
    try:
        from graspfactory.factory.assets.decompose import convex_hull

        hulls = (convex_hull(pm.vertices),) if not pm.convex else ((pm.vertices, pm.faces),)
    except ImportError:  # pragma: no cover
        h = trimesh.Trimesh(pm.vertices, pm.faces, process=False).convex_hull
        hulls = ((np.asarray(h.vertices, np.float64), np.asarray(h.faces, np.int32)),)
    asset = ObjectAsset(
        asset_id=asset_id, source=source, mesh_hash=mesh_hash(pm.vertices, pm.faces), vertices=pm.vertices,
        faces=pm.faces, hulls=tuple((np.asarray(hv, np.float64), np.asarray(hf, np.int32)) for hv, hf in hulls),
        scale=float(scale), density=dens, mass=mass, inertia=inertia, friction=float(friction), split=split,
    )
    return asset, com_fit


def unique_assets(records: Sequence[SceneRecord]) -> list[ObjectAsset]:
    """Assets of all records, deduplicated by asset_id, in order of first appearance."""
    first: dict[str, ObjectAsset] = {}
    for a in itertools.chain.from_iterable(r.scene.assets for r in records):
        first.setdefault(a.asset_id, a)
    return list(first.values())


class AssetNames:
    """Stable export names and ids of the object instances met while streaming records.

    An instance is keyed by (asset_id, mesh_hash): factory scenes hold scaled instances of one library asset
    under the same asset_id, and each scale needs its own mesh file. ``add`` returns (id, name, is_new);
    names are ``<source>/<name>`` made file-safe, suffixed ``-<hash8>`` for the second and later scales.
    """

    def __init__(self) -> None:
        self.ids: dict[tuple[str, str], int] = {}
        self.names: list[str] = []
        self.assets: list[ObjectAsset] = []
        self._by_id: dict[str, int] = {}

    def add(self, a: ObjectAsset) -> tuple[int, str, bool]:
        key = (a.asset_id, a.mesh_hash)
        if key in self.ids:
            i = self.ids[key]
            return i, self.names[i], False
        src, _, name = a.asset_id.partition("/")
        cat, nm = safe_name(src if name else "object"), safe_name(name or src)
        if a.asset_id in self._by_id:
            nm = f"{nm}-{a.mesh_hash[:8]}"
        self._by_id.setdefault(a.asset_id, len(self.names))
        i = len(self.names)
        self.ids[key] = i
        self.names.append(f"{cat}/{nm}")
        self.assets.append(a)
        return i, self.names[i], True
