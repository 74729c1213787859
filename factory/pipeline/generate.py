"""``generate``: a spec → a dataset. Builds the object library once, creates (or resumes) the store,
runs the shard tasks on an executor, shows progress and returns a summary."""

from __future__ import annotations

import dataclasses
import logging
import pathlib
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from graspfactory.factory.assets import ObjectLibrary, build_library
from graspfactory.factory.assets.library import HullJob, run_hull_job
from graspfactory.factory.core.payloads import FailureRecord
from graspfactory.factory.core.provenance import provenance
from graspfactory.factory.core.rng import scene_rng
from graspfactory.factory.executors import Executor, ShardTaskError, describe_where, make_executor
from graspfactory.factory.executors.base import note
from graspfactory.factory.pipeline.stages import run_shard, sample_assets
from graspfactory.factory.store import create_dataset
from graspfactory.factory.store.library import library_difference, read_library
from graspfactory.factory.store.urls import Location
from graspfactory.factory.store.writer import DatasetMismatchError, DatasetWriter, check_growth, is_dataset

if TYPE_CHECKING:
    from tqdm.std import tqdm as ProgressBar

    from graspfactory.factory.spec.schema import SceneSpec

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GenerateResult:
    """What a run did. ``timings`` are seconds per stage summed over the shards written in this run."""

    url: str
    scenes_planned: int
    shards_planned: int
    shards_skipped: int
    shards_written: int
    scenes_written: int
    failures: int
    failures_by_stage: dict[str, int]
    rejected_objects: int
    objects: int
    bytes_written: int
    wall_s: float
    library_s: float
    timings: dict[str, float] = field(default_factory=dict)
    peak_rss_bytes: int = 0
    #: the first failed scene of this run, "scene I (stage): reason", or "" when none failed
    first_failure: str = ""

    #: drops re-drawn by the scene builder's speed guard (``factory.scene.redraw``), by stage and by object
    redraws_by_stage: dict[str, int] = field(default_factory=dict)
    redraws_by_object: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Every planned scene of this run was written, and the run wrote something or resumed a finished one."""
        return self.failures == 0 and (self.scenes_written > 0 or self.shards_skipped > 0)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def build_object_library(spec: SceneSpec, *, lazy: bool = False) -> ObjectLibrary:
    """The spec's object library (``factory.assets.build_library``; hulls cached on disk). ``lazy``: CoACD
    decompositions are deferred (see :func:`decompose_used`)."""
    base = pathlib.Path(spec.source_file).resolve().parent if getattr(spec, "source_file", None) else pathlib.Path.cwd()
    if getattr(spec, "asset_root", None):
        base = pathlib.Path(spec.asset_root)
    return build_library(spec.objects, base_dir=base, cache_dir=spec.objects.cache_dir, lazy=lazy)


def planned_assets(spec: SceneSpec, library: ObjectLibrary, scenes: range) -> list[int]:
    """Base-asset indices the planned scenes use: scene i draws its objects first from
    ``scene_rng(seed, i, "scene")`` (:func:`stages.sample_assets`), so this replays exactly those draws."""
    ids = {a.asset_id: k for k, a in enumerate(library.assets)}
    used: set[int] = set()
    for i in scenes:
        used.update(ids[a.asset_id] for a in sample_assets(spec, library, scene_rng(int(spec.seed), i, "scene")))
    return sorted(used)


def _hull_task(key: str, jobs: dict[str, HullJob]) -> list:
    note(stage="decompose", mesh=key[:12])
    return run_hull_job(jobs[key])


def decompose_used(spec: SceneSpec, library: ObjectLibrary, ex: Executor, *, progress: bool = True) -> ObjectLibrary:
    """Decompose (CoACD) only the library meshes the planned ``spec.scenes`` use and the cache lacks, on the
    executor's workers in parallel, with a progress bar (meshes done, ETA); returns the library with those hulls
    filled in and nothing left deferred. A no-op for libraries that defer nothing."""
    if not getattr(library, "deferred", None):
        return library
    used = planned_assets(spec, library, range(int(spec.scenes)))
    jobs = library.jobs(used)
    computed: dict[str, Any] = {}
    if jobs:
        n_lib = len(library.deferred)
        log.warning("CoACD: decomposing %d of %d meshes (the ones %d planned scenes use; the rest are cached or "
                    "unused) on %d worker(s); results are cached in %s", len(jobs), n_lib, spec.scenes,
                    ex.workers, getattr(library.cache, "root", "?"))
        from tqdm.auto import tqdm
        bar = tqdm(total=len(jobs), unit="mesh", desc="CoACD", disable=not progress, dynamic_ncols=True, smoothing=0.1)
        errors = []
        try:
            for key, res in ex.map(_hull_task, list(jobs), jobs, label="mesh"):
                bar.update(1)
                if isinstance(res, ShardTaskError):
                    errors.append(res)
                    continue
                computed[key] = res
                library.cache.store(key, res)  # now, so an interrupted run keeps what it decomposed
        finally:
            bar.close()
        if errors:
            raise ShardTaskError(f"{len(errors)} mesh decomposition(s) failed: " + "; ".join(str(e) for e in errors[:3]),
                                 traceback=errors[0].traceback, where=errors[0].where)
    lib = library.with_hulls(used, computed)
    return dataclasses.replace(lib, deferred={})  # unused meshes stay undecomposed; nothing heavy is shipped


def reuse_stored_hulls(out: str, spec: SceneSpec, library: ObjectLibrary) -> ObjectLibrary:
    """When ``out`` holds a dataset of this spec (a resume or a grown run), fill the library's deferred assets
    with the hulls the dataset already stores, so only meshes it has none for are decomposed, and scenes of a
    grown dataset use exactly the hulls its library holds (not a cache's, which may be cold or another
    machine's). Refuses (``DatasetMismatchError``) a stored library of another identity before any CoACD."""
    if not getattr(library, "deferred", None):
        return library
    loc = Location.from_url(out)
    attrs = is_dataset(loc)
    if attrs is None or attrs.get("spec_hash") != spec.content_hash():
        return library
    stored = read_library(loc).assets
    why = library_difference(stored, library.assets)
    if why:
        raise DatasetMismatchError(f"{out}: the object library differs from the stored one ({why}); use another "
                                   "--out or --overwrite")
    return library.with_known_hulls({a.asset_id: a.hulls for a in stored if a.hulls})


def _record_shard_failure(writer: DatasetWriter, spec: SceneSpec, shard_index: int, err: ShardTaskError) -> None:
    """Put a shard that could not be written into the dataset's failure log (one record per planned scene: the
    stage the worker was in — ``write`` for the store —, the reason and the worker's traceback)."""
    where = dict(getattr(err, "where", {}) or {})
    stage = str(where.get("stage") or "write")
    reason = f"{getattr(err, 'kind', 'error')}: {err}"[:500]
    tb = str(getattr(err, "traceback", "") or "")
    tb = tb if len(tb) <= 4000 else "…" + tb[-4000:]
    fails = [FailureRecord(scene_index=i, stage=stage, reason=reason, seed=int(spec.seed), traceback=tb)
             for i in writer.shard_scenes(shard_index)]
    try:
        writer.record_failure(shard_index, fails, extra={"kind": getattr(err, "kind", "error"),
                                                         "where": describe_where(where)})
    except Exception as e:  # noqa: BLE001 - the store itself may be what failed; the error is raised anyway
        log.warning("could not record the failure of shard %d in %s: %s: %s", shard_index, writer.url,
                    type(e).__name__, e)


def _shard_task(shard_index: int, writer: DatasetWriter, spec: SceneSpec, library: ObjectLibrary) -> dict[str, Any]:
    return run_shard(writer, spec, library, shard_index)


def generate(spec: SceneSpec, out: str, *, workers: int = 1, address: str | None = None, overwrite: bool = False,
             progress: bool = True, executor: Executor | None = None, library: ObjectLibrary | None = None,
             command: list[str] | None = None, on_shard: Callable[[dict[str, Any]], None] | None = None,
             ray_options: dict[str, Any] | None = None) -> GenerateResult:
    """Generate ``spec.scenes`` scenes into the dataset at ``out`` (path or fsspec URL).

    Resumes a dataset of the same spec hash (committed shards are skipped); refuses one of another hash
    unless ``overwrite``. ``workers > 1`` or ``address`` run on Ray. Raises :class:`ShardTaskError` after all
    shards ran when some shard could not be written (the others stay committed; rerun to resume); it carries the
    first worker's ``traceback`` (the CLI prints it under ``--debug``).

    Grows a dataset: the spec hash leaves ``scenes`` out, so a larger ``spec.scenes`` than stored appends shards
    (and rewrites a short last shard); a smaller one raises ``DatasetShrinkError`` and changes nothing. CoACD runs
    first, on the executor's workers, only for the meshes the planned scenes use (:func:`decompose_used`).
    """
    t_start = time.perf_counter()
    # Refuse a mismatching output (another spec, fewer scenes than planned) before the (possibly slow) library build.
    _check_output(spec, out, overwrite)
    ex = executor or make_executor(workers, address, **(ray_options or {}))
    try:
        return _generate(spec, out, ex, overwrite=overwrite, progress=progress, library=library, command=command,
                         on_shard=on_shard, t_start=t_start)
    finally:
        if executor is None:
            ex.close()


def _generate(spec: SceneSpec, out: str, ex: Executor, *, overwrite: bool, progress: bool, library: ObjectLibrary | None,
              command: list[str] | None, on_shard: Callable[[dict[str, Any]], None] | None,
              t_start: float) -> GenerateResult:
    t0 = time.perf_counter()
    lib = library if library is not None else build_object_library(spec, lazy=True)
    if not overwrite:
        lib = reuse_stored_hulls(out, spec, lib)
    lib = decompose_used(spec, lib, ex, progress=progress)
    library_s = time.perf_counter() - t0
    rejected = tuple(getattr(lib, "rejected", ()) or ())
    for r in rejected:
        log.warning("object rejected: %s", " / ".join(map(str, r)))
    if not tuple(lib.assets):
        raise ValueError("the object library is empty (every object was rejected); see the rejection reasons above")
    writer = create_dataset(out, spec=spec, provenance=provenance(spec, command=command), overwrite=overwrite, library=lib)
    todo = writer.pending()
    skipped = writer.num_shards - len(todo)
    n_todo = sum(len(writer.shard_scenes(k)) for k in todo)

    timings: Counter[str] = Counter()
    fails: Counter[str] = Counter()
    redraw_stage: Counter[str] = Counter()
    redraw_object: Counter[str] = Counter()
    errors: list[ShardTaskError] = []
    written = scenes = nbytes = peak = 0
    first = ""
    bar = _progress(n_todo, progress, skipped)
    try:
        for k, res in ex.map(_shard_task, todo, writer, spec, lib, label="shard"):
            if isinstance(res, ShardTaskError):
                errors.append(res)
                log.error("%s", res)
                _record_shard_failure(writer, spec, k, res)
                bar.update(len(writer.shard_scenes(k)))
                continue
            written += 1
            scenes += len(res["scenes"])
            nbytes += int(res.get("bytes", 0))
            peak = max(peak, int(res.get("peak_rss_bytes", 0)))
            timings.update(res.get("timings", {}))
            fails.update(f["stage"] for f in res.get("failures", []))
            for f in res.get("failures", [])[:1]:
                if not first:
                    first = f"scene {f.get('scene_index', '?')} ({f['stage']}): {f.get('reason', '')}"
            rd = res.get("redraws") or {}
            redraw_stage.update(rd.get("by_stage", {}))
            redraw_object.update(rd.get("by_object", {}))
            if on_shard is not None:
                on_shard(res)
            bar.update(len(res["planned"]))
            bar.set_postfix(failed=sum(fails.values()), refresh=False)
    finally:
        bar.close()
    writer.finalize()
    if errors:
        for e in errors:  # the cause stays visible: --debug (or -v logging) prints every worker traceback
            if getattr(e, "traceback", ""):
                log.debug("worker traceback of %s:\n%s", e, e.traceback)
        raise ShardTaskError(f"{len(errors)} shard(s) could not be written (rerun the same command to resume): "
                             + "; ".join(str(e) for e in errors[:3]), traceback=errors[0].traceback,
                             where=errors[0].where)
    return GenerateResult(
        url=str(out), scenes_planned=writer.num_scenes, shards_planned=writer.num_shards, shards_skipped=skipped,
        shards_written=written, scenes_written=scenes, failures=sum(fails.values()),
        failures_by_stage=dict(sorted(fails.items())), rejected_objects=len(rejected), objects=len(tuple(lib.assets)),
        bytes_written=nbytes, wall_s=time.perf_counter() - t_start, library_s=library_s,
        timings={k: float(v) for k, v in sorted(timings.items())}, peak_rss_bytes=peak, first_failure=first,
        redraws_by_stage=dict(sorted(redraw_stage.items())), redraws_by_object=dict(sorted(redraw_object.items())))


def _check_output(spec: SceneSpec, out: str, overwrite: bool) -> None:
    loc = Location.from_url(out)
    attrs = is_dataset(loc)
    if attrs is not None and not overwrite and attrs.get("spec_hash") == spec.content_hash():
        check_growth(out, attrs, int(spec.scenes))
    if attrs is not None and not overwrite and attrs.get("spec_hash") != spec.content_hash():
        raise DatasetMismatchError(
            f"{out} holds a dataset of another spec (hash {str(attrs.get('spec_hash'))[:12]}…, this spec "
            f"{spec.content_hash()[:12]}…); use another --out or pass --overwrite to replace it")
    if attrs is None and loc.exists() and loc.ls_names():
        raise DatasetMismatchError(f"{out} exists and is not a graspfactory dataset; choose an empty or new location")


def _progress(total: int, enabled: bool, skipped: int) -> ProgressBar:
    from tqdm.auto import tqdm
    return tqdm(total=total, unit="scene", desc="generate" + (f" (resumed, {skipped} shards done)" if skipped else ""),
                disable=not enabled, dynamic_ncols=True, smoothing=0.1)
