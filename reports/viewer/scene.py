"""A stored scene as the viewer draws it: plain arrays, world frame, no drawing library.

:func:`scene_model` turns a :class:`SceneRecord` (and, optionally, a model's predicted grasps) into a
:class:`SceneModel`: the table, each object's mesh and convex parts at its pose, the fused cloud, the TSDF surface,
the cameras, the labelled grasps with their outcome class, μ* and reason, the suction points and the predictions.
:func:`GraspLayer.select` is the filter behind the viewer's sliders (μ*, score), per-object and per-outcome
toggles; :func:`GraspLayer.row` is what a click on a grasp shows. Only stored data is read; nothing is recomputed
except the TSDF's surface (a picture of the stored grid).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspfactory.factory.core.frames import quat_to_matrix
from graspfactory.factory.core.payloads import GraspOutcome, Sampler, SceneRecord
from graspfactory.labelers.gripper import GripperSpec, preset
from graspfactory.reports.viewer import geometry as G

#: (8, 3) uint8 object colours (muted, none of them the outcome green / red), cycled by object index.
OBJECT_PALETTE = np.array([[86, 126, 196], [196, 148, 86], [150, 110, 180], [90, 170, 190], [200, 120, 140],
                           [130, 130, 90], [110, 150, 220], [180, 170, 120]], dtype=np.uint8)
TABLE_COLOR = (205, 200, 190)


@dataclass(frozen=True, eq=False)
class ObjectView:
    """One object. vertices (V, 3) float32 m and faces (F, 3) uint32 in the object frame; hulls likewise;
    pose ``wxyz`` (4,) and ``position`` (3,) of the object frame in the world; ``color`` RGB uint8."""

    index: int
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    hulls: tuple[tuple[np.ndarray, np.ndarray], ...]
    wxyz: np.ndarray
    position: np.ndarray
    color: tuple[int, int, int]


@dataclass(frozen=True, eq=False)
class CameraView:
    """One rendered view: pose of the OpenCV camera frame (+z forward, +y down) in the world, vertical fov (rad),
    aspect (width / height)."""

    index: int
    wxyz: np.ndarray
    position: np.ndarray
    fov: float
    aspect: float


@dataclass(frozen=True, eq=False)
class GraspLayer:
    """Grasps of one kind (``labels`` or ``predictions``), N rows, world frame.

    position (N, 3) float64 m; quat_xyzw (N, 4); width (N,) m; object_index (N,) int (-1 unknown / predictions);
    outcome (N,) int8 into :data:`geometry.OUTCOMES` (``not run`` for predictions); min_mu (N,) (inf: never in
    force closure; inf for predictions); score (N,) (NaN for labels); collision (N,) bool; physics (N,) uint8;
    sampler (N,) uint8; success (N,) bool (False for predictions).
    """

    kind: str
    position: np.ndarray
    quat_xyzw: np.ndarray
    width: np.ndarray
    object_index: np.ndarray
    outcome: np.ndarray
    min_mu: np.ndarray
    score: np.ndarray
    collision: np.ndarray
    physics: np.ndarray
    sampler: np.ndarray
    success: np.ndarray

    def __len__(self) -> int:
        return int(self.position.shape[0])

    @property
    def physics_run(self) -> bool:
        """Whether any grasp of the layer had a physics trial (else the outcome classes are collision / not run)."""
        return bool(np.any(self.physics != int(GraspOutcome.NOT_RUN)))

    def select(self, *, max_mu: float | None = None, min_score: float | None = None,
               objects: Sequence[int] | None = None, outcomes: Sequence[int] | None = None) -> np.ndarray:
        """Indices (sorted int64) of the grasps that pass every given filter: μ* <= ``max_mu`` (a grasp never in
        force closure passes only ``max_mu = inf``), score >= ``min_score``, object index in ``objects``,
        outcome class in ``outcomes``. ``None`` leaves a filter off."""
        keep = np.ones(len(self), dtype=bool)
        if max_mu is not None:
            keep &= (self.min_mu <= max_mu + 1e-6) if math.isfinite(max_mu) else np.ones(len(self), bool)  # float32 μ*
        if min_score is not None:
            keep &= self.score >= min_score
        if objects is not None:
            keep &= np.isin(self.object_index, np.asarray(list(objects), dtype=np.int64))
        if outcomes is not None:
            keep &= np.isin(self.outcome, np.asarray(list(outcomes), dtype=np.int64))
        return np.flatnonzero(keep)

    def row(self, i: int, object_names: Sequence[str] = ()) -> dict[str, Any]:
        """Everything stored about grasp ``i``, for the click panel: pose, approach and closing axes, width, μ*,
        outcome class, trial outcome and reason (labels) or score (predictions)."""
        R = quat_to_matrix(self.quat_xyzw[i])
        k = int(self.object_index[i])
        out: dict[str, Any] = {
            "kind": self.kind, "row": int(i),
            "position_m": [round(float(x), 5) for x in self.position[i]],
            "quat_xyzw": [round(float(x), 5) for x in self.quat_xyzw[i]],
            "approach": [round(float(x), 4) for x in R[:, 2]], "closing": [round(float(x), 4) for x in R[:, 0]],
            "width_m": round(float(self.width[i]), 5),
        }
        if self.kind == "predictions":
            out["score"] = round(float(self.score[i]), 4)
            return out
        mu = float(self.min_mu[i])
        out.update({
            "object": f"{k}: {object_names[k]}" if 0 <= k < len(object_names) else str(k),
            "min_mu": round(mu, 4) if math.isfinite(mu) else "inf (never in force closure)",
            "outcome": G.OUTCOMES[int(self.outcome[i])],
            "trial": GraspOutcome(int(self.physics[i])).name,
            "reason": G.grasp_reason(bool(self.collision[i]), int(self.physics[i]), mu),
            "collision": bool(self.collision[i]), "success": bool(self.success[i]),
            "sampler": Sampler(int(self.sampler[i])).name if int(self.sampler[i]) in Sampler._value2member_map_
            else str(int(self.sampler[i])),
        })
        return out


@dataclass(frozen=True, eq=False)
class SuctionLayer:
    """Suction points: point (N, 3) m world, normal (N, 3) unit (out of the surface; the cup approaches along
    −normal), score / seal / wrench / flatness (N,), collision (N,) bool, object_index (N,)."""

    point: np.ndarray
    normal: np.ndarray
    score: np.ndarray
    seal: np.ndarray
    wrench: np.ndarray
    flatness: np.ndarray
    collision: np.ndarray
    object_index: np.ndarray

    def __len__(self) -> int:
        return int(self.point.shape[0])

    def row(self, i: int) -> dict[str, Any]:
        return {"kind": "suction", "row": int(i), "point_m": [round(float(x), 5) for x in self.point[i]],
                "normal": [round(float(x), 4) for x in self.normal[i]], "score": round(float(self.score[i]), 4),
                "seal": round(float(self.seal[i]), 4), "wrench": round(float(self.wrench[i]), 4),
                "flatness": round(float(self.flatness[i]), 4), "collision": bool(self.collision[i]),
                "object": int(self.object_index[i])}


@dataclass(frozen=True, eq=False)
class SceneModel:
    """Everything the viewer draws of one scene (see the module docstring). ``cloud_points`` (P, 3) float32 m and
    ``cloud_colors`` (P, 3) uint8; ``tsdf_vertices`` (V, 3) float32 m, ``tsdf_faces`` (F, 3) uint32;
    ``table_center`` (3,) and ``table_size`` (3,) m (a slab whose top is z = 0); ``focus`` (3,) m, the centre of
    the objects; ``extent`` m, the workspace diagonal."""

    title: str
    gripper: GripperSpec
    objects: tuple[ObjectView, ...]
    cameras: tuple[CameraView, ...]
    table_center: np.ndarray
    table_size: np.ndarray
    cloud_points: np.ndarray
    cloud_colors: np.ndarray
    tsdf_vertices: np.ndarray
    tsdf_faces: np.ndarray
    labels: GraspLayer
    suction: SuctionLayer
    cup_radius: float
    focus: np.ndarray
    extent: float
    predictions: GraspLayer | None = None
    prediction_source: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def object_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)


def _label_layer(record: SceneRecord) -> GraspLayer:
    g = record.labels.grasps
    n = len(g)
    return GraspLayer(kind="labels", position=np.asarray(g.position, np.float64).reshape(n, 3),
                      quat_xyzw=np.asarray(g.quat_xyzw, np.float64).reshape(n, 4),
                      width=np.asarray(g.width, np.float64).reshape(n),
                      object_index=np.asarray(g.object_index, np.int64).reshape(n),
                      outcome=G.grasp_outcomes(g.collision, g.physics),
                      min_mu=np.asarray(g.min_mu, np.float64).reshape(n), score=np.full(n, np.nan),
                      collision=np.asarray(g.collision, bool).reshape(n), physics=np.asarray(g.physics, np.uint8).reshape(n),
                      sampler=np.asarray(g.sampler, np.uint8).reshape(n), success=np.asarray(g.success, bool).reshape(n))


def prediction_layer(position: np.ndarray, quat_xyzw: np.ndarray, width: np.ndarray, score: np.ndarray) -> GraspLayer:
    """A model's predicted grasps (``GraspPredictions`` columns) as a layer: world frame, m."""
    n = int(np.asarray(position).reshape(-1, 3).shape[0])
    return GraspLayer(kind="predictions", position=np.asarray(position, np.float64).reshape(n, 3),
                      quat_xyzw=np.asarray(quat_xyzw, np.float64).reshape(n, 4),
                      width=np.asarray(width, np.float64).reshape(n), object_index=np.full(n, -1, np.int64),
                      outcome=np.full(n, G.NOT_RUN, np.int8), min_mu=np.full(n, np.inf),
                      score=np.asarray(score, np.float64).reshape(n), collision=np.zeros(n, bool),
                      physics=np.zeros(n, np.uint8), sampler=np.zeros(n, np.uint8), success=np.zeros(n, bool))


def _cloud_colors(object_index: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Object points in their object's colour (a little darker than the mesh), table points grey by height."""
    k = np.asarray(object_index, np.int64)
    out = np.empty((len(k), 3), np.uint8)
    obj = k >= 0
    out[obj] = (OBJECT_PALETTE[k[obj] % len(OBJECT_PALETTE)].astype(np.float64) * 0.7).astype(np.uint8)
    out[~obj] = (70, 70, 75)
    return out


def scene_model(record: SceneRecord, gripper: GripperSpec, *, predictions: GraspLayer | None = None,
                prediction_source: str = "", cup_radius: float = 0.01, max_points: int = 60000,
                title: str = "") -> SceneModel:
    """The :class:`SceneModel` of ``record`` drawn with ``gripper``; ``max_points`` caps the fused cloud (evenly
    spaced subset, with a note)."""
    st = record.scene
    notes: list[str] = []
    objects = []
    for k, a in enumerate(st.assets):
        wxyz, pos = G.pose_wxyz(st.T_world_obj[k])
        hulls = tuple((np.asarray(v, np.float32), np.asarray(f, np.uint32)) for v, f in a.hulls)
        objects.append(ObjectView(index=k, name=a.asset_id, vertices=np.asarray(a.vertices, np.float32),
                                  faces=np.asarray(a.faces, np.uint32), hulls=hulls, wxyz=wxyz, position=pos,
                                  color=tuple(int(c) for c in OBJECT_PALETTE[k % len(OBJECT_PALETTE)])))
    v = record.views
    cams = []
    if v.num_views:
        H, W = v.depth.shape[1:3]
        fov, aspect = G.frustum_params(v.K, W, H)
        for i in range(v.num_views):
            wxyz, pos = G.pose_wxyz(v.T_world_cam[i])
            cams.append(CameraView(index=i, wxyz=wxyz, position=pos, fov=fov, aspect=aspect))
    wmin, wmax = np.asarray(st.workspace_min, np.float64), np.asarray(st.workspace_max, np.float64)
    ts = np.asarray(st.table_size, np.float64)
    thick = 0.01
    centre = np.array([(wmin[0] + wmax[0]) / 2, (wmin[1] + wmax[1]) / 2, -thick / 2])
    pts = np.asarray(record.cloud.points, np.float32).reshape(-1, 3)
    keep = G.subsample(len(pts), max_points)
    if len(keep) < len(pts):
        notes.append(f"point cloud: showing {len(keep):,} of {len(pts):,} points (evenly spaced)")
    pts = pts[keep]
    cols = _cloud_colors(np.asarray(record.cloud.object_index)[keep], pts)
    t = record.tsdf
    tv, tf = G.surface_nets(t.tsdf, t.weight, np.asarray(t.origin, np.float64), float(t.voxel_size))
    su = record.labels.suction
    suction = SuctionLayer(point=np.asarray(su.point, np.float64).reshape(-1, 3),
                           normal=np.asarray(su.normal, np.float64).reshape(-1, 3),
                           score=np.asarray(su.score, np.float64).reshape(-1), seal=np.asarray(su.seal, np.float64).reshape(-1),
                           wrench=np.asarray(su.wrench, np.float64).reshape(-1),
                           flatness=np.asarray(su.flatness, np.float64).reshape(-1),
                           collision=np.asarray(su.collision, bool).reshape(-1),
                           object_index=np.asarray(su.object_index, np.int64).reshape(-1))
    if len(st.T_world_obj):
        focus = np.asarray(st.T_world_obj, np.float64)[:, :3, 3].mean(0)
    else:
        focus = (wmin + wmax) / 2
    return SceneModel(title=title or f"scene {record.index}", gripper=gripper, objects=tuple(objects),
                      cameras=tuple(cams), table_center=centre, table_size=np.array([ts[0], ts[1], thick]),
                      cloud_points=pts, cloud_colors=cols, tsdf_vertices=tv, tsdf_faces=tf,
                      labels=_label_layer(record), suction=suction, cup_radius=float(cup_radius),
                      focus=focus, extent=float(np.linalg.norm(wmax - wmin)), predictions=predictions,
                      prediction_source=prediction_source, notes=tuple(notes))


def spec_gripper(spec: dict[str, Any] | None, where: str = "") -> GripperSpec:
    """The gripper a dataset's stored spec names (``gripper:``; the Franka hand when it names none)."""
    import pathlib

    from graspfactory.factory.core.errors import Ctx
    from graspfactory.labelers.spec import parse_gripper

    node = (spec or {}).get("gripper")
    if node is None:
        return preset("franka")
    return parse_gripper(node, Ctx(file=where), pathlib.Path("."))


def spec_cup_radius(spec: dict[str, Any] | None) -> float:
    """The suction cup radius of a dataset's stored spec (m; SuctionNet's 0.01 when it says none)."""
    try:
        return float(((spec or {}).get("labels") or {}).get("suction", {}).get("cup", {}).get("radius", 0.01))
    except (AttributeError, TypeError, ValueError):
        return 0.01


def load_record(url: str, scene_index: int) -> tuple[SceneRecord, dict[str, Any]]:
    """Scene ``scene_index`` of the dataset at ``url`` and the dataset's stored spec. ``KeyError`` naming the stored
    scenes (and why the asked one is missing) when it is not there."""
    from graspfactory.factory.store import open_dataset

    ds = open_dataset(url)
    try:
        rec = ds.by_scene_index(scene_index)
    except KeyError:
        failed = [f for f in ds.failures if f.scene_index == scene_index]
        why = f"it failed in {failed[0].stage}: {failed[0].reason}" if failed else "it is not stored"
        idx = ds.scene_indices
        shown = ", ".join(str(i) for i in idx[:20]) + (" ..." if len(idx) > 20 else "")
        raise KeyError(f"scene {scene_index} of {url}: {why} (stored scenes: {shown or 'none'})") from None
    return rec, dict(ds.spec_dict or {})


def dataset_scene(url: str, scene_index: int, *, predictions: GraspLayer | None = None, prediction_source: str = "",
                  max_points: int = 60000) -> SceneModel:
    """:func:`scene_model` of stored scene ``scene_index`` of the dataset at ``url``, drawn with the dataset's own
    gripper and suction cup."""
    rec, spec = load_record(url, scene_index)
    name = spec.get("name") or url
    return scene_model(rec, spec_gripper(spec, url), predictions=predictions, prediction_source=prediction_source,
                       cup_radius=spec_cup_radius(spec), max_points=max_points,
                       title=f"{name} — scene {scene_index} ({len(rec.scene.assets)} objects)")
