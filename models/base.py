"""The one interface every grasp model implements, and the records it consumes and produces.

A model consumes one kind of observation (:class:`InputKind`), turns a store sample into its
training target (``make_sample``), computes its loss, and predicts grasps in the project grasp
frame (origin at the grasp centre, +z approach, +x closing; see ``factory/core/frames.py``).

Models are registered builders in :data:`MODELS`; ``build_model(name, config="lite")``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from graspfactory.factory.core.arrays import F32, F64
from graspfactory.factory.core.payloads import PointCloud, SceneRecord, TSDFGrid
from graspfactory.factory.core.registry import Registry
from graspfactory.factory.core.tables import ColumnTable, column


class InputKind(str, enum.Enum):
    TSDF = "tsdf"  #: TSDFGrid (R³)
    DEPTH = "depth"  #: one depth image (H, W) + intrinsics + camera pose
    RGBD = "rgbd"  #: one RGB-D image
    CLOUD = "cloud"  #: observed point cloud in the camera or world frame
    NONE = "none"  #: baselines that need nothing learned (they still receive an observation)


@dataclass(frozen=True, eq=False)
class Observation:
    """What a model sees at test time: built from a stored scene, never from ground-truth labels.

    tsdf : TSDFGrid or None.
    depth : (H, W) float32 m z-depth of one view, or None.  rgb : (H, W, 3) uint8 or None.
    K : (3, 3) float64 intrinsics.  T_world_cam : (4, 4) float64 (OpenCV camera → world).
    cloud : PointCloud (world frame) or None.
    workspace_min, workspace_max : (3,) float64, m, world.
    """

    tsdf: TSDFGrid | None = None
    depth: F32 | None = None
    rgb: np.ndarray | None = None
    K: F64 | None = None
    T_world_cam: F64 | None = None
    cloud: PointCloud | None = None
    workspace_min: F64 | None = None
    workspace_max: F64 | None = None

    @classmethod
    def from_record(cls, record: SceneRecord, view: int = 0) -> Observation:
        v = record.views
        return cls(tsdf=record.tsdf, depth=v.depth[view], rgb=None if v.rgb is None else v.rgb[view],
                   K=v.K, T_world_cam=v.T_world_cam[view], cloud=record.cloud,
                   workspace_min=record.scene.workspace_min, workspace_max=record.scene.workspace_max)

    def points(self, model: str) -> PointCloud:
        """The observed cloud; a ``ValueError`` naming ``model`` when there is none or it is empty."""
        if self.cloud is None or len(self.cloud) == 0:
            raise ValueError(f"{model}: the observation has no point cloud (Observation.cloud)")
        return self.cloud


@dataclass(frozen=True, eq=False)
class GraspPredictions(ColumnTable):
    """Predicted 6-DoF grasps, sorted by descending score."""

    table_name = "predicted_grasps"
    position: F32 = column("float32", (3,), unit="m", frame="world", doc="grasp centre")
    quat_xyzw: F32 = column("float32", (4,), frame="world", doc="grasp frame orientation, scalar last")
    width: F32 = column("float32", (), unit="m", doc="opening")
    score: F32 = column("float32", (), doc="confidence, higher is better")


@dataclass(frozen=True, eq=False)
class SuctionPredictions(ColumnTable):
    table_name = "predicted_suction"
    point: F32 = column("float32", (3,), unit="m", frame="world", doc="suction point")
    normal: F32 = column("float32", (3,), frame="world", doc="outward surface normal; the cup approaches along -normal")
    score: F32 = column("float32", (), doc="confidence")


@dataclass(frozen=True, eq=False)
class RectanglePredictions(ColumnTable):
    """Planar grasp rectangles in image pixels (image models)."""

    table_name = "predicted_rectangles"
    center: F32 = column("float32", (2,), unit="px", doc="(u, v) centre")
    angle: F32 = column("float32", (), unit="rad", doc="closing-direction angle in the image, in (-pi/2, pi/2]")
    width: F32 = column("float32", (), unit="px", doc="opening along the closing direction")
    length: F32 = column("float32", (), unit="px", doc="jaw size across the closing direction")
    score: F32 = column("float32", (), doc="confidence")


@dataclass(frozen=True, eq=False)
class Predictions:
    grasps: GraspPredictions = field(default_factory=GraspPredictions.empty)
    suction: SuctionPredictions = field(default_factory=SuctionPredictions.empty)
    rectangles: RectanglePredictions = field(default_factory=RectanglePredictions.empty)
    #: SGSIN's gripper-selection output: "gripper" or "suction" (empty for other models)
    chosen_effector: str = ""
    #: how the predictions were made: the precision plan (``models.precision.PrecisionPlan.provenance()``:
    #: requested, precision, device_type, channels_last, reason, cpu, cpu_flags); empty when not recorded
    provenance: dict[str, Any] = field(default_factory=dict)
    #: summaries of the predictions against the observation, computed by the common predict path
    #: (``models.precision.predict_with_plan``): ``"between_fingers"`` = ``models.closing.ClosingStats.to_dict()`` (how many
    #: grasp proposals hold any observed object point between the fingers); empty when not computed
    stats: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class GraspModel(Protocol):
    """What the trainer, the benchmark runner and the CLI rely on.

    Implementations are ``torch.nn.Module`` subclasses (the analytic baselines may have no
    parameters). ``name`` is the registry name, ``config`` a frozen dataclass (``to_dict()`` gives a
    JSON-able dict stored in checkpoints).
    """

    name: str
    input_kind: InputKind
    config: Any

    def make_sample(self, record: SceneRecord, rng: np.random.Generator, train: bool) -> dict[str, np.ndarray]:
        """Inputs and targets of one training sample as numpy arrays (augmentation when ``train``)."""
        ...

    def forward(self, batch: dict[str, Any]) -> dict[str, Any]:
        """Raw network outputs for a collated batch of samples (torch tensors)."""
        ...

    def loss(self, outputs: dict[str, Any], batch: dict[str, Any]) -> tuple[Any, dict[str, float]]:
        """(scalar loss tensor, metrics dict of floats)."""
        ...

    def predict(self, obs: Observation) -> Predictions:
        """Decoded predictions for one observation, in the project grasp frame, world coordinates.

        The learned families also take ``precision="auto" | "fp32" | "bf16" | "fp16"`` (see
        :mod:`graspfactory.models.precision`; call ``models.precision.predict_with_plan(model, obs, precision)`` to
        cover every model alike) and record the plan in ``Predictions.provenance``."""
        ...


#: Registered model builders: ``MODELS.get(name)(config: str | dict = "lite") -> GraspModel``.
MODELS: Registry[Any] = Registry("model")
