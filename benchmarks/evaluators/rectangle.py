"""``rectangle``: the Cornell / Jacquard rectangle metric of the planar (image) models, top-1 accuracy.

Per view of every stored test scene:

* ground truth: the scene's labelled **successful** grasps whose approach lies within ``max_approach_deg`` (30°)
  of the camera's viewing axis (near top-down for that camera), projected into the view: centre → pixel, closing
  axis → angle θ = atan2(−Δv, Δu) (the project's rectangle convention), opening → width in px, jaw size
  (``jaw_size``, default the gripper's finger width) → length in px. Grasps whose centre projects outside the
  image are dropped;
* the model's top-scored rectangle (top-1) is correct when, against **any** ground-truth rectangle, the angle
  difference (mod π, so +89° and −89° are 2° apart) is below ``max_angle_deg`` (30°) **and** the IoU exceeds
  ``iou`` (0.25), GR-ConvNet's ``calculate_iou_match``.

``accuracy`` = correct views / views with at least one ground-truth rectangle. Views without any are counted
(``no_gt_views``) and left out; a view where the model predicts nothing counts as wrong.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

from graspfactory.benchmarks.evaluators._geometry import rect_angle_diff, rect_corners, rect_iou
from graspfactory.benchmarks.evaluators.base import EVALUATORS, EvalContext, EvalResult, MetricInfo, MetricValue, Output
from graspfactory.benchmarks.evaluators.views import View, ViewSelection, gripper_of
from graspfactory.factory.core.frames import quat_to_matrix
from graspfactory.factory.core.payloads import GraspTable, SceneRecord
from graspfactory.models.base import Predictions


@dataclass(frozen=True)
class RectangleParams:
    iou: float = 0.25
    max_angle_deg: float = 30.0
    max_approach_deg: float = 30.0  #: labelled grasps this close to the camera axis become ground truth
    jaw_size: float = 0.0  #: m, ground-truth rectangle length; 0 = the gripper's finger width
    top_n: int = 1
    max_scenes: int = 0
    max_views: int = 0


@dataclass(frozen=True)
class GTRects:
    """Ground-truth rectangles of one view: center (N, 2) px, angle (N,) rad, width (N,) px, length (N,) px."""

    center: np.ndarray
    angle: np.ndarray
    width: np.ndarray
    length: np.ndarray

    def __len__(self) -> int:
        return len(self.angle)


def project_grasps(grasps: GraspTable, K: np.ndarray, T_world_cam: np.ndarray, image_wh: tuple[int, int], *,
                   max_approach: float, jaw_size: float) -> GTRects:
    """Successful near-axis grasps of ``grasps`` as rectangles in the view (see the module docstring).

    K (3, 3); T_world_cam (4, 4) OpenCV camera → world; image_wh (W, H) px; max_approach rad; jaw_size m."""
    empty = GTRects(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0))
    if len(grasps) == 0:
        return empty
    R = quat_to_matrix(np.asarray(grasps.quat_xyzw, float))
    T_cw = np.linalg.inv(np.asarray(T_world_cam, float))
    a_cam = R[:, :, 2] @ T_cw[:3, :3].T  # approach in the camera frame
    ok = np.asarray(grasps.success, bool) & (a_cam[:, 2] >= np.cos(max_approach))
    p = np.asarray(grasps.position, float) @ T_cw[:3, :3].T + T_cw[:3, 3]
    ok &= p[:, 2] > 1e-6
    if not ok.any():
        return empty
    p, x = p[ok], R[ok, :, 0] @ T_cw[:3, :3].T
    w = np.asarray(grasps.width, float)[ok]

    def proj(q: np.ndarray) -> np.ndarray:
        return np.stack([K[0, 0] * q[:, 0] / q[:, 2] + K[0, 2], K[1, 1] * q[:, 1] / q[:, 2] + K[1, 2]], axis=1)

    c = proj(p)
    d = proj(p + 0.5 * w[:, None] * x) - proj(p - 0.5 * w[:, None] * x)
    W, H = image_wh
    inside = (c[:, 0] >= 0) & (c[:, 0] < W) & (c[:, 1] >= 0) & (c[:, 1] < H)
    ang = np.arctan2(-d[:, 1], d[:, 0])
    ang = np.where(ang <= -np.pi / 2, ang + np.pi, np.where(ang > np.pi / 2, ang - np.pi, ang))
    f = 0.5 * (K[0, 0] + K[1, 1])
    return GTRects(c[inside], ang[inside], np.linalg.norm(d, axis=1)[inside], (f * jaw_size / p[:, 2])[inside])


def rectangle_correct(center: np.ndarray, angle: float, width: float, length: float, gt: GTRects, *,
                      iou: float = 0.25,
                      max_angle: float = np.deg2rad(30.0)) -> tuple[bool, float]:
    """(correct, best IoU among the angle-matching GT) of one predicted rectangle against every GT rectangle."""
    if len(gt) == 0:
        return False, 0.0
    pc = rect_corners(center, angle, width, length)[0]
    match = rect_angle_diff(angle, gt.angle) < max_angle
    best = 0.0
    gc = rect_corners(gt.center, gt.angle, gt.width, gt.length)
    for j in np.flatnonzero(match):
        best = max(best, rect_iou(pc, gc[j]))
    return best > iou, best


@EVALUATORS.register("rectangle")
class Rectangle:
    name: ClassVar[str] = "rectangle"
    needs: ClassVar[frozenset] = frozenset({Output.RECTANGLES})
    Params: ClassVar[type] = RectangleParams
    metrics: ClassVar[tuple[MetricInfo, ...]] = (
        MetricInfo("accuracy", doc="top-1 rectangle accuracy: IoU > 0.25 and angle < 30° against any GT rectangle"),
        MetricInfo("no_gt_views", unit="views", higher_is_better=False, doc="views without a GT rectangle (skipped)"),
    )

    @classmethod
    def selection(cls, params: object) -> ViewSelection:
        p = params if isinstance(params, RectangleParams) else RectangleParams()
        return ViewSelection(p.max_scenes, p.max_views, "fused", every_view=False)

    def reset(self, ctx: EvalContext) -> ViewSelection:
        p = ctx.params if isinstance(ctx.params, RectangleParams) else RectangleParams()
        self.p, self.jaw = p, p.jaw_size or gripper_of(ctx).finger_width
        self.rows: list[dict] = []
        self.gt: GTRects | None = None
        return self.selection(p)

    def begin(self, record: SceneRecord) -> None:
        pass

    def wants(self, view: View) -> bool:
        """Only views with a ground-truth rectangle are predicted (their rectangles kept for :meth:`process`)."""
        V = view.record.views
        H, W = V.depth.shape[1:3]
        self.gt = project_grasps(view.record.labels.grasps, V.K, V.T_world_cam[view.view], (W, H),
                                 max_approach=np.deg2rad(self.p.max_approach_deg), jaw_size=self.jaw)
        return len(self.gt) > 0

    def process(self, view: View, pred: Predictions | None, model_s: float) -> None:
        p, gt = self.p, self.gt
        row = {"scene": int(view.record.index), "view": view.view, "split": view.split, "n_gt": len(gt),
               "correct": False, "iou": 0.0, "n_predicted": 0}
        if pred is not None:
            r = pred.rectangles
            row["n_predicted"] = len(r)
            order = np.argsort(-np.asarray(r.score, float), kind="stable")[: p.top_n]
            for i in order:
                ok, best = rectangle_correct(r.center[i], r.angle[i], r.width[i], r.length[i], gt, iou=p.iou,
                                             max_angle=np.deg2rad(p.max_angle_deg))
                row["iou"] = max(row["iou"], best)
                row["correct"] = row["correct"] or ok
                if ok:
                    break
        self.rows.append(row)

    def evaluate(self) -> EvalResult:
        p, rows = self.p, self.rows
        df = pd.DataFrame(rows)
        if df.empty:
            raise ValueError("rectangle: the test dataset has no scenes")
        scored = df[df["n_gt"] > 0]
        if scored.empty:
            raise ValueError("rectangle: no view of the test dataset has a labelled successful grasp within "
                             f"{p.max_approach_deg}° of its camera axis (rectangle.max_approach_deg)")
        m = [MetricValue("accuracy", float(scored["correct"].mean()), "all", len(scored))]
        for split in ("seen", "novel"):
            s = scored[scored["split"] == split]
            if len(s):
                m.append(MetricValue("accuracy", float(s["correct"].mean()), split, len(s)))
        m.append(MetricValue("no_gt_views", float((df["n_gt"] == 0).sum()), "all", len(df)))
        return EvalResult(tuple(m), {"views": df})
