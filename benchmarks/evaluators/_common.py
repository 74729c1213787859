"""Plumbing the evaluators share: the cell's gripper, the test records, per-view observations, the truth hand-off
to models that need it (the ``oracle``), and the seen/novel split of a scene."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any

import numpy as np

from graspfactory.factory.core.payloads import SceneRecord
from graspfactory.labelers.gripper import GripperSpec, preset
from graspfactory.models.base import Observation, Predictions


def gripper_of(ctx: Any) -> GripperSpec:
    """The gripper of the cell's scene spec (the Franka hand when the spec has none or there is no spec)."""
    g = getattr(ctx.scene_spec, "gripper", None) if ctx.scene_spec is not None else None
    return g if isinstance(g, GripperSpec) else preset("franka")


def eval_records(ctx: Any, max_scenes: int = 0) -> Iterator[SceneRecord]:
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


def predict(model: Any, obs: Observation, truth: SceneRecord | None, gripper: GripperSpec,
            physics: Any = None, precision: str = "auto") -> Predictions:
    """``model.predict(obs)`` in ``precision`` (``models.precision``: fp32 for models without a reduced-precision
    path), first handing the true scene to a model with ``uses_ground_truth`` (the oracle). The predictions carry
    ``stats["between_fingers"]``: the share of grasp proposals with an observed object point between the fingers of
    ``gripper`` (``models.closing``)."""
    from graspfactory.models.precision import predict_with_plan as predict_in

    if getattr(model, "uses_ground_truth", False):
        if truth is None:
            raise ValueError(f"model {getattr(model, 'name', model)!r} needs the true scene, and none is available")
        model.observe_truth(truth, gripper, physics)
    return predict_in(model, obs, precision, stats=True, gripper=gripper)


def scene_split(record: SceneRecord) -> str:
    """"novel" when a scene holds an object of the test split of assets (unseen in training), else "seen"."""
    return "novel" if any(getattr(a, "split", "train") == "test" for a in record.scene.assets) else "seen"


def num_views(record: SceneRecord) -> int:
    return max(1, int(record.views.num_views))
