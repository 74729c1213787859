"""The Ray executor (the only module of graspfactory that imports Ray, and only when used).

Two ways to run, never mixed up:

* **local** (``address=None``): a *private* Ray instance started for this run
  (``ray.init(address="local", num_cpus=workers, …)``), whatever else runs on the machine — a cluster started
  with ``ray start``, another user's instance, a stale ``ray_current_cluster`` file, ``RAY_ADDRESS`` are all
  ignored. It is shut down by :meth:`RayExecutor.close`.
* **cluster** (``address="auto"``, ``"HOST:PORT"`` or ``"ray://HOST:10001"``): attach to a running cluster and use
  its resources (no ``num_cpus`` is passed). ``auto`` means ``RAY_ADDRESS``, else the address file of the last
  ``ray start`` on this machine (``$RAY_TMPDIR|$TMPDIR|/tmp`` + ``/ray/ray_current_cluster``) — never "some Ray
  process found on the machine". The address is probed first: a dead or missing cluster is a
  :class:`ClusterUnavailableError` within seconds. The output URL must be reachable from every node (shared
  file system or an object store such as ``s3://``).

Tasks are spread over the nodes (``SPREAD``). A task whose worker process or node died is retried
(``max_retries``); a retried shard is simply rewritten, since a shard only exists once its commit marker is
written. What each running task last :func:`~graspfactory.factory.executors.base.note` d (scene, stage, node,
pid) is kept in the cluster's key-value store, so a failure report names them even for a killed process.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import socket
import uuid
from collections.abc import Callable, Iterator, Sequence
from types import ModuleType
from typing import Any

from graspfactory.factory.executors.base import Item, Result, TaskError, _enter_task, describe_where, item_name

log = logging.getLogger(__name__)

#: Environment every worker needs (headless rendering, one BLAS thread per process, no telemetry).
WORKER_ENV = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "OMP_NUM_THREADS": "1",
              "RAY_USAGE_STATS_ENABLED": "0"}
#: Seconds to wait for a cluster's GCS port to answer before giving up.
PROBE_TIMEOUT_S = 3.0
_KV_NAMESPACE = "graspfactory"


class ClusterUnavailableError(ConnectionError):
    """``--address`` names no live Ray cluster (none started, stopped, or a stale address file)."""


def _ray() -> ModuleType:
    try:
        import ray
    except ImportError as e:  # pragma: no cover - ray is a dependency, but keep the message useful
        raise ImportError("--workers > 1 and --address need Ray: pip install 'ray>=2.9'") from e
    return ray


def ray_address_file() -> str:
    """Where ``ray start`` on this machine records its address (Ray's own rule: ``$RAY_TMPDIR``, else
    ``$TMPDIR`` on Linux, else ``/tmp``; then ``ray/ray_current_cluster``)."""
    base = os.environ.get("RAY_TMPDIR") or os.environ.get("TMPDIR") or "/tmp"
    return os.path.join(base, "ray", "ray_current_cluster")


def resolve_address(address: str, timeout_s: float = PROBE_TIMEOUT_S) -> str:
    """The concrete address to attach to (``HOST:PORT`` or ``ray://HOST:PORT``), after checking that it answers.

    Raises :class:`ClusterUnavailableError` (saying where the address came from and what to do) when no address
    is found or nothing listens there within ``timeout_s``.
    """
    source = f"--address {address}"
    if address == "auto":
        env = os.environ.get("RAY_ADDRESS", "").strip()
        path = ray_address_file()
        if env and env not in ("auto", "local"):
            address, source = env, "RAY_ADDRESS"
        elif os.path.exists(path):
            with open(path) as f:
                address, source = f.read().strip(), f"the address file {path}"
            if not address:
                raise ClusterUnavailableError(f"--address auto: {path} is empty; pass --address HOST:PORT")
        else:
            raise ClusterUnavailableError(
                f"--address auto: no Ray cluster is known on this machine (RAY_ADDRESS is unset and {path} does not "
                "exist). Start one with `ray start --head`, pass --address HOST:PORT, or drop --address to run on "
                "a private local instance (--workers N).")
    hostport = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = hostport.rstrip("/").rpartition(":")
    if not sep or not port.isdigit():
        raise ClusterUnavailableError(f"{source}: {address!r} is not HOST:PORT, ray://HOST:PORT or auto")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        stale = " (the cluster that wrote it has stopped: the file is stale; remove it or start a cluster)" \
            if source.startswith("the address file") else ""
        raise ClusterUnavailableError(
            f"no Ray cluster answers at {hostport} (from {source}){stale}: {type(e).__name__}: {e}. Start one with "
            "`ray start --head`, check the address, or drop --address to run on a private local instance.") from e
    return address


def _run_task(fn: Callable[..., Result], item: Item, kv_key: str, *args: object) -> Result:
    """Runs in the Ray worker: describe the worker, route :func:`note` to the cluster's KV store, call ``fn``."""
    import ray
    from ray.experimental import internal_kv

    ctx = ray.get_runtime_context()
    worker = {"executor": "ray", "host": socket.gethostname(), "pid": os.getpid(), "node": ctx.get_node_id(),
              "cluster": ctx.gcs_address}

    def sink(activity: dict[str, Any]) -> None:
        internal_kv._internal_kv_put(kv_key, json.dumps(activity, default=str), namespace=_KV_NAMESPACE)

    _enter_task(worker, sink)
    sink({"node": worker["node"], "pid": worker["pid"], "host": worker["host"]})
    try:
        return fn(item, *args)
    finally:
        _enter_task(None, None)


class RayExecutor:
    """Runs tasks as Ray tasks (one CPU each), retried ``max_retries`` times when a worker or node dies.

    workers : CPUs of the private local instance (ignored with ``address``: the cluster's CPUs count).
    address : ``None`` (private local instance), ``"auto"``, ``"HOST:PORT"`` or ``"ray://HOST:PORT"``.
    max_retries : retries of a task whose worker process or node died (also after an OOM kill, on a local
        instance, where this executor sets Ray's ``task_oom_retries``).
    object_store_memory : bytes of the local instance's object store.
    temp_dir : Ray's session directory of the local instance (default Ray's own).
    memory_usage_threshold : node memory fraction above which Ray's memory monitor kills a worker (local only;
        default Ray's 0.95).
    """

    def __init__(self, workers: int = 2, address: str | None = None, *, max_retries: int = 3,
                 object_store_memory: int | None = 10**9, temp_dir: str | None = None,
                 memory_usage_threshold: float | None = None) -> None:
        ray = _ray()
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        self.max_retries = max_retries
        self.address = address
        self._owns = False
        self._run_id = uuid.uuid4().hex[:12]
        self._names: dict[str, str] = {}  # digest keys -> a readable prefix of the item's name
        if not ray.is_initialized():
            common: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                      "runtime_env": {"env_vars": WORKER_ENV}}
            if address is None:
                sysconf: dict[str, Any] = {"task_oom_retries": int(max_retries)}
                if memory_usage_threshold is not None:
                    sysconf["memory_usage_threshold"] = float(memory_usage_threshold)
                kwargs = {**common, "address": "local", "num_cpus": workers,
                          "object_store_memory": object_store_memory, "_system_config": sysconf}
                if temp_dir:
                    kwargs["_temp_dir"] = str(temp_dir)
            else:
                kwargs = {**common, "address": resolve_address(address)}
            ray.init(**kwargs)
            self._owns = True
        self.workers = int(ray.cluster_resources().get("CPU", workers)) if address is not None else workers

    def nodes(self) -> list[dict[str, Any]]:
        """The alive nodes: ``node`` id, ``ip``, ``cpus``."""
        return [{"node": n["NodeID"], "ip": n.get("NodeManagerAddress"), "cpus": n.get("Resources", {}).get("CPU", 0)}
                for n in _ray().nodes() if n.get("Alive")]

    def activity(self, item: object) -> dict[str, Any]:
        """What the task of ``item`` last noted in this run (node, pid, scene, stage …); ``{}`` before it started."""
        from ray.experimental import internal_kv
        raw = internal_kv._internal_kv_get(self._key(item), namespace=_KV_NAMESPACE)
        return json.loads(raw) if raw else {}

    def running(self) -> dict[str, dict[str, Any]]:
        """The last note of every task of this run that has started and not yet been collected, keyed by the
        item's name (``str(item)``, e.g. a shard index or a benchmark cell id): node, pid, scene / cell, stage."""
        from ray.experimental import internal_kv
        prefix = f"{self._run_id}:"
        out = {}
        for k in internal_kv._internal_kv_list(prefix, namespace=_KV_NAMESPACE):
            raw = internal_kv._internal_kv_get(k, namespace=_KV_NAMESPACE)
            key = k.decode() if isinstance(k, bytes) else str(k)
            if raw:
                out[self._names.get(key, key[len(prefix):])] = json.loads(raw)
        return out

    def _key(self, item: object) -> str:
        """The key-value key of ``item``'s notes: its name when short, else a digest of it (a long repr, such as
        a dataclass holding a whole spec, must not become a key)."""
        name = str(item)
        if len(name) <= 120:
            return f"{self._run_id}:{name}"
        key = f"{self._run_id}:#{hashlib.sha1(name.encode()).hexdigest()[:16]}"
        self._names[key] = name[:120]
        return key

    def map(self, fn: Callable[..., Result], items: Sequence[Item], *args: object,
            label: str = "task") -> Iterator[tuple[Item, Result | TaskError]]:
        ray = _ray()
        remote = ray.remote(num_cpus=1, max_retries=self.max_retries, retry_exceptions=False,
                            scheduling_strategy="SPREAD")(_run_task)
        fn_ref = ray.put(fn)
        arg_refs = [ray.put(a) for a in args]  # shared once through the object store
        pending = {remote.remote(fn_ref, item, self._key(item), *arg_refs): item for item in items}
        try:
            while pending:
                refs = list(pending)
                done, _ = ray.wait(refs, num_returns=1)
                if len(refs) > 1:  # take every finished one in one pass (keeps the driver O(n) per batch)
                    done, _ = ray.wait(refs, num_returns=len(refs), timeout=0)
                for ref in done:
                    item = pending.pop(ref)
                    try:
                        yield item, ray.get(ref)
                    except Exception as e:  # noqa: BLE001 - classified and reported, the other items go on
                        yield item, self._task_error(e, item, label)
                    finally:
                        self._forget(item)
        finally:
            for ref in pending:  # the caller stopped early: do not leave tasks running
                ray.cancel(ref, force=True)

    def _forget(self, item: object) -> None:
        from ray.experimental import internal_kv
        try:
            internal_kv._internal_kv_del(self._key(item), namespace=_KV_NAMESPACE)
        except Exception:  # noqa: BLE001 - best effort
            pass

    def _task_error(self, e: BaseException, item: object, label: str) -> TaskError:
        ex = _ray().exceptions
        try:
            where = self.activity(item)
        except Exception:  # noqa: BLE001 - the cluster may be gone with the node
            where = {}
        at = describe_where(where)
        node = f" on node {str(where['node'])[:12]}… (pid {where.get('pid')})" if where.get("node") else ""
        tries = f"after {self.max_retries + 1} attempts"
        if isinstance(e, ex.OutOfMemoryError):
            kind, what = "out_of_memory", f"was killed by Ray's memory monitor (out of memory){node} {at}, {tries}"
        elif isinstance(e, ex.NodeDiedError):
            kind, what = "node_died", f"lost its node{node} {at}, {tries}"
        elif isinstance(e, (ex.WorkerCrashedError, ex.ObjectLostError)):
            kind, what = "worker_died", f"lost its worker process{node} {at}, {tries}"
        elif isinstance(e, ex.RayTaskError):
            cause = getattr(e, "cause", None)
            name = type(cause).__name__ if cause is not None else type(e).__name__
            first = str(cause) if cause is not None else (str(e).splitlines() or [""])[0]
            return TaskError(f"{label} {item_name(item)}: {name}: {first}" + (f" ({at})" if at else ""), item=item, kind="error",
                             where=where, traceback=str(e))
        else:
            kind, what = "error", f"failed: {type(e).__name__}: {(str(e).splitlines() or [''])[0]}{node} {at}"
        return TaskError(f"{label} {item_name(item)} {' '.join(what.split())}", item=item, kind=kind, where=where)

    def close(self) -> None:
        if self._owns:
            _ray().shutdown()
            self._owns = False
