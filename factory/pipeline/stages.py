"""The per-scene stages and the per-shard task. Pure and seeded; never imports Ray.

Scene ``i`` of a spec is a function of (spec, object library, i) only: every stage draws from
``scene_rng(spec.seed, i, stream)``, so the worker count, the shard a scene lands in and retries
never change what is written.
"""

from __future__ import annotations

import dataclasses
import logging
import time
import traceback
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from graspfactory.factory.core.payloads import FailureRecord, ObjectAsset, SceneRecord
from graspfactory.factory.core.rng import scene_rng
from graspfactory.factory.executors.base import note, worker_info

if TYPE_CHECKING:
    import numpy as np

    from graspfactory.factory.assets.library import AssetIndex
    from graspfactory.factory.spec.schema import SceneSpec
    from graspfactory.factory.store.writer import DatasetWriter

log = logging.getLogger(__name__)

#: Stage names, in order, as they appear in failure logs and timings.
STAGES = ("assets", "scene", "render", "fuse", "label")
#: Characters of traceback kept per failure.
TRACEBACK_CHARS = 2000


class StageFailure(Exception):
    """A stage raised; carries the stage name."""

    def __init__(self, stage: str, error: BaseException) -> None:
        super().__init__(f"{stage}: {type(error).__name__}: {error}")
        self.stage, self.error = stage, error


def short_traceback(error: BaseException, limit: int = 6) -> str:
    text = "".join(traceback.format_exception(type(error), error, error.__traceback__, limit=-limit))
    return text if len(text) <= TRACEBACK_CHARS else "…" + text[-TRACEBACK_CHARS:]


def sample_assets(spec: SceneSpec, library: AssetIndex, rng: np.random.Generator) -> tuple[ObjectAsset, ...]:
    """The scene's objects: count from ``objects.count`` (at most the layout's ``max_objects``), then scaled
    instances from the library."""
    o = spec.objects
    count = int(o.count.sample(rng))
    if spec.layout.max_objects is not None:
        count = min(count, int(spec.layout.max_objects))
    return tuple(library.sample(rng, count, o.size, o.density, o.friction, scale_dist=o.scale))


def run_scene(spec: SceneSpec, library: AssetIndex, index: int, spec_hash: str,
              timings: dict[str, float] | None = None) -> SceneRecord:
    """Generate scene ``index``. Raises :class:`StageFailure` naming the stage that failed.

    timings : seconds per stage are added to it (also for the stages that ran before a failure).
    """
    from graspfactory.factory.fusion import fuse
    from graspfactory.factory.render import render_views
    from graspfactory.factory.scene import build_scene

    tim = timings if timings is not None else {}

    def timed(stage: str, fn: Callable[[], Any]) -> Any:
        note(scene=index, stage=stage)  # the executor's failure report names scene and stage, even after a kill
        t0 = time.perf_counter()
        try:
            return fn()
        except Exception as e:  # noqa: BLE001 - every failure is recorded with its stage
            raise StageFailure(stage, e) from e
        finally:
            tim[stage] = tim.get(stage, 0.0) + time.perf_counter() - t0

    seed = int(spec.seed)
    rng = scene_rng(seed, index, "scene")
    assets = timed("assets", lambda: sample_assets(spec, library, rng))
    state = timed("scene", lambda: build_scene(spec, assets, rng))
    views = timed("render", lambda: render_views(spec, state, scene_rng(seed, index, "render")))
    tsdf, cloud, view_clouds = timed("fuse", lambda: fuse(spec, state, views, scene_rng(seed, index, "fuse")))
    record = SceneRecord(index=index, seed=seed, spec_hash=spec_hash, scene=state, views=views, tsdf=tsdf,
                         cloud=cloud, view_clouds=view_clouds)
    if getattr(spec, "labels", None) is not None:
        def label() -> Any:
            from graspfactory.labelers import run_labels
            return run_labels(spec.labels, spec.gripper, record, scene_rng(seed, index, "label"))
        record = dataclasses.replace(record, labels=timed("label", label))
    return record


def run_shard(writer: DatasetWriter, spec: SceneSpec, library: AssetIndex, shard_index: int, *, scene_fn: Callable[..., SceneRecord] | None = None,
              scene_indices: Sequence[int] | None = None) -> dict[str, Any]:
    """Generate and commit one shard; returns its manifest entry (with ``timings``, ``failures``).

    Per-scene exceptions become :class:`FailureRecord` s in the shard's failure log; nothing is dropped.
    Exceptions of the write itself propagate (the executor retries or reports them).
    """
    fn = scene_fn or run_scene
    indices = list(scene_indices) if scene_indices is not None else list(writer.shard_scenes(shard_index))
    timings: dict[str, float] = {}
    records, failures = [], []
    for i in indices:
        try:
            records.append(fn(spec, library, i, writer.spec_hash, timings))
        except StageFailure as f:
            log.info("scene %d failed in %s: %s", i, f.stage, f.error)
            failures.append(FailureRecord(scene_index=i, stage=f.stage, reason=f"{type(f.error).__name__}: {f.error}"[:500],
                                          seed=int(spec.seed), traceback=short_traceback(f.error)))
    note(scene=None, stage="write")
    from graspfactory.factory.scene import count_redraws

    # the manifest entry records where the shard was made (executor, host, pid; on Ray the node id and cluster)
    # and the drops the scene builder's speed guard re-drew, by stage and by object
    redraws = count_redraws(n for r in records for n in r.scene.removed)
    return writer.write_shard(shard_index, records, failures, timings, scene_indices=indices,
                              extra={"worker": worker_info(), "redraws": redraws})
