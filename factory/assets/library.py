"""The object library: prepared base assets (metres, unit scale) and seeded scaled instances of them.

``build_library(spec.objects, base_dir=..., cache_dir=...)`` loads every source, repairs or rejects each mesh
(rejections are recorded with their reason, the run goes on), decomposes it (cached CoACD, a convex hull,
or itself when convex), assigns the deterministic train/test split and keeps the assets of the requested split.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import multiprocessing as mp
import os
import pathlib
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from graspfactory.factory.assets.checks import clean_parts
from graspfactory.factory.assets.decompose import (
    DECOMPOSITIONS,
    Hull,
    HullCache,
    convex_hull,
    decompose,
    default_cache_dir,
    run_coacd,
)
from graspfactory.factory.assets.mesh import (
    MeshRejected,
    PreparedMesh,
    mass_properties,
    mesh_hash,
    normalised_mesh,
    prepare_mesh,
)
from graspfactory.factory.assets.sources import RawAsset
from graspfactory.factory.assets.spec import SOURCES, ObjectsSpec
from graspfactory.factory.core.distributions import Distribution
from graspfactory.factory.core.payloads import ObjectAsset

log = logging.getLogger(__name__)

__all__ = ["ObjectLibrary", "build_library", "split_of", "scale_asset", "Rejection", "HullJob", "run_hull_job",
           "checked_parts", "complete_hulls"]

#: (source, name, reason)
Rejection = tuple[str, str, str]


def checked_parts(asset_id: str, vertices: np.ndarray, parts: Sequence[Hull]) -> tuple[tuple[Hull, ...], tuple[str, ...]]:
    """The convex parts of a mesh (``vertices`` (V, 3) m, object frame) that can be collision geoms
    (:func:`factory.assets.checks.clean_parts`: zero-volume and sliver parts dropped), and a note per change.
    When no part is left the mesh's convex hull is its one part (a mesh that passed ``prepare_mesh`` is no
    sliver, so its hull is a valid part)."""
    v = np.asarray(vertices, dtype=np.float64)
    extent = float(np.max(np.ptp(v, axis=0))) if len(v) else 0.0
    keep, notes = clean_parts(parts, extent)
    if not keep:
        keep = (convex_hull(v),)
        notes = (*notes, "no usable part left: the mesh's convex hull is its collision part")
    for n in notes:
        log.info("%s: %s", asset_id, n)
    return keep, notes


def split_of(asset_id: str, test_fraction: float) -> str:
    """Deterministic split by asset id: ``"test"`` when sha256(id) as a fraction of 2^64 is below ``test_fraction``."""
    u = int.from_bytes(hashlib.sha256(asset_id.encode("utf-8")).digest()[:8], "big") / 2.0**64
    return "test" if u < test_fraction else "train"


def scale_asset(base: ObjectAsset, scale: float, density: float, friction: float) -> ObjectAsset:
    """An instance of a base asset (scale 1): vertices and hulls × ``scale``, mass = density·V·s³, inertia ∝ s⁵."""
    if not scale > 0 or not density > 0:
        raise ValueError(f"scale and density must be > 0, got scale={scale}, density={density}")
    s = float(scale)
    v = base.vertices * s
    unit_mass = base.mass / base.density  # volume of the base, m³
    return ObjectAsset(
        asset_id=base.asset_id, source=base.source, mesh_hash=mesh_hash(v, base.faces), vertices=v,
        faces=base.faces, hulls=tuple((hv * s, hf) for hv, hf in base.hulls), scale=s, density=float(density),
        mass=float(density) * unit_mass * s**3, inertia=base.inertia / base.density * float(density) * s**5,
        friction=float(friction), split=base.split)


class AssetIndex:
    """Lookups over an ``assets`` tuple, shared by :class:`ObjectLibrary` and the store's ``StoredLibrary``."""

    assets: tuple[ObjectAsset, ...]

    def __len__(self) -> int:
        return len(self.assets)

    def index_of(self, asset_id: str) -> int:
        for i, a in enumerate(self.assets):
            if a.asset_id == asset_id:
                return i
        raise KeyError(f"asset {asset_id!r} is not in the library ({len(self.assets)} assets)")


@dataclass(frozen=True, eq=False)
class ObjectLibrary(AssetIndex):
    """Prepared assets of one ``objects`` spec.

    assets : tuple[ObjectAsset] — base assets of the selected split, unit scale (metres), density 1000 kg/m³
        placeholder, in a deterministic order (sources in spec order, then by id).
    rejected : tuple[(source, name, reason)] — meshes that failed to load or repair.
    repaired : tuple[(source, asset id, note)] — convex parts dropped before any simulation (zero-volume or
        sliver parts, :func:`checked_parts`), one entry per change.
    cache_hits / cache_misses : CoACD cache lookups during the build.
    """

    assets: tuple[ObjectAsset, ...]
    rejected: tuple[Rejection, ...] = ()
    cache_hits: int = 0
    cache_misses: int = 0
    #: asset id → :class:`HullJob` of assets whose (CoACD) decomposition is deferred (``build_library(lazy=True)``);
    #: their ``hulls`` are ``()`` until :meth:`with_hulls` fills them.
    deferred: dict[str, HullJob] = field(default_factory=dict)
    cache: HullCache | None = None
    repaired: tuple[Rejection, ...] = ()

    def jobs(self, asset_indices: Sequence[int] | None = None) -> dict[str, HullJob]:
        """Cache key → job of the deferred *cached* (CoACD) decompositions of these assets (default: all) that the
        cache lacks: the slow ones, worth running on workers. Uncached methods (a convex hull, milliseconds) are
        computed by :meth:`with_hulls` itself."""
        ids = [self.assets[i].asset_id for i in asset_indices] if asset_indices is not None else list(self.deferred)
        out: dict[str, HullJob] = {}
        for aid in ids:
            j = self.deferred.get(aid)
            if j is None or not j.cached or j.key in out:
                continue
            if self.cache is None or self.cache.load(j.key) is None:
                out[j.key] = j
        return out

    def with_hulls(self, asset_indices: Sequence[int], computed: dict[str, list] | None = None) -> ObjectLibrary:
        """A library whose assets ``asset_indices`` carry their hulls: from ``computed`` (cache key → parts in the
        normalised frame, also stored in the cache), the cache, or (uncached methods) computed here. Other
        deferred assets stay without hulls."""
        computed = dict(computed or {})
        if self.cache is not None:
            for k, parts in computed.items():
                self.cache.store(k, parts)
        assets = list(self.assets)
        deferred = dict(self.deferred)
        hits = misses = 0
        repaired = list(self.repaired)

        def finish(a: ObjectAsset, parts: Sequence[Hull]) -> ObjectAsset:
            keep, notes = checked_parts(a.asset_id, a.vertices, parts)
            repaired.extend((a.source, a.asset_id, n) for n in notes)
            return dataclasses.replace(a, hulls=keep)

        for i in sorted(set(int(x) for x in asset_indices)):
            a = assets[i]
            j = deferred.pop(a.asset_id, None)
            if j is None:
                continue
            if not j.cached:  # object frame already: exactly what the eager build computes
                assets[i] = finish(a, run_hull_job(j))
                continue
            parts = computed.get(j.key)
            if parts is None:
                parts = self.cache.load(j.key) if self.cache is not None else None
                hits += 1
            else:
                misses += 1
            if parts is None:
                raise RuntimeError(f"no decomposition of {a.asset_id} (cache key {j.key[:12]}…): compute it first")
            assets[i] = finish(a, [(v * j.extent + j.centre, f) for v, f in parts])
        return dataclasses.replace(self, assets=tuple(assets), deferred=deferred, cache_hits=self.cache_hits + hits,
                                   cache_misses=self.cache_misses + misses, repaired=tuple(repaired))

    def with_known_hulls(self, hulls_by_id: Mapping[str, Sequence[Hull]]) -> ObjectLibrary:
        """A library whose deferred assets named in ``hulls_by_id`` (asset id → convex parts, object frame, as a
        dataset stores them) carry those hulls and are no longer deferred. A grown dataset reuses the hulls it
        stored instead of the cache's (which may be cold, or on another machine), so its scenes stay consistent
        with the library it holds."""
        if not hulls_by_id:
            return self
        assets = list(self.assets)
        deferred = dict(self.deferred)
        for i, a in enumerate(assets):
            h = hulls_by_id.get(a.asset_id)
            if h and a.asset_id in deferred:
                deferred.pop(a.asset_id)
                assets[i] = dataclasses.replace(a, hulls=tuple((np.asarray(v, np.float64), np.asarray(f, np.int32))
                                                               for v, f in h))
        return dataclasses.replace(self, assets=tuple(assets), deferred=deferred)

    def instance(self, asset_index: int, scale: float, density: float, friction: float) -> ObjectAsset:
        """Exact rebuild of an instance: ``lib.instance(i, a.scale, a.density, a.friction)`` reproduces a
        sampled ``a`` of base asset ``i`` (``scale`` is relative to the base asset)."""
        return scale_asset(self.assets[asset_index], scale, density, friction)

    def sample(self, rng: np.random.Generator, count: int, size_dist: Distribution | None,
               density_dist: Distribution, friction_dist: Distribution,
               scale_dist: Distribution | None = None) -> tuple[ObjectAsset, ...]:
        """``count`` scaled instances of base assets drawn uniformly with replacement.

        Each instance's largest extent is drawn from ``size_dist`` (m; ``None`` keeps the base size), then
        multiplied by ``scale_dist`` (default 1); density (kg/m³) and friction come from their distributions.
        """
        if not self.assets:
            raise ValueError("the object library is empty (every mesh was rejected or the split is empty); "
                             f"rejected: {len(self.rejected)}; change objects.sources or objects.split")
        out = []
        for _ in range(int(count)):
            i = int(rng.integers(len(self.assets)))
            base = self.assets[i]
            s = 1.0
            if size_dist is not None:
                s = float(size_dist.sample(rng)) / float(np.max(np.ptp(base.vertices, axis=0)))
            if scale_dist is not None:
                s *= float(scale_dist.sample(rng))
            out.append(scale_asset(base, s, float(density_dist.sample(rng)), float(friction_dist.sample(rng))))
        return tuple(out)

    def summary(self) -> dict[str, int]:
        return {"assets": len(self.assets), "rejected": len(self.rejected), "cache_hits": self.cache_hits,
                "cache_misses": self.cache_misses}


@dataclass(frozen=True, eq=False)
class HullJob:
    """A deferred decomposition. For a cached method (CoACD): the mesh normalised as the cache keys it
    (``vertices`` (V, 3) float64, ``faces`` (F, 3) int32, unit frame), the way back to the object frame
    (``x * extent + centre``, m), the cache ``key`` and the ``params``. For an uncached method (``convex_hull``):
    the mesh in the object frame (``centre`` 0, ``extent`` 1) and a key naming method and mesh.
    :func:`run_hull_job` computes it (in any process)."""

    key: str
    vertices: np.ndarray
    faces: np.ndarray
    centre: np.ndarray
    extent: float
    params: dict
    method: str = "coacd"

    @property
    def cached(self) -> bool:
        return DECOMPOSITIONS.get(self.method).cached


def run_hull_job(job: HullJob) -> list:
    """Convex parts of a deferred job: for a cached method the normalised frame (what the cache stores), else
    the object frame."""
    if job.cached:
        return run_coacd(job.vertices, job.faces, job.params)
    return list(decompose(job.vertices, job.faces, convex=False, method=job.method, params=job.params, cache=None))


def _asset(raw: RawAsset, p: PreparedMesh, hulls: Sequence[Hull], objects: ObjectsSpec) -> ObjectAsset:
    density = 1000.0  # placeholder for base assets; instances get the spec's density
    return ObjectAsset(asset_id=raw.asset_id, source=raw.source, mesh_hash=mesh_hash(p.vertices, p.faces),
                       vertices=p.vertices, faces=p.faces, hulls=tuple(hulls), scale=1.0, density=density,
                       mass=density * p.volume, inertia=p.inertia_unit * density, friction=1.0,
                       split=split_of(raw.asset_id, objects.test_fraction))


def _coacd_job(args: tuple[np.ndarray, np.ndarray, dict]) -> list:
    return run_coacd(*args)


def build_library(objects_spec: ObjectsSpec, *, base_dir: str | os.PathLike[str] | None = None,
                  cache_dir: str | os.PathLike[str] | HullCache | None = None, workers: int = 1,
                  lazy: bool = False) -> ObjectLibrary:
    """Load, repair, decompose and split every object of ``objects_spec``.

    ``lazy=True`` defers the decomposition of every non-convex mesh (CoACD, cached ones too, and a convex hull):
    those assets get ``hulls=()`` and a :class:`HullJob` in ``deferred``; the caller decomposes only the assets its scenes use, where it likes (the
    pipeline: on the executor's workers) and fills them in with :meth:`ObjectLibrary.with_hulls`.

    ``cache_dir``: CoACD cache folder (or a :class:`HullCache`); default ``objects_spec.cache_dir``, then
    ``$GRASPFACTORY_CACHE`` / ``~/.cache/graspfactory``. Meshes that fail are recorded in ``rejected``.
    ``workers`` > 1 runs the CoACD cache misses in that many processes (one core each).
    """
    if isinstance(cache_dir, HullCache):
        cache = cache_dir
    else:
        cache = HullCache(cache_dir or objects_spec.cache_dir or default_cache_dir())
    h0, m0 = cache.hits, cache.misses
    base = pathlib.Path(base_dir) if base_dir is not None else None
    dec = objects_spec.decomposition
    params = dec.coacd_params()
    prepared, rejected = _prepared_meshes(objects_spec, base)
    # decomposition: convex meshes are their own hull; CoACD results come from the cache or are computed once
    plan = _plan_hulls(prepared, dec.method, params, cache, lazy)
    if plan.pending:
        _decompose_pending(plan.pending, params, cache, workers)
    for aid, (centre, extent, key) in plan.denorm.items():
        parts = cache.load(key)
        if parts is None:  # pragma: no cover - the entry was just written
            raise RuntimeError(f"hull cache entry {cache.path(key)} vanished")
        if key not in plan.pending:
            cache.hits += 1
        plan.hulls[aid] = tuple((v * extent + centre, f) for v, f in parts)
    repaired: list[Rejection] = []
    for raw, p in prepared:
        if plan.hulls[raw.asset_id]:  # deferred ones are checked when filled in (ObjectLibrary.with_hulls)
            plan.hulls[raw.asset_id], notes = checked_parts(raw.asset_id, p.vertices, plan.hulls[raw.asset_id])
            repaired.extend((raw.source, raw.asset_id, n) for n in notes)
    assets = [_asset(raw, p, plan.hulls[raw.asset_id], objects_spec) for raw, p in prepared]
    return ObjectLibrary(tuple(assets), tuple(rejected), cache.hits - h0, cache.misses - m0, deferred=plan.deferred,
                         cache=cache, repaired=tuple(repaired))


def _prepared_meshes(objects_spec: ObjectsSpec, base: pathlib.Path | None
                     ) -> tuple[list[tuple[RawAsset, PreparedMesh]], list[Rejection]]:
    """Every mesh of the spec's sources loaded and prepared (:func:`prepare_mesh`), those of the spec's split only,
    and the rejections (sources matching nothing, duplicate ids, meshes preparation refused)."""
    rejected: list[Rejection] = []
    seen: set[str] = set()
    prepared: list[tuple[RawAsset, PreparedMesh]] = []
    for src in objects_spec.sources:
        raws = SOURCES.get(src.type).load(src, base)
        if not raws:
            rejected.append((src.type, str(getattr(src, "path", src.type)), "source matched no meshes"))
        for raw in raws:
            if raw.asset_id in seen:
                rejected.append((raw.source, raw.name, f"duplicate asset id {raw.asset_id!r}"))
                continue
            seen.add(raw.asset_id)
            try:
                mesh, scale = raw.load()
                prepared.append((raw, prepare_mesh(mesh, scale)))
            except MeshRejected as e:
                log.info("rejected %s: %s", raw.asset_id, e)
                rejected.append((raw.source, raw.name, str(e)))
    if objects_spec.split != "all":
        prepared = [(r, p) for r, p in prepared if split_of(r.asset_id, objects_spec.test_fraction) == objects_spec.split]
    return prepared, rejected


@dataclass
class _HullPlan:
    """How each prepared mesh gets its convex parts (:func:`_plan_hulls`).

    hulls : asset id → parts known now (``()`` for deferred and cached ones, filled in later);
    pending : cache key → normalised mesh (V, 3), (F, 3) to decompose now (cache misses);
    denorm : asset id → (centre (3,) m, extent m, cache key) of the cached decompositions, normalised frame;
    deferred : asset id → the job that decomposes it later (``lazy``)."""

    hulls: dict[str, tuple] = field(default_factory=dict)
    pending: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    denorm: dict[str, tuple[np.ndarray, float, str]] = field(default_factory=dict)
    deferred: dict[str, HullJob] = field(default_factory=dict)


def _plan_hulls(prepared: Sequence[tuple[RawAsset, PreparedMesh]], method: str, params: dict, cache: HullCache,
                lazy: bool) -> _HullPlan:
    """Convex meshes (and uncached methods) are decomposed at once; cached methods look up the cache by the
    normalised mesh's key; with ``lazy`` every non-convex mesh becomes a :class:`HullJob` instead."""
    plan = _HullPlan()
    cached = DECOMPOSITIONS.get(method).cached
    for raw, p in prepared:
        if lazy and not p.convex and not cached:  # deferred too: a grown dataset decomposes only what it uses
            plan.deferred[raw.asset_id] = HullJob(f"{method}:{mesh_hash(p.vertices, p.faces)}", p.vertices, p.faces,
                                                  np.zeros(3), 1.0, dict(params), method=method)
            plan.hulls[raw.asset_id] = ()
            continue
        if p.convex or not cached:
            plan.hulls[raw.asset_id] = decompose(p.vertices, p.faces, convex=p.convex, method=method,
                                                 params=params, cache=None)
            continue
        vn, fn, centre, extent, h = normalised_mesh(p.vertices, p.faces)
        key = cache.key(h, params)
        if lazy:
            plan.deferred[raw.asset_id] = HullJob(key, vn, fn, np.asarray(centre, np.float64), float(extent),
                                                  dict(params), method=method)
            plan.hulls[raw.asset_id] = ()
            continue
        plan.denorm[raw.asset_id] = (centre, extent, key)
        if key not in plan.pending and cache.load(key) is None:
            plan.pending[key] = (vn, fn)
    return plan


def _decompose_pending(pending: Mapping[str, tuple[np.ndarray, np.ndarray]], params: dict, cache: HullCache,
                       workers: int) -> None:
    """CoACD on the cache misses (``workers`` > 1: that many spawned processes), stored in the cache."""
    log.info("CoACD: decomposing %d meshes (%d workers); results are cached in %s", len(pending), workers,
             cache.root)
    keys = list(pending)
    jobs = [(pending[k][0], pending[k][1], params) for k in keys]
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=mp.get_context("spawn")) as ex:
            results = list(ex.map(_coacd_job, jobs))
    else:
        results = [_coacd_job(j) for j in jobs]
    for k, r in zip(keys, results, strict=True):
        cache.store(k, r)
        cache.misses += 1


def complete_hulls(library: object, decomposition: object, *,
                   cache_dir: str | os.PathLike[str] | HullCache | None = None) -> ObjectLibrary:
    """An :class:`ObjectLibrary` of the same assets in which every asset carries convex parts.

    A dataset's stored library holds hulls only for the meshes its scenes used (decomposition is lazy), so a
    consumer that draws *other* objects from it (clutter-removal rounds draw from the whole test split) must
    decompose the rest first: an object without parts has no collision geom and falls through the table. The
    missing ones are decomposed here with ``decomposition`` (a :class:`DecompositionSpec`: the dataset spec's
    ``objects.decomposition``; CoACD results come from / go to the hull cache, so this is what generation
    would have computed), and checked like every part (:func:`checked_parts`). Assets that have hulls keep them.

    library : anything with ``assets`` (and optionally ``rejected``): an ObjectLibrary or a StoredLibrary.
    """
    cache = cache_dir if isinstance(cache_dir, HullCache) else HullCache(cache_dir or default_cache_dir())
    assets = list(library.assets)  # type: ignore[attr-defined]
    rejected = tuple(tuple(r) for r in (getattr(library, "rejected", ()) or ()))
    repaired = list(getattr(library, "repaired", ()) or ())
    method = str(getattr(decomposition, "method", "coacd"))
    params = decomposition.coacd_params() if hasattr(decomposition, "coacd_params") else {}
    h0, m0 = cache.hits, cache.misses
    for i, a in enumerate(assets):
        if a.hulls:
            continue
        v, f = np.asarray(a.vertices, np.float64), np.asarray(a.faces, np.int32)
        vol = mass_properties(v, f)[0]
        hv, hf = convex_hull(v)
        convex = bool(mass_properties(hv, hf)[0] <= vol * (1 + 1e-6) + 1e-15)
        parts = decompose(v, f, convex=convex, method=method, params=params,
                          cache=cache if DECOMPOSITIONS.get(method).cached else None)
        keep, notes = checked_parts(a.asset_id, v, parts)
        repaired.extend((a.source, a.asset_id, n) for n in notes)
        assets[i] = dataclasses.replace(a, hulls=keep)
        log.info("decomposed %s for simulation (%d parts; its dataset stored none)", a.asset_id, len(keep))
    return ObjectLibrary(tuple(assets), rejected, cache.hits - h0, cache.misses - m0, cache=cache,
                         repaired=tuple(repaired))


def volume_of(asset: ObjectAsset) -> float:
    """Enclosed volume of an asset's mesh, m³."""
    return mass_properties(asset.vertices, asset.faces)[0]


def sizes(assets: Sequence[ObjectAsset]) -> np.ndarray:
    """(N, 3) float64 bounding-box extents, m."""
    return np.array([np.ptp(a.vertices, axis=0) for a in assets])
