"""Does a grasp close on something? The share of a model's proposals with any object between the fingers.

A parallel-jaw grasp can only hold an object that lies in the region its pads sweep while closing: in the grasp
frame (origin at the grasp centre, +z approach, +x closing; ``factory/core/frames.py``) the box

    |x| <= opening / 2,   |y| <= finger_width / 2,   palm_face_z <= z <= tip_offset

(the pads' inner faces at x = ±opening/2, from the finger roots to the tips; ``labelers.gripper.GripperSpec``).
The trial opens the hand fully, so ``opening`` defaults to the gripper's ``max_opening``. A grasp with no object
point in that box closes on air: the trial ends ``NO_CONTACT`` whatever the rest of the scene looks like.

:func:`points_between_fingers` counts points in that box for N grasps (pure numpy + a KD-tree). It takes any
points, so one check serves both sides:

* at prediction time, what the observation saw (the fused cloud and the TSDF's voxels just behind an observed
  surface), above the table (:func:`observed_points`): what :func:`closing_stats` reports for every model's ``predict`` in
  ``Predictions.stats["between_fingers"]`` (``models.precision.predict_with_plan`` attaches it, so the CLI, the benchmark
  evaluators and every family get it alike);
* in tests and analyses, the **true** surface: ``labelers.scene.SceneGeometry(state).dense_samples`` (objects
  only, about one point per 2 mm²), via :func:`true_points`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from graspfactory.factory.core.frames import quat_to_matrix
from graspfactory.labelers.gripper import GripperSpec, preset

#: default gripper of the check when the caller names none (the factory's default hand)
DEFAULT_GRIPPER = "franka"
#: points at most this far above the table top (z = 0) are the table, not an object (m)
TABLE_MARGIN = 0.003
#: observed points a grasp's closing box must hold to count as closing on something (the fused cloud is
#: voxel-downsampled at a few mm: an object across a 2 cm pad leaves dozens; 3 ignores a stray point)
MIN_POINTS = 3


def closing_box(gripper: GripperSpec, opening: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(half extents (3,), centre (3,)) of the region the pads sweep, grasp frame, m (see module docstring)."""
    w = gripper.max_opening if opening is None else float(opening)
    z0, z1 = gripper.palm_face_z, gripper.tip_offset
    return (np.array([w / 2.0, gripper.finger_width / 2.0, (z1 - z0) / 2.0]),
            np.array([0.0, 0.0, (z0 + z1) / 2.0]))


def points_between_fingers(points: np.ndarray, position: np.ndarray, R: np.ndarray, gripper: GripperSpec, *,
                           opening: float | np.ndarray | None = None) -> np.ndarray:
    """Number of ``points`` inside each grasp's closing box.

    points : (P, 3) float, m, world.  position : (N, 3) grasp centres, m, world.  R : (N, 3, 3) grasp frames
    (columns x closing, y, z approach), world.  opening : m, scalar or (N,) (default ``gripper.max_opening``).
    Returns (N,) int64.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    pos = np.asarray(position, np.float64).reshape(-1, 3)
    R = np.asarray(R, np.float64).reshape(-1, 3, 3)
    N = len(pos)
    out = np.zeros(N, np.int64)
    if N == 0 or len(pts) == 0:
        return out
    w = np.broadcast_to(np.asarray(gripper.max_opening if opening is None else opening, np.float64), (N,))
    half0, c0 = closing_box(gripper, 0.0)
    from scipy.spatial import cKDTree

    tree = cKDTree(pts)
    # a ball around each box centre holds the whole box: radius = the box's half diagonal
    centre = pos + np.einsum("nij,j->ni", R, c0)
    radius = np.sqrt((w / 2.0) ** 2 + half0[1] ** 2 + half0[2] ** 2) + 1e-9
    for n, idx in enumerate(tree.query_ball_point(centre, radius)):
        if not idx:
            continue
        local = (pts[idx] - centre[n]) @ R[n]  # (k, 3) in the grasp frame, about the box centre
        inside = (np.abs(local[:, 0]) <= w[n] / 2.0) & (np.abs(local[:, 1]) <= half0[1]) \
            & (np.abs(local[:, 2]) <= half0[2])
        out[n] = int(inside.sum())
    return out


def observed_points(obs: Any, table_margin: float = TABLE_MARGIN) -> tuple[np.ndarray, str]:
    """(points (P, 3) float64 m world, source) of what an observation saw of the objects: the fused cloud's points
    (``"cloud"``) and the centres of the TSDF's observed voxels just behind a surface, −1 < tsdf < 0 with weight > 0
    (``"tsdf"``: the solid a camera saw the front of, within the truncation — what lets a side grasp below the
    visible top face count); without either, the depth image back-projected (``"depth"``: what an image model
    saw); points within ``table_margin`` of the table top (z = 0) or below it dropped. ``source`` names the parts
    used ("cloud+tsdf", "cloud", "tsdf", "depth"; (0, 3) and "none" without any)."""
    parts, names = [], []
    cloud = getattr(obs, "cloud", None)
    if cloud is not None and len(cloud):
        parts.append(np.asarray(cloud.points, np.float64))
        names.append("cloud")
    g = getattr(obs, "tsdf", None)
    if g is not None:
        t, w = np.asarray(g.tsdf), np.asarray(g.weight)
        ijk = np.argwhere((w > 0) & (t < 0.0) & (t > -1.0))
        parts.append(np.asarray(g.origin, np.float64) + (ijk + 0.5) * float(g.voxel_size))
        names.append("tsdf")
    if not parts and getattr(obs, "depth", None) is not None and getattr(obs, "K", None) is not None \
            and getattr(obs, "T_world_cam", None) is not None:
        from graspfactory.factory.core.geometry import depth_to_points

        parts.append(depth_to_points(np.asarray(obs.depth), np.asarray(obs.K), np.asarray(obs.T_world_cam))[0])
        names.append("depth")
    if not parts:
        return np.zeros((0, 3)), "none"
    p = np.concatenate(parts)
    return p[p[:, 2] > table_margin], "+".join(names)


def true_points(state: Any) -> np.ndarray:
    """(P, 3) float64 m world: a dense sample of the objects' true surfaces (no table) of a ``SceneState``
    (``labelers.scene.SceneGeometry.dense_samples``)."""
    from graspfactory.labelers.scene import SceneGeometry

    return np.asarray(SceneGeometry(state).dense_samples[0], np.float64)


@dataclass(frozen=True)
class ClosingStats:
    """How many proposals hold something between the fingers.

    proposals : grasps checked.  closing : those with at least ``min_points`` points in the closing box.
    share : closing / proposals (0 when there are none).  top : whether the best-scored grasp closes on something
    (None without proposals).  source : the points checked ("cloud+tsdf", "cloud", "tsdf", "true", "none").
    gripper, min_points : the check's parameters.
    """

    proposals: int
    closing: int
    share: float
    top: bool | None
    source: str
    gripper: str
    min_points: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def closing_stats(grasps: Any, points: np.ndarray, gripper: GripperSpec | None = None, *, source: str = "",
                  min_points: int = MIN_POINTS, opening: float | np.ndarray | None = None) -> ClosingStats:
    """:class:`ClosingStats` of ``grasps`` (``GraspPredictions``: position, quat_xyzw, score) against ``points``
    ((P, 3) m world). ``gripper`` defaults to the Franka hand; ``opening`` to its max opening (the trial's)."""
    g = preset(DEFAULT_GRIPPER) if gripper is None else gripper
    n = len(grasps)
    if n == 0:
        return ClosingStats(0, 0, 0.0, None, source, g.name, int(min_points))
    R = quat_to_matrix(np.asarray(grasps.quat_xyzw, np.float64))
    counts = points_between_fingers(points, np.asarray(grasps.position, np.float64), R, g, opening=opening)
    ok = counts >= int(min_points)
    top = int(np.argmax(np.asarray(grasps.score, np.float64)))
    return ClosingStats(n, int(ok.sum()), float(ok.mean()), bool(ok[top]), source, g.name, int(min_points))


def closes_on_something(grasps: Any, obs: Any, gripper: GripperSpec | None = None, *,
                        min_points: int = MIN_POINTS) -> np.ndarray:
    """(N,) bool: which of ``grasps`` (``GraspPredictions``) hold at least ``min_points`` of what ``obs`` saw
    (:func:`observed_points`) between the fingers of ``gripper`` (default the Franka hand) opened fully — the
    check :func:`closing_stats` reports. All True when the observation has no cloud, TSDF or depth (nothing to
    judge by); all False when it saw nothing above the table."""
    n = len(grasps)
    pts, src = observed_points(obs)
    if src == "none":
        return np.ones(n, bool)
    g = preset(DEFAULT_GRIPPER) if gripper is None else gripper
    R = quat_to_matrix(np.asarray(grasps.quat_xyzw, np.float64))
    return points_between_fingers(pts, np.asarray(grasps.position, np.float64), R, g) >= int(min_points)


def drop_closing_on_air(grasps: Any, obs: Any, min_points: int = MIN_POINTS, gripper: GripperSpec | None = None) -> Any:
    """``grasps`` (``GraspPredictions``, order kept) without those that close on nothing the observation saw
    (:func:`closes_on_something`): what every grasp family's ``predict`` applies last (its ``closing_points``
    config, 0 = keep all). A grasp with no observed object between the pads ends ``NO_CONTACT`` whatever its
    score — e.g. the table-level peaks an image model's decoder or a contact model's table points give."""
    if min_points <= 0 or len(grasps) == 0:
        return grasps
    return grasps.take(np.flatnonzero(closes_on_something(grasps, obs, gripper, min_points=min_points)))


def with_closing_stats(pred: Any, obs: Any, gripper: GripperSpec | None = None) -> Any:
    """``pred`` (``Predictions``) with ``stats["between_fingers"]`` = :func:`closing_stats` of its grasps against
    the observation's points (:func:`observed_points`). Predictions without grasps get ``proposals`` 0."""
    if not (dataclasses.is_dataclass(pred) and hasattr(pred, "stats")):
        return pred
    pts, src = observed_points(obs)
    st = closing_stats(pred.grasps, pts, gripper, source=src)
    return dataclasses.replace(pred, stats={**pred.stats, "between_fingers": st.to_dict()})


def dataset_gripper(records: Any) -> GripperSpec:
    """The gripper of a dataset's scene spec (``spec_dict["gripper"]``: a preset name or the full mapping that
    ``labelers.spec.gripper_to_dict`` stores), else the Franka hand (imported datasets, record lists)."""
    d = getattr(records, "spec_dict", None)
    node = d.get("gripper") if isinstance(d, dict) else None
    if node is None:
        return preset(DEFAULT_GRIPPER)
    from graspfactory.factory.core.errors import Ctx
    from graspfactory.labelers.spec import parse_gripper

    return parse_gripper(node, Ctx(file="dataset spec", path=("gripper",)), base_dir=Path("."))
