"""The clock of the labeler perf scripts: process CPU time by default (per-core throughput = work / CPU time,
robust to other processes sharing the cores), the wall clock when ``GF_BENCH_WALL`` is set (``--wall``)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def clock() -> float:
    """Seconds of the chosen clock (process CPU time, or ``time.perf_counter`` under ``GF_BENCH_WALL``)."""
    return time.perf_counter() if os.environ.get("GF_BENCH_WALL") else time.process_time()


def clock_name() -> str:
    """What :func:`clock` measures, for the printed headers."""
    return "wall clock" if os.environ.get("GF_BENCH_WALL") else "process CPU time"


def timeit(fn: Callable[..., Any], *a: Any, repeat: int = 1, **kw: Any) -> tuple[float, Any]:
    """(best seconds of ``repeat`` calls of ``fn(*a, **kw)`` by :func:`clock`, the last call's result)."""
    best, out = np.inf, None
    for _ in range(repeat):
        t = clock()
        out = fn(*a, **kw)
        best = min(best, clock() - t)
    return best, out


def cpu_model() -> str:
    """The CPU's model name from ``/proc/cpuinfo`` ("unknown" where there is none)."""
    try:
        for line in open("/proc/cpuinfo", encoding="utf-8"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"
