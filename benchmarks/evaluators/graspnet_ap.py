"""``graspnet_ap``: GraspNet-1Billion's offline AP, graspnetAPI 1.2.11's protocol on our stored scenes.

Per view of every stored test scene, as graspnetAPI's ``GraspNetEval.eval_scene`` / ``eval_utils.eval_grasp`` do it
(the judge itself is :mod:`labelers.graspnet_rule`):

1. the model's grasps in graspnetAPI's parametrisation (:func:`labelers.graspnet_rule.to_graspnet`: GraspNet's
   fingertips at ours, its bottom plate at our palm face, width = predicted + 2 × ``width_clearance``, clipped to
   [0, 0.1] m);
2. pose NMS on GraspNet's grasp point ``t`` and rotation: greedy by score, suppressed within 3 cm **and** 30°;
3. each grasp assigned to the object of the nearest *model point* (the exported model surface voxel-downsampled at
   8 mm, as graspnetAPI's ``voxel_sample_points``); the best 10 per object kept, then every kept grasp scoring at
   least the scene's 50th best score;
4. per object, the scene points (all model points and graspnetAPI's 1 m table lattice) inside the object's box
   ± 5 cm against GraspNet's finger, bottom-plate and between-finger boxes: a point in the hand is a collision,
   fewer than 10 between the fingers is empty — wrong at every μ;
5. the rest: dex-net's force closure on one contact line at the fingertips of the assigned object (unsigned
   friction-cone angle): by default (``contacts: sdf``) dex-net's own line search on a signed-distance grid of the
   object's true mesh made as GraspNet's are (100 cells across, 5 cells padding, 6 significant digits), quirks
   included (a nearly linear zero crossing is refused, which loses some contacts on flat faces); ``contacts: mesh``
   casts the line on the true mesh instead. graspnetAPI's score = the least μ of {0.2, …, 1.2} in closure, −1 none;
6. sorted by score; precision@k for k = 1..50 (missing grasps wrong), right at μ when 0 < score <= μ.

AP_μ = mean of precision@k over k and views; AP = mean over μ. ``seen``/``novel`` split as the other evaluators.
Tested against graspnetAPI itself (``tests/benchmarks/test_graspnet_reference.py``, slow). ``pad_contact_ap`` keeps
the same list handling with our stricter hand and pad-contact judge.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

from graspfactory.benchmarks.evaluators._geometry import pose_nms, precision_at_k
from graspfactory.benchmarks.evaluators.base import EVALUATORS, EvalContext, EvalResult, MetricInfo, MetricValue, Output
from graspfactory.benchmarks.evaluators.views import View, ViewSelection, gripper_of
from graspfactory.factory.core.frames import quat_to_matrix
from graspfactory.factory.core.payloads import SceneRecord
from graspfactory.labelers import graspnet_rule as gr
from graspfactory.labelers.gripper import GripperSpec
from graspfactory.models.base import GraspPredictions, Predictions

#: graspnetAPI's friction list (``eval_scene``'s ``list_coe_of_friction``).
GRASPNET_MU = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)

GraspNetScene = gr.GraspNetScene


@dataclass(frozen=True)
class GraspNetJudgement:
    """Per judged grasp (M,), in graspnetAPI's scene-level order (descending score): index into the view's
    predictions; object; collision; empty; score = graspnetAPI's quality (least listed μ in closure, −1 wrong);
    alpha = the friction-cone angle (rad, inf where no contacts)."""

    index: np.ndarray
    object_index: np.ndarray
    collision: np.ndarray
    empty: np.ndarray
    score: np.ndarray
    alpha: np.ndarray


def select_grasps(scene: GraspNetScene, g: gr.GNGrasps, score: np.ndarray, *, per_object: int = 10,
                  top_k: int = 50, nms_trans: float = 0.03, nms_rot: float = np.deg2rad(30.0)
                  ) -> tuple[np.ndarray, np.ndarray, int]:
    """Steps 2–3: (indices of the selected grasps by object then score, their objects, grasps left after NMS)."""
    s = np.asarray(score, float)
    keep = pose_nms(g.t, g.R, s, trans_thresh=nms_trans, rot_thresh=nms_rot)
    obj = scene.assign(g.t[keep])
    per: list[np.ndarray] = []
    for k in range(len(scene.models)):
        idx = keep[obj == k]
        per.append(idx[np.argsort(-s[idx], kind="stable")][:per_object])
    allk = np.concatenate(per) if per else np.zeros(0, np.int64)
    if len(allk) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), len(keep)
    ranked = np.sort(s[allk])[::-1]
    min_score = ranked[min(top_k - 1, len(ranked) - 1)]
    sel = [p[s[p] >= min_score] for p in per]
    objs = [np.full(len(p), k, np.int64) for k, p in enumerate(sel)]
    return np.concatenate(sel), np.concatenate(objs), len(keep)


def judge_view(scene: GraspNetScene, g: gr.GNGrasps, score: np.ndarray, **select) -> tuple[GraspNetJudgement, int]:
    """Steps 2–6 for one view's grasps (graspnetAPI parametrisation, world frame) and scores (N,)."""
    sel, obj, n_nms = select_grasps(scene, g, score, **select)
    v = gr.judge_grasps(scene, g.take(sel), obj)
    col, empty, q, alpha = v.collision, v.empty, v.score, v.alpha
    order = np.argsort(-np.asarray(score, float)[sel], kind="stable")
    j = GraspNetJudgement(sel[order], obj[order], col[order], empty[order], q[order], alpha[order])
    return j, n_nms


def view_accuracy(j: GraspNetJudgement, mu: tuple[float, ...] = GRASPNET_MU, top_k: int = 50) -> np.ndarray:
    """(top_k, len(mu)) precision@k of a judged view: right at μ when 0 < score <= μ (graspnetAPI ``eval_scene``)."""
    return np.stack([precision_at_k((j.score > 0) & (j.score <= m + 1e-9), top_k) for m in mu], axis=1)


@dataclass(frozen=True)
class GraspNetAPParams:
    top_k: int = 50  #: grasps scored per view
    per_object: int = 10  #: best grasps kept per object before the scene-level top-k (graspnetAPI)
    nms_trans: float = 0.03  #: m
    nms_rot_deg: float = 30.0
    mu: tuple[float, ...] = GRASPNET_MU
    max_scenes: int = 0  #: 0 = every test scene
    max_views: int = 0  #: views per scene, 0 = all stored views
    cloud: str = "fused"  #: "fused" (what the models train on) | "view" (only that view's cloud)
    width_clearance: float = gr.WIDTH_CLEARANCE  #: m per side added to the predicted width (as ``export graspnet``)
    contacts: str = "sdf"  #: "sdf" (dex-net's line search on a GraspNet-like SDF) | "mesh" (ray cast, true mesh)


@dataclass(frozen=True)
class ViewScore:
    """The judged list of one view: accuracy (top_k, len(mu)) precision@k; ranked rows for the raw table."""

    accuracy: np.ndarray
    ranked: pd.DataFrame
    n_predicted: int
    n_after_nms: int
    judge_s: float


def score_view(scene: GraspNetScene, grasps: GraspPredictions, p: GraspNetAPParams, gripper: GripperSpec
               ) -> ViewScore:
    """Steps 1–6 of the module docstring for one view's ``GraspPredictions`` (world frame)."""
    t0 = time.perf_counter()
    n = len(grasps)
    cols = ["rank", "score", "x", "y", "z", "width", "object", "collision", "empty", "gn_score", "alpha"]
    if n == 0:
        return ViewScore(np.zeros((p.top_k, len(p.mu))), pd.DataFrame({c: [] for c in cols}), 0, 0,
                         time.perf_counter() - t0)
    pos = np.asarray(grasps.position, float)
    R = quat_to_matrix(np.asarray(grasps.quat_xyzw, float))
    s = np.asarray(grasps.score, float)
    g = gr.to_graspnet(pos, R, np.asarray(grasps.width, float), gripper, clearance=p.width_clearance)
    j, n_nms = judge_view(scene, g, s, per_object=p.per_object, top_k=p.top_k, nms_trans=p.nms_trans,
                          nms_rot=np.deg2rad(p.nms_rot_deg))
    acc = view_accuracy(j, p.mu, p.top_k)
    i = j.index
    ranked = pd.DataFrame({"rank": np.arange(len(i)), "score": s[i], "x": pos[i, 0], "y": pos[i, 1], "z": pos[i, 2],
                           "width": g.width[i], "object": j.object_index, "collision": j.collision, "empty": j.empty,
                           "gn_score": j.score, "alpha": j.alpha})
    return ViewScore(acc, ranked, n, n_nms, time.perf_counter() - t0)


@EVALUATORS.register("graspnet_ap")
class GraspNetAP:
    name: ClassVar[str] = "graspnet_ap"
    needs: ClassVar[frozenset] = frozenset({Output.GRASPS})
    Params: ClassVar[type] = GraspNetAPParams
    metrics: ClassVar[tuple[MetricInfo, ...]] = (
        MetricInfo("ap", doc="GraspNet AP by graspnetAPI's protocol and judge: precision@k (k = 1..50) averaged over "
                             "views, k and μ ∈ {0.2..1.2}"),
        MetricInfo("ap_0.8", doc="AP at μ = 0.8"),
        MetricInfo("ap_0.4", doc="AP at μ = 0.4"),
        *(MetricInfo(f"ap_mu_{m:.1f}", doc=f"AP at μ = {m:.1f}") for m in GRASPNET_MU),
        MetricInfo("collision_rate", higher_is_better=False,
                   doc="fraction of the judged grasps in collision or empty by GraspNet's point hand"),
    )

    @classmethod
    def selection(cls, params: object) -> ViewSelection:
        p = params if isinstance(params, GraspNetAPParams) else GraspNetAPParams()
        return ViewSelection(p.max_scenes, p.max_views, p.cloud)

    def reset(self, ctx: EvalContext) -> ViewSelection:
        p = ctx.params if isinstance(ctx.params, GraspNetAPParams) else GraspNetAPParams()
        if p.cloud not in ("fused", "view"):
            raise ValueError(f"graspnet_ap.cloud: {p.cloud!r} is not one of: fused, view")
        self.p, self.gripper, self.tally = p, gripper_of(ctx), APTally()
        return self.selection(p)

    def begin(self, record: SceneRecord) -> None:
        self.scene = GraspNetScene(record.scene, self.p.contacts)

    def wants(self, view: View) -> bool:
        return True

    def process(self, view: View, pred: Predictions | None, model_s: float) -> None:
        vs = score_view(self.scene, pred.grasps, self.p, self.gripper)
        bad = int((vs.ranked["collision"] | vs.ranked["empty"]).sum()) if len(vs.ranked) else 0
        self.tally.add(view, vs, self.p.mu, bad, model_s)

    def evaluate(self) -> EvalResult:
        return self.tally.result(self.name, self.p.mu, self.p.top_k)


class APTally:
    """The judged views of one cell (shared by ``graspnet_ap`` and ``pad_contact_ap``): per split the views'
    (top_k, len(mu)) accuracy arrays, a row per view, the ranked grasps, and how many judged grasps were bad."""

    def __init__(self) -> None:
        self.accs: dict[str, list[np.ndarray]] = {"all": [], "seen": [], "novel": []}
        self.views: list[dict] = []
        self.ranked: list[pd.DataFrame] = []
        self.bad = self.judged = 0

    def add(self, view: View, vs: ViewScore, mu: Sequence[float], bad: int, model_s: float) -> None:
        """One view's score ``vs``; ``bad`` of its judged grasps collide (or are empty)."""
        rec, v = view.record, view.view
        self.accs["all"].append(vs.accuracy)
        self.accs[view.split].append(vs.accuracy)
        self.bad += bad
        self.judged += len(vs.ranked)
        row = {"scene": int(rec.index), "view": v, "split": view.split, "n_predicted": vs.n_predicted,
               "n_after_nms": vs.n_after_nms, "n_judged": len(vs.ranked), "ap": float(vs.accuracy.mean()),
               "model_s": model_s, "judge_s": vs.judge_s}
        for i, m in enumerate(mu):
            row[f"ap_mu_{m:.1f}"] = float(vs.accuracy[:, i].mean())
        self.views.append(row)
        r = vs.ranked.copy()
        r.insert(0, "view", v)
        r.insert(0, "scene", int(rec.index))
        self.ranked.append(r)

    def result(self, name: str, mu: Sequence[float], top_k: int) -> EvalResult:
        if not self.accs["all"]:
            raise ValueError(f"{name}: the test dataset has no scenes")
        return ap_result(self.accs, mu, top_k, self.bad, self.judged, self.views, self.ranked)


def ap_result(accs: dict[str, list[np.ndarray]], mu: Sequence[float], top_k: int, bad: int, judged: int,
              views: list[dict], ranked: list[pd.DataFrame]) -> EvalResult:
    """The AP metrics of judged views (shared by ``graspnet_ap`` and ``pad_contact_ap``): ``accs`` maps a split to
    its views' (top_k, len(mu)) accuracy arrays; AP overall, AP0.8 / AP0.4 where those μ are in the list, AP per μ,
    the share of judged grasps that collide (``bad`` of ``judged``), and per-view precision@k curves."""
    metrics: list[MetricValue] = []
    mu = list(mu)
    for split, a in accs.items():
        if not a:
            continue
        A = np.stack(a)  # (views, top_k, len(mu))
        n = len(a)
        metrics.append(MetricValue("ap", float(A.mean()), split, n))
        for name, m in (("ap_0.8", 0.8), ("ap_0.4", 0.4)):
            if any(abs(m - x) < 1e-9 for x in mu):
                metrics.append(MetricValue(name, float(A[:, :, [abs(m - x) < 1e-9 for x in mu]].mean()), split, n))
        for i, m in enumerate(mu):
            metrics.append(MetricValue(f"ap_mu_{m:.1f}", float(A[:, :, i].mean()), split, n))
    metrics.append(MetricValue("collision_rate", bad / judged if judged else 0.0, "all", judged))
    curves = [{"view_row": i, "k": k + 1, **{f"p_mu_{m:.1f}": float(a[k, j]) for j, m in enumerate(mu)}}
              for i, a in enumerate(accs["all"]) for k in range(top_k)]
    raw = {"views": pd.DataFrame(views), "ranked": pd.concat(ranked, ignore_index=True),
           "precision_at_k": pd.DataFrame(curves)}
    return EvalResult(tuple(metrics), raw)
