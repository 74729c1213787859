"""Executors: run the shard task over shard indices and yield results as they finish.

One code path, three executors:

* :class:`SerialExecutor` — in this process (tests, debugging; the default for one worker);
* :class:`factory.pipeline.ray_executor.RayExecutor` — Ray on this machine (default for ``workers > 1``)
  or a Ray cluster (``address``). Only that module imports Ray, lazily.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol


class ShardTaskError(RuntimeError):
    """A shard task failed outside the per-scene stages (e.g. writing), after the executor's retries."""


class Executor(Protocol):
    workers: int

    def map(self, fn: Callable[..., Any], items: Sequence[int], *args: Any) -> Iterator[tuple[int, Any]]:
        """Call ``fn(item, *args)`` for every item; yield ``(item, result)`` in completion order.
        A failing call yields ``(item, ShardTaskError)`` instead of raising, so other items go on."""
        ...

    def close(self) -> None: ...


class SerialExecutor:
    """Runs every task in the calling process, in order."""

    workers = 1

    def map(self, fn: Callable[..., Any], items: Sequence[int], *args: Any) -> Iterator[tuple[int, Any]]:
        for item in items:
            try:
                yield item, fn(item, *args)
            except Exception as e:  # noqa: BLE001 - reported by the caller after the other shards
                yield item, ShardTaskError(f"shard {item}: {type(e).__name__}: {e}")

    def close(self) -> None:
        pass


def make_executor(workers: int = 1, address: str | None = None, **ray_options: Any) -> Executor:
    """Serial for one local worker, Ray otherwise (``address`` = a Ray cluster, e.g. ``auto``)."""
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if address is None and workers == 1:
        return SerialExecutor()
    from factory.pipeline.ray_executor import RayExecutor
    return RayExecutor(workers=workers, address=address, **ray_options)
