"""The view pass: the one loop over a cell's test records and their views that view-based evaluators share.

detectron2's split (``inference_on_dataset`` / ``DatasetEvaluator``): the driver (:func:`score_views`) walks the
test records and their views once, builds each view's observation, calls the model once per view, and feeds the
predictions to every evaluator's ``process``; each evaluator's ``evaluate()`` then returns its result. A
view-based evaluator (:class:`ViewEvaluator`) says which views it scores (:class:`ViewSelection`) and never calls
the model itself; evaluators that drive their own episodes (clutter removal, latency) implement ``run(ctx)``.
:func:`evaluate_cell` runs either kind.

Several view-based evaluators of one model may share a pass (:func:`score_views` with more than one): those whose
selections are equal and predict on every selected view (:func:`shared_passes`) get the same predictions of the
same observations, in the order each would have made them alone, so their results equal separate passes on a fresh
model each, even for a model that draws from its own generator. An evaluator that predicts on some views only
(``ViewSelection.every_view`` False: rectangle predicts where a view has ground truth) needs a pass of its own.

Also here: what the passes build on — the cell's gripper, the test records, a view's observation, the model's
predictions with the truth handed to the oracle, and the seen/novel split of a scene.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from graspfactory.benchmarks.evaluators.base import EvalContext, EvalResult, Evaluator
from graspfactory.factory.core.payloads import SceneRecord
from graspfactory.labelers.gripper import GripperSpec, preset
from graspfactory.models.base import Observation, Predictions

if TYPE_CHECKING:
    from graspfactory.labelers.spec import PhysicsSpec
    from graspfactory.models.base import GraspModel


# ---------------------------------------------------------------------------------------------- building blocks


def gripper_of(ctx: EvalContext) -> GripperSpec:
    """The gripper of the cell's scene spec (the Franka hand when the spec has none or there is no spec)."""
    g = getattr(ctx.scene_spec, "gripper", None) if ctx.scene_spec is not None else None
    return g if isinstance(g, GripperSpec) else preset("franka")


def eval_records(ctx: EvalContext, max_scenes: int = 0) -> Iterator[SceneRecord]:
    """The cell's test records in dataset order (at most ``max_scenes``; 0 = all). A clear error without data."""
    if ctx.dataset is None:
        raise ValueError(f"evaluator needs a test dataset (EvalContext.dataset is None) for model {ctx.model_name!r}")
    for i, rec in enumerate(ctx.dataset):
        if max_scenes and i >= max_scenes:
            return
        yield rec


def observation(record: SceneRecord, view: int, cloud: str = "fused") -> Observation:
    """What the model sees of ``view`` of a stored scene: its depth image and camera, the fused TSDF, and the fused
    cloud (``cloud="fused"``, what the models train on) or only that view's cloud (``cloud="view"``)."""
    if record.views.num_views == 0:  # a record without images (tests, imported clouds): cloud and TSDF only
        obs = Observation(tsdf=record.tsdf, cloud=record.cloud, workspace_min=record.scene.workspace_min,
                          workspace_max=record.scene.workspace_max)
    else:
        obs = Observation.from_record(record, view)
    if cloud == "view" and len(record.view_clouds):
        vc = record.view_clouds
        obs = dataclasses.replace(obs, cloud=vc.take(np.flatnonzero(np.asarray(vc.view) == view)))
    return obs


def predict_with_truth(model: GraspModel, obs: Observation, truth: SceneRecord | None, gripper: GripperSpec,
                       physics: PhysicsSpec | None = None, precision: str = "auto") -> Predictions:
    """``model.predict(obs)`` in ``precision`` (``models.precision``: fp32 for models without a reduced-precision
    path), first handing the true scene to a model with ``uses_ground_truth`` (the oracle). The predictions carry
    ``stats["between_fingers"]``: the share of grasp proposals with an observed object point between the fingers of
    ``gripper`` (``models.closing``)."""
    from graspfactory.models.precision import predict_with_plan

    if getattr(model, "uses_ground_truth", False):
        if truth is None:
            raise ValueError(f"model {getattr(model, 'name', model)!r} needs the true scene, and none is available")
        model.observe_truth(truth, gripper, physics)
    return predict_with_plan(model, obs, precision, stats=True, gripper=gripper)


def scene_split(record: SceneRecord) -> str:
    """"novel" when a scene holds an object of the test split of assets (unseen in training), else "seen"."""
    return "novel" if any(getattr(a, "split", "train") == "test" for a in record.scene.assets) else "seen"


def num_views(record: SceneRecord) -> int:
    return max(1, int(record.views.num_views))


# ---------------------------------------------------------------------------------------------- the pass


@dataclass(frozen=True)
class ViewSelection:
    """The views a view-based evaluator scores: the first ``max_scenes`` test records (0 = all), the first
    ``max_views`` views of each (0 = every stored view), observed with the ``cloud`` "fused" | "view".
    ``every_view`` False: the evaluator predicts only on the views its ``wants`` accepts."""

    max_scenes: int = 0
    max_views: int = 0
    cloud: str = "fused"
    every_view: bool = True

    def views(self, record: SceneRecord) -> range:
        n = num_views(record)
        return range(n if not self.max_views else min(self.max_views, n))


@dataclass(frozen=True)
class View:
    """One view of a test record: ``record``, its view index ``view``, the scene's ``split`` ("seen" | "novel")."""

    record: SceneRecord
    view: int
    split: str


@runtime_checkable
class ViewEvaluator(Protocol):
    """An evaluator fed by the view pass (its class also has ``name``, ``needs``, ``Params`` and ``metrics``)."""

    @classmethod
    def selection(cls, params: object) -> ViewSelection:
        """The views it scores with ``params`` (its defaults when ``params`` is not its ``Params``)."""
        ...

    def reset(self, ctx: EvalContext) -> ViewSelection:
        """Start a cell (forget earlier ones); its :meth:`selection`."""
        ...

    def begin(self, record: SceneRecord) -> None:
        """A new test record, before its views (e.g. build its judge)."""
        ...

    def wants(self, view: View) -> bool:
        """Whether ``view`` needs the model's predictions (asked only when ``every_view`` is False)."""
        ...

    def process(self, view: View, pred: Predictions | None, model_s: float) -> None:
        """Score one view: ``pred`` the model's predictions (None when it did not want them), ``model_s`` the
        seconds the model took on it."""
        ...

    def evaluate(self) -> EvalResult:
        """The cell's result, from the views processed since ``reset``."""
        ...


def _one_pass(ctx: EvalContext, sel: ViewSelection, evaluators: Sequence[ViewEvaluator]) -> None:
    """Walk ``sel``'s views of ``ctx``'s test records once; predict where an evaluator wants it; feed them all."""
    gripper = gripper_of(ctx)
    for rec in eval_records(ctx, sel.max_scenes):
        for ev in evaluators:
            ev.begin(rec)
        split = scene_split(rec)
        for v in sel.views(rec):
            view = View(rec, v, split)
            wanted = [sel.every_view or ev.wants(view) for ev in evaluators]
            pred, model_s = None, 0.0
            if any(wanted):
                t0 = time.perf_counter()
                pred = predict_with_truth(ctx.model, observation(rec, v, sel.cloud), rec, gripper,
                                          precision=ctx.precision)
                model_s = time.perf_counter() - t0
            for ev, w in zip(evaluators, wanted, strict=True):
                ev.process(view, pred if w else None, model_s)


def shared_passes(selections: Sequence[ViewSelection]) -> list[list[int]]:
    """Which evaluators may share a pass, given their selections: groups of indices (in first-seen order) whose
    selections are equal and score every view; an evaluator that predicts on some views only is a group alone."""
    groups: dict[ViewSelection | int, list[int]] = {}
    for i, sel in enumerate(selections):
        groups.setdefault(sel if sel.every_view else i, []).append(i)
    return list(groups.values())


def score_views(cells: Sequence[tuple[ViewEvaluator, EvalContext]]) -> list[EvalResult]:
    """The results of view-based evaluators from one pass over the views (``cells``: each evaluator with its cell's
    context; they share ``model``, ``dataset`` and ``precision``, and their selections one group of
    :func:`shared_passes`). Each result equals that of the evaluator's own pass on the same fresh model."""
    sels = [ev.reset(ctx) for ev, ctx in cells]
    c0 = cells[0][1]
    if any(c.model is not c0.model or c.dataset is not c0.dataset or c.precision != c0.precision for _, c in cells):
        raise ValueError("score_views: the evaluators of one pass must share the model, dataset and precision")
    if len(shared_passes(sels)) != 1:
        raise ValueError(f"score_views: these evaluators cannot share one pass (selections {sels})")
    _one_pass(c0, sels[0], [ev for ev, _ in cells])
    return [ev.evaluate() for ev, _ in cells]


def evaluate_cell(evaluator: ViewEvaluator | Evaluator, ctx: EvalContext) -> EvalResult:
    """One cell's result: a :class:`ViewEvaluator` through its own view pass, any other evaluator by ``run(ctx)``."""
    if isinstance(evaluator, ViewEvaluator):
        return score_views([(evaluator, ctx)])[0]
    run = getattr(evaluator, "run", None)
    if run is None:
        raise TypeError(f"evaluator {type(evaluator).__name__} has neither run(ctx) nor the view-pass methods "
                        "(reset, begin, wants, process, evaluate)")
    return run(ctx)
