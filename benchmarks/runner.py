"""The benchmark runner: a matrix → datasets (generated and cached) → trained checkpoints (cached) → cells.

``run_matrix(matrix, out)`` does, in order:

1. opens the results directory (``benchmarks/results.py``): a new one is created, one of the same matrix hash
   is resumed (committed cells are skipped; an interrupted cell starts over), one of another matrix is
   refused unless ``overwrite``;
2. makes the datasets the pending cells need (``benchmarks/datasets.py``: cached by spec hash, resumable);
3. trains each learned model once per (model, config, overrides, steps, seed, training-data hash, device)
   through the one trainer (``graspfactory.models.trainer.train``) into
   ``<cache>/checkpoints/<model>-<key[:16]>/``; a finished run has ``done.json`` and is shared by every matrix
   and cell that names the same key; an interrupted one resumes from its last checkpoint;
4. runs the cells on the executor (serial, Ray local, Ray cluster). Each cell builds its model, calls the
   evaluator and commits its rows, raw tables and provenance itself (``cell.json`` last), so a ``kill -9`` of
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
import hashlib
import inspect
import json
import logging
import os
import pathlib
import socket
import sys
import time
import traceback as _tb
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from graspfactory.benchmarks.datasets import default_cache_dir, ensure_part, load_part_spec, part_url
from graspfactory.benchmarks.device import device_info, device_label
from graspfactory.benchmarks.evaluators import EVALUATORS, EvalContext, EvalResult
from graspfactory.benchmarks.matrix import CellPlan, DataPart, EvaluatorEntry, Matrix, ModelEntry
from graspfactory.benchmarks.results import Cell, ResultsWriter, open_results
from graspfactory.factory.core.provenance import git_revision, package_versions
from graspfactory.factory.core.rng import stream_rng, stream_seed
from graspfactory.factory.executors import Executor, SerialExecutor, TaskError, make_executor, note, worker_info

log = logging.getLogger(__name__)

TRAIN_DONE = "done.json"


# ---------------------------------------------------------------------------------------------- training


@dataclass(frozen=True)
class TrainJob:
    """One training run: ``key`` (content hash of what determines the weights) and where it goes."""

    key: str
    model: str
    config: str
    overrides: tuple[tuple[str, Any], ...]
    steps: int | None
    seed: int
    data_url: str
    data_hash: str
    device: str
    threads: int
    run_dir: str
    #: show the trainer's step bar (step, loss, steps/s, data share, ETA); set when training runs in the driver
    progress: bool = False

    @property
    def checkpoint(self) -> str:
        return str(pathlib.Path(self.run_dir) / "checkpoints" / "last.pt")

    def __str__(self) -> str:  # how executors name the job in notes and errors
        return f"{self.model}-{self.key[:8]}"


def train_key(m: ModelEntry, seed: int, data_hash: str, device: str) -> str:
    """sha256 of (model, config, overrides, steps, seed, training-data spec hash, device)."""
    d = {"model": m.model, "config": m.config, "overrides": [list(kv) for kv in m.overrides], "steps": m.steps,
         "seed": int(seed), "data": data_hash, "device": device}
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()


def train_job(m: ModelEntry, seed: int, part: DataPart, cache: str, device: str, threads: int) -> TrainJob:
    key = train_key(m, seed, part.key, device)
    return TrainJob(key=key, model=m.model, config=m.config, overrides=m.overrides, steps=m.steps, seed=int(seed),
                    data_url=part_url(part, cache), data_hash=part.key, device=device, threads=threads,
                    run_dir=str(pathlib.Path(cache) / "checkpoints" / f"{m.model}-{key[:16]}"))


def file_sha256(path: str | os.PathLike[str]) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def training_done(job: TrainJob) -> dict[str, Any] | None:
    """The ``done.json`` of a finished run of ``job`` (None when it has not finished)."""
    p = pathlib.Path(job.run_dir) / TRAIN_DONE
    if not p.is_file() or not pathlib.Path(job.checkpoint).is_file():
        return None
    try:
        d = json.loads(p.read_text())
    except ValueError:
        return None
    return d if d.get("key") == job.key else None


def run_training(job: TrainJob) -> dict[str, Any]:
    """Train (or resume) ``job`` through the one trainer; write ``done.json`` (key, steps, checkpoint sha256)."""
    import torch

    from graspfactory.models.trainer import train

    done = training_done(job)
    if done is not None:
        return done
    torch.set_num_threads(job.threads)
    note(stage="train", cell=f"{job.model}-{job.key[:8]}")
    over = {k: v for k, v in job.overrides}
    over.setdefault("train.seed", job.seed)
    over.setdefault("train.device", job.device)
    t0 = time.perf_counter()
    res = train(job.model, job.data_url, job.run_dir, config=job.config, overrides=over, steps=job.steps,
                progress=job.progress, leave=False)
    d = {"key": job.key, "model": job.model, "config": job.config, "seed": job.seed, "steps": int(res.step),
         "data_hash": job.data_hash, "checkpoint": job.checkpoint, "checkpoint_sha256": file_sha256(job.checkpoint),
         "last_metrics": res.last_metrics, "train_s": time.perf_counter() - t0}
    tmp = pathlib.Path(job.run_dir) / f".{TRAIN_DONE}.tmp-{os.getpid()}"
    tmp.write_text(json.dumps(d, indent=2, sort_keys=True, default=str))
    os.replace(tmp, pathlib.Path(job.run_dir) / TRAIN_DONE)
    return d


# ---------------------------------------------------------------------------------------------- cells


@dataclass(frozen=True)
class CellTask:
    """Everything a cell needs, picklable (it travels to Ray workers)."""

    plan: CellPlan
    out: str
    matrix_name: str
    matrix_hash: str
    dataset_url: str
    dataset_hash: str
    scene: str
    scene_spec: Any
    model: ModelEntry
    evaluator: EvaluatorEntry
    device: str
    precision: str
    threads: int
    train: TrainJob | None = None
    #: the evaluator class, resolved from the registry in the driver (a worker need not have registered it)
    evaluator_cls: Any = None
    setup_error: str = ""  #: a dataset or training failure: the cell is committed as failed with it
    setup_traceback: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __str__(self) -> str:  # how executors name the task in notes and errors: the cell id
        return self.plan.cell_id


def supports_precision(model: Any) -> bool:
    """Whether ``model.predict`` takes a ``precision=`` keyword."""
    try:
        return "precision" in inspect.signature(model.predict).parameters
    except (TypeError, ValueError):
        return False


def build_cell_model(task: CellTask) -> tuple[Any, dict[str, Any]]:
    """(model ready for predict, provenance of its weights)."""
    import torch

    from graspfactory.models.registry import build_model
    from graspfactory.models.trainer import load_model, resolve_device, split_overrides

    m = task.model
    dev = str(resolve_device(task.device))
    if m.checkpoint:
        ck = pathlib.Path(m.checkpoint)
        ck = ck / "checkpoints" / "last.pt" if ck.is_dir() else ck
        model, _ = load_model(ck, device=dev)
        return model, {"checkpoint": str(ck), "checkpoint_sha256": file_sha256(ck)}
    if task.train is not None:
        done = training_done(task.train)
        if done is None:
            raise RuntimeError(f"training of {m.label} ({task.train.run_dir}) has not finished")
        model, _ = load_model(task.train.checkpoint, device=dev)
        return model, {"checkpoint": task.train.checkpoint, "checkpoint_sha256": done["checkpoint_sha256"],
                       "train_run_dir": task.train.run_dir, "train_key": task.train.key,
                       "train_steps": done["steps"], "train_data_hash": task.train.data_hash}
    over = dict(m.overrides)
    mo, _ = split_overrides(m.model, m.config, over) if over else ({}, {})
    probe = build_model(m.model, m.config)
    if "seed" in {f.name for f in dataclasses.fields(probe.config)} and "seed" not in mo:
        mo["seed"] = int(task.plan.seed)  # a stochastic baseline draws from the cell seed
    torch.manual_seed(stream_seed(task.plan.seed, "init"))
    model = build_model(m.model, {"preset": m.config, **mo} if mo else m.config)
    if hasattr(model, "to"):
        model = model.to(dev)
    if hasattr(model, "eval"):
        model.eval()
    return model, {"checkpoint": "", "checkpoint_sha256": "", "model_config": getattr(model.config, "to_dict",
                                                                                      dict)()}


def _rows(task: CellTask, res: EvalResult, device: str, precision: str) -> list[dict[str, Any]]:
    p = task.plan
    return [{"matrix": task.matrix_name, "matrix_hash": task.matrix_hash, "cell": p.cell_id, "dataset": p.dataset,
             "scene": task.scene, "dataset_hash": task.dataset_hash, "model": p.model, "config": p.config,
             "seed": int(p.seed), "evaluator": p.evaluator, "metric": v.metric, "split": v.split,
             "value": float(v.value), "count": int(v.count), "device": device, "precision": precision}
            for v in res.metrics]


def _base_provenance(task: CellTask) -> dict[str, Any]:
    return {"matrix_hash": task.matrix_hash, "dataset_url": task.dataset_url, "dataset_spec_hash": task.dataset_hash,
            "model_registry_name": task.model.model, "model_entry": task.model.to_dict(),
            "evaluator_params": task.evaluator.to_dict()["params"], "git_revision": git_revision() or "",
            "packages": package_versions(), "python": sys.version.split()[0], "host": socket.gethostname(),
            "pid": os.getpid(), "worker": worker_info()}


def _plain(d: Mapping[str, Any]) -> dict[str, Any]:
    """``d`` as plain JSON types (numpy scalars, paths and other objects as strings)."""
    return json.loads(json.dumps(d, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def run_cell(task: CellTask, executor: Executor | None = None) -> dict[str, Any]:
    """Run one cell and commit it (ok or failed) into ``task.out``. Returns ``{cell, status, error, wall_s}``."""
    import torch

    from graspfactory.factory.store import open_dataset

    t0 = time.perf_counter()
    p = task.plan
    writer = ResultsWriter.open(task.out)
    note(cell=p.cell_id, stage="setup")
    prov = _base_provenance(task)
    cell = Cell(cell_id=p.cell_id, dataset=p.dataset, model=p.model, config=p.config, seed=p.seed,
                evaluator=p.evaluator, status="ok")

    def failed(error: str, tb: str) -> dict[str, Any]:
        c = dataclasses.replace(cell, status="failed", error=error, traceback=tb, wall_s=time.perf_counter() - t0,
                                provenance=_plain(prov))
        writer.write_failed(c)
        return {"cell": p.cell_id, "status": "failed", "error": error, "wall_s": c.wall_s}

    if task.setup_error:
        return failed(task.setup_error, task.setup_traceback)
    try:
        torch.set_num_threads(task.threads)
        model, wprov = build_cell_model(task)
        from graspfactory.models.trainer import resolve_device
        dev = str(resolve_device(task.device))
        prov.update(wprov)
        prov["device"] = device_info(dev)
        plan = getattr(model, "precision_plan", None)
        precision = plan(task.precision).precision if supports_precision(model) and plan else "fp32"
        prov["precision"] = precision
        ev = (task.evaluator_cls or EVALUATORS.get(p.evaluator))()
        ctx = EvalContext(model=model, model_name=task.model.model, dataset=open_dataset(task.dataset_url),
                          scene_spec=task.scene_spec, params=task.evaluator.params, seed=int(p.seed),
                          rng=stream_rng(p.seed, "eval", zlib.crc32(p.evaluator.encode())),
                          executor=executor or SerialExecutor(), device=dev, precision=precision,
                          extra={"cell": p.cell_id, "model_label": p.model, **dict(task.extra)})
        note(cell=p.cell_id, stage="evaluate")
        torch.manual_seed(stream_seed(p.seed, "dropout", 0))
        with torch.no_grad():
            res = ev.evaluate(ctx)
        if not isinstance(res, EvalResult):
            raise TypeError(f"evaluator {p.evaluator} returned {type(res).__name__}, not EvalResult")
        rows = _rows(task, res, device_label(dev), precision)
    except Exception as e:  # noqa: BLE001 - a failing cell is recorded, the run goes on
        return failed(f"{type(e).__name__}: {e}", "".join(_tb.format_exception(type(e), e, e.__traceback__)))
    raw = dict(res.raw)
    if prov.get("train_run_dir") and "train_metrics" not in raw:
        raw["train_metrics"] = train_metrics(str(prov["train_run_dir"]))
    c = dataclasses.replace(cell, wall_s=time.perf_counter() - t0, provenance=_plain(prov))
    writer.write_cell(c, rows, raw=raw)
    return {"cell": p.cell_id, "status": "ok", "error": "", "wall_s": c.wall_s}


def train_metrics(run_dir: str) -> pd.DataFrame:
    """The trainer's per-step metrics of the run that made a cell's checkpoint (``step``, ``loss``, the model's
    loss terms, learning rate, timings), stored with the cell so reports can draw training curves."""
    from graspfactory.models.trainer import read_metrics

    df = read_metrics(run_dir)
    return df if len(df.columns) else pd.DataFrame({"step": pd.Series(dtype="int64")})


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
    from graspfactory.benchmarks.results import CELL_MARKER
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
    from tqdm.auto import tqdm

    mhash = matrix.content_hash()
    # 1. datasets (test data of every pending cell; training data of the models to train)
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
    # 2. training, once per key
    jobs: dict[tuple[str, str, int], TrainJob] = {}
    train_err: dict[str, tuple[str, str]] = {}
    for d, mlabel, seed in sorted(need_train):
        if (d, "train") in part_err:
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
    # 3. cells
    tasks = []
    for c in pending:
        m = matrix.model(c.model)
        job = jobs.get((c.dataset, c.model, c.seed))
        err = part_err.get((c.dataset, "test"))
        if err is None and (c.dataset, c.model, c.seed) in need_train:
            err = part_err.get((c.dataset, "train"))
        if err is not None:
            err = (f"dataset failed: {err[0]}", err[1])
        elif job is not None and job.key in train_err:
            err = (f"training failed: {train_err[job.key][0]}", train_err[job.key][1])
        tasks.append(CellTask(plan=c, out=out, matrix_name=matrix.name, matrix_hash=mhash,
                              dataset_url=urls.get((c.dataset, "test"), ""),
                              dataset_hash=matrix.dataset(c.dataset).test.spec_hash,
                              scene=matrix.dataset(c.dataset).scene, scene_spec=specs.get(c.dataset), model=m,
                              evaluator=matrix.evaluator(c.evaluator), device=matrix.device,
                              precision=matrix.precision, threads=matrix.threads, train=job,
                              evaluator_cls=EVALUATORS.get(c.evaluator),
                              setup_error=err[0] if err else "", setup_traceback=err[1] if err else ""))
    results = []
    bar = tqdm(total=total, initial=initial, desc=f"bench {matrix.name}", unit="cell", disable=not progress,
               dynamic_ncols=True)
    writer = ResultsWriter.open(out)

    def record(task: CellTask, res: Any) -> None:
        if isinstance(res, BaseException):  # the task itself died (worker killed, out of memory)
            error, tb = _err(res)
            kind = res.kind if isinstance(res, TaskError) else "error"
            prov = _plain({"error_kind": kind, "where": res.where}) if isinstance(res, TaskError) else {}
            writer.write_failed(Cell(cell_id=task.plan.cell_id, dataset=task.plan.dataset, model=task.plan.model,
                                     config=task.plan.config, seed=task.plan.seed, evaluator=task.plan.evaluator,
                                     status="failed", error=error, traceback=tb, provenance=prov))
            res = {"cell": task.plan.cell_id, "status": "failed", "error": error, "kind": kind, "wall_s": 0.0}
        results.append(res)
        bar.update(1)
        bar.set_postfix_str(f"{task.plan.cell_id} {res['status']}", refresh=True)
        if on_cell is not None:
            on_cell(res)

    inside = getattr(ex, "workers", 1) > 1 and len(tasks) < getattr(ex, "workers", 1)
    if inside or isinstance(ex, SerialExecutor):
        for t in tasks:
            bar.set_postfix_str(f"{t.plan.cell_id} running", refresh=True)
            try:
                res: Any = run_cell(t, ex if inside else None)
            except Exception as e:  # noqa: BLE001 - e.g. the results store itself failed: still recorded
                res = e
            record(t, res)
    else:
        for t, res in ex.map(run_cell, tasks, label="cell"):
            record(t, res)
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
