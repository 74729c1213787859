"""``suction_ap``: SuctionNet-1Billion's AP of suction predictions, scored on the true meshes.

Per view of every stored test scene (following suctionnetAPI's ``SuctionNetEval.eval_scene`` / ``eval_suction``):

1. the model's suction points (point, outward normal, score);
2. distance NMS at 2 cm (suctionnetAPI ``nms(0.02, 181°)``: the normal does not matter);
3. each point assigned to the nearest object surface (farther than ``max_object_distance`` from every object =
   on the table or in the air: scored 0); the best 10 per object kept;
4. scored with the labelers' cup model (:func:`labelers.suction.suction_scores`, the cup of the spec's labels):
   seal ("smoothness" in SuctionNet) × wrench, 0 when the cup's approach collides;
5. sorted by predicted score; precision@k for k = 1..50 (missing predictions count as wrong) at the score
   thresholds {0.2, 0.4, 0.6, 0.8}.

AP_t = mean precision@k over k and views; ``suction_ap`` = mean over t; split by scene as in ``graspnet_ap``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

from graspfactory.benchmarks.evaluators._geometry import point_nms, precision_at_k, rank_by_score, top_per_group
from graspfactory.benchmarks.evaluators._judge import SceneJudge
from graspfactory.benchmarks.evaluators.base import EVALUATORS, EvalContext, EvalResult, MetricInfo, MetricValue, Output
from graspfactory.benchmarks.evaluators.views import View, ViewSelection, gripper_of
from graspfactory.factory.core.payloads import SceneRecord
from graspfactory.labelers.gripper import SuctionCupSpec
from graspfactory.labelers.suction import suction_scores
from graspfactory.models.base import Predictions, SuctionPredictions

SUCTIONNET_THRESHOLDS = (0.2, 0.4, 0.6, 0.8)


@dataclass(frozen=True)
class SuctionAPParams:
    top_k: int = 50
    per_object: int = 10
    nms_dist: float = 0.02  #: m
    thresholds: tuple[float, ...] = SUCTIONNET_THRESHOLDS
    max_object_distance: float = 0.005  #: m, farther from every object = not on an object (score 0)
    max_scenes: int = 0
    max_views: int = 0
    cloud: str = "fused"


def cup_of(ctx: EvalContext) -> SuctionCupSpec:
    labels = getattr(ctx.scene_spec, "labels", None) if ctx.scene_spec is not None else None
    s = getattr(labels, "suction", None)
    return s.cup if s is not None else SuctionCupSpec()


def score_suction_view(judge: SceneJudge, cup: SuctionCupSpec, suction: SuctionPredictions, p: SuctionAPParams
                       ) -> tuple[np.ndarray, pd.DataFrame]:
    """(accuracy (top_k, len(thresholds)), ranked rows) of one view's ``SuctionPredictions``."""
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


@EVALUATORS.register("suction_ap")
class SuctionAP:
    name: ClassVar[str] = "suction_ap"
    needs: ClassVar[frozenset] = frozenset({Output.SUCTION})
    Params: ClassVar[type] = SuctionAPParams
    metrics: ClassVar[tuple[MetricInfo, ...]] = (
        MetricInfo("suction_ap", doc="SuctionNet AP: precision@k (k = 1..50) over views, k and seal·wrench "
                                     "thresholds {0.2, 0.4, 0.6, 0.8}"),
        *(MetricInfo(f"suction_ap_{t:.1f}", doc=f"AP at threshold {t:.1f}") for t in SUCTIONNET_THRESHOLDS),
        MetricInfo("gripper_rate", doc="share of views where a model that selects its effector (SGSIN) chose the "
                   "parallel gripper over the suction cup; only for such models"),
    )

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

    def begin(self, record: SceneRecord) -> None:
        self.judge = SceneJudge(record.scene, self.gripper)

    def wants(self, view: View) -> bool:
        return True

    def process(self, view: View, pred: Predictions | None, model_s: float) -> None:
        rec, v = view.record, view.view
        acc, r = score_suction_view(self.judge, self.cup, pred.suction, self.p)
        self.accs["all"].append(acc)
        self.accs[view.split].append(acc)
        self.views.append({"scene": int(rec.index), "view": v, "split": view.split, "n_predicted": len(pred.suction),
                           "n_judged": len(r), "suction_ap": float(acc.mean()),
                           "chosen_effector": str(getattr(pred, "chosen_effector", "") or "")})
        r = r.copy()
        r.insert(0, "view", v)
        r.insert(0, "scene", int(rec.index))
        self.ranked.append(r)

    def evaluate(self) -> EvalResult:
        p, accs, views, ranked = self.p, self.accs, self.views, self.ranked
        if not accs["all"]:
            raise ValueError("suction_ap: the test dataset has no scenes")
        metrics = []
        for split, a in accs.items():
            if a:
                A = np.stack(a)
                metrics.append(MetricValue("suction_ap", float(A.mean()), split, len(a)))
                for i, t in enumerate(p.thresholds):
                    metrics.append(MetricValue(f"suction_ap_{t:.1f}", float(A[:, :, i].mean()), split, len(a)))
        chosen = [v["chosen_effector"] for v in views if v["chosen_effector"]]
        if chosen:  # a model that picks an effector per view (SGSIN): how often it picked the gripper
            metrics.append(MetricValue("gripper_rate", sum(c == "gripper" for c in chosen) / len(chosen), "all",
                                       len(chosen)))
        return EvalResult(tuple(metrics), {"views": pd.DataFrame(views), "ranked": pd.concat(ranked, ignore_index=True)})
