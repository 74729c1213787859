"""``pad_contact_ap``: GraspNet-1Billion's ranking protocol with a stricter judge — our hand and pad contacts.

The list handling is graspnetAPI's (NMS, top-10 per object, top-50, precision@k over GraspNet's μ list); the judge
is not: collision is the open FCL hand (palm and fingers as boxes, swept along the approach) against the objects'
convex parts and the table, and force closure is found on 3 × 5 pad lines cast on the convex parts, keeping the
line that needs least friction (:mod:`._judge`). It is the physics the labels and the MuJoCo trials use; its numbers
are *not* graspnetAPI's (``graspnet_ap`` gives those). Per view of every stored test scene:

1. the model's grasps for that view; widths clipped to [0, the gripper's opening] (graspnetAPI: [0, 0.1] m);
2. pose NMS: greedy by score, suppress within 3 cm **and** 30° (graspnetAPI ``nms(0.03, 30°)``);
3. each grasp assigned to the nearest object surface point; the best 10 per object kept, then the best
   ``top_k`` (50) of the scene, sorted by score;
4. each judged on the true meshes (:mod:`._judge`): collision of the open hand with objects or table (at the
   pose or along the approach) or fingers that close on no single object → wrong at every μ; otherwise right
   at μ when its minimal force-closure friction μ* <= μ, for μ in {0.2, 0.4, …, 1.2};
5. precision@k for k = 1..50, missing grasps counting as wrong (precision@k divides by k).

AP_μ = mean of precision@k over k and views; AP = mean of AP_μ over μ. Reported for all views and by scene
split: ``seen`` (every object from the train split of assets) and ``novel`` (an object of the test split).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

from graspfactory.benchmarks.evaluators._geometry import pose_nms, precision_at_k, rank_by_score, top_per_group
from graspfactory.benchmarks.evaluators._judge import GRASPNET_MU, SceneJudge
from graspfactory.benchmarks.evaluators.base import EVALUATORS, EvalContext, EvalResult, MetricInfo, Output
from graspfactory.benchmarks.evaluators.graspnet_ap import APTally, ViewScore
from graspfactory.benchmarks.evaluators.views import View, ViewSelection, gripper_of
from graspfactory.factory.core.frames import quat_to_matrix
from graspfactory.factory.core.payloads import SceneRecord
from graspfactory.models.base import GraspPredictions, Predictions


@dataclass(frozen=True)
class PadContactAPParams:
    top_k: int = 50  #: grasps scored per view
    per_object: int = 10  #: best grasps kept per object before the scene-level top-k (graspnetAPI)
    nms_trans: float = 0.03  #: m
    nms_rot_deg: float = 30.0
    mu: tuple[float, ...] = GRASPNET_MU
    max_scenes: int = 0  #: 0 = every test scene
    max_views: int = 0  #: views per scene, 0 = all stored views
    cloud: str = "fused"  #: "fused" (what the models train on) | "view" (only that view's cloud)
    approach: float = 0.05  #: m, approach distance of the collision check
    open_margin: float = 0.005  #: m per side added to the predicted width for the open hand


def score_view(judge: SceneJudge, grasps: GraspPredictions, p: PadContactAPParams) -> ViewScore:
    """Steps 1–5 of the module docstring for one view's ``GraspPredictions`` against ``judge``'s scene."""
    t0 = time.perf_counter()
    n = len(grasps)
    mu = np.asarray(p.mu, float)
    cols = {"rank": [], "score": [], "x": [], "y": [], "z": [], "width": [], "object": [], "collision": [],
            "empty": [], "mu_star": []}
    if n == 0:
        return ViewScore(np.zeros((p.top_k, len(mu))), pd.DataFrame(cols), 0, 0, time.perf_counter() - t0)
    pos = np.asarray(grasps.position, float)
    q = np.asarray(grasps.quat_xyzw, float)
    w = np.clip(np.asarray(grasps.width, float), 0.0, judge.gripper.max_opening)
    s = np.asarray(grasps.score, float)
    keep = pose_nms(pos, quat_to_matrix(q), s, trans_thresh=p.nms_trans, rot_thresh=np.deg2rad(p.nms_rot_deg))
    obj = judge.nearest_object(pos[keep])
    sel = keep[top_per_group(obj, s[keep], p.per_object)]
    sel = sel[rank_by_score(s[sel])][: p.top_k]
    j = judge.grasps(pos[sel], q[sel], w[sel])
    acc = np.stack([precision_at_k(j.correct(m), p.top_k) for m in mu], axis=1)
    ranked = pd.DataFrame({"rank": np.arange(len(sel)), "score": s[sel], "x": pos[sel, 0], "y": pos[sel, 1],
                           "z": pos[sel, 2], "width": w[sel], "object": j.object_index.astype(np.int64),
                           "collision": j.collision, "empty": j.empty, "mu_star": j.mu_star})
    return ViewScore(acc, ranked, n, len(keep), time.perf_counter() - t0)


@EVALUATORS.register("pad_contact_ap")
class PadContactAP:
    name: ClassVar[str] = "pad_contact_ap"
    needs: ClassVar[frozenset] = frozenset({Output.GRASPS})
    Params: ClassVar[type] = PadContactAPParams
    metrics: ClassVar[tuple[MetricInfo, ...]] = (
        MetricInfo("ap", doc="pad-contact AP (our hand, pad-line closure on the convex parts): precision@k (k = 1..50) averaged over views, k and μ ∈ {0.2..1.2}"),
        MetricInfo("ap_0.8", doc="AP at μ = 0.8"),
        MetricInfo("ap_0.4", doc="AP at μ = 0.4"),
        *(MetricInfo(f"ap_mu_{m:.1f}", doc=f"AP at μ = {m:.1f}") for m in GRASPNET_MU),
        MetricInfo("collision_rate", higher_is_better=False, doc="fraction of the judged top-k grasps in collision"),
    )

    @classmethod
    def selection(cls, params: object) -> ViewSelection:
        p = params if isinstance(params, PadContactAPParams) else PadContactAPParams()
        return ViewSelection(p.max_scenes, p.max_views, p.cloud)

    def reset(self, ctx: EvalContext) -> ViewSelection:
        p = ctx.params if isinstance(ctx.params, PadContactAPParams) else PadContactAPParams()
        if p.cloud not in ("fused", "view"):
            raise ValueError(f"pad_contact_ap.cloud: {p.cloud!r} is not one of: fused, view")
        self.p, self.gripper, self.tally = p, gripper_of(ctx), APTally()
        return self.selection(p)

    def begin(self, record: SceneRecord) -> None:
        self.judge = SceneJudge(record.scene, self.gripper, approach=self.p.approach, open_margin=self.p.open_margin)

    def wants(self, view: View) -> bool:
        return True

    def process(self, view: View, pred: Predictions | None, model_s: float) -> None:
        vs = score_view(self.judge, pred.grasps, self.p)
        self.tally.add(view, vs, self.p.mu, int(vs.ranked["collision"].sum()), model_s)

    def evaluate(self) -> EvalResult:
        return self.tally.result(self.name, self.p.mu, self.p.top_k)
