"""Writing datasets: root attributes, the object library, shards committed atomically, the manifest.

Protocol (see ``factory/store/urls.py`` and ``docs/DATASET.md``):

1. ``create_dataset`` writes the root group (schema, resolved spec, spec hash, provenance) and the
   object library once. An existing dataset of the *same* spec hash is resumed; of another hash it is
   refused (:class:`DatasetMismatchError`) unless ``overwrite=True``, which deletes it first.
2. ``DatasetWriter.write_shard`` writes one shard group (locally under ``_tmp/`` and renamed to
   ``shards/<name>``; on object stores, which have no rename, in place at ``shards/<name>``) and then, last,
   the commit marker ``manifest/<name>.json`` (counts, failures, timings, bytes). Readers trust only
   markers. Shards of different tasks never share a file.
3. Resuming skips shards that have a marker; anything else of an interrupted run is rewritten.
4. A shard that could not be written is recorded in ``failures/<name>.json`` (:meth:`DatasetWriter.record_failure`;
   stage, reason, traceback per planned scene); readers include it in the failure log until a rerun commits it.
5. A grown dataset whose new scenes use meshes the stored library has no hulls for appends them as a committed
   hull batch (``store/library.py``) before any of its shards is written.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import logging
import math
import os
import socket
import time
import uuid
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict
from typing import Any, Protocol

import numpy as np

from graspfactory.factory.core.payloads import FailureRecord, SceneRecord
from graspfactory.factory.store import schema as S
from graspfactory.factory.store.codec import encode_shard
from graspfactory.factory.store.library import (
    LibraryInput,
    append_hulls,
    encode_library,
    library_difference,
    library_identity,
    library_parts,
    read_library,
    remove_uncommitted_hull_batches,
)
from graspfactory.factory.store.urls import Location

log = logging.getLogger(__name__)

#: Target uncompressed bytes per chunk of row-chunked arrays.
CHUNK_BYTES = 1 << 20


class StoreError(Exception):
    """A user-facing problem with a dataset location (the CLI prints it as one line, exit 2)."""


class DatasetMismatchError(StoreError):
    """The output holds a dataset of another spec (or is not a graspfactory dataset)."""


class DatasetShrinkError(StoreError):
    """A run asked for fewer scenes than the dataset already plans; datasets grow, they never shrink."""


def spec_dict_hash(spec_dict: Mapping[str, Any]) -> str:
    """sha256 of the canonical JSON of a spec dict without ``scenes`` (the planned count, not the content: a
    dataset grows), used when no SceneSpec.content_hash is available."""
    d = {k: v for k, v in spec_dict.items() if k != "scenes"}
    return hashlib.sha256(json.dumps(d, sort_keys=True, separators=(",", ":"), default=str).encode()).hexdigest()


def check_growth(url: str, stored: Mapping[str, Any], n: int) -> None:
    """Raise :class:`DatasetShrinkError` when ``n`` scenes are fewer than the ``stored`` root attributes plan."""
    old = int(stored.get("num_scenes", 0))
    if n < old:
        raise DatasetShrinkError(
            f"{url} already plans {old} scenes; this run asks for {n}. A dataset grows but never shrinks: nothing "
            f"was changed (rerun with --scenes {old} or more to resume or grow it, or --overwrite to start again)")


#: zstd level of every numeric array. Plain zstd (one thread per writer, so N workers use N cores) beat
#: blosc-zstd with byte shuffle on rendered depth here: smaller output at the same speed.
ZSTD_LEVEL = 3


def _compressor(dtype: np.dtype) -> Any:
    from zarr.codecs import ZstdCodec
    return ZstdCodec(level=ZSTD_LEVEL)


def _layout(spec: S.ArraySpec | None, shape: tuple[int, ...], dtype: np.dtype) -> tuple[tuple[int, ...], tuple[int, ...] | None]:
    """(chunks, shards) of an array: one chunk per scene for volumes and per view for images,
    about 1 MiB chunks for row tables; every array of a shard group is one Zarr shard (one file)."""
    n, trail = shape[0], shape[1:]
    row_bytes = max(1, int(np.prod(trail, dtype=np.int64)) * dtype.itemsize)
    if spec is not None and (spec.rows == "views" or (spec.rows == "scenes" and row_bytes >= 64 * 1024)):
        rows = 1
    else:
        rows = max(1, min(max(n, 1), CHUNK_BYTES // row_bytes))
    chunks = (rows, *[max(1, t) for t in trail])
    if n == 0 or any(t == 0 for t in trail):
        return chunks, None
    shards = (math.ceil(n / rows) * rows, *trail)
    return chunks, shards if shards != chunks else None


#: Chunk files named ``c.0.0.0`` (flat) instead of nested ``c/0/0/0`` folders: fewer folders to list and remove.
_KEYS = {"name": "default", "separator": "."}


def _array_kwargs(path: str, arr: np.ndarray, specs: Mapping[str, S.ArraySpec]) -> dict[str, Any]:
    if arr.dtype.kind in "UOT":
        return {"shape": arr.shape, "dtype": str, "chunks": (max(1, arr.shape[0]),), "chunk_key_encoding": _KEYS}
    spec = specs.get(path)
    chunks, shards = _layout(spec, arr.shape, arr.dtype)
    return {"shape": arr.shape, "dtype": arr.dtype, "chunks": chunks, "shards": shards,
            "compressors": _compressor(arr.dtype), "fill_value": spec.fill if spec is not None else 0,
            "chunk_key_encoding": _KEYS}


def write_group(url: str, arrays: Mapping[str, np.ndarray], attrs: Mapping[str, Any],
                specs: Mapping[str, S.ArraySpec]) -> None:
    """Write a fresh Zarr v3 group of arrays (chunked, sharded, zstd-compressed) with attributes.

    All arrays are created and written concurrently on zarr's event loop (one round trip of
    latency instead of one per array, which matters on object stores and with many small arrays).
    """
    import asyncio

    import zarr.api.asynchronous as za
    from zarr.core.sync import sync

    data = {p: np.asarray(a) for p, a in arrays.items()}
    parents = sorted({p.rsplit("/", i)[0] for p in data for i in range(1, p.count("/") + 1)}, key=lambda x: x.count("/"))

    async def run() -> None:
        g = await za.open_group(store=url, mode="w", zarr_format=3, attributes=dict(attrs))
        for depth in sorted({x.count("/") for x in parents}):  # intermediate groups, one level at a time
            await asyncio.gather(*(g.require_group(x) for x in parents if x.count("/") == depth))

        async def one(path: str, arr: np.ndarray) -> None:
            a = await g.create_array(path, **_array_kwargs(path, arr, specs))
            if arr.size:
                await a.setitem(Ellipsis, arr)

        await asyncio.gather(*(one(p, a) for p, a in data.items()))

    sync(run())


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _peak_rss_bytes() -> int:
    import resource
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


class DatasetWriter:
    """Handle on a dataset being written. Picklable (holds only the URL and small metadata), so executor
    tasks receive it and call :meth:`write_shard` for their own shard."""

    def __init__(self, url: str, root_attrs: Mapping[str, Any], asset_ids: Sequence[str]) -> None:
        self.url = str(url)
        self.attrs = dict(root_attrs)
        self.asset_index = {a: i for i, a in enumerate(asset_ids)}

    # ------------------------------------------------------------------ metadata
    @property
    def location(self) -> Location:
        return Location.from_url(self.url)

    @property
    def spec_hash(self) -> str:
        return str(self.attrs["spec_hash"])

    @property
    def num_scenes(self) -> int:
        return int(self.attrs["num_scenes"])

    @property
    def shard_size(self) -> int:
        return int(self.attrs["shard_size"])

    @property
    def num_shards(self) -> int:
        return math.ceil(self.num_scenes / self.shard_size) if self.num_scenes else 0

    def shard_scenes(self, shard_index: int) -> range:
        """Global scene indices planned for a shard."""
        lo = shard_index * self.shard_size
        return range(lo, min(lo + self.shard_size, self.num_scenes))

    def committed(self) -> set[int]:
        """Indices of shards with a commit marker."""
        out = set()
        for name in self.location.ls_names(S.MANIFEST_DIR):
            if name.startswith("shard-") and name.endswith(".json"):
                out.add(int(name[len("shard-"):-len(".json")]))
        return out

    def pending(self) -> list[int]:
        """Shards to write: those without a commit marker, and committed ones whose marker plans fewer scenes
        than the plan now gives them (the short last shard of a dataset that has since grown: it is rewritten
        whole, so a grown dataset equals one planned that large from the start)."""
        done = self.committed()
        loc = self.location
        out = []
        for k in range(self.num_shards):
            if k in done:
                want = list(self.shard_scenes(k))
                try:
                    planned = loc.read_json(S.MANIFEST_DIR, f"{S.shard_name(k)}.json").get("planned", want)
                except FileNotFoundError:
                    planned = None
                if planned is not None and list(planned) == want:
                    continue
            out.append(k)
        return out

    # ------------------------------------------------------------------ shards
    def write_shard(self, shard_index: int, records: Sequence[SceneRecord], failures: Sequence[FailureRecord] = (),
                    timings: Mapping[str, float] | None = None, *, scene_indices: Iterable[int] | None = None,
                    extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Write and commit one shard; returns its manifest entry.

        records : the scenes that succeeded (any order; stored sorted by scene index).
        failures : scenes of this shard that failed (stage, reason, seed, traceback).
        timings : seconds per stage summed over the shard's scenes; ``write`` is added here.
        scene_indices : the scenes the shard was meant to hold (default: the planned range).
        """
        t0 = time.perf_counter()
        loc = self.location
        records = sorted(records, key=lambda r: r.index)
        planned = list(scene_indices) if scene_indices is not None else list(self.shard_scenes(shard_index))
        for r in records:
            if r.spec_hash != self.spec_hash:
                raise DatasetMismatchError(f"scene {r.index} has spec hash {r.spec_hash[:12]}…, the dataset {self.spec_hash[:12]}…")
        arrays = encode_shard(records, self.asset_index)
        name = S.shard_name(shard_index)
        fail_dicts = [asdict(f) for f in failures]
        rows = {"scenes": len(records), "views": int(arrays["views/offsets"][-1]),
                "objects": int(arrays["objects/offsets"][-1]),
                **{t: int(arrays[f"tables/{t}/offsets"][-1]) for t in S.TABLES}}
        attrs = {"shard": shard_index, "spec_hash": self.spec_hash, "planned": planned, "failures": fail_dicts,
                 "rows": rows, "has_rgb": "views/rgb" in arrays}
        final = f"{S.SHARDS_DIR}/{name}"
        loc.rm(S.MANIFEST_DIR, f"{name}.json")  # a rewrite (grown dataset, shorter last shard) uncommits first
        if loc.has_rename:  # local: write aside, rename into place (atomic)
            tmp = f"{S.TMP_DIR}/{name}-{uuid.uuid4().hex[:12]}"
            write_group(loc.url(tmp), arrays, {S.ROOT_ATTR + "_shard": attrs}, S.SHARD_ARRAY_BY_PATH)
            loc.rm(final)  # an uncommitted leftover of an interrupted run
            os.makedirs(loc.path(S.SHARDS_DIR), exist_ok=True)
            loc.move(tmp, final)
        else:  # object store: no rename; write in place over any uncommitted leftover, the marker commits
            loc.rm(final)
            write_group(loc.url(final), arrays, {S.ROOT_ATTR + "_shard": attrs}, S.SHARD_ARRAY_BY_PATH)
        nbytes = loc.du(final)
        tim = dict(timings or {})
        tim["write"] = tim.get("write", 0.0) + (time.perf_counter() - t0)
        raw = int(sum(a.nbytes for a in arrays.values() if a.dtype.kind not in "UOT"))
        entry = {**attrs, "name": name, "scenes": [r.index for r in records], "bytes": nbytes, "raw_bytes": raw,
                 "timings": tim, "committed_at": _now(), "host": socket.gethostname(), "pid": os.getpid(),
                 "peak_rss_bytes": _peak_rss_bytes(), **dict(extra or {})}
        loc.write_json_atomic(entry, S.MANIFEST_DIR, f"{name}.json")
        loc.rm(S.FAILURES_DIR, f"{name}.json")  # committed now: an earlier write failure is history
        log.debug("committed %s: %d scenes, %d failures, %d bytes", name, len(records), len(failures), nbytes)
        return entry

    def record_failure(self, shard_index: int, failures: Sequence[FailureRecord], *,
                       extra: Mapping[str, Any] | None = None) -> None:
        """Record in the dataset's failure log a shard that could not be written (``failures/<name>.json``: one
        :class:`FailureRecord` per planned scene, e.g. stage ``write`` with the worker's reason and traceback).
        Readers list it while the shard has no commit marker; committing the shard (a resume) removes it."""
        name = S.shard_name(shard_index)
        doc = {"shard": shard_index, "name": name, "planned": list(self.shard_scenes(shard_index)),
               "spec_hash": self.spec_hash, "failures": [asdict(f) for f in failures], "recorded_at": _now(),
               **dict(extra or {})}
        self.location.write_json_atomic(doc, S.FAILURES_DIR, f"{name}.json")

    def failed_shards(self) -> list[dict[str, Any]]:
        """The failure records of shards that could not be written and are not committed since."""
        return read_failed_shards(self.location, self.committed())

    def finalize(self) -> dict[str, Any]:
        """Write ``manifest.json`` (all commit markers merged, for humans and quick listing) and return it."""
        loc = self.location
        entries = [loc.read_json(S.MANIFEST_DIR, f"{S.shard_name(k)}.json") for k in sorted(self.committed())]
        failed = self.failed_shards()
        doc = {"spec_hash": self.spec_hash, "num_scenes": self.num_scenes, "num_shards": self.num_shards,
               "complete": len(entries) == self.num_shards, "shards": entries, "updated_at": _now(),
               "failed_shards": [{k: f[k] for k in ("shard", "name", "recorded_at") if k in f} for f in failed]}
        loc.write_json_atomic(doc, "manifest.json")
        return doc


def read_failed_shards(loc: Location, committed: Iterable[int] = ()) -> list[dict[str, Any]]:
    """Failure records (``failures/shard-NNNNNN.json``) of shards not in ``committed``, by shard index."""
    done = set(committed)
    out = []
    for n in loc.ls_names(S.FAILURES_DIR):
        if n.startswith("shard-") and n.endswith(".json") and int(n[len("shard-"):-len(".json")]) not in done:
            try:
                out.append(loc.read_json(S.FAILURES_DIR, n))
            except FileNotFoundError:  # committed (and removed) meanwhile
                continue
    return sorted(out, key=lambda d: int(d.get("shard", 0)))


# ---------------------------------------------------------------------------------------------- create

class HashedSpec(Protocol):
    """What the store needs of a spec (a ``factory.spec.SceneSpec``): its dict and its content hash."""

    def to_dict(self) -> dict[str, Any]: ...

    def content_hash(self) -> str: ...


def _spec_parts(spec: HashedSpec | Mapping[str, Any]) -> tuple[dict[str, Any], str]:
    if isinstance(spec, Mapping):
        d = dict(spec)
        return d, spec_dict_hash(d)
    return spec.to_dict(), str(spec.content_hash())


def is_dataset(loc: Location) -> dict[str, Any] | None:
    if not loc.exists("zarr.json"):
        return None
    try:
        meta = loc.read_json("zarr.json")
    except Exception:  # noqa: BLE001 - an unreadable zarr.json is "not ours"
        return None
    attrs = (meta.get("attributes") or {}).get(S.ROOT_ATTR)
    return attrs if isinstance(attrs, dict) and attrs.get("format") == S.FORMAT_NAME else None


def read_root_attrs(url: str) -> dict[str, Any]:
    """The ``graspfactory`` root attributes of a dataset; :class:`StoreError` when it is not one."""
    loc = Location.from_url(url)
    attrs = is_dataset(loc)
    if attrs is None:
        what = "does not exist" if not loc.exists() else "is not a graspfactory dataset (no root attributes)"
        raise StoreError(f"{url}: {what}")
    return attrs


def create_dataset(url: str, *, spec: HashedSpec | Mapping[str, Any], provenance: Mapping[str, Any] | None = None, overwrite: bool = False,
                   library: LibraryInput = None, num_scenes: int | None = None, shard_size: int | None = None) -> DatasetWriter:
    """Create (or resume) a dataset at ``url``.

    spec : a SceneSpec (``to_dict()``, ``content_hash()``, ``scenes``, ``shard_size``, ``seed``, ``name``) or a
        plain spec dict (its hash is then the sha256 of its canonical JSON).
    library : ObjectLibrary(-like, ``.assets`` + ``.rejected``) or a sequence of base ObjectAssets; stored once.
    num_scenes, shard_size : default to ``spec.scenes`` / ``spec.shard_size``.

    Same spec hash already there → resumed (committed shards are kept, leftovers of interrupted writers
    removed); a larger ``num_scenes`` than stored grows the plan (root ``num_scenes`` and the stored spec's
    ``scenes``), a smaller one raises :class:`DatasetShrinkError` and changes nothing. Another hash (the hash
    leaves ``scenes`` out) → :class:`DatasetMismatchError` unless ``overwrite``.
    """
    spec_dict, spec_hash = _spec_parts(spec)
    loc = Location.from_url(url)
    existing = is_dataset(loc)
    if existing is not None and (overwrite or existing.get("spec_hash") != spec_hash):
        if not overwrite:
            raise DatasetMismatchError(
                f"{url} holds a dataset of another spec (hash {str(existing.get('spec_hash'))[:12]}…, "
                f"this spec {spec_hash[:12]}…); use another --out or pass --overwrite to replace it")
        loc.rm()
        existing = None
    elif existing is None and loc.exists() and loc.ls_names():
        raise DatasetMismatchError(f"{url} exists and is not a graspfactory dataset; choose an empty or new location")
    assets, rejected = library_parts(library)
    n = int(num_scenes if num_scenes is not None else spec_dict.get("scenes", 0))
    ss = int(shard_size if shard_size is not None else spec_dict.get("shard_size", 1) or 1)
    if existing is not None:
        if int(existing.get("schema_version", -1)) != S.SCHEMA_VERSION:
            raise DatasetMismatchError(f"{url}: schema version {existing.get('schema_version')} != {S.SCHEMA_VERSION}; use --overwrite")
        if int(existing.get("shard_size", ss)) != ss:
            raise DatasetMismatchError(f"{url}: stored shard_size {existing.get('shard_size')} != {ss}; keep the "
                                       "stored shard size to resume or grow, or use --overwrite")
        check_growth(url, existing, n)
        loc.rm(S.TMP_DIR)
        remove_uncommitted_hull_batches(loc)
        stored = read_library(loc).assets
        ids = [a.asset_id for a in stored]
        if assets:
            why = library_difference(stored, assets)
            if why:
                raise DatasetMismatchError(f"{url}: the object library differs from the stored one ({why}); use "
                                           "another --out or --overwrite")
            # the library grows: hulls of meshes the stored library has none for (lazy decomposition) are appended
            batch = append_hulls(loc, stored, assets, write_group=write_group)
            if batch is not None:
                log.info("%s: appended hull batch %s to the object library", url, batch)
        if n > int(existing.get("num_scenes", 0)):  # grow: the plan (and the stored spec's scenes) becomes n
            log.info("%s: growing from %s to %d planned scenes", url, existing.get("num_scenes"), n)
            existing = {**existing, "num_scenes": n, "spec": {**dict(existing.get("spec", {})), "scenes": n}}
            import zarr
            root = zarr.open_group(loc.url(), mode="a", zarr_format=3)
            root.attrs[S.ROOT_ATTR] = json.loads(json.dumps(existing, default=str))
        return DatasetWriter(url, existing, ids)

    attrs = {"format": S.FORMAT_NAME, "schema_version": S.SCHEMA_VERSION, "schema": S.schema_dict(),
             "spec": spec_dict, "spec_hash": spec_hash, "name": spec_dict.get("name", ""),
             "seed": spec_dict.get("seed", 0), "num_scenes": n, "shard_size": ss,
             "provenance": dict(provenance or {}), "created_at": _now()}
    import zarr
    # Library first, root attributes last: a root without attributes is not a dataset yet.
    write_group(loc.url(S.LIBRARY_GROUP), encode_library(assets),
                {"rejected": [list(r) for r in rejected], "identity": library_identity(assets)},
                {a.path: a for a in S.LIBRARY_ARRAYS})
    root = zarr.open_group(loc.url(), mode="a", zarr_format=3)
    root.attrs[S.ROOT_ATTR] = json.loads(json.dumps(attrs, default=str))
    return DatasetWriter(url, attrs, [a.asset_id for a in assets])


def write_records(url: str, records: Sequence[SceneRecord], *, spec_dict: Mapping[str, Any],
                  provenance: Mapping[str, Any] | None = None, library_assets: LibraryInput = (), overwrite: bool = False,
                  shard_size: int = 100, failures: Sequence[FailureRecord] = ()) -> DatasetWriter:
    """Write a whole dataset from records in memory (converters). Records are renumbered by position
    when their indices are not 0..N-1, and given the spec dict's hash."""
    spec_hash = spec_dict_hash(spec_dict)
    recs = [dataclasses.replace(r, index=i, spec_hash=spec_hash) if (r.index != i or r.spec_hash != spec_hash) else r
            for i, r in enumerate(records)]
    n_total = len(recs) + len(failures)
    w = create_dataset(url, spec=dict(spec_dict), provenance=provenance, overwrite=overwrite, library=library_assets,
                       num_scenes=max(len(recs), n_total), shard_size=shard_size)
    fail_by_shard: dict[int, list[FailureRecord]] = {}
    for f in failures:
        fail_by_shard.setdefault(f.scene_index // shard_size, []).append(f)
    for k in w.pending():
        rng = w.shard_scenes(k)
        w.write_shard(k, [r for r in recs if r.index in rng], fail_by_shard.get(k, ()), {})
    w.finalize()
    return w
