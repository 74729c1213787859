"""The Ray executor (the only module of graspfactory that imports Ray, and only when used).

Local: ``ray.init(num_cpus=workers, include_dashboard=False, object_store_memory=…)``; a cluster:
``ray.init(address=…)`` (``auto`` or ``ray://host:10001``), where the output URL must be reachable from
every node (shared file system or an object store such as ``s3://``). Tasks whose worker process died
are retried (``max_retries``); a retried shard is simply rewritten, since a shard only exists once its
commit marker is written.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from factory.pipeline.executors import ShardTaskError

log = logging.getLogger(__name__)

#: Environment every worker needs (headless rendering, one BLAS thread per process, no telemetry).
WORKER_ENV = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "OMP_NUM_THREADS": "1",
              "RAY_USAGE_STATS_ENABLED": "0"}


def _ray() -> Any:
    try:
        import ray
    except ImportError as e:  # pragma: no cover - ray is a dependency, but keep the message useful
        raise ImportError("--workers > 1 and --address need Ray: pip install 'ray>=2.9'") from e
    return ray


class RayExecutor:
    """Runs shard tasks as Ray tasks (one CPU each), ``max_retries`` times on worker death."""

    def __init__(self, workers: int = 2, address: str | None = None, *, max_retries: int = 3,
                 object_store_memory: int | None = 10**9, temp_dir: str | None = None) -> None:
        ray = _ray()
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        self.workers = workers
        self.max_retries = max_retries
        self._owns = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                      "runtime_env": {"env_vars": WORKER_ENV}}
            if address is None:
                kwargs.update(num_cpus=workers, object_store_memory=object_store_memory)
                if temp_dir:
                    kwargs["_temp_dir"] = str(temp_dir)
            else:
                kwargs = {"address": address, "runtime_env": {"env_vars": WORKER_ENV}, "log_to_driver": False}
            ray.init(**kwargs)
            self._owns = True

    def map(self, fn: Callable[..., Any], items: Sequence[int], *args: Any) -> Iterator[tuple[int, Any]]:
        ray = _ray()
        remote = ray.remote(num_cpus=1, max_retries=self.max_retries)(fn)
        arg_refs = [ray.put(a) for a in args]  # shared once through the object store
        pending = {remote.remote(item, *arg_refs): item for item in items}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                item = pending.pop(ref)
                try:
                    yield item, ray.get(ref)
                except Exception as e:  # noqa: BLE001 - RayTaskError / WorkerCrashedError after retries
                    yield item, ShardTaskError(f"shard {item}: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")

    def close(self) -> None:
        if self._owns:
            _ray().shutdown()
            self._owns = False
