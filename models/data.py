"""Torch datasets over stored scenes: projection, a byte-bounded cache, (scene, grasp) pairs, parallel loading.

* :class:`SceneDataset` wraps any indexable collection of :class:`~graspfactory.factory.core.payloads.SceneRecord`
  (``factory.store.open_dataset(url)``, a list of records, or several of those) and calls
  ``model.make_sample(record, rng, train)``. It reads **only the record fields the model declares**
  (``model.record_fields()``, names of :mod:`graspfactory.factory.store.fields`; a store reads just those
  arrays, a list of records is projected the same way so a missing declaration fails in every test) and keeps
  the projected records in a :class:`RecordCache` (LRU by bytes; ``cache="auto"`` = a quarter of the available
  memory, see :func:`cache_budget`).
* Its *items* are scenes, or — for a model whose ``sampler`` is ``"pairs"`` (VGN, as in its paper) — (scene,
  grasp) pairs: every labelled grasp whose centre lies in the scene's workspace, all positives and as many
  negatives, drawn once from stream ``"pairs"`` of the run seed (VGN rebalances its data the same way); such a
  model makes a sample with ``model.make_pair_sample(record, grasp_row, rng, train)``.
* The generator of item ``i`` in epoch ``e`` is derived from ``(seed, e, i)`` only (:func:`sample_rng`, its own
  named stream of the run seed), so a resumed run draws exactly the augmentations of an uninterrupted one.
* :class:`BatchPlan` says which items make the batch of a step (a seeded permutation per epoch) and
  :func:`iterate_batches` makes those batches in order, in worker processes (``torch.utils.data.DataLoader``
  with prefetch) or in this process: since a batch depends on its step alone, the batches — and so the
  trained weights — are the same for any worker count.
* :func:`collate` stacks the numpy arrays of a list of samples into torch tensors.
* The augmentation helpers the model families use (grid turns, image warps, point sampling) are in
  :mod:`graspfactory.models.augment`.

Synthetic scenes for tests and benchmarks live in :mod:`graspfactory.factory.testing.scenes`.
"""

from __future__ import annotations

import logging
import os
import time
import traceback
from collections import OrderedDict
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from graspfactory.factory.core.payloads import SceneRecord
from graspfactory.factory.core.rng import stream_rng
from graspfactory.factory.store.fields import check_fields, project_record, record_nbytes

log = logging.getLogger(__name__)

# ============================================================================================ sources


class ConcatRecords:
    """Several record collections seen as one (e.g. datasets opened from several URLs)."""

    def __init__(self, parts: Sequence[Any]) -> None:
        self.parts = list(parts)
        self.offsets = np.cumsum([0] + [len(p) for p in self.parts])
        hashes = {spec_hash_of(p) for p in self.parts}
        self.spec_hash = "+".join(sorted(h for h in hashes if h))

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def __getitem__(self, i: int) -> SceneRecord:
        if not 0 <= i < len(self):
            raise IndexError(f"record {i} out of range [0, {len(self)})")
        p = int(np.searchsorted(self.offsets, i, side="right") - 1)
        return self.parts[p][i - int(self.offsets[p])]

    def read(self, i: int, fields: frozenset[str]) -> SceneRecord:
        """Record ``i`` with only ``fields`` (each part's projected read)."""
        if not 0 <= i < len(self):
            raise IndexError(f"record {i} out of range [0, {len(self)})")
        p = int(np.searchsorted(self.offsets, i, side="right") - 1)
        return read_projected(self.parts[p], i - int(self.offsets[p]), fields)


def open_source(source: Any) -> Any:
    """A dataset URL/path (``factory.store.open_dataset``), a list of SceneRecords, or a list of URLs.

    Returns an object with ``len()`` and ``[i] -> SceneRecord``.
    """
    if isinstance(source, (str, Path)):
        try:
            from graspfactory.factory.store import open_dataset
        except ImportError as e:  # the store is another part of the project
            raise RuntimeError(f"cannot open dataset {str(source)!r}: factory.store is not available ({e})") from e
        return open_dataset(str(source))
    if isinstance(source, Sequence) and source and all(isinstance(s, (str, Path)) for s in source):
        return ConcatRecords([open_source(s) for s in source])
    if hasattr(source, "__len__") and hasattr(source, "__getitem__"):
        return source
    raise TypeError(f"expected a dataset URL, a list of URLs or a sequence of SceneRecords, got {type(source).__name__}")


def spec_hash_of(records: Any) -> str:
    """Spec hash of a record collection: ``.spec_hash`` if it has one, else that of its first record."""
    h = getattr(records, "spec_hash", None)
    if isinstance(h, str):
        return h
    try:
        return str(records[0].spec_hash) if len(records) else ""
    except Exception:  # pragma: no cover - exotic sources
        return ""


def sample_rng(seed: int, epoch: int, index: int, train: bool = True) -> np.random.Generator:
    """The generator of sample ``index`` in ``epoch`` of a run seeded with ``seed``: stream ``"train"``
    (augmentation) or, with ``train=False``, ``"eval"`` of :func:`graspfactory.factory.core.rng.stream_rng`."""
    return stream_rng(seed, "train" if train else "eval", epoch, index)


# ============================================================================================ memory

#: Share of the available memory an ``"auto"`` cache may fill (split between the loader's worker processes).
AUTO_CACHE_FRACTION = 0.25
_UNITS = {"": 1, "b": 1, "k": 1 << 10, "kb": 1 << 10, "kib": 1 << 10, "m": 1 << 20, "mb": 1 << 20, "mib": 1 << 20,
          "g": 1 << 30, "gb": 1 << 30, "gib": 1 << 30, "t": 1 << 40, "tb": 1 << 40, "tib": 1 << 40}


def available_memory_bytes() -> int:
    """``MemAvailable`` of ``/proc/meminfo`` (Linux), else psutil's, else 4 GiB."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except Exception:  # noqa: BLE001 - psutil missing or unsupported: a fixed guess
        return 4 << 30


def cache_budget(spec: str | int | float | None = "auto") -> int:
    """Bytes a record cache may hold: ``"auto"`` (or None) = :data:`AUTO_CACHE_FRACTION` of the available memory;
    ``"off"`` / ``"0"`` = no cache; a size like ``"512M"``, ``"4G"``, ``"1.5GiB"``; or a number of bytes."""
    if spec is None or (isinstance(spec, str) and spec.strip().lower() == "auto"):
        return int(AUTO_CACHE_FRACTION * available_memory_bytes())
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        if spec < 0:
            raise ValueError(f"cache size must be >= 0 bytes, got {spec}")
        return int(spec)
    text = str(spec).strip().lower()
    if text in ("off", "none", "no", "false"):
        return 0
    num = text.rstrip("abcdefghijklmnopqrstuvwxyz")
    unit = text[len(num):].strip()
    try:
        value = float(num)
    except ValueError:
        value = -1.0
    if unit not in _UNITS or value < 0:
        raise ValueError(f"cache size {spec!r}: expected auto, off, a number of bytes or a size like 512M, 4G")
    return int(value * _UNITS[unit])


class RecordCache:
    """Least-recently-used records by bytes: never holds more than ``max_bytes`` (a record larger than the budget
    is not kept). ``hits``, ``misses``, ``evictions`` count since creation."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max(int(max_bytes), 0)
        self._items: OrderedDict[Any, tuple[Any, int]] = OrderedDict()
        self.nbytes = 0
        self.hits = self.misses = self.evictions = 0

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key: Any) -> bool:
        return key in self._items

    def get(self, key: Any) -> Any | None:
        item = self._items.get(key)
        if item is None:
            self.misses += 1
            return None
        self._items.move_to_end(key)
        self.hits += 1
        return item[0]

    def put(self, key: Any, value: Any, nbytes: int) -> bool:
        """Keep ``value`` (``nbytes`` bytes), evicting the least recently used; False when it exceeds the budget."""
        nbytes = int(nbytes)
        if key in self._items:
            self.nbytes -= self._items.pop(key)[1]
        if nbytes > self.max_bytes:
            return False
        self._items[key] = (value, nbytes)
        self.nbytes += nbytes
        self._evict()
        return True

    def resize(self, max_bytes: int) -> None:
        self.max_bytes = max(int(max_bytes), 0)
        self._evict()

    def clear(self) -> None:
        self._items.clear()
        self.nbytes = 0

    def _evict(self) -> None:
        while self.nbytes > self.max_bytes and self._items:
            _, (_, n) = self._items.popitem(last=False)
            self.nbytes -= n
            self.evictions += 1

    def stats(self) -> dict[str, int]:
        return {"entries": len(self._items), "bytes": self.nbytes, "max_bytes": self.max_bytes, "hits": self.hits,
                "misses": self.misses, "evictions": self.evictions}


# ============================================================================================ datasets


def model_fields(model: Any) -> frozenset[str]:
    """The record fields ``model.make_sample`` reads (``model.record_fields()``; every field when it declares none)."""
    get = getattr(model, "record_fields", None)
    name = getattr(model, "name", type(model).__name__)
    return check_fields(get() if callable(get) else None, f"{name}.record_fields()")


def model_sampler(model: Any) -> str:
    """``"scenes"`` (one sample per scene) or ``"pairs"`` (one per labelled grasp, ``make_pair_sample``)."""
    s = str(getattr(model, "sampler", "scenes"))
    if s not in SAMPLERS:
        raise ValueError(f"{getattr(model, 'name', model)}: unknown sampler {s!r}; known: {', '.join(SAMPLERS)}")
    if s == "pairs" and not callable(getattr(model, "make_pair_sample", None)):
        raise ValueError(f"{getattr(model, 'name', model)}: sampler 'pairs' needs a make_pair_sample method")
    return s


#: What an item of a :class:`SceneDataset` is, per model: a scene, or one (scene, labelled grasp) pair.
SAMPLERS = ("scenes", "pairs")


def read_projected(records: Any, j: int, fields: frozenset[str]) -> SceneRecord:
    """Record ``j`` of ``records`` with only ``fields`` (the store's own projected read when it has one)."""
    read = getattr(records, "read", None)
    if callable(read):
        return read(j, fields)
    return project_record(records[j], fields)


@dataclass(frozen=True)
class PairIndex:
    """The (scene, grasp) pairs of a dataset: ``pairs (P, 2)`` int64 [scene position, grasp row], sorted, and
    ``label (P,)`` bool. ``positives``, ``negatives`` (kept), ``negatives_total``, ``outside`` (grasps whose centre
    lies outside the workspace box, left out) count the labelled grasps."""

    pairs: np.ndarray
    label: np.ndarray
    positives: int
    negatives: int
    negatives_total: int
    outside: int

    def __len__(self) -> int:
        return int(len(self.pairs))


def grasp_pairs(records: Any, indices: np.ndarray, seed: int, balance: bool) -> PairIndex:
    """Every labelled grasp of the scenes ``records[indices]`` whose centre lies in the scene's workspace box;
    with ``balance`` all positives and ``min(positives, negatives)`` negatives drawn without replacement from
    stream ``"pairs"`` of ``seed`` (all negatives when a dataset has no positive). Reads only the grasp tables."""
    rows, labels, outside = [], [], 0
    for p, j in enumerate(np.asarray(indices, np.int64)):
        r = read_projected(records, int(j), frozenset({"grasps"}))
        g = r.labels.grasps
        pos = np.asarray(g.position, np.float64)
        inside = np.all((pos >= r.scene.workspace_min) & (pos < r.scene.workspace_max), axis=1)
        outside += int((~inside).sum())
        k = np.flatnonzero(inside)
        rows.append(np.stack([np.full(len(k), p, np.int64), k.astype(np.int64)], axis=1))
        labels.append(np.asarray(g.success, bool)[k])
    pairs = np.concatenate(rows) if rows else np.zeros((0, 2), np.int64)
    label = np.concatenate(labels) if labels else np.zeros(0, bool)
    pos_i, neg_i = np.flatnonzero(label), np.flatnonzero(~label)
    n_neg = len(neg_i)
    if balance and len(pos_i) and len(neg_i) > len(pos_i):
        neg_i = np.sort(stream_rng(seed, "pairs").choice(neg_i, size=len(pos_i), replace=False))
    keep = np.sort(np.concatenate([pos_i, neg_i]))
    return PairIndex(pairs[keep], label[keep], int(len(pos_i)), int(len(neg_i)), int(n_neg), outside)


class SceneDataset(torch.utils.data.Dataset):
    """``model.make_sample`` over projected, cached scene records (or ``make_pair_sample`` over (scene, grasp)
    pairs when ``model.sampler == "pairs"``).

    Parameters
    ----------
    source : dataset URL, list of URLs, or sequence of SceneRecords (see :func:`open_source`).
    model : a GraspModel (``make_sample`` / ``make_pair_sample``, ``record_fields()``, ``sampler`` are used).
    train : augment (True) or not.
    seed : run seed; item ``i`` of epoch ``e`` uses :func:`sample_rng(seed, e, i) <sample_rng>`.
    indices : optional subset of record indices (e.g. a train/validation split).
    cache : byte budget of the record cache (:func:`cache_budget`: ``"auto"``, ``"off"``, ``"2G"``, bytes).
    """

    def __init__(self, source: Any, model: Any, *, train: bool = True, seed: int = 0,
                 indices: Sequence[int] | None = None, cache: str | int | None = "auto") -> None:
        self.records = open_source(source)
        self.train = bool(train)
        self.seed = int(seed)
        self.indices = np.arange(len(self.records)) if indices is None else np.asarray(indices, dtype=np.int64)
        if len(self.indices) == 0:
            raise ValueError("the dataset has no scenes (check the URL, the shard selection or the split)")
        self.epoch = 0
        self.spec_hash = spec_hash_of(self.records)
        self.cache = RecordCache(cache_budget(cache))
        self.read_s = self.make_s = 0.0  #: seconds spent reading records / making samples in this process
        self.worker_cache_bytes = self.cache.max_bytes  #: a loader worker's share (set by iterate_batches)
        self.worker_nice = 0  #: niceness a loader worker adds (set by iterate_batches)
        self.model = model

    # ------------------------------------------------------------------ the model decides what is read
    @property
    def model(self) -> Any:
        return self._model

    @model.setter
    def model(self, model: Any) -> None:
        self._model = model
        self.fields = model_fields(model)
        self.sampler = model_sampler(model)
        self._pairs: PairIndex | None = None
        self.cache.clear()

    @property
    def pairs(self) -> PairIndex:
        """The (scene, grasp) pairs (sampler ``"pairs"``), built on first use from the grasp tables only."""
        if self._pairs is None:
            balance = bool(getattr(getattr(self.model, "config", None), "balance", True))
            self._pairs = grasp_pairs(self.records, self.indices, self.seed, balance)
            if len(self._pairs) == 0:
                raise ValueError(f"{getattr(self.model, 'name', 'model')}: the scenes hold no labelled grasp inside "
                                 "their workspace; a (scene, grasp) sampler has nothing to draw")
            log.info("%s: %d (scene, grasp) pairs: %d positives, %d of %d negatives%s",
                     getattr(self.model, "name", "model"), len(self._pairs), self._pairs.positives,
                     self._pairs.negatives, self._pairs.negatives_total,
                     f", {self._pairs.outside} outside the workspace left out" if self._pairs.outside else "")
        return self._pairs

    def __len__(self) -> int:
        """Items per epoch: scenes, or (scene, grasp) pairs."""
        return len(self.pairs) if self.sampler == "pairs" else int(len(self.indices))

    @property
    def num_scenes(self) -> int:
        return int(len(self.indices))

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def record(self, i: int) -> SceneRecord:
        """Scene position ``i`` projected to the model's fields, from the cache when it holds it."""
        rec = self.cache.get(i)
        if rec is None:
            t0 = time.perf_counter()
            rec = read_projected(self.records, int(self.indices[i]), self.fields)
            self.read_s += time.perf_counter() - t0
            self.cache.put(i, rec, record_nbytes(rec))
        return rec

    def full_record(self, i: int) -> SceneRecord:
        """Scene position ``i`` with every field (no cache)."""
        return self.records[int(self.indices[i])]

    def sample(self, i: int, epoch: int | None = None) -> dict[str, np.ndarray]:
        """Item ``i`` of ``epoch`` (default: the current one)."""
        e = self.epoch if epoch is None else int(epoch)
        rng = sample_rng(self.seed, e, i, self.train)
        if self.sampler == "pairs":
            scene, row = (int(x) for x in self.pairs.pairs[i])
            rec = self.record(scene)
            t0 = time.perf_counter()
            out = self.model.make_pair_sample(rec, row, rng, self.train)
        else:
            rec = self.record(i)
            t0 = time.perf_counter()
            out = self.model.make_sample(rec, rng, self.train)
        self.make_s += time.perf_counter() - t0
        return out

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        return self.sample(i)


# ============================================================================================ batches


@dataclass(frozen=True)
class BatchPlan:
    """Which items make the batch of each step: epoch ``e`` is a permutation of the ``n`` items drawn from stream
    ``"batch_order"`` at (e,), cut into ``n // batch_size`` batches (a smaller dataset repeats its items)."""

    n: int
    batch_size: int
    seed: int

    @property
    def steps_per_epoch(self) -> int:
        return max(self.n // self.batch_size, 1) if self.n >= self.batch_size else 1

    def __call__(self, step: int) -> tuple[int, np.ndarray]:
        """(epoch, item positions) of the batch of ``step``."""
        epoch, k = divmod(int(step), self.steps_per_epoch)
        perm = stream_rng(self.seed, "batch_order", epoch).permutation(self.n)
        if self.n >= self.batch_size:
            return epoch, perm[k * self.batch_size:(k + 1) * self.batch_size]
        return epoch, np.resize(perm, self.batch_size)


#: Key of the loader's bookkeeping in a batch (popped by :func:`iterate_batches`' consumer).
STATS_KEY = "_loader"


class StepBatches(torch.utils.data.Dataset):
    """Item ``step`` = the collated batch of that step (``plan(step)`` → items of ``dataset``), plus
    ``batch[STATS_KEY]``: seconds reading records / making samples for it, cache counters and the process id."""

    def __init__(self, dataset: SceneDataset, plan: BatchPlan) -> None:
        self.dataset = dataset
        self.plan = plan

    def __len__(self) -> int:  # steps are unbounded; the sampler says which ones
        return 1 << 62

    def __getitem__(self, step: int) -> dict[str, Any]:
        ds = self.dataset
        r0, m0, t0 = ds.read_s, ds.make_s, time.perf_counter()
        try:
            epoch, idx = self.plan(step)
            batch: dict[str, Any] = collate([ds.sample(int(i), epoch) for i in idx])
        except Exception as e:  # in a worker: carried to the trainer and raised there with its own message
            if torch.utils.data.get_worker_info() is None:
                raise
            return {STATS_KEY: {"error": e, "traceback": traceback.format_exc()}}
        batch[STATS_KEY] = {"read_s": ds.read_s - r0, "make_s": ds.make_s - m0,
                            "batch_s": time.perf_counter() - t0, "pid": os.getpid(), **ds.cache.stats()}
        return batch


@dataclass(frozen=True)
class LoaderConfig:
    """How batches are made: ``workers`` processes (0 = in the trainer's process; -1 = :func:`default_workers`),
    each holding ``prefetch`` batches ahead, one torch thread each and ``nice`` added to their niceness, so that
    on a small machine the trainer's intra-op threads win the cores and the workers fill the idle time (a worker
    the trainer waits for runs at full speed: nothing else is runnable then). The cache budget is split evenly
    between the workers."""

    workers: int = -1
    prefetch: int = 2
    nice: int = 5

    def resolved_workers(self) -> int:
        return default_workers() if self.workers < 0 else int(self.workers)


def default_workers() -> int:
    """1 worker on a machine of up to 2 cores (the trainer keeps its intra-op threads), else half the cores, ≤ 4."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        n = os.cpu_count() or 1
    return 1 if n <= 2 else min(4, n // 2)


def _worker_init(worker_id: int) -> None:
    info = torch.utils.data.get_worker_info()
    ds = info.dataset.dataset
    ds.cache.resize(ds.worker_cache_bytes)  # the budget is for all workers together
    ds.read_s = ds.make_s = 0.0
    torch.set_num_threads(1)
    if ds.worker_nice > 0 and hasattr(os, "nice"):
        try:
            os.nice(ds.worker_nice)
        except OSError:  # not allowed here: run at the trainer's priority
            pass


def _passthrough(batch: Any) -> Any:
    return batch


def iterate_batches(batches: StepBatches, steps: Iterable[int], config: LoaderConfig = LoaderConfig()) -> Iterator[dict[str, Any]]:
    """The batches of ``steps``, in order: made in ``config.workers`` processes with prefetch, or here when 0.

    Each batch is the same for any worker count (it depends on its step only). An error in a worker is raised
    here as the same exception type with the worker's message. Use it for validation batches the same way."""
    steps = list(steps)
    workers = config.resolved_workers()
    if workers <= 0 or len(steps) <= 1:
        for s in steps:
            yield batches[s]
        return
    cache = batches.dataset.cache
    kept = cache.max_bytes
    loader = torch.utils.data.DataLoader(
        batches, batch_size=None, sampler=steps, num_workers=workers, prefetch_factor=max(int(config.prefetch), 1),
        collate_fn=_passthrough, worker_init_fn=_worker_init, persistent_workers=False,
        generator=torch.Generator().manual_seed(0), multiprocessing_context="fork" if hasattr(os, "fork") else None)
    batches.dataset.worker_cache_bytes = kept // workers
    batches.dataset.worker_nice = int(config.nice)
    cache.clear()  # the workers hold the records while they run (each its share); this process holds none
    cache.resize(0)
    try:
        for batch in loader:
            err = batch.get(STATS_KEY, {}).get("error")
            if err is not None:
                log.error("data loader worker failed:\n%s", batch[STATS_KEY]["traceback"])
                raise err
            yield batch
    finally:
        cache.resize(kept)


def collate(samples: Sequence[dict[str, Any]]) -> dict[str, torch.Tensor]:
    """Stack same-shape numpy arrays key by key into torch tensors with a leading batch axis.

    Raises ``ValueError`` naming the key when samples disagree on keys or shapes.
    """
    if not samples:
        raise ValueError("collate: empty batch")
    keys = list(samples[0])
    out: dict[str, torch.Tensor] = {}
    for k in keys:
        try:
            arrs = [np.asarray(s[k]) for s in samples]
        except KeyError:
            raise ValueError(f"collate: key {k!r} missing from some samples") from None
        shapes = {a.shape for a in arrs}
        if len(shapes) != 1:
            raise ValueError(f"collate: key {k!r} has different shapes in one batch: {sorted(shapes)}; "
                             "make_sample must pad to a fixed size")
        out[k] = torch.from_numpy(np.ascontiguousarray(np.stack(arrs, axis=0)))
    return out


def to_device(batch: dict[str, Any], device: torch.device | str) -> dict[str, Any]:
    return {k: (v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v) for k, v in batch.items()}
