"""``contact_coverage``: Contact-GraspNet's success–coverage curve, and the test loss CGT compares.

Curve (Contact-GraspNet ``tools/plot_pr.py: metric_coverage_success_rate``, see reference/formats.md §2):

1. one observation per stored test scene (view 0); the model's grasps of all scenes pooled with their scores;
2. each predicted grasp judged on the true meshes (:mod:`._judge`): success = collision-free, fingers on one
   object and force closure at the μ the dataset's labels use (:meth:`._judge.SceneJudge.success_mu`, the
   labelers' ``success_friction``: the spec's ``force_closure.success_mu`` where it is a number, else — ``pair``,
   the default — ``max(gripper friction, object friction)``, the friction the physics trial simulates), or at the
   ``success_mu`` parameter where it is > 0 — CGN uses a FleX trial here;
3. ground-truth positives: each scene's labelled successful grasps (the dataset's own labels);
4. in descending score order: success = cumulative successes / grasps seen; a positive is *covered* once any
   predicted grasp's centre is within ``radius`` (0.02 m) of its centre; coverage = covered / positives.
   Scores within 1e-3 of each other form one curve point.

Metrics: ``auc`` (trapezoidal area under success vs coverage, from coverage 0), ``coverage`` (final coverage),
``success`` (success rate of all predictions), and ``test_loss`` — ``model.loss`` on the test samples
(``make_sample(train=False)``, batch 1, mean over scenes), for trained models only (the baselines have no loss).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd

from graspfactory.benchmarks.evaluators._judge import SceneJudge
from graspfactory.benchmarks.evaluators.base import EVALUATORS, EvalContext, EvalResult, MetricInfo, MetricValue, Output
from graspfactory.benchmarks.evaluators.views import View, ViewSelection, gripper_of
from graspfactory.factory.core.payloads import SceneRecord
from graspfactory.models.base import GraspModel, Predictions


@dataclass(frozen=True)
class ContactCoverageParams:
    radius: float = 0.02  #: m, coverage radius on grasp centres (CGN)
    success_mu: float = 0.0  #: > 0 fixes μ; 0 = the labels' own rule (``SceneJudge.success_mu``)
    max_grasps: int = 200  #: predictions per scene (CGN's num_samples)
    merge: float = 1e-3  #: scores closer than this form one curve point
    max_scenes: int = 0
    test_loss: bool = True


def success_coverage(scores: np.ndarray, success: np.ndarray, pred_pos: np.ndarray, pred_scene: np.ndarray,
                     gt_pos: np.ndarray, gt_scene: np.ndarray, radius: float, merge: float = 1e-3
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(coverage, success) arrays of the curve points, in descending score order (see the module docstring).

    scores, success (P,); pred_pos (P, 3) m; pred_scene (P,) scene id; gt_pos (G, 3); gt_scene (G,)."""
    from scipy.spatial import cKDTree

    order = np.argsort(-np.asarray(scores, float), kind="stable")
    s = np.asarray(scores, float)[order]
    ok = np.asarray(success, bool)[order]
    pp, ps = np.asarray(pred_pos, float)[order], np.asarray(pred_scene)[order]
    G = len(gt_pos)
    covered = np.zeros(G, bool)
    trees = {}
    for sc in np.unique(gt_scene):
        idx = np.flatnonzero(gt_scene == sc)
        trees[sc] = (cKDTree(np.asarray(gt_pos, float)[idx]), idx)
    cov, suc = [], []
    hits = 0
    for i in range(len(s)):
        hits += int(ok[i])
        t = trees.get(ps[i])
        if t is not None:
            near = t[0].query_ball_point(pp[i], radius)
            covered[t[1][near]] = True
        last = i == len(s) - 1 or s[i] - s[i + 1] > merge
        if last:
            cov.append(covered.sum() / G if G else 0.0)
            suc.append(hits / (i + 1))
    return np.asarray(cov), np.asarray(suc)


def curve_auc(coverage: np.ndarray, success: np.ndarray) -> float:
    """Trapezoidal area under success vs coverage, starting at coverage 0 with the first point's success."""
    if len(coverage) == 0:
        return 0.0
    c = np.concatenate([[0.0], coverage])
    s = np.concatenate([[success[0]], success])
    return float(np.sum(np.diff(c) * 0.5 * (s[1:] + s[:-1])))


def mean_test_loss(model: GraspModel, records: list[SceneRecord], seed: int) -> float:
    """Mean ``model.loss`` over the records (batch 1, no augmentation, no grad); NaN for untrainable models."""
    if not getattr(model, "trainable", True) or not records:
        return float("nan")
    import torch

    from graspfactory.factory.core.rng import stream_rng
    from graspfactory.models.data import collate

    was = model.training
    model.eval()
    losses = []
    try:
        with torch.no_grad():
            for i, rec in enumerate(records):
                batch = collate([model.make_sample(rec, stream_rng(seed, "eval", 1, i), False)])
                loss, _ = model.loss(model(batch), batch)
                losses.append(float(loss))
    finally:
        model.train(was)
    return float(np.mean(losses))


@EVALUATORS.register("contact_coverage")
class ContactCoverage:
    name: ClassVar[str] = "contact_coverage"
    needs: ClassVar[frozenset] = frozenset({Output.GRASPS})
    Params: ClassVar[type] = ContactCoverageParams
    metrics: ClassVar[tuple[MetricInfo, ...]] = (
        MetricInfo("auc", doc="area under the success–coverage curve (Contact-GraspNet)"),
        MetricInfo("coverage", doc="fraction of labelled positives within 2 cm of a prediction"),
        MetricInfo("success", doc="success rate of all predicted grasps (judged on the true meshes)"),
        MetricInfo("test_loss", higher_is_better=False, doc="model.loss on the test samples (CGT's comparison)"),
    )

    @classmethod
    def selection(cls, params: object) -> ViewSelection:
        p = params if isinstance(params, ContactCoverageParams) else ContactCoverageParams()
        return ViewSelection(p.max_scenes, 1, "fused")  # one observation per scene: view 0

    def reset(self, ctx: EvalContext) -> ViewSelection:
        p = ctx.params if isinstance(ctx.params, ContactCoverageParams) else ContactCoverageParams()
        self.p, self.ctx, self.gripper = p, ctx, gripper_of(ctx)
        self.labels = getattr(ctx.scene_spec, "labels", None) if ctx.scene_spec is not None else None
        self.preds: list[pd.DataFrame] = []
        self.gts: list[pd.DataFrame] = []
        self.records: list[SceneRecord] = []
        return self.selection(p)

    def begin(self, record: SceneRecord) -> None:
        self.records.append(record)

    def wants(self, view: View) -> bool:
        return True

    def process(self, view: View, pred: Predictions | None, model_s: float) -> None:
        p, rec = self.p, view.record
        g = pred.grasps
        order = np.argsort(-np.asarray(g.score, float), kind="stable")[: p.max_grasps]
        g = g.take(order)
        judge = SceneJudge(rec.scene, self.gripper)
        j = judge.grasps(g.position, g.quat_xyzw, g.width)
        mu = np.full(len(g), p.success_mu) if p.success_mu > 0 else judge.success_mu(self.labels, j.object_index)
        ok = j.correct(mu)
        self.preds.append(pd.DataFrame({"scene": int(rec.index), "score": np.asarray(g.score, float),
                                        "x": g.position[:, 0], "y": g.position[:, 1], "z": g.position[:, 2],
                                        "success": ok, "collision": j.collision, "mu_star": j.mu_star,
                                        "success_mu": mu}))
        lab = rec.labels.grasps
        pos = np.asarray(lab.position, float)[np.asarray(lab.success, bool)] if len(lab) else np.zeros((0, 3))
        self.gts.append(pd.DataFrame({"scene": int(rec.index), "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]}))

    def evaluate(self) -> EvalResult:
        p, ctx, preds, gts, records = self.p, self.ctx, self.preds, self.gts, self.records
        if not records:
            raise ValueError("contact_coverage: the test dataset has no scenes")
        P = pd.concat(preds, ignore_index=True)
        Gt = pd.concat(gts, ignore_index=True)
        if Gt.empty:
            raise ValueError("contact_coverage: the test scenes have no labelled successful grasps to cover "
                             "(generate the dataset with labels.grasps)")
        cov, suc = success_coverage(P["score"].to_numpy(), P["success"].to_numpy(), P[["x", "y", "z"]].to_numpy(),
                                    P["scene"].to_numpy(), Gt[["x", "y", "z"]].to_numpy(), Gt["scene"].to_numpy(),
                                    p.radius, p.merge)
        m = [MetricValue("auc", curve_auc(cov, suc), "all", len(P)),
             MetricValue("coverage", float(cov[-1]) if len(cov) else 0.0, "all", len(Gt)),
             MetricValue("success", float(P["success"].mean()) if len(P) else 0.0, "all", len(P))]
        if p.test_loss:
            tl = mean_test_loss(ctx.model, records, int(ctx.seed))
            if np.isfinite(tl):
                m.append(MetricValue("test_loss", tl, "all", len(records)))
        raw = {"predictions": P, "success_coverage": pd.DataFrame({"coverage": cov, "success": suc})}
        return EvalResult(tuple(m), raw)
