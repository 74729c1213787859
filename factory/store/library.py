"""The object library as stored in a dataset: base meshes and properties written once, hulls that grow.

Scenes store per object only (asset index, scale, density, mass, inertia, friction, mesh hash, pose);
the meshes come from here, so any scene can be rebuilt exactly for evaluation.

Decomposition is lazy (only the meshes the planned scenes use get hulls), so a dataset that grows needs hulls
of meshes its first run left without. The library's *identity* (:func:`library_identity`: asset ids, sources,
mesh content hashes, splits and properties, in order) is fixed at creation; hulls of a later run are appended
as a *hull batch*: a Zarr group ``library_hulls/hulls-NNNNNN`` written first (locally under ``_tmp/`` and
renamed; on object stores in place) and its commit marker ``library_hulls/hulls-NNNNNN.json`` last. Readers
(:func:`read_library`) merge the base group with the committed batches only (an asset's first hulls win), so a
killed run never leaves a half library, and an interrupted batch is removed on the next resume.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspfactory.factory.assets.decompose import Hull
from graspfactory.factory.assets.library import AssetIndex, ObjectLibrary
from graspfactory.factory.assets.mesh import mesh_hash as content_hash
from graspfactory.factory.core.distributions import Distribution
from graspfactory.factory.core.payloads import ObjectAsset
from graspfactory.factory.store import schema as S
from graspfactory.factory.store.urls import Location

#: What the store accepts as a dataset's object library: an ObjectLibrary, a StoredLibrary (any
#: :class:`AssetIndex`), a plain sequence of assets, or None (no library).
LibraryInput = AssetIndex | Sequence[ObjectAsset] | None
#: ``write_group(url, arrays, attrs, array_specs)`` of :mod:`factory.store.writer` (one Zarr group).
GroupWriter = Callable[[str, Mapping[str, np.ndarray], Mapping[str, Any], Mapping[str, S.ArraySpec]], None]

#: Folder of appended hull batches (Zarr groups) and their commit markers.
HULLS_DIR = "library_hulls"


def _offsets(counts: Sequence[int]) -> np.ndarray:
    out = np.zeros(len(counts) + 1, dtype=np.int64)
    np.cumsum(np.asarray(counts, dtype=np.int64), out=out[1:])
    return out


def encode_library(assets: Sequence[ObjectAsset]) -> dict[str, np.ndarray]:
    """Library arrays (see ``schema.LIBRARY_ARRAYS``) of base assets in library order."""
    hulls = [h for a in assets for h in a.hulls]
    f64_3 = np.zeros((0, 3), np.float64)
    i32_3 = np.zeros((0, 3), np.int32)
    return {
        "assets/asset_id": np.array([a.asset_id for a in assets], dtype=str),
        "assets/source": np.array([a.source for a in assets], dtype=str),
        "assets/mesh_hash": np.array([a.mesh_hash for a in assets], dtype=str),
        "assets/split": np.array([a.split for a in assets], dtype=str),
        "assets/scale": np.array([a.scale for a in assets], np.float64),
        "assets/density": np.array([a.density for a in assets], np.float64),
        "assets/mass": np.array([a.mass for a in assets], np.float64),
        "assets/inertia": np.array([np.asarray(a.inertia, np.float64) for a in assets], np.float64).reshape(-1, 3, 3),
        "assets/friction": np.array([a.friction for a in assets], np.float64),
        "assets/vertex_offsets": _offsets([len(a.vertices) for a in assets]),
        "assets/face_offsets": _offsets([len(a.faces) for a in assets]),
        "assets/hull_offsets": _offsets([len(a.hulls) for a in assets]),
        "mesh/vertices": np.concatenate([np.asarray(a.vertices, np.float64).reshape(-1, 3) for a in assets] or [f64_3]),
        "mesh/faces": np.concatenate([np.asarray(a.faces, np.int32).reshape(-1, 3) for a in assets] or [i32_3]),
        "hulls/vertex_offsets": _offsets([len(v) for v, _ in hulls]),
        "hulls/face_offsets": _offsets([len(f) for _, f in hulls]),
        "hulls/vertices": np.concatenate([np.asarray(v, np.float64).reshape(-1, 3) for v, _ in hulls] or [f64_3]),
        "hulls/faces": np.concatenate([np.asarray(f, np.int32).reshape(-1, 3) for _, f in hulls] or [i32_3]),
    }


def decode_library(arrays: Mapping[str, np.ndarray]) -> tuple[ObjectAsset, ...]:
    """Inverse of :func:`encode_library`."""
    vo, fo, ho = arrays["assets/vertex_offsets"], arrays["assets/face_offsets"], arrays["assets/hull_offsets"]
    hvo, hfo = arrays["hulls/vertex_offsets"], arrays["hulls/face_offsets"]
    V, F, HV, HF = arrays["mesh/vertices"], arrays["mesh/faces"], arrays["hulls/vertices"], arrays["hulls/faces"]
    out = []
    for a in range(len(arrays["assets/asset_id"])):
        hulls = tuple((HV[hvo[h]:hvo[h + 1]].copy(), HF[hfo[h]:hfo[h + 1]].copy()) for h in range(ho[a], ho[a + 1]))
        out.append(ObjectAsset(
            asset_id=str(arrays["assets/asset_id"][a]), source=str(arrays["assets/source"][a]),
            mesh_hash=str(arrays["assets/mesh_hash"][a]), vertices=V[vo[a]:vo[a + 1]].copy(),
            faces=F[fo[a]:fo[a + 1]].copy(), hulls=hulls, scale=float(arrays["assets/scale"][a]),
            density=float(arrays["assets/density"][a]), mass=float(arrays["assets/mass"][a]),
            inertia=arrays["assets/inertia"][a].copy(), friction=float(arrays["assets/friction"][a]),
            split=str(arrays["assets/split"][a])))
    return tuple(out)


def scale_factor(base: ObjectAsset, scale: float) -> float:
    """Factor that maps base-mesh coordinates to an instance of ``scale`` (1.0 exactly when equal)."""
    return 1.0 if scale == base.scale else float(scale) / float(base.scale)


@dataclass(frozen=True, eq=False)
class StoredLibrary(AssetIndex):
    """The object library read from a dataset (ObjectLibrary-like: ``len``, ``index_of`` from ``AssetIndex``).

    assets : base assets in library order (the ``objects/asset_index`` of a scene indexes them).
    rejected : (source, name, reason) of every object the library builder rejected.
    """

    assets: tuple[ObjectAsset, ...]
    rejected: tuple[tuple[str, str, str], ...] = ()

    def to_object_library(self) -> ObjectLibrary:
        """The same assets as a ``factory.assets.ObjectLibrary`` (for regenerating scenes)."""
        return ObjectLibrary(self.assets, self.rejected)

    def sample(self, rng: np.random.Generator, count: int, size_dist: Distribution | None, density_dist: Distribution,
               friction_dist: Distribution, scale_dist: Distribution | None = None) -> tuple[ObjectAsset, ...]:
        """Scaled instances drawn exactly as the pipeline draws them (``ObjectLibrary.sample``)."""
        return self.to_object_library().sample(rng, count, size_dist, density_dist, friction_dist, scale_dist=scale_dist)

    def instance(self, asset_index: int, scale: float, density: float, friction: float, *,
                 mass: float | None = None, inertia: np.ndarray | None = None, mesh_hash: str | None = None) -> ObjectAsset:
        """An object instance: the base mesh and hulls scaled, mass/inertia from density.

        With ``mass``/``inertia``/``mesh_hash`` given (as stored per scene) those exact values are used;
        otherwise mass and inertia are scaled from the base asset (volume ∝ s³, inertia ∝ s⁵) and the hash is
        recomputed from the scaled mesh bytes.
        """
        base = self.assets[int(asset_index)]
        f = scale_factor(base, scale)
        verts = base.vertices * f if f != 1.0 else base.vertices.copy()
        hulls = tuple(((v * f if f != 1.0 else v.copy()), fc.copy()) for v, fc in base.hulls)
        if mass is None or inertia is None:
            rho = float(density) / float(base.density) if base.density else 1.0
            mass = float(base.mass) * rho * f ** 3
            inertia = np.asarray(base.inertia, np.float64) * rho * f ** 5
        if mesh_hash is None:
            mesh_hash = content_hash(verts, base.faces)
        return ObjectAsset(asset_id=base.asset_id, source=base.source, mesh_hash=mesh_hash, vertices=verts,
                           faces=base.faces.copy(), hulls=hulls, scale=float(scale), density=float(density),
                           mass=float(mass), inertia=np.asarray(inertia, np.float64).copy(), friction=float(friction),
                           split=base.split)


def library_parts(library: LibraryInput) -> tuple[tuple[ObjectAsset, ...], tuple[tuple[str, str, str], ...]]:
    """Accept an ObjectLibrary(-like) object, a StoredLibrary or a plain sequence of assets."""
    if library is None:
        return (), ()
    if hasattr(library, "assets"):
        rejected = tuple(tuple(str(x) for x in r) for r in getattr(library, "rejected", ()) or ())
        return tuple(library.assets), rejected  # type: ignore[return-value]
    return tuple(library), ()


# ---------------------------------------------------------------------------------------------- identity, growth

def library_identity(assets: Sequence[ObjectAsset]) -> str:
    """sha256 of what makes a library *this* library: per asset, in order, its id, source, mesh content hash,
    split, scale, density, mass, inertia and friction. Hulls are left out: which meshes carry hulls depends on
    how many scenes have been generated so far, not on what the library is."""
    rows = [[a.asset_id, a.source, a.mesh_hash, a.split, repr(float(a.scale)), repr(float(a.density)),
             repr(float(a.mass)), [repr(float(x)) for x in np.asarray(a.inertia, np.float64).ravel()],
             repr(float(a.friction))] for a in assets]
    return hashlib.sha256(json.dumps(rows, separators=(",", ":")).encode()).hexdigest()


def library_difference(stored: Sequence[ObjectAsset], new: Sequence[ObjectAsset]) -> str:
    """A one-line reason why two libraries have different identities (``""`` when they have the same)."""
    if library_identity(stored) == library_identity(new):
        return ""
    if len(stored) != len(new):
        return f"the stored library has {len(stored)} assets, this spec's {len(new)}"
    for a, b in zip(stored, new, strict=True):
        if library_identity([a]) != library_identity([b]):
            what = [f for f in ("asset_id", "source", "mesh_hash", "split", "scale", "density", "mass", "friction")
                    if getattr(a, f) != getattr(b, f)] or ["inertia"]
            return f"asset {a.asset_id!r} (stored) vs {b.asset_id!r} (this spec) differ in {', '.join(what)}"
    return "the assets differ"  # pragma: no cover


def encode_hull_batch(entries: Sequence[tuple[int, Sequence[tuple[np.ndarray, np.ndarray]]]]) -> dict[str, np.ndarray]:
    """Arrays of a hull batch (``schema.HULL_BATCH_ARRAYS``): ``entries`` = (asset index, convex parts in the
    object frame) in any order (stored sorted by asset index)."""
    entries = sorted(((int(i), tuple(h)) for i, h in entries), key=lambda e: e[0])
    hulls = [h for _, hs in entries for h in hs]
    f64_3 = np.zeros((0, 3), np.float64)
    i32_3 = np.zeros((0, 3), np.int32)
    return {
        "assets/asset_index": np.array([i for i, _ in entries], np.int32),
        "assets/hull_offsets": _offsets([len(hs) for _, hs in entries]),
        "hulls/vertex_offsets": _offsets([len(v) for v, _ in hulls]),
        "hulls/face_offsets": _offsets([len(f) for _, f in hulls]),
        "hulls/vertices": np.concatenate([np.asarray(v, np.float64).reshape(-1, 3) for v, _ in hulls] or [f64_3]),
        "hulls/faces": np.concatenate([np.asarray(f, np.int32).reshape(-1, 3) for _, f in hulls] or [i32_3]),
    }


def decode_hull_batch(arrays: Mapping[str, np.ndarray]) -> dict[int, tuple[tuple[np.ndarray, np.ndarray], ...]]:
    """Inverse of :func:`encode_hull_batch`: asset index → convex parts."""
    ho, hvo, hfo = arrays["assets/hull_offsets"], arrays["hulls/vertex_offsets"], arrays["hulls/face_offsets"]
    HV, HF = arrays["hulls/vertices"], arrays["hulls/faces"]
    out = {}
    for k, a in enumerate(arrays["assets/asset_index"]):
        out[int(a)] = tuple((HV[hvo[h]:hvo[h + 1]].copy(), HF[hfo[h]:hfo[h + 1]].copy()) for h in range(ho[k], ho[k + 1]))
    return out


def committed_hull_batches(loc: Location) -> list[str]:
    """Names of the committed hull batches (those with a marker), in commit order (name order)."""
    return sorted(n[:-len(".json")] for n in loc.ls_names(HULLS_DIR) if n.startswith("hulls-") and n.endswith(".json"))


def _read_group(loc: Location, rel: str, paths: Sequence[str]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    import zarr
    g = zarr.open_group(loc.url(rel), mode="r")
    return {p: g[p][...] for p in paths}, dict(g.attrs)


def read_library(loc: Location) -> StoredLibrary:
    """The dataset's object library: the base group plus every committed hull batch (an asset that already has
    hulls keeps them; batches are applied in commit order). Uncommitted batches are ignored."""
    arrays, attrs = _read_group(loc, S.LIBRARY_GROUP, [a.path for a in S.LIBRARY_ARRAYS])
    assets = list(decode_library(arrays))
    for name in committed_hull_batches(loc):
        batch, _ = _read_group(loc, f"{HULLS_DIR}/{name}", [a.path for a in S.HULL_BATCH_ARRAYS])
        for i, hulls in decode_hull_batch(batch).items():
            if 0 <= i < len(assets) and not assets[i].hulls:
                assets[i] = _with_hulls(assets[i], hulls)
    rejected = tuple(tuple(str(x) for x in r) for r in attrs.get("rejected", []))
    return StoredLibrary(tuple(assets), rejected)  # type: ignore[arg-type]


def _with_hulls(a: ObjectAsset, hulls: Iterable[Hull]) -> ObjectAsset:
    return dataclasses.replace(a, hulls=tuple(hulls))


def remove_uncommitted_hull_batches(loc: Location) -> list[str]:
    """Delete hull-batch groups without a commit marker (left by a killed run); returns their names."""
    done = set(committed_hull_batches(loc))
    gone = [n for n in loc.ls_names(HULLS_DIR) if not n.endswith(".json") and n not in done]
    for n in gone:
        loc.rm(HULLS_DIR, n)
    return gone


def append_hulls(loc: Location, stored: Sequence[ObjectAsset], new: Sequence[ObjectAsset], *,
                 write_group: GroupWriter) -> str | None:
    """Append, as one committed hull batch, the hulls of ``new`` (same identity as ``stored``) for the assets
    the stored library holds without hulls. Returns the batch name, or ``None`` when nothing was missing.

    The batch group is written first (locally aside under ``_tmp/`` and renamed into place; on object stores in
    place), the marker last: a reader sees the library before or after the batch, never a part of it."""
    todo = [(i, b.hulls) for i, (a, b) in enumerate(zip(stored, new, strict=True)) if not a.hulls and b.hulls]
    if not todo:
        return None
    names = committed_hull_batches(loc)
    nxt = 1 + max((int(n.split("-")[1]) for n in names), default=0)
    name = f"hulls-{nxt:06d}"
    arrays = encode_hull_batch(todo)
    attrs = {"identity": library_identity(new), "assets": len(todo)}
    specs = {a.path: a for a in S.HULL_BATCH_ARRAYS}
    final = f"{HULLS_DIR}/{name}"
    if loc.has_rename:
        import os
        tmp = f"{S.TMP_DIR}/{name}-{uuid.uuid4().hex[:12]}"
        write_group(loc.url(tmp), arrays, attrs, specs)
        loc.rm(final)
        os.makedirs(loc.path(HULLS_DIR), exist_ok=True)
        loc.move(tmp, final)
    else:
        loc.rm(final)
        write_group(loc.url(final), arrays, attrs, specs)
    loc.write_json_atomic({"name": name, "asset_index": [int(i) for i, _ in todo], "identity": attrs["identity"],
                           "hulls": int(sum(len(h) for _, h in todo))}, HULLS_DIR, f"{name}.json")
    return name
