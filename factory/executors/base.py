"""The executor interface and the serial executor: run a task over items and yield results as they finish.

One code path, three executors:

* :class:`SerialExecutor` — in this process (tests, debugging; the default for one worker);
* :class:`graspfactory.factory.executors.ray.RayExecutor` — a private Ray instance on this machine (default
  for ``workers > 1``) or a Ray cluster (``address``). Only that module imports Ray, lazily.

Fault reporting is generic (the generation pipeline maps shards, the benchmark runner maps cells): a call that
fails yields a :class:`TaskError` naming the item, what went wrong (``kind``: ``error``, ``out_of_memory``,
``worker_died``, ``node_died``), the remote traceback where there is one, and ``where``: the last activity the
task reported with :func:`note` (e.g. ``{"scene": 3, "stage": "render"}``) — which survives the task's process,
so a worker killed by the OOM killer or ``kill -9`` still says what it was doing.
"""

from __future__ import annotations

import os
import socket
import traceback as _tb
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any, Protocol, TypeVar

#: An item a task is called with, and what the task returns.
Item = TypeVar("Item")
Result = TypeVar("Result")

#: What a failed task can be; ``kind`` of :class:`TaskError`.
TASK_ERROR_KINDS = ("error", "out_of_memory", "worker_died", "node_died")


class TaskError(RuntimeError):
    """A task failed after the executor's retries.

    item : the item the task was called with (``None`` for an error that sums up several).
    kind : one of :data:`TASK_ERROR_KINDS`.
    where : the task's last :func:`note` (e.g. ``{"scene": 3, "stage": "render", "node": …, "pid": …}``).
    traceback : the remote traceback (``kind == "error"``), else ``""``.
    """

    def __init__(self, message: str, *, item: object = None, kind: str = "error", where: Mapping[str, Any] | None = None,
                 traceback: str = "") -> None:
        if kind not in TASK_ERROR_KINDS:
            raise ValueError(f"TaskError kind must be one of {TASK_ERROR_KINDS}, got {kind!r}")
        super().__init__(message)
        self.item, self.kind, self.where, self.traceback = item, kind, dict(where or {}), traceback


#: The name the generation pipeline knows it by (a shard task that could not be written).
ShardTaskError = TaskError


def describe_where(where: Mapping[str, Any]) -> str:
    """``"during scene 3, stage render"`` from a task's last :func:`note` (``""`` when it noted nothing)."""
    parts = [f"{k} {where[k]}" for k in ("scene", "cell", "stage") if where.get(k) is not None]
    return ("during " + ", ".join(parts)) if parts else ""


def item_name(item: object, limit: int = 120) -> str:
    """How messages name an item: ``str(item)`` (a shard index, a cell id), cut to ``limit`` characters."""
    name = str(item)
    return name if len(name) <= limit else name[: limit - 1] + "…"


# --------------------------------------------------------------------------- what the running task says

_worker: dict[str, Any] = {}
_activity: dict[str, Any] = {}
_sink: Callable[[dict[str, Any]], None] | None = None


def worker_info() -> dict[str, Any]:
    """Where the current task runs: ``executor`` (serial | ray), ``host``, ``pid`` and, on Ray, ``node`` (the
    Ray node id) and ``cluster`` (the GCS address). Recorded in each shard's manifest entry."""
    return dict(_worker) if _worker else {"executor": "serial", "host": socket.gethostname(), "pid": os.getpid()}


def note(**fields: object) -> None:
    """Record what the current task is doing (``note(scene=3, stage="render")``); cheap, never raises.

    The executor keeps the last note of every running task outside the task's process, so a failure report
    (also for a process that was killed) names the scene and stage."""
    global _activity
    _activity = {**_activity, **fields}
    if _sink is not None:
        try:
            _sink({**_activity, **{k: v for k, v in _worker.items() if k in ("node", "pid", "host")}})
        except Exception:  # noqa: BLE001 - reporting must never break the task
            pass


def last_note() -> dict[str, Any]:
    """The current task's notes so far (in this process)."""
    return dict(_activity)


def _enter_task(worker: Mapping[str, Any] | None, sink: Callable[[dict[str, Any]], None] | None) -> None:
    """Executors call this around each task (worker description, where notes go)."""
    global _worker, _activity, _sink
    _worker, _activity, _sink = dict(worker or {}), {}, sink


# --------------------------------------------------------------------------- the interface and serial


class Executor(Protocol):
    workers: int

    def map(self, fn: Callable[..., Result], items: Sequence[Item], *args: object,
            label: str = "task") -> Iterator[tuple[Item, Result | TaskError]]:
        """Call ``fn(item, *args)`` for every item; yield ``(item, result)`` in completion order.
        A failing call yields ``(item, TaskError)`` instead of raising, so other items go on. ``label`` names an
        item in messages (``"shard"``, ``"cell"``)."""
        ...

    def close(self) -> None: ...


class SerialExecutor:
    """Runs every task in the calling process, in order."""

    workers = 1

    def map(self, fn: Callable[..., Result], items: Sequence[Item], *args: object,
            label: str = "task") -> Iterator[tuple[Item, Result | TaskError]]:
        for item in items:
            _enter_task(None, None)
            try:
                yield item, fn(item, *args)
            except Exception as e:  # noqa: BLE001 - reported by the caller after the other items
                where = last_note()
                msg = f"{label} {item_name(item)}: {type(e).__name__}: {e}"
                if describe_where(where):
                    msg += f" ({describe_where(where)})"
                yield item, TaskError(msg, item=item, kind="error", where=where,
                                      traceback="".join(_tb.format_exception(type(e), e, e.__traceback__)))
            finally:
                _enter_task(None, None)

    def close(self) -> None:
        pass
