"""The benchmark runner: a matrix → datasets (generated and cached) → trained checkpoints (cached) → cells.

``run_matrix(matrix, out)`` does, in order (steps 2–4 are :func:`plan_data`, :func:`train_models` and
:func:`score_cells`):

1. opens the results directory (``benchmarks/results.py``): a new one is created, one of the same matrix hash
   is resumed (committed cells are skipped; an interrupted cell starts over), one of another matrix is
   refused unless ``overwrite``;
2. makes the datasets the pending cells need (``benchmarks/datasets.py``: cached by spec hash, resumable);
3. trains each learned model once per (model, config, overrides, steps, seed, training-data hash, device)
   through the one trainer (``graspfactory.models.trainer.train``) into the checkpoint cache
   (``benchmarks/checkpoints.py``: ``<cache>/checkpoints/<model>-<key[:16]>/``); a finished run has ``done.json``
   and is shared by every matrix and cell that names the same key; an interrupted one resumes from its last
   checkpoint;
4. runs the cells on the executor (serial, Ray local, Ray cluster; ``benchmarks/cells.py``). Each cell builds its
   model, calls the evaluator and commits its rows, raw tables and provenance itself (``cell.json`` last); cells of
   one (dataset, model, seed) whose view-based evaluators score the same views share one model and one prediction
   pass (``cells.run_group``), each still committed as its own cell with the numbers it has alone. A ``kill -9`` of
   the driver or a worker loses only the cells in flight. An exception in training or evaluation is a
   committed *failed* cell (error + traceback), never a crash of the run. A cell whose worker or node died, or
   that Ray's memory monitor killed, is retried by the executor; if it still fails it is committed failed with
   ``provenance.error_kind`` (``worker_died`` | ``node_died`` | ``out_of_memory``) and ``where`` (cell, stage,
   node, pid), and a rerun runs it again (:data:`RERUN_KINDS`). Each cell's provenance has ``worker``.

Determinism: every task sets torch's thread count to the matrix's ``threads`` and draws from named streams of
the cell seed only (``eval`` stream keyed by the evaluator name; models share it, so every model sees the same
test draws), so the numbers do not depend on the worker count or on which cells ran before. When there are
fewer pending cells than workers, cells run one after the other in the driver and the executor is handed to
the evaluator instead (``EvalContext.executor``: clutter-removal rounds run on it); otherwise cells run in
parallel with a serial executor inside each.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import socket
import sys
import time
import traceback as _tb
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from graspfactory.benchmarks.cells import CellGroup, CellTask, cell_groups, plain_json, run_group
from graspfactory.benchmarks.checkpoints import TrainJob, run_training, train_job, training_done
from graspfactory.benchmarks.datasets import default_cache_dir, ensure_part, load_part_spec, part_url
from graspfactory.benchmarks.device import device_info
from graspfactory.benchmarks.evaluators import EVALUATORS
from graspfactory.benchmarks.matrix import CellPlan, DataPart, Matrix
from graspfactory.benchmarks.results import CELL_MARKER, Cell, ResultsWriter, open_results
from graspfactory.factory.core.provenance import git_revision, package_versions
from graspfactory.factory.executors import Executor, SerialExecutor, TaskError, make_executor

log = logging.getLogger(__name__)

# ---------------------------------------------------------------------------------------------- cells


# ---------------------------------------------------------------------------------------------- the run


@dataclass(frozen=True)
class RunSummary:
    out: str
    planned: int
    dropped: int
    skipped: int  #: committed before this run
    ok: int
    failed: int
    wall_s: float
    failures: tuple[dict[str, Any], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def run_provenance(matrix: Matrix) -> dict[str, Any]:
    return {"matrix_file": matrix.file, "git_revision": git_revision() or "", "packages": package_versions(),
            "python": sys.version.split()[0], "host": socket.gethostname(), "command": list(sys.argv),
            "device": device_info("cpu")}


def open_writer(matrix: Matrix, out: str, overwrite: bool = False) -> tuple[ResultsWriter, list[CellPlan]]:
    planned, dropped = matrix.cells()
    w = ResultsWriter.create(out, matrix=matrix.to_dict(), matrix_hash=matrix.content_hash(),
                             planned=[c.cell_id for c in planned], dropped=dropped,
                             provenance=run_provenance(matrix), overwrite=overwrite)
    return w, planned


def dataset_summaries(matrix: Matrix, cache: str) -> dict[str, dict[str, Any]]:
    """Per dataset of the matrix, what a reader of the results needs to know of its test data: where it is, its
    spec hash, scenes stored, scene type and the label figures ``graspfactory inspect`` prints (collision-free,
    force-closure and final positive rates, suction and per-point shares). A dataset that is not there (its
    generation failed) is recorded as such."""
    from graspfactory.factory.store import open_dataset
    from graspfactory.labelers.stats import dataset_label_summary, key_figures

    out: dict[str, dict[str, Any]] = {}
    for d in matrix.datasets:
        url = part_url(d.test, cache)
        try:
            ds = open_dataset(url)
        except Exception as e:  # noqa: BLE001 - recorded, never fatal
            out[d.name] = {"url": url, "error": f"{type(e).__name__}: {e}"}
            continue
        labels = dataset_label_summary(ds)
        g = labels.get("grasps", {})
        figures = {f"grasps_{k}": g.get(k) for k in ("rows", "collision_free_rate", "force_closure_rate",
                                                     "physics_success_rate", "success_rate")}
        figures.update(key_figures(labels))
        out[d.name] = {"url": url, "spec_hash": ds.spec_hash, "scenes": len(ds), "split": d.test.split,
                       "scene_type": labels.get("scene_type", ""),
                       **{k: v for k, v in figures.items() if isinstance(v, (int, float, str))}}
    return out


#: TaskError kinds that are failures of the machine, not of the cell: a rerun runs such a failed cell again
RERUN_KINDS = ("out_of_memory", "worker_died", "node_died")


def machine_failures(writer: ResultsWriter, cids: set[str]) -> set[str]:
    """The committed cells among ``cids`` that failed because their worker or node died or ran out of memory
    (``provenance.error_kind`` in :data:`RERUN_KINDS`): a rerun runs them again."""
    out = set()
    for cid in cids:
        d = writer.loc.read_json("cells", cid, CELL_MARKER)
        if d.get("status") == "failed" and (d.get("provenance") or {}).get("error_kind") in RERUN_KINDS:
            out.add(cid)
    return out


def _err(e: BaseException) -> tuple[str, str]:
    if isinstance(e, TaskError):
        return str(e), e.traceback
    return f"{type(e).__name__}: {e}", "".join(_tb.format_exception(type(e), e, e.__traceback__))


def run_matrix(matrix: Matrix, out: str, *, cache: str | os.PathLike[str] | None = None, workers: int = 1,
               address: str | None = None, overwrite: bool = False, progress: bool = True,
               executor: Executor | None = None, on_cell: Callable[[dict[str, Any]], None] | None = None,
               ray_options: Mapping[str, Any] | None = None) -> RunSummary:
    """Run (or resume) every planned cell of ``matrix`` into the results directory ``out``; returns a summary.

    ``workers > 1`` runs on a private local Ray instance, ``address`` on a Ray cluster (``executor`` overrides
    both). ``cache``: where generated datasets and checkpoints go (default :func:`default_cache_dir`).
    """

    t_start = time.perf_counter()
    cache = str(cache or default_cache_dir())
    writer, planned = open_writer(matrix, out, overwrite)
    done = set(writer.committed())
    done -= machine_failures(writer, done)
    pending = [c for c in planned if c.cell_id not in done]
    n_dropped = len(writer.meta["dropped"])
    results: list[dict[str, Any]] = []
    own = executor is None
    if pending:
        ex = executor or make_executor(workers, address, **dict(ray_options or {}))
        try:
            results = _run_pending(matrix, out, cache, pending, ex, progress, len(planned), len(done), on_cell)
        finally:
            if own:
                ex.close()
    writer.update_provenance(datasets=dataset_summaries(matrix, cache))
    writer.consolidate()
    fails = tuple(r for r in results if r["status"] != "ok")
    return RunSummary(out=str(out), planned=len(planned), dropped=n_dropped, skipped=len(done),
                      ok=sum(r["status"] == "ok" for r in results), failed=len(fails),
                      wall_s=time.perf_counter() - t_start, failures=fails)


def _run_pending(matrix: Matrix, out: str, cache: str, pending: list[CellPlan], ex: Executor, progress: bool,
                 total: int, initial: int, on_cell: Callable[[dict[str, Any]], None] | None) -> list[dict[str, Any]]:
    """The three steps of a run of the ``pending`` cells: plan their data, train their models, score them."""
    data = plan_data(matrix, cache, pending, ex, progress)
    training = train_models(matrix, cache, data, ex, progress)
    tasks = cell_tasks(matrix, out, pending, data, training)
    return score_cells(matrix.name, out, tasks, ex, progress, total, initial, on_cell)


@dataclass(frozen=True)
class DataPlan:
    """Step 1's result: the datasets the pending cells need, made (or found in the cache).

    need_train : (dataset, model label, seed) of every pending cell whose model is trained here.
    urls : (dataset, "test" | "train") -> the dataset's url in the cache.
    errors : (dataset, part) -> (error, traceback) of a part that could not be made.
    specs : dataset -> the root scene spec of its test part.
    """

    need_train: set[tuple[str, str, int]]
    urls: dict[tuple[str, str], str]
    errors: dict[tuple[str, str], tuple[str, str]]
    specs: dict[str, Any]


@dataclass(frozen=True)
class Training:
    """Step 2's result: ``jobs`` (dataset, model label, seed) -> its training run; ``errors`` train key ->
    (error, traceback) of the runs that failed."""

    jobs: dict[tuple[str, str, int], TrainJob]
    errors: dict[str, tuple[str, str]]


def plan_data(matrix: Matrix, cache: str, pending: list[CellPlan], ex: Executor, progress: bool) -> DataPlan:
    """Step 1, the datasets: the test data of every pending cell and the training data of the models to train,
    generated (resumably, cached by spec hash) on ``ex``. A failure is recorded, never raised."""
    need_train = {(c.dataset, c.model, c.seed) for c in pending
                  if matrix.model(c.model).trainable and not matrix.model(c.model).checkpoint}
    parts: dict[tuple[str, str], DataPart] = {}
    for c in pending:
        parts[(c.dataset, "test")] = matrix.dataset(c.dataset).test
    for d, _, _ in need_train:
        tr = matrix.dataset(d).train
        if tr is not None:
            parts[(d, "train")] = tr
    urls: dict[tuple[str, str], str] = {}
    part_err: dict[tuple[str, str], tuple[str, str]] = {}
    specs: dict[str, Any] = {}
    for key, part in parts.items():
        try:
            urls[key] = ensure_part(part, cache, executor=ex, progress=progress)
            if key[1] == "test":
                specs[key[0]] = load_part_spec(part)
        except Exception as e:  # noqa: BLE001 - recorded on the cells that need it
            part_err[key] = _err(e)
            log.error("dataset %s (%s): %s", key[0], key[1], part_err[key][0])
    return DataPlan(need_train, urls, part_err, specs)


def train_models(matrix: Matrix, cache: str, data: DataPlan, ex: Executor, progress: bool) -> Training:
    """Step 2, training: each learned model once per key (:mod:`benchmarks.checkpoints`), the runs not yet done on
    ``ex``. A failed run is recorded, never raised."""
    from tqdm.auto import tqdm

    jobs: dict[tuple[str, str, int], TrainJob] = {}
    train_err: dict[str, tuple[str, str]] = {}
    for d, mlabel, seed in sorted(data.need_train):
        if (d, "train") in data.errors:
            continue
        jobs[(d, mlabel, seed)] = train_job(matrix.model(mlabel), seed, matrix.dataset(d).train, cache,
                                            matrix.device, matrix.threads)
    todo = {j.key: j for j in jobs.values() if training_done(j) is None}
    if progress and isinstance(ex, SerialExecutor):  # trained here: the trainer's step bar shows under this one
        todo = {k: dataclasses.replace(j, progress=True) for k, j in todo.items()}
    if todo:
        bar = tqdm(total=len(todo), desc=f"train {matrix.name}", unit="model", disable=not progress,
                   dynamic_ncols=True)
        for job, res in ex.map(run_training, list(todo.values()), label="training"):
            if isinstance(res, BaseException):
                train_err[job.key] = _err(res)
                log.error("training %s failed: %s", job.run_dir, train_err[job.key][0])
            bar.update(1)
            bar.set_postfix_str(f"{job.model} seed {job.seed}", refresh=False)
        bar.close()
    return Training(jobs, train_err)


def cell_tasks(matrix: Matrix, out: str, pending: list[CellPlan], data: DataPlan, training: Training
               ) -> list[CellTask]:
    """Step 3's tasks: one :class:`CellTask` per pending cell, carrying its dataset or training failure."""
    mhash = matrix.content_hash()
    tasks = []
    for c in pending:
        job = training.jobs.get((c.dataset, c.model, c.seed))
        err = data.errors.get((c.dataset, "test"))
        if err is None and (c.dataset, c.model, c.seed) in data.need_train:
            err = data.errors.get((c.dataset, "train"))
        if err is not None:
            err = (f"dataset failed: {err[0]}", err[1])
        elif job is not None and job.key in training.errors:
            err = (f"training failed: {training.errors[job.key][0]}", training.errors[job.key][1])
        tasks.append(CellTask(plan=c, out=out, matrix_name=matrix.name, matrix_hash=mhash,
                              dataset_url=data.urls.get((c.dataset, "test"), ""),
                              dataset_hash=matrix.dataset(c.dataset).test.spec_hash,
                              scene=matrix.dataset(c.dataset).scene, scene_spec=data.specs.get(c.dataset),
                              model=matrix.model(c.model), evaluator=matrix.evaluator(c.evaluator),
                              device=matrix.device, precision=matrix.precision, threads=matrix.threads, train=job,
                              evaluator_cls=EVALUATORS.get(c.evaluator),
                              setup_error=err[0] if err else "", setup_traceback=err[1] if err else ""))
    return tasks


def _task_died(writer: ResultsWriter, task: CellTask, res: BaseException) -> dict[str, Any]:
    """Commit the cell of a task that itself died (worker killed, out of memory) as failed; its result."""
    error, tb = _err(res)
    kind = res.kind if isinstance(res, TaskError) else "error"
    prov = plain_json({"error_kind": kind, "where": res.where}) if isinstance(res, TaskError) else {}
    p = task.plan
    writer.write_failed(Cell(cell_id=p.cell_id, dataset=p.dataset, model=p.model, config=p.config, seed=p.seed,
                             evaluator=p.evaluator, status="failed", error=error, traceback=tb, provenance=prov))
    return {"cell": p.cell_id, "status": "failed", "error": error, "kind": kind, "wall_s": 0.0}


def score_cells(name: str, out: str, tasks: list[CellTask], ex: Executor, progress: bool, total: int, initial: int,
                on_cell: Callable[[dict[str, Any]], None] | None) -> list[dict[str, Any]]:
    """Step 3, the cells: the tasks in groups that share a model and a view pass (:func:`cells.cell_groups`), each
    group run and its cells committed (:func:`cells.run_group`); in the driver, one after the other, when ``ex`` is
    serial or has more workers than there are groups (the executor then goes to the evaluators), else in parallel
    on ``ex``. Returns each cell's ``{cell, status, error, wall_s}`` in completion order."""
    from tqdm.auto import tqdm

    results: list[dict[str, Any]] = []
    bar = tqdm(total=total, initial=initial, desc=f"bench {name}", unit="cell", disable=not progress,
               dynamic_ncols=True)
    writer = ResultsWriter.open(out)

    def record(group: CellGroup, res: list[dict[str, Any]] | BaseException) -> None:
        if isinstance(res, BaseException):  # the task itself died (worker killed, out of memory)
            res = [_task_died(writer, t, res) for t in group.tasks]
        for r in res:
            results.append(r)
            bar.update(1)
            bar.set_postfix_str(f"{r['cell']} {r['status']}", refresh=True)
            if on_cell is not None:
                on_cell(r)

    groups = cell_groups(tasks)
    inside = getattr(ex, "workers", 1) > 1 and len(groups) < getattr(ex, "workers", 1)
    if inside or isinstance(ex, SerialExecutor):
        for g in groups:
            bar.set_postfix_str(f"{g} running", refresh=True)
            try:
                res: list[dict[str, Any]] | BaseException = run_group(g, ex if inside else None)
            except Exception as e:  # noqa: BLE001 - e.g. the results store itself failed: still recorded
                res = e
            record(g, res)
    else:
        for g, res in ex.map(run_group, groups, label="cell"):
            record(g, res)
    bar.close()
    return results


# ---------------------------------------------------------------------------------------------- listing


def list_cells(matrix: Matrix, out: str | None = None) -> list[dict[str, Any]]:
    """Every cell of the matrix with its status: ``done`` / ``failed`` (committed), ``not run``, or ``dropped``
    (with the reason). Reads ``out`` when it holds results of this matrix."""
    planned, dropped = matrix.cells()
    status: dict[str, Cell] = {}
    if out is not None:
        try:
            rs = open_results(out)
            if rs.matrix_hash == matrix.content_hash():
                status = {c.cell_id: c for c in rs.cells}
        except Exception:  # noqa: BLE001 - nothing there yet: every cell is "not run"
            status = {}
    rows = []
    for c in planned:
        s = status.get(c.cell_id)
        rows.append({"cell": c.cell_id, "dataset": c.dataset, "model": c.model, "config": c.config, "seed": c.seed,
                     "evaluator": c.evaluator,
                     "status": "not run" if s is None else ("done" if s.status == "ok" else "failed"),
                     "reason": s.error.splitlines()[0] if s is not None and s.error else ""})
    for d in dropped:
        rows.append({"cell": d["cell"], "dataset": d["dataset"], "model": d["model"],
                     "config": matrix.model(d["model"]).config_label, "seed": d["seed"], "evaluator": d["evaluator"],
                     "status": "dropped", "reason": d["reason"]})
    return rows
