"""``suction_ap``: SuctionNet-1Billion's AP of suction predictions — suctionnetAPI's own protocol and judge, on our
geometry — and ``suction_cup_ap``, the same list handling judged by the labelers' cup model.

Per view of every stored test scene (suctionnetAPI ``SuctionNetEval.eval_scene`` / ``eval_suction``):

1. the model's suction points (point, outward normal, score);
2. distance NMS at 2 cm (suctionnetAPI ``nms(0.02, 181°)``: the normal does not matter);
3. ``suction_ap``: in the view's camera frame, each point assigned to the object of its nearest model point
   (5 mm voxel samples of the model surface; every point belongs to some object, as in suctionnetAPI), the best 10
   per object kept and judged by :mod:`labelers.suctionnet_rule` (seal on the object's dense cloud, wrench with
   suctionnetAPI's gravity, the approach cylinder against model points and the table lattice);
   ``suction_cup_ap``: each point assigned to the nearest object surface (farther than ``max_object_distance`` from
   every object: scored 0), the best 10 per object kept and judged by :func:`labelers.suction.suction_scores` (the
   cup of the spec's labels, on the true meshes);
4. sorted by predicted score; precision@k for k = 1..50 (missing predictions count as wrong) at the seal × wrench
   thresholds {0.2, 0.4, 0.6, 0.8}, 0 in collision.

AP_t = mean precision@k over k and views; the AP = mean over t; split by scene as in ``graspnet_ap``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

from graspfactory.benchmarks.evaluators._geometry import point_nms, precision_at_k, rank_by_score, top_per_group
from graspfactory.benchmarks.evaluators._judge import SceneJudge
from graspfactory.benchmarks.evaluators.base import EVALUATORS, EvalContext, EvalResult, MetricInfo, MetricValue, Output
from graspfactory.benchmarks.evaluators.views import View, ViewSelection, gripper_of
from graspfactory.factory.camera import look_at
from graspfactory.factory.core.frames import translate
from graspfactory.factory.core.payloads import SceneRecord
from graspfactory.labelers.gripper import SuctionCupSpec
from graspfactory.labelers.suction import suction_scores
from graspfactory.labelers.suctionnet_rule import SuctionNetScene, rank_view
from graspfactory.models.base import Predictions, SuctionPredictions

SUCTIONNET_THRESHOLDS = (0.2, 0.4, 0.6, 0.8)


@dataclass(frozen=True)
class SuctionAPParams:
    top_k: int = 50
    per_object: int = 10
    nms_dist: float = 0.02  #: m
    thresholds: tuple[float, ...] = SUCTIONNET_THRESHOLDS
    #: m; ``suction_cup_ap`` only: farther from every object = not on an object (score 0)
    max_object_distance: float = 0.005
    max_scenes: int = 0
    max_views: int = 0
    cloud: str = "fused"


def cup_of(ctx: EvalContext) -> SuctionCupSpec:
    labels = getattr(ctx.scene_spec, "labels", None) if ctx.scene_spec is not None else None
    s = getattr(labels, "suction", None)
    return s.cup if s is not None else SuctionCupSpec()


def score_cup_view(judge: SceneJudge, cup: SuctionCupSpec, suction: SuctionPredictions, p: SuctionAPParams
                       ) -> tuple[np.ndarray, pd.DataFrame]:
    """``suction_cup_ap``'s (accuracy (top_k, len(thresholds)), ranked rows) of one view's ``SuctionPredictions``."""
    th = np.asarray(p.thresholds, float)
    if len(suction) == 0:
        return np.zeros((p.top_k, len(th))), pd.DataFrame(
            {c: [] for c in ("rank", "score", "object", "seal", "wrench", "collision", "quality")})
    P = np.asarray(suction.point, float)
    N = np.asarray(suction.normal, float)
    N = N / np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)
    s = np.asarray(suction.score, float)
    keep = point_nms(P, s, p.nms_dist)
    obj = judge.nearest_object(P[keep]).astype(np.int64)
    if judge.geom.num_objects:
        d, _ = judge.geom.dense_tree.query(P[keep])
        obj = np.where(d <= p.max_object_distance, obj, -1)
    idx = top_per_group(obj, s[keep], p.per_object)
    sel, obj = keep[idx], obj[idx]
    order = rank_by_score(s[sel])
    sel, obj = sel[order], obj[order]
    sc = suction_scores(judge.geom, P[sel], N[sel], obj, cup)
    on = obj >= 0
    quality = np.where(sc.collision | ~on, 0.0, sc.seal * sc.wrench)
    # SuctionNet counts every remaining point in precision@k (its per-object cut bounds them): the ranked list
    acc = np.stack([precision_at_k(quality >= t, p.top_k) for t in th], axis=1)
    ranked = pd.DataFrame({"rank": np.arange(len(sel)), "score": s[sel], "object": obj, "seal": sc.seal,
                           "wrench": sc.wrench, "collision": sc.collision, "quality": quality})
    return acc, ranked


RANKED_COLUMNS = ("rank", "score", "object", "seal", "wrench", "collision", "quality")


def table_frame(record: SceneRecord) -> np.ndarray:
    """(4, 4) ``T_world_table`` as ``export graspnet`` writes it (``cam0_wrt_table``): the workspace centre on the
    table top. suctionnetAPI's gravity direction depends on it (:func:`labelers.suctionnet_rule.gravity_direction`)."""
    st = record.scene
    c = (np.asarray(st.workspace_min, float)[:2] + np.asarray(st.workspace_max, float)[:2]) / 2
    return translate([c[0], c[1], 0.0])


def stand_in_camera(record: SceneRecord) -> np.ndarray:
    """(4, 4) ``T_world_cam`` for a record without views (tests, imported clouds): 0.3 m aside of the workspace centre
    in x and y and 0.5 m above it, looking at it. SuctionNet's judge needs a camera frame; an oblique one, since a
    direction along the optical axis scores 0 there (:func:`labelers.suctionnet_rule.seal_frame`)."""
    c = table_frame(record)[:3, 3]
    return look_at(c + np.array([0.3, -0.3, 0.5]), c)


def score_suctionnet_view(scene: SuctionNetScene, suction: SuctionPredictions, p: SuctionAPParams
                          ) -> tuple[np.ndarray, pd.DataFrame]:
    """``suction_ap``'s (accuracy (top_k, len(thresholds)), ranked rows) of one view's ``SuctionPredictions``
    (world frame), judged as suctionnetAPI judges them in that view's camera frame."""
    if len(suction) == 0:
        return np.zeros((p.top_k, len(p.thresholds))), pd.DataFrame({c: [] for c in RANKED_COLUMNS})
    P = np.asarray(suction.point, float)
    N = np.asarray(suction.normal, float)
    N = N / np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)
    s = np.asarray(suction.score, float)
    keep = point_nms(P, s, p.nms_dist)
    Pc, Nc = scene.to_camera(P[keep], N[keep])
    r = rank_view(scene, Pc, Nc, s[keep], per_object=p.per_object, top_k=p.top_k, thresholds=tuple(p.thresholds))
    v = r.verdict
    ranked = pd.DataFrame({"rank": np.arange(len(r.index)), "score": s[keep][r.index], "object": r.object,
                           "seal": v.seal, "wrench": v.wrench, "collision": v.collision,
                           "quality": np.nan_to_num(v.quality, nan=0.0)})
    return r.accuracy, ranked


def _metrics(name: str, judge: str) -> tuple[MetricInfo, ...]:
    return (MetricInfo(name, doc=f"SuctionNet AP ({judge}): precision@k (k = 1..50) over views, k and seal·wrench "
                                 "thresholds {0.2, 0.4, 0.6, 0.8}"),
            *(MetricInfo(f"{name}_{t:.1f}", doc=f"AP at threshold {t:.1f}") for t in SUCTIONNET_THRESHOLDS),
            MetricInfo("gripper_rate", doc="share of views where a model that selects its effector (SGSIN) chose the "
                       "parallel gripper over the suction cup; only for such models"))


class _SuctionAPBase(ABC):
    """The view pass of both suction APs; subclasses say how one view is judged (:meth:`score`)."""

    name: ClassVar[str]
    needs: ClassVar[frozenset] = frozenset({Output.SUCTION})
    Params: ClassVar[type] = SuctionAPParams

    @abstractmethod
    def score(self, view: View, suction: SuctionPredictions) -> tuple[np.ndarray, pd.DataFrame]:
        """(accuracy (top_k, len(thresholds)), ranked rows) of one view's suction predictions."""

    @classmethod
    def selection(cls, params: object) -> ViewSelection:
        p = params if isinstance(params, SuctionAPParams) else SuctionAPParams()
        return ViewSelection(p.max_scenes, p.max_views, p.cloud)

    def reset(self, ctx: EvalContext) -> ViewSelection:
        p = ctx.params if isinstance(ctx.params, SuctionAPParams) else SuctionAPParams()
        self.p, self.gripper, self.cup = p, gripper_of(ctx), cup_of(ctx)
        self.accs: dict[str, list[np.ndarray]] = {"all": [], "seen": [], "novel": []}
        self.views: list[dict] = []
        self.ranked: list[pd.DataFrame] = []
        return self.selection(p)

    def wants(self, view: View) -> bool:
        return True

    def process(self, view: View, pred: Predictions | None, model_s: float) -> None:
        rec, v = view.record, view.view
        acc, r = self.score(view, pred.suction)
        self.accs["all"].append(acc)
        self.accs[view.split].append(acc)
        self.views.append({"scene": int(rec.index), "view": v, "split": view.split, "n_predicted": len(pred.suction),
                           "n_judged": len(r), self.name: float(acc.mean()),
                           "chosen_effector": str(getattr(pred, "chosen_effector", "") or "")})
        r = r.copy()
        r.insert(0, "view", v)
        r.insert(0, "scene", int(rec.index))
        self.ranked.append(r)

    def evaluate(self) -> EvalResult:
        p, accs, views, ranked = self.p, self.accs, self.views, self.ranked
        if not accs["all"]:
            raise ValueError(f"{self.name}: the test dataset has no scenes")
        metrics = []
        for split, a in accs.items():
            if a:
                A = np.stack(a)
                metrics.append(MetricValue(self.name, float(A.mean()), split, len(a)))
                for i, t in enumerate(p.thresholds):
                    metrics.append(MetricValue(f"{self.name}_{t:.1f}", float(A[:, :, i].mean()), split, len(a)))
        chosen = [v["chosen_effector"] for v in views if v["chosen_effector"]]
        if chosen:  # a model that picks an effector per view (SGSIN): how often it picked the gripper
            metrics.append(MetricValue("gripper_rate", sum(c == "gripper" for c in chosen) / len(chosen), "all",
                                       len(chosen)))
        return EvalResult(tuple(metrics), {"views": pd.DataFrame(views), "ranked": pd.concat(ranked, ignore_index=True)})


@EVALUATORS.register("suction_ap")
class SuctionAP(_SuctionAPBase):
    """suctionnetAPI's judge (:mod:`labelers.suctionnet_rule`), in each view's camera frame."""

    name: ClassVar[str] = "suction_ap"
    metrics: ClassVar[tuple[MetricInfo, ...]] = _metrics("suction_ap", "suctionnetAPI's judge")

    def begin(self, record: SceneRecord) -> None:
        """Nothing to build per record: the judge's scene is per view (its camera frame)."""

    def score(self, view: View, suction: SuctionPredictions) -> tuple[np.ndarray, pd.DataFrame]:
        rec = view.record
        T = rec.views.T_world_cam[view.view] if rec.views.num_views else stand_in_camera(rec)
        return score_suctionnet_view(SuctionNetScene(rec.scene, T, table_frame(rec)), suction, self.p)


@EVALUATORS.register("suction_cup_ap")
class SuctionCupAP(_SuctionAPBase):
    """The labelers' cup model on the true meshes (:func:`labelers.suction.suction_scores`)."""

    name: ClassVar[str] = "suction_cup_ap"
    metrics: ClassVar[tuple[MetricInfo, ...]] = _metrics("suction_cup_ap", "the labelers' cup model")

    def begin(self, record: SceneRecord) -> None:
        self.judge = SceneJudge(record.scene, self.gripper)

    def score(self, view: View, suction: SuctionPredictions) -> tuple[np.ndarray, pd.DataFrame]:
        return score_cup_view(self.judge, self.cup, suction, self.p)
