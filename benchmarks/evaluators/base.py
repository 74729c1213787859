"""The one interface of every evaluator, and the registry that names them.

An evaluator scores one model on one dataset for one seed (a *cell* of the benchmark matrix). It declares

* ``needs`` — which model outputs it scores (:class:`Output`); the matrix drops (model, evaluator) pairs whose
  model does not produce them, and ``graspfactory bench --list`` says why;
* ``Params`` — a frozen dataclass of its parameters with defaults (the matrix's ``evaluators.<name>`` mapping
  is validated against its fields);
* ``metrics`` — the metrics it emits, with units, so reports can label them;

and is one of two kinds. A *view-based* evaluator (:class:`~graspfactory.benchmarks.evaluators.views.ViewEvaluator`:
``reset(ctx)``, ``begin(record)``, ``wants(view)``, ``process(view, predictions, model_s)``, ``evaluate()``) is fed
by the one view pass of ``benchmarks/evaluators/views.py``, which calls the model; an evaluator that drives its own
episodes (clutter removal, latency) implements ``run(ctx) -> EvalResult`` (:class:`Evaluator`). The runner calls
either through ``views.evaluate_cell``. An evaluator never writes files: the runner stores what it returns
(``benchmarks/results.py``). It never draws from a global RNG: ``ctx.rng`` is the cell's ``eval`` stream.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable

import numpy as np
import pandas as pd

from graspfactory.factory.core.registry import Registry

if TYPE_CHECKING:
    from graspfactory.factory.core.payloads import SceneRecord
    from graspfactory.factory.executors import Executor
    from graspfactory.factory.spec.schema import SceneSpec
    from graspfactory.factory.store import Dataset
    from graspfactory.models.base import GraspModel


class Output(str, enum.Enum):
    """What a model can produce (a model declares the set it produces; an evaluator the set it needs)."""

    GRASPS = "grasps"          #: 6-DoF parallel-jaw grasps in the project grasp frame, world coordinates
    SUCTION = "suction"        #: suction points with normals
    RECTANGLES = "rectangles"  #: planar grasp rectangles in image pixels (image models)
    FORWARD = "forward"        #: a timed forward pass (every model; analytic baselines time predict only)


@dataclass(frozen=True)
class MetricInfo:
    """A metric an evaluator emits: ``name`` as stored, ``unit`` ("" for ratios in [0, 1]), and whether higher is
    better (reports mark the best value per column accordingly)."""

    name: str
    unit: str = ""
    higher_is_better: bool = True
    doc: str = ""


@dataclass(frozen=True)
class MetricValue:
    """One value of one metric over a sub-population (``split``: "all", "seen", "novel", ...) of ``count`` items."""

    metric: str
    value: float
    split: str = "all"
    count: int = 1


@dataclass(frozen=True)
class EvalContext:
    """Everything an evaluator may use for one cell.

    model : the trained model or baseline (``predict(Observation) -> Predictions``).
    model_name : its registry name.
    dataset : the test-split ``Dataset`` (``graspfactory.factory.store``), or any sequence of records (tests), or
        ``None`` for evaluators that build their own scenes.
    scene_spec : the root ``SceneSpec`` the dataset was made from (or ``None`` for imported data): clutter
        removal builds fresh test scenes from it, with its gripper, physics and label settings.
    params : the evaluator's ``Params`` instance (a frozen dataclass; an evaluator given anything else uses its
        defaults).   seed : the cell's seed.
    rng : the cell's generator (stream "eval" of the seed), for anything random in the protocol.
    executor : an ``Executor`` (``graspfactory.factory.executors``) for work items inside the cell (e.g.
        clutter-removal rounds; ``None`` runs them here); ``map(fn, items, *args)`` needs a module-level ``fn``.
    device : e.g. "cpu" or "cuda".   precision : "fp32" | "bf16" | "fp16" | "auto" for the model's predict.
    extra : what the runner or a caller adds (the cell id, the model's label; ``library`` for clutter removal).
    """

    model: GraspModel
    model_name: str
    dataset: Dataset | Sequence[SceneRecord] | None
    scene_spec: SceneSpec | None
    params: object
    seed: int
    rng: np.random.Generator
    executor: Executor | None
    device: str = "cpu"
    precision: str = "auto"
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class EvalResult:
    """What an evaluator returns: its metric values and raw record tables (each a DataFrame) that reports draw
    curves and pictures from without recomputing anything."""

    metrics: tuple[MetricValue, ...]
    raw: Mapping[str, pd.DataFrame] = field(default_factory=dict)


@runtime_checkable
class Evaluator(Protocol):
    """An evaluator that drives its own episodes (view-based ones are ``views.ViewEvaluator``)."""

    name: ClassVar[str]
    needs: ClassVar[frozenset[Output]]
    Params: ClassVar[type]
    metrics: ClassVar[tuple[MetricInfo, ...]]

    def run(self, ctx: EvalContext) -> EvalResult: ...


#: name → evaluator class (instantiated with no arguments by the runner).
EVALUATORS: Registry[type] = Registry("evaluator")
