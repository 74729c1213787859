"""Stage payloads: the frozen records passed between the factory stages, the labelers and the store.

Frames and conventions (also in ``docs/DATASET.md``):

* **world**: metres, +z up, the table top is the plane z = 0. The workspace is the axis-aligned box
  ``[workspace_min, workspace_max]``.
* **object**: the frame the asset's vertices are expressed in (after scaling, centred at the mesh's
  centre of mass). ``T_world_obj`` maps object coordinates to world.
* **camera**: OpenCV convention: +z forward (viewing direction), +x right, +y down.
  ``T_world_cam`` maps camera coordinates to world. Depth images hold z-depth in metres; 0 = no return.
* **grasp**: origin at the grasp centre (midway between the finger pads), +z approach (hand → object),
  +x closing direction, y = z × x. See ``factory/core/frames.py``.
* Quaternions on disk are scalar-last ``(x, y, z, w)`` (SciPy order), unit norm, ``w >= 0``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from graspfactory.factory.core.arrays import F32, F64, I32
from graspfactory.factory.core.tables import ColumnTable, column

# --------------------------------------------------------------------------------------------- assets


@dataclass(frozen=True, eq=False)
class ObjectAsset:
    """A prepared object: watertight mesh, convex decomposition and inertial properties.

    Attributes
    ----------
    asset_id : str
        Stable id, unique in the object library, e.g. ``"primitives/box-0007"`` or ``"pybullet/random_urdfs/017"``.
    source : str
        Name of the object source that produced it.
    mesh_hash : str
        sha256 hex of the scaled mesh's vertex and face bytes; the CoACD cache key includes it.
    vertices : (V, 3) float64, m, object frame (origin at the centre of mass).
    faces : (F, 3) int32, indices into ``vertices``; the mesh is watertight and consistently wound.
    hulls : tuple of (vertices (Vi, 3) float64 m object frame, faces (Fi, 3) int32)
        Convex parts used for physics (MuJoCo collides mesh geoms as their convex hulls).
    scale : float
        Uniform scale applied to the source mesh (1.0 for procedural primitives).
    density : float, kg/m³.   mass : float, kg.
    inertia : (3, 3) float64, kg·m², about the centre of mass, object axes.
    friction : float, sliding friction coefficient used in physics.
    split : str, ``"train"`` or ``"test"`` (deterministic split by asset id).
    """

    asset_id: str
    source: str
    mesh_hash: str
    vertices: F64
    faces: I32
    hulls: tuple[tuple[F64, I32], ...]
    scale: float
    density: float
    mass: float
    inertia: F64
    friction: float
    split: str = "train"


# --------------------------------------------------------------------------------------------- scene


@dataclass(frozen=True, eq=False)
class SceneState:
    """A settled scene.

    Attributes
    ----------
    assets : tuple[ObjectAsset, ...]
        The objects that remain in the scene after settling, in scene order (object index k).
    T_world_obj : (K, 4, 4) float64, pose of object k in the world frame after settling.
    workspace_min, workspace_max : (3,) float64, m, world. The table top is z = 0.
    table_size : (2,) float64, m, x and y extent of the table (centred on the workspace centre).
    removed : tuple[str, ...]
        Human-readable notes of objects removed while building (left the workspace, interpenetrating) and of
        drops re-drawn by the speed guard (notes starting "re-drawn [stage]", ``factory.scene.count_redraws``).
    settle_steps : int, physics steps taken to settle.
    """

    assets: tuple[ObjectAsset, ...]
    T_world_obj: F64
    workspace_min: F64
    workspace_max: F64
    table_size: F64
    removed: tuple[str, ...] = ()
    settle_steps: int = 0


@dataclass(frozen=True, eq=False)
class DepthViews:
    """Rendered views of one scene.

    Attributes
    ----------
    K : (3, 3) float64, pixel intrinsics (fx, fy, cx, cy), shared by all views.
    T_world_cam : (V, 4, 4) float64, camera poses (OpenCV camera frame → world).
    depth : (V, H, W) float32, m, z-depth (not range); 0 where nothing was hit or the noise model dropped it.
    mask : (V, H, W) int16, object index k of the scene visible at the pixel, -1 table, -2 nothing.
    rgb : (V, H, W, 3) uint8 or None.
    """

    K: F64
    T_world_cam: F64
    depth: F32
    mask: np.ndarray
    rgb: np.ndarray | None = None

    @property
    def num_views(self) -> int:
        return int(self.depth.shape[0])


@dataclass(frozen=True, eq=False)
class TSDFGrid:
    """A truncated signed distance grid (VGN convention).

    Attributes
    ----------
    tsdf : (R, R, R) float32, indexed [x, y, z]; signed distance / truncation, in [-1, 1]; positive outside.
    weight : (R, R, R) float32, integration weight; 0 = never observed.
    origin : (3,) float64, m, world: the corner of the grid; voxel (i, j, k) has centre origin + (ijk + 0.5) * voxel_size.
    voxel_size : float, m.   truncation : float, m.
    """

    tsdf: F32
    weight: F32
    origin: F64
    voxel_size: float
    truncation: float

    @property
    def resolution(self) -> int:
        return int(self.tsdf.shape[0])


@dataclass(frozen=True, eq=False)
class PointCloud(ColumnTable):
    """Observed points (back-projected depth), cropped to the workspace."""

    table_name = "cloud"
    points: F32 = column("float32", (3,), unit="m", frame="world", doc="observed surface point")
    normals: F32 = column("float32", (3,), unit="1", frame="world", doc="unit normal, pointing towards the camera side (out of the surface)")
    object_index: np.ndarray = column("int16", (), doc="object index k from the render mask; -1 table")
    view: np.ndarray = column("int16", (), doc="view the point came from; -1 in the fused cloud")


# --------------------------------------------------------------------------------------------- labels


class GraspOutcome(enum.IntEnum):
    """Outcome of a physics grasp trial (stored as uint8)."""

    NOT_RUN = 0  #: no trial was run (e.g. decided by collision, or physics disabled)
    SUCCESS = 1  #: object held above the lift height (and through the shake, if enabled)
    COLLIDES_ON_APPROACH = 2  #: the hand hit something while moving from pre-grasp to grasp
    NO_CONTACT = 3  #: the fingers closed on nothing
    SLIPPED = 4  #: the object slid out while closing or lifting
    DROPPED_ON_LIFT = 5  #: contact lost during lift
    TWO_OBJECTS = 6  #: more than one object ended up in the hand
    OBJECT_EJECTED = 7  #: the object was pushed away / flew off while closing
    DROPPED_ON_SHAKE = 8  #: dropped during the shake phase
    FAILED = 9  #: the trial failed, reason not recorded (imported labels: ACRONYM flex, VGN)
    SIM_UNSTABLE = 10  #: the simulation diverged (MuJoCo reported NaN/huge accelerations); counted as a failure


class Sampler(enum.IntEnum):
    """Candidate sampler that produced a grasp (stored as uint8)."""

    UNKNOWN = 0
    SURFACE_NORMAL = 1  #: VGN-style: surface point + normal, k yaws, depth offsets
    ANTIPODAL = 2  #: antipodal pairs inside the friction cone
    GRID = 3  #: GraspNet-style views × in-plane angles × depths
    IMPORTED = 4  #: read by a converter


#: Value of ``GraspTable.min_mu`` for a grasp that is not in force closure for any μ in the list.
NEVER_MU = float("inf")


@dataclass(frozen=True, eq=False)
class GraspTable(ColumnTable):
    """Parallel-jaw grasps of one scene (or one object, for object-level datasets)."""

    table_name = "grasps"
    position: F32 = column("float32", (3,), unit="m", frame="world", doc="grasp centre (midway between the finger pads)")
    quat_xyzw: F32 = column("float32", (4,), unit="1", frame="world", doc="orientation of the grasp frame (z approach, x closing), scalar last")
    width: F32 = column("float32", (), unit="m", doc="opening between the pads at contact (or the sampled opening when no contact)")
    object_index: np.ndarray = column("int16", (), doc="object index k in the scene; -1 unknown")
    collision: np.ndarray = column("bool", (), doc="the hand collides with objects or table at the grasp pose or on approach")
    min_mu: F32 = column("float32", (), unit="1", doc="smallest μ in the force-closure list at which the grasp holds; inf = never", fill=np.inf)
    physics: np.ndarray = column("uint8", (), doc="GraspOutcome of the physics trial (0 = not run)")
    sampler: np.ndarray = column("uint8", (), doc="Sampler enum")
    contacts: F32 = column("float32", (2, 3), unit="m", frame="world", doc="finger contact points (NaN when unknown)", fill=np.nan)
    success: np.ndarray = column("bool", (), doc="final label: collision-free and held (physics when run, else force closure at the spec's μ)")


@dataclass(frozen=True, eq=False)
class SuctionTable(ColumnTable):
    """Suction affordances of one scene."""

    table_name = "suction"
    point: F32 = column("float32", (3,), unit="m", frame="world", doc="suction point on the surface")
    normal: F32 = column("float32", (3,), unit="1", frame="world", doc="unit surface normal pointing out of the object; the cup approaches along -normal")
    object_index: np.ndarray = column("int16", (), doc="object index k; -1 table")
    seal: F32 = column("float32", (), unit="1", doc="seal score in [0, 1] (spring model of the cup rim)")
    wrench: F32 = column("float32", (), unit="1", doc="wrench resistance score in [0, 1]")
    flatness: F32 = column("float32", (), unit="1", doc="flatness score in [0, 1]")
    collision: np.ndarray = column("bool", (), doc="the cup's approach collides")
    score: F32 = column("float32", (), unit="1", doc="combined score (0 when in collision)")


@dataclass(frozen=True, eq=False)
class PointLabels(ColumnTable):
    """Per-point labels aligned row by row with the scene's fused ``PointCloud``."""

    table_name = "point_labels"
    graspness: F32 = column("float32", (), unit="1", doc="fraction of collision-free force-closure grasps over views × angles × depths")
    contact: np.ndarray = column("bool", (), doc="within the contact radius of a positive grasp's contact (Contact-GraspNet label)")
    grasp_index: np.ndarray = column("int32", (), doc="row of the nearest positive grasp in the scene's GraspTable; -1 none", fill=-1)


@dataclass(frozen=True, eq=False)
class LabelSet:
    """Everything the labelers produced for one scene. Empty tables when a labeler is disabled."""

    grasps: GraspTable = field(default_factory=GraspTable.empty)
    suction: SuctionTable = field(default_factory=SuctionTable.empty)
    point_labels: PointLabels = field(default_factory=PointLabels.empty)


# --------------------------------------------------------------------------------------------- record


@dataclass(frozen=True, eq=False)
class SceneRecord:
    """One finished scene: what the writer stores and what ``open_dataset(url)[i]`` returns.

    ``cloud`` is the fused cloud (``view == -1``); ``view_clouds`` holds the per-view clouds
    (downsampled), each row tagged with its view.
    """

    index: int
    seed: int
    spec_hash: str
    scene: SceneState
    views: DepthViews
    tsdf: TSDFGrid
    cloud: PointCloud
    view_clouds: PointCloud
    labels: LabelSet = field(default_factory=LabelSet)


@dataclass(frozen=True)
class FailureRecord:
    """A scene (or object) that failed in a stage. Stored in the dataset's failure log."""

    scene_index: int
    stage: str
    reason: str
    seed: int
    traceback: str = ""
