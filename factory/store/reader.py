"""Reading datasets: all committed shards as one indexable collection of SceneRecords (numpy only).

Example::

    from graspfactory.factory.store import open_dataset
    ds = open_dataset("data/pile.zarr")          # or "s3://bucket/pile.zarr", "memory://x"
    len(ds); rec = ds[12]                          # SceneRecord; rec.tsdf.tsdf is (40, 40, 40) float32
    rec = ds.read(12, {"tsdf", "grasps"})          # only those arrays read (factory.store.fields)
    ds.summary()["failures_by_stage"]; ds.library.assets[0].vertices
"""

from __future__ import annotations

import bisect
import functools
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

import numpy as np

from graspfactory.factory.core.payloads import (
    FailureRecord,
    GraspTable,
    LabelSet,
    PointLabels,
    SceneRecord,
    SuctionTable,
)
from graspfactory.factory.store import schema as S
from graspfactory.factory.store.codec import SMALL_ARRAYS, decode_scene
from graspfactory.factory.store.fields import check_fields
from graspfactory.factory.store.library import HULLS_DIR, StoredLibrary, read_library
from graspfactory.factory.store.urls import Location
from graspfactory.factory.store.writer import StoreError, read_failed_shards, read_root_attrs


class ShardReader:
    """One committed shard: per-scene arrays loaded on open, large arrays read per scene."""

    def __init__(self, loc: Location, entry: dict[str, Any], library: StoredLibrary) -> None:
        import zarr
        self.entry = entry
        self.name = entry["name"]
        self.group = zarr.open_group(loc.url(S.SHARDS_DIR, self.name), mode="r")
        self.has_rgb = bool(entry.get("has_rgb", False))
        self.library = library
        self._arrays: dict[str, Any] = {}
        self.small = self.fetch({p: Ellipsis for p in SMALL_ARRAYS})

    def __len__(self) -> int:
        return int(self.small["scene/index"].shape[0])

    def array(self, path: str) -> Any:
        a = self._arrays.get(path)
        if a is None:
            a = self._arrays[path] = self.group[path]
        return a

    def get(self, path: str, index: slice | int) -> np.ndarray:
        return self.fetch({path: index})[path]

    def fetch(self, requests: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """Read {path: rows} concurrently (one round trip on zarr's event loop instead of one per array)."""
        import asyncio

        from zarr.core.sync import sync

        out: dict[str, np.ndarray] = {}
        todo = []
        for path, index in requests.items():
            a = self.array(path)
            if isinstance(index, slice) and index.stop <= index.start:  # zero rows: no I/O
                out[path] = np.zeros((0, *a.shape[1:]), dtype=a.dtype if a.dtype.kind not in "OT" else str)
            else:
                todo.append((path, a, index))

        if not all(hasattr(a, "_async_array") for _, a, _ in todo):  # another zarr 3.x layout: one by one
            values = [a[index] for _, a, index in todo]
        else:
            async def run() -> list[Any]:
                return await asyncio.gather(*(a._async_array.getitem(index) for _, a, index in todo))
            values = sync(run())
        for (path, _, _), value in zip(todo, values, strict=True):
            out[path] = np.asarray(value)
        return out

    def record(self, s: int, fields: Iterable[str] | None = None) -> SceneRecord:
        """Scene row ``s``, reading only the arrays of the record ``fields`` (``factory.store.fields``; None = all)."""
        return decode_scene(self.fetch, self.small, s, self.library, self.has_rgb, fields)

    def table_columns(self, table: str, columns: Iterable[str]) -> list[dict[str, np.ndarray]]:
        """Per scene row, {column: values} of ragged table ``table`` (e.g. ``"grasps"``), one request per column."""
        if table not in S.TABLES:
            raise ValueError(f"unknown table {table!r}; known: {', '.join(S.TABLES)}")
        known = [c.name for c in S.TABLES[table][0].columns()]
        cols = list(columns)
        bad = sorted(set(cols) - set(known))
        if bad:
            raise ValueError(f"table {table!r} has no column(s) {bad}; its columns: {', '.join(known)}")
        off = self.small[f"tables/{table}/offsets"]
        got = self.fetch({f"tables/{table}/{c}": slice(0, int(off[-1])) for c in cols})
        return [{c: got[f"tables/{table}/{c}"][off[s]:off[s + 1]] for c in cols} for s in range(len(self))]

    def label_sets(self) -> list[LabelSet]:
        """The labels of every scene of the shard, reading only the label tables (one request per column)."""
        names = {"grasps": GraspTable, "suction": SuctionTable, "point_labels": PointLabels}
        got = self.fetch({f"tables/{n}/{c.name}": slice(0, int(self.small[f"tables/{n}/offsets"][-1]))
                          for n, cls in names.items() for c in cls.columns()})
        out = []
        for s in range(len(self)):
            parts = {}
            for n, cls in names.items():
                off = self.small[f"tables/{n}/offsets"]
                parts[n] = cls.from_columns({c.name: got[f"tables/{n}/{c.name}"][off[s]:off[s + 1]]
                                             for c in cls.columns()})
            out.append(LabelSet(**parts))
        return out


class Dataset:
    """A graspfactory dataset: ``len(ds)``, ``ds[i]`` → :class:`SceneRecord` (i-th stored scene, in scene
    index order), iteration, ``spec_dict``, ``spec_hash``, ``library``, ``failures``, ``summary()``."""

    def __init__(self, url: str) -> None:
        self.url = str(url)
        self.loc = Location.from_url(self.url)
        self.attrs = read_root_attrs(self.url)
        version = int(self.attrs.get("schema_version", -1))
        if version > S.SCHEMA_VERSION:
            raise StoreError(f"{url}: schema version {version} is newer than this graspfactory ({S.SCHEMA_VERSION}); upgrade")
        self.entries = [self.loc.read_json(S.MANIFEST_DIR, n) for n in self.loc.ls_names(S.MANIFEST_DIR)
                        if n.startswith("shard-") and n.endswith(".json")]
        self.entries.sort(key=lambda e: int(e["shard"]))
        self._starts = np.cumsum([0] + [len(e["scenes"]) for e in self.entries]).tolist()

    # ------------------------------------------------------------------ metadata
    @property
    def spec_dict(self) -> dict[str, Any]:
        return dict(self.attrs["spec"])

    @property
    def spec_hash(self) -> str:
        return str(self.attrs["spec_hash"])

    @property
    def provenance(self) -> dict[str, Any]:
        return dict(self.attrs.get("provenance", {}))

    @property
    def num_shards_planned(self) -> int:
        n, ss = int(self.attrs["num_scenes"]), int(self.attrs["shard_size"])
        return -(-n // ss) if n else 0

    @functools.cached_property
    def library(self) -> StoredLibrary:
        """The object library: base group plus committed hull batches (``store.library.read_library``)."""
        return read_library(self.loc)

    @functools.cached_property
    def failed_shards(self) -> list[dict[str, Any]]:
        """Records of shards that could not be written (``failures/<name>.json``) and are not committed since."""
        return read_failed_shards(self.loc, [int(e["shard"]) for e in self.entries])

    @property
    def failures(self) -> list[FailureRecord]:
        """The failure log: failed scenes of committed shards and the scenes of shards that could not be written
        (stage ``write`` or the stage the worker was in, with the worker's reason and traceback)."""
        out = [FailureRecord(**f) for e in self.entries for f in e.get("failures", [])]
        out += [FailureRecord(**f) for d in self.failed_shards for f in d.get("failures", [])]
        return sorted(out, key=lambda f: (f.scene_index, f.stage))

    @property
    def scene_indices(self) -> list[int]:
        return [i for e in self.entries for i in e["scenes"]]

    # ------------------------------------------------------------------ records
    def __len__(self) -> int:
        return int(self._starts[-1])

    @functools.lru_cache(maxsize=8)  # noqa: B019 - a Dataset lives as long as its user wants it
    def shard(self, k: int) -> ShardReader:
        """Reader of the k-th committed shard (position in ``entries``)."""
        return ShardReader(self.loc, self.entries[k], self.library)

    def locate(self, i: int) -> tuple[int, int]:
        """(committed shard position, row inside it) of the i-th stored scene."""
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"scene {i} out of range: the dataset holds {n} scenes")
        k = bisect.bisect_right(self._starts, i) - 1
        return k, i - self._starts[k]

    def __getitem__(self, i: int) -> SceneRecord:
        k, s = self.locate(int(i))
        return self.shard(k).record(s)

    def read(self, i: int, fields: Iterable[str] | None = None) -> SceneRecord:
        """The i-th stored scene with only the record ``fields`` read (``factory.store.fields``: e.g.
        ``{"tsdf", "grasps"}``; ``None`` = all, the same as ``ds[i]``). Parts left out are empty placeholders."""
        k, s = self.locate(int(i))
        return self.shard(k).record(s, fields)

    def projected(self, fields: Iterable[str] | None) -> ProjectedDataset:
        """This dataset seen through a projection: ``len()`` and ``[i]`` → ``self.read(i, fields)``."""
        return ProjectedDataset(self, check_fields(fields))

    def table_columns(self, table: str, columns: Iterable[str]) -> list[dict[str, np.ndarray]]:
        """{column: values} of table ``table`` for every stored scene, in ``ds[i]`` order, reading just those
        columns (e.g. the grasp labels and positions a (scene, grasp) sampler indexes)."""
        cols = list(columns)
        return [row for k in range(len(self.entries)) for row in self.shard(k).table_columns(table, cols)]

    def __iter__(self) -> Iterator[SceneRecord]:
        for i in range(len(self)):
            yield self[i]

    def iter_labels(self) -> Iterator[LabelSet]:
        """The LabelSet of every stored scene, in ``ds[i]`` order, without reading views or TSDFs.

        The label summary of ``graspfactory inspect`` is computed from these by the labelers
        (``labelers.stats.dataset_label_summary(ds)``): the store knows the tables, not what they mean."""
        for k in range(len(self.entries)):
            yield from self.shard(k).label_sets()

    def by_scene_index(self, scene_index: int) -> SceneRecord:
        """The scene whose global index (``SceneRecord.index``) is ``scene_index``."""
        for k, e in enumerate(self.entries):
            if scene_index in e["scenes"]:
                return self.shard(k).record(e["scenes"].index(scene_index))
        raise KeyError(f"scene index {scene_index} is not stored (failed or not generated yet)")

    # ------------------------------------------------------------------ summary
    def summary(self) -> dict[str, Any]:
        """Counts, failures by stage, rows per table, bytes and time per stage (JSON-ready)."""
        rows: Counter[str] = Counter()
        timings: Counter[str] = Counter()
        for e in self.entries:
            rows.update(e.get("rows", {}))
            timings.update(e.get("timings", {}))
        n = len(self)
        fails = self.failures
        attempted = n + len(fails)
        lib = self.library
        nbytes = (sum(int(e.get("bytes", 0)) for e in self.entries) + self.loc.du(S.LIBRARY_GROUP)
                  + self.loc.du(HULLS_DIR))
        return {
            "url": self.url,
            "name": self.attrs.get("name", ""),
            "spec_hash": self.spec_hash,
            "seed": self.attrs.get("seed"),
            "schema_version": self.attrs.get("schema_version"),
            "scenes": n,
            "scenes_planned": int(self.attrs["num_scenes"]),
            "shards": len(self.entries),
            "shards_planned": self.num_shards_planned,
            "complete": len(self.entries) == self.num_shards_planned,
            "failures": len(fails),
            "failures_by_stage": dict(sorted(Counter(f.stage for f in fails).items())),
            "failure_log": [{"scene_index": f.scene_index, "stage": f.stage, "reason": f.reason, "seed": f.seed,
                             "traceback": f.traceback} for f in fails[:50]],
            "failed_shards": [d.get("name", "") for d in self.failed_shards],
            "objects": len(lib),
            "rejected_objects": len(lib.rejected),
            "rejected": [{"source": r[0], "name": r[1], "reason": r[2]} for r in lib.rejected],
            "rows": {k: int(rows.get(k, 0)) for k in ("scenes", "views", "objects", *S.TABLES)},
            "bytes": int(nbytes),
            "raw_bytes": int(sum(int(e.get("raw_bytes", 0)) for e in self.entries)),
            "time_per_stage_s": {k: round(float(v), 4) for k, v in sorted(timings.items())},
            "time_per_scene_s": {k: round(float(v) / attempted, 5) for k, v in sorted(timings.items())} if attempted else {},
            "peak_rss_bytes_max": max((int(e.get("peak_rss_bytes", 0)) for e in self.entries), default=0),
            "provenance": self.provenance,
        }


class ProjectedDataset:
    """A :class:`Dataset` read through a projection: ``[i]`` → ``dataset.read(i, fields)``."""

    def __init__(self, dataset: Dataset, fields: frozenset[str]) -> None:
        self.dataset = dataset
        self.fields = fields
        self.spec_hash = dataset.spec_hash

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, i: int) -> SceneRecord:
        return self.dataset.read(i, self.fields)


def open_dataset(url: str) -> Dataset:
    """Open a dataset (local path or fsspec URL) for reading. Raises :class:`StoreError` if it is not one."""
    return Dataset(url)
