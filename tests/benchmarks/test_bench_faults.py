"""Benchmark cells under Ray faults, on 2 tiny generated scenes (the runner's test matrix, 1 view, no physics).

Default suite (one private Ray instance of 2 workers for the module):

* a Ray worker killed (``kill -9`` by pid) while its cell evaluates: the task is retried, every cell commits
  and the results equal an uninterrupted serial run; the cell's provenance names the worker (Ray, node, pid)
  that committed it — not the killed one;
* a cell that raises is a committed failed cell with its traceback, the other cells go on; a cell whose worker
  dies on every attempt is a failed cell of kind ``worker_died`` naming cell and stage, and — being a failure
  of the machine, not of the cell — the rerun runs it again and finishes it.

Slow (each in a subprocess driver with its own private Ray instance):

* a cell that exceeds its memory: Ray's memory monitor kills it, the failed cell says "out of memory" with
  the cell and stage, and the rerun (memory to spare) finishes it;
* the driver killed mid-run (``kill -9`` of its process group): committed cells stay, the rerun resumes and
  the results equal an uninterrupted run.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from typing import ClassVar

ROOT = pathlib.Path(__file__).resolve().parents[2]
for _p in (ROOT / "tests" / "benchmarks", ROOT / "tests" / "factory"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import pandas as pd  # noqa: E402
import pytest  # noqa: E402
from _ray_helpers import cleanup, env_for, own_pids, private_tmp  # noqa: E402
from _runner_support import matrix_yaml, write  # noqa: E402

from graspfactory.benchmarks.evaluators import (  # noqa: E402
    EVALUATORS,
    EvalContext,
    EvalResult,
    MetricInfo,
    MetricValue,
    Output,
)
from graspfactory.benchmarks.matrix import load_matrix  # noqa: E402
from graspfactory.benchmarks.results import open_results  # noqa: E402
from graspfactory.benchmarks.runner import run_matrix  # noqa: E402

pytestmark = [pytest.mark.ray, pytest.mark.sim]


class DiesIfFlag:
    """Kills its own worker process (``os._exit``) for the model ``model`` while the file ``flag`` exists;
    otherwise emits ``scenes`` = the number of test scenes."""

    name: ClassVar[str] = "dies_if_flag"
    needs: ClassVar[frozenset] = frozenset({Output.GRASPS})

    @dataclass(frozen=True)
    class Params:
        flag: str = ""
        model: str = ""

    metrics: ClassVar[tuple] = (MetricInfo("scenes"),)

    def run(self, ctx: EvalContext) -> EvalResult:
        if ctx.model_name == ctx.params.model and os.path.exists(ctx.params.flag):
            os._exit(1)
        return EvalResult(metrics=(MetricValue("scenes", float(len(ctx.dataset)), count=len(ctx.dataset)),))


class HogIfFlag(DiesIfFlag):
    """Allocates memory (200 MB every 50 ms, up to 16 GB) while the file ``flag`` exists: Ray's memory monitor
    kills it long before; otherwise emits ``scenes``."""

    name: ClassVar[str] = "hog_if_flag"

    def run(self, ctx: EvalContext) -> EvalResult:
        import numpy as np
        if os.path.exists(ctx.params.flag):
            hog = []
            for _ in range(80):
                hog.append(np.ones(200 * 2**20, dtype=np.uint8))
                time.sleep(0.05)
            raise AssertionError("Ray's memory monitor did not step in")
        return EvalResult(metrics=(MetricValue("scenes", float(len(ctx.dataset)), count=len(ctx.dataset)),))


for _cls in (DiesIfFlag, HogIfFlag):
    if _cls.name not in EVALUATORS:
        EVALUATORS.add(_cls.name, _cls)

SLOW_MATRIX = dict(evaluators="slow_top_score: {sleep_s: 0.6}", models="random: {}\n  antipodal: {}", seeds="[0, 1]")


def _values(url: str) -> pd.DataFrame:
    t = open_results(url).table
    return t[["cell", "metric", "split", "value", "count"]].sort_values(["cell", "metric", "split"]).reset_index(drop=True)


def _by_value() -> None:
    """The test evaluators travel to the Ray workers by value (the workers cannot import the test modules)."""
    import _runner_support
    import ray.cloudpickle as cp
    cp.register_pickle_by_value(_runner_support)
    if __name__ != "__main__":
        cp.register_pickle_by_value(sys.modules[__name__])


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("bench-fault-cache")


@pytest.fixture(scope="module")
def slow_ref(tmp_path_factory, cache):
    """4 cells of ~0.6 s each (2 baselines x 2 seeds), run serially: the reference (and a warm dataset cache)."""
    tmp = tmp_path_factory.mktemp("slow-ref")
    mfile = write(tmp / "m.yaml", matrix_yaml(**SLOW_MATRIX))
    s = run_matrix(load_matrix(mfile), str(tmp / "ref"), cache=cache, progress=False)
    assert (s.ok, s.failed) == (4, 0), s.failures
    return mfile, _values(str(tmp / "ref"))


@pytest.fixture(scope="module")
def ex():
    """The module's one private Ray instance: 2 workers, a task retried twice when its worker dies."""
    pytest.importorskip("ray")
    from graspfactory.factory.executors.ray import RayExecutor
    _by_value()
    rt = private_tmp()
    e = RayExecutor(workers=2, max_retries=2, temp_dir=str(rt / "s"))
    try:
        yield e
    finally:
        e.close()
        cleanup(rt)


def test_worker_killed_mid_cell_is_retried_and_results_equal_an_uninterrupted_run(slow_ref, ex, cache, tmp_path):
    mfile, ref = slow_ref
    out = str(tmp_path / "killed")
    got: dict = {}
    run = threading.Thread(target=lambda: got.update(s=run_matrix(load_matrix(mfile), out, cache=cache,
                                                                  executor=ex, progress=False)))
    run.start()
    killed: dict = {}
    deadline = time.monotonic() + 180
    while run.is_alive() and not killed and time.monotonic() < deadline:
        for cell, act in ex.running().items():
            if act.get("stage") == "evaluate" and act.get("pid"):  # inside the evaluator, nothing committed
                os.kill(int(act["pid"]), signal.SIGKILL)
                killed = {"cell": cell, "pid": int(act["pid"])}
                break
        time.sleep(0.005)
    run.join(timeout=300)
    assert killed, "no worker was caught inside a cell"
    s = got["s"]
    assert (s.ok, s.failed) == (4, 0), s.failures
    pd.testing.assert_frame_equal(_values(out), ref)
    w = open_results(out).cell(killed["cell"]).provenance["worker"]
    assert w["executor"] == "ray" and w["node"] and w["pid"] != killed["pid"], w  # committed by the retry
    assert all(c.provenance["worker"]["pid"] != os.getpid() for c in open_results(out).cells)


def test_cell_that_raises_is_a_failed_cell_and_a_dead_worker_cell_is_rerun(ex, cache, tmp_path):
    flag = tmp_path / "die"
    flag.write_text("x")
    evaluators = f"top_score: {{}}\n  boom: {{}}\n  dies_if_flag: {{flag: '{flag}', model: antipodal}}"
    m = load_matrix(write(tmp_path / "m.yaml", matrix_yaml(evaluators=evaluators)))
    out = str(tmp_path / "res")
    s = run_matrix(m, out, cache=cache, executor=ex, progress=False)
    assert (s.planned, s.ok, s.failed) == (6, 3, 3), s.failures
    cells = {(c.model, c.evaluator): c for c in open_results(out).cells}
    for model in ("random", "antipodal"):  # the cell raised: its error and traceback, from the worker
        c = cells[(model, "boom")]
        assert c.status == "failed" and f"RuntimeError: boom in {model}" in c.error
        assert "Traceback" in c.traceback and "evaluate" in c.traceback
        assert c.provenance["worker"]["executor"] == "ray" and "error_kind" not in c.provenance
    dead = cells[("antipodal", "dies_if_flag")]
    assert dead.status == "failed" and dead.provenance["error_kind"] == "worker_died"
    assert f"cell {dead.cell_id} lost its worker process" in dead.error and "after 3 attempts" in dead.error
    assert f"cell {dead.cell_id}, stage evaluate" in dead.error and dead.provenance["where"]["pid"] > 0
    assert cells[("random", "dies_if_flag")].status == "ok"
    # the rerun: cell failures stay committed, the machine failure runs again and finishes
    flag.unlink()
    s2 = run_matrix(m, out, cache=cache, executor=ex, progress=False)
    assert (s2.skipped, s2.ok, s2.failed) == (5, 1, 0), s2.failures
    rs = open_results(out)
    again = rs.cell(dead.cell_id)
    assert again.status == "ok"  # (one pending cell < 2 workers: the runner runs it in the driver)
    assert rs.table[rs.table.cell == dead.cell_id]["value"].tolist() == [2.0]  # the 2 test scenes
    assert sum(c.status == "failed" for c in rs.cells) == 2  # the boom cells


# ------------------------------------------------------------------------------------- slow: own drivers


def _driver(args: list[str], env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(pathlib.Path(__file__)), *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _summary(stdout: str) -> dict:
    """The driver's JSON summary: its last line (Ray's raylet also prints to stdout)."""
    return json.loads(stdout.strip().splitlines()[-1])


def _used_fraction() -> tuple[float, int]:
    info = {line.split(":")[0]: int(line.split()[1]) * 1024 for line in open("/proc/meminfo")}
    return 1 - info["MemAvailable"] / info["MemTotal"], info["MemTotal"]


@pytest.mark.slow  # a private Ray instance in a driver subprocess, twice (~40 s on 2 cores)
def test_cell_out_of_memory_is_reported_with_the_cell_and_the_rerun_finishes_it(cache, tmp_path):
    pytest.importorskip("ray")
    flag = tmp_path / "hungry"
    flag.write_text("x")
    m = write(tmp_path / "m.yaml", matrix_yaml(evaluators=f"top_score: {{}}\n  hog_if_flag: {{flag: '{flag}'}}",
                                                models="random: {}"))
    used, total = _used_fraction()
    threshold = min(0.9, used + 3 * 2**30 / total)  # what the machine uses now + ~3 GiB
    out = tmp_path / "res"
    rt = private_tmp()
    try:
        args = [str(m), str(out), str(cache), "--oom-threshold", f"{threshold:.4f}"]
        p = _driver(args, env_for(rt))
        stdout, err = p.communicate(timeout=400)
        assert p.returncode == 0, err[-3000:]
        summary = _summary(stdout)
        assert (summary["ok"], summary["failed"]) == (1, 1), summary
        [bad] = [c for c in open_results(str(out)).cells if c.status == "failed"]
        assert bad.evaluator == "hog_if_flag" and bad.provenance["error_kind"] == "out_of_memory"
        assert f"cell {bad.cell_id} was killed by Ray's memory monitor (out of memory)" in bad.error, bad.error
        assert f"cell {bad.cell_id}, stage evaluate" in bad.error and "after 2 attempts" in bad.error
        flag.unlink()  # the rerun, with memory to spare, finishes it
        p = _driver(args, env_for(rt))
        stdout, err = p.communicate(timeout=400)
        assert p.returncode == 0, err[-3000:]
        summary = _summary(stdout)
        assert (summary["skipped"], summary["ok"], summary["failed"]) == (1, 1, 0), summary
        rs = open_results(str(out))
        assert all(c.status == "ok" for c in rs.cells) and len(rs.cells) == 2
        assert rs.table[rs.table.cell == bad.cell_id]["value"].tolist() == [2.0]
    finally:
        cleanup(rt)


@pytest.mark.slow  # a private Ray instance in a driver subprocess, twice (~45 s on 2 cores)
def test_driver_killed_mid_run_then_rerun_resumes_to_equal_results(slow_ref, cache, tmp_path):
    pytest.importorskip("ray")
    mfile, ref = slow_ref
    out = tmp_path / "driver"
    rt = private_tmp()
    try:
        env = env_for(rt)
        args = [str(mfile), str(out), str(cache), "--workers", "2"]
        p = _driver(args, env)
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and p.poll() is None:
            cells = out / "cells"
            if cells.is_dir() and sum((c / "cell.json").exists() for c in cells.iterdir()) >= 1:
                break
            time.sleep(0.05)
        assert p.poll() is None, p.stderr.read()[-2000:]
        os.killpg(p.pid, signal.SIGKILL)  # the driver and its process group
        p.wait(timeout=30)
        p.stdout.close()
        p.stderr.close()
        for pid in own_pids(rt):  # Ray daemons that left the driver's group
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        partial = open_results(str(out))
        assert 1 <= len(partial.cells) < 4 and partial.not_run()
        p = _driver(args, env)
        stdout, err = p.communicate(timeout=400)
        assert p.returncode == 0, err[-3000:]
        summary = _summary(stdout)
        assert summary["skipped"] == len(partial.cells) and summary["ok"] == 4 - len(partial.cells), summary
        assert len(open_results(str(out)).cells) == 4
        pd.testing.assert_frame_equal(_values(str(out)), ref)
    finally:
        cleanup(rt)


if __name__ == "__main__":  # a bench driver: python test_bench_faults.py MATRIX OUT CACHE [--workers N | --oom-threshold F]
    ap = argparse.ArgumentParser()
    ap.add_argument("matrix")
    ap.add_argument("out")
    ap.add_argument("cache")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--oom-threshold", type=float, default=None)
    a = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _by_value()
    ex = None
    if a.oom_threshold is not None:  # one worker, so that the memory monitor's victim is the hungry cell
        from graspfactory.factory.executors.ray import RayExecutor
        ex = RayExecutor(workers=1, max_retries=1, memory_usage_threshold=a.oom_threshold)
    try:
        res = run_matrix(load_matrix(a.matrix), a.out, cache=a.cache, workers=a.workers, executor=ex, progress=False)
    finally:
        if ex is not None:
            ex.close()
    print(json.dumps(res.to_dict(), default=str))
