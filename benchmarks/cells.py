"""One cell of a benchmark run: the task that travels to a worker, the model it builds, the commit of its rows.

``run_cell(task)`` builds the cell's model (a checkpoint of the cache, a given checkpoint, or a baseline seeded from
the cell), opens the test dataset, runs the evaluator (``evaluators.evaluate_cell``) and commits rows, raw tables and
provenance itself (``cell.json`` last); an exception is a committed *failed* cell.

``run_group(group)`` runs cells of one (dataset, model, seed) whose view-based evaluators select the same views
(``evaluators.shared_passes``) on one model and one view pass — one prediction per view for all of them — and
commits each as its own cell, with the rows, raw tables and provenance it has alone: a pass is shared only where
the predictions are the ones each cell would make alone. If anything in the shared pass raises, each cell of the
group runs alone instead, so failures stay per cell.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import os
import pathlib
import socket
import sys
import time
import traceback as _tb
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from graspfactory.benchmarks.checkpoints import TrainJob, file_sha256, train_metrics, training_done
from graspfactory.benchmarks.device import device_info, device_label
from graspfactory.benchmarks.evaluators import (
    EVALUATORS,
    EvalContext,
    EvalResult,
    Evaluator,
    ViewEvaluator,
    evaluate_cell,
    score_views,
)
from graspfactory.benchmarks.matrix import CellPlan, EvaluatorEntry, ModelEntry
from graspfactory.benchmarks.results import Cell, ResultsWriter
from graspfactory.factory.core.provenance import git_revision, package_versions
from graspfactory.factory.core.rng import stream_rng, stream_seed
from graspfactory.factory.executors import Executor, SerialExecutor, note, worker_info

if TYPE_CHECKING:
    from graspfactory.factory.spec.schema import SceneSpec
    from graspfactory.factory.store import Dataset
    from graspfactory.models.base import GraspModel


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
    scene_spec: SceneSpec | None
    model: ModelEntry
    evaluator: EvaluatorEntry
    device: str
    precision: str
    threads: int
    train: TrainJob | None = None
    #: the evaluator class, resolved from the registry in the driver (a worker need not have registered it)
    evaluator_cls: type | None = None
    setup_error: str = ""  #: a dataset or training failure: the cell is committed as failed with it
    setup_traceback: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __str__(self) -> str:  # how executors name the task in notes and errors: the cell id
        return self.plan.cell_id


def supports_precision(model: GraspModel) -> bool:
    """Whether ``model.predict`` takes a ``precision=`` keyword."""
    try:
        return "precision" in inspect.signature(model.predict).parameters
    except (TypeError, ValueError):
        return False


def build_cell_model(task: CellTask) -> tuple[GraspModel, dict[str, Any]]:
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


def plain_json(d: Mapping[str, Any]) -> dict[str, Any]:
    """``d`` as plain JSON types (numpy scalars, paths and other objects as strings)."""
    return json.loads(json.dumps(d, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


@dataclass(frozen=True)
class CellGroup:
    """Cells that share one model and one view pass (one cell alone is a group too); picklable."""

    tasks: tuple[CellTask, ...]

    def __str__(self) -> str:  # how executors name the group in notes and errors
        return " + ".join(t.plan.cell_id for t in self.tasks)


@dataclass(frozen=True)
class _Model:
    """A cell's model ready for predict, on ``device`` in ``precision``, and ``prov``: what the cell records of it."""

    model: GraspModel
    device: str
    precision: str
    prov: dict[str, Any]


def _build(task: CellTask) -> _Model:
    import torch

    from graspfactory.models.trainer import resolve_device

    torch.set_num_threads(task.threads)
    model, wprov = build_cell_model(task)
    dev = str(resolve_device(task.device))
    plan = getattr(model, "precision_plan", None)
    precision = plan(task.precision).precision if supports_precision(model) and plan else "fp32"
    return _Model(model, dev, precision, {**wprov, "device": device_info(dev), "precision": precision})


def _context(task: CellTask, m: _Model, dataset: Dataset, executor: Executor | None
             ) -> tuple[ViewEvaluator | Evaluator, EvalContext]:
    """(the cell's evaluator, its context: the model, the dataset, the cell's ``eval`` stream keyed by evaluator)."""
    p = task.plan
    ev = (task.evaluator_cls or EVALUATORS.get(p.evaluator))()
    ctx = EvalContext(model=m.model, model_name=task.model.model, dataset=dataset, scene_spec=task.scene_spec,
                      params=task.evaluator.params, seed=int(p.seed),
                      rng=stream_rng(p.seed, "eval", zlib.crc32(p.evaluator.encode())),
                      executor=executor or SerialExecutor(), device=m.device, precision=m.precision,
                      extra={"cell": p.cell_id, "model_label": p.model, **dict(task.extra)})
    return ev, ctx


class _Commit:
    """Commits one cell into ``task.out``: failed (error, traceback) or ok (rows, raw tables), with provenance."""

    def __init__(self, task: CellTask, t0: float) -> None:
        p = task.plan
        self.task, self.t0 = task, t0
        self.writer = ResultsWriter.open(task.out)
        self.prov = _base_provenance(task)
        self.cell = Cell(cell_id=p.cell_id, dataset=p.dataset, model=p.model, config=p.config, seed=p.seed,
                         evaluator=p.evaluator, status="ok")

    def failed(self, error: str, tb: str) -> dict[str, Any]:
        c = dataclasses.replace(self.cell, status="failed", error=error, traceback=tb,
                                wall_s=time.perf_counter() - self.t0, provenance=plain_json(self.prov))
        self.writer.write_failed(c)
        return {"cell": c.cell_id, "status": "failed", "error": error, "wall_s": c.wall_s}

    def rows(self, res: EvalResult, m: _Model) -> list[dict[str, Any]]:
        if not isinstance(res, EvalResult):
            raise TypeError(f"evaluator {self.task.plan.evaluator} returned {type(res).__name__}, not EvalResult")
        return _rows(self.task, res, device_label(m.device), m.precision)

    def ok(self, res: EvalResult, rows: list[dict[str, Any]]) -> dict[str, Any]:
        raw = dict(res.raw)
        if self.prov.get("train_run_dir") and "train_metrics" not in raw:
            raw["train_metrics"] = train_metrics(str(self.prov["train_run_dir"]))
        c = dataclasses.replace(self.cell, wall_s=time.perf_counter() - self.t0, provenance=plain_json(self.prov))
        self.writer.write_cell(c, rows, raw=raw)
        return {"cell": c.cell_id, "status": "ok", "error": "", "wall_s": c.wall_s}


def run_cell(task: CellTask, executor: Executor | None = None) -> dict[str, Any]:
    """Run one cell and commit it (ok or failed) into ``task.out``. Returns ``{cell, status, error, wall_s}``."""
    import torch

    from graspfactory.factory.store import open_dataset

    p = task.plan
    commit = _Commit(task, time.perf_counter())
    note(cell=p.cell_id, stage="setup")
    if task.setup_error:
        return commit.failed(task.setup_error, task.setup_traceback)
    try:
        m = _build(task)
        commit.prov.update(m.prov)
        ev, ctx = _context(task, m, open_dataset(task.dataset_url), executor)
        note(cell=p.cell_id, stage="evaluate")
        torch.manual_seed(stream_seed(p.seed, "dropout", 0))
        with torch.no_grad():
            res = evaluate_cell(ev, ctx)
        rows = commit.rows(res, m)
    except Exception as e:  # noqa: BLE001 - a failing cell is recorded, the run goes on
        return commit.failed(f"{type(e).__name__}: {e}", "".join(_tb.format_exception(type(e), e, e.__traceback__)))
    return commit.ok(res, rows)


def _run_shared(group: CellGroup, executor: Executor | None) -> list[dict[str, Any]]:
    """The cells of ``group`` on one model and one view pass; each committed as its own cell."""
    import torch

    from graspfactory.factory.store import open_dataset

    t0 = time.perf_counter()
    first = group.tasks[0]
    commits = [_Commit(t, t0) for t in group.tasks]
    note(cell=str(group), stage="setup")
    m = _build(first)
    dataset = open_dataset(first.dataset_url)
    cells = [_context(t, m, dataset, executor) for t in group.tasks]
    note(cell=str(group), stage="evaluate")
    torch.manual_seed(stream_seed(first.plan.seed, "dropout", 0))
    with torch.no_grad():
        results = score_views(cells)
    rows = [c.rows(r, m) for c, r in zip(commits, results, strict=True)]
    for c in commits:
        c.prov.update(m.prov)
    return [c.ok(r, w) for c, r, w in zip(commits, results, rows, strict=True)]


def run_group(group: CellGroup, executor: Executor | None = None) -> list[dict[str, Any]]:
    """Run the cells of ``group`` (module docstring) and commit each; their ``{cell, status, error, wall_s}``."""
    if len(group.tasks) == 1:
        return [run_cell(group.tasks[0], executor)]
    try:
        return _run_shared(group, executor)
    except Exception:  # noqa: BLE001 - one of them fails: each alone, so that the failure is that cell's
        return [run_cell(t, executor) for t in group.tasks]


def cell_groups(tasks: list[CellTask]) -> list[CellGroup]:
    """``tasks`` in groups that may share a model and a view pass: the cells of one (dataset, model, seed) whose
    view-based evaluators select the same views and predict on each (``ViewSelection.every_view``); every other
    cell (a setup failure, an evaluator with its own episodes) alone. Groups in the order of their first task."""
    groups: dict[Any, list[CellTask]] = {}
    for t in tasks:
        cls = t.evaluator_cls
        sel = cls.selection(t.evaluator.params) if cls is not None and issubclass(cls, ViewEvaluator) else None
        shared = sel is not None and sel.every_view and not t.setup_error
        key = (t.plan.dataset, t.plan.model, t.plan.config, t.plan.seed, sel) if shared else t.plan.cell_id
        groups.setdefault(key, []).append(t)
    return [CellGroup(tuple(g)) for g in groups.values()]
