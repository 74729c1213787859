"""SGSIN — Simultaneous Grasp and Suction Inference Network (paper §II), pure PyTorch.

Pipeline: points → voxel backbone with point/channel attention (:mod:`.backbone`) → per-point
affordances (objectness 2, graspness 1, suction seal / wrench / flatness 3) → grasp seeds (object ∧
graspness > T_g, FPS to M) → view selection over ``num_views`` views → cylinder grouping among the seeds
in the view frame → angle × depth scores and widths (12 × 4) → grasps in the project frame; suction seeds
(object ∧ seal·wrench·flatness > T_s, FPS) with directions from local PCA normals; the gripper-selection
policy with quantile-transform calibration (:mod:`.policy`).

Training samples are turned by a random angle about the vertical (``augment_rotation``; labels turned
with the cloud before the targets are computed). Training uses teacher forcing: ``make_sample`` chooses the grasp seeds from the labels (object ∧
graspness > T_g, FPS) and each seed's view (its best target view), as GSNet does with its labelled
views; at test time both come from the network's own predictions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from graspfactory.factory.core.frames import matrix_to_quat
from graspfactory.factory.core.payloads import SceneRecord
from graspfactory.models.augment import sample_point_indices
from graspfactory.models.base import GraspPredictions, InputKind, Observation, Predictions, SuctionPredictions
from graspfactory.models.closing import drop_closing_on_air
from graspfactory.models.config import ModelConfig, resolve_config
from graspfactory.models.pointnet2 import SharedMLP, farthest_point_sample, index_points, knn
from graspfactory.models.pointnet2.modules import BatchNormLast
from graspfactory.models.precision import FastInference, to_float32
from graspfactory.models.ptv3 import voxelize_points

from .backbone import SparseResUNetPCA
from .policy import calibrate_grasp_affordance, fit_quantiles, select_effector
from .targets import anchor_grasps, point_targets, rotate_record_z, seed_targets
from .views import fibonacci_views, view_frames


@dataclass(frozen=True)
class SGSINConfig(ModelConfig):
    preset: str = "lite"
    num_points: int = 4096
    grid_size: float = 0.008  #: m, voxel edge of the finest backbone level
    channels: tuple[int, ...] = (16, 32, 64, 128)
    dec_channels: tuple[int, ...] = (64, 48, 48)
    feat_dim: int = 64  #: C, per-point feature width
    attn_levels: tuple[int, ...] = (2, 3)
    pa_window: int = 256
    num_seeds: int = 256  #: M grasp seeds
    num_suction_seeds: int = 128
    num_views: int = 300
    num_angles: int = 12
    num_depths: int = 4
    depth_step: float = 0.01  #: m
    tip_offset: float = 0.0088  #: m, fingertips ahead of the pad centre (Franka preset)
    max_opening: float = 0.08
    cylinder_radius: float = 0.05
    cylinder_hmin: float = -0.02
    cylinder_hmax: float = 0.04
    cylinder_nsample: int = 16
    cylinder_candidates: int = 64  #: kNN candidates among the seeds before the cylinder test
    crop_mlp: tuple[int, ...] = (128, 128)
    graspness_threshold: float = 0.1  #: T_g
    suction_threshold: float = 0.2  #: T_s
    normal_k: int = 16
    assign_radius: float = 0.01  #: m, grasp approach line ↔ seed point
    suction_radius: float = 0.005
    view_sigma_deg: float = 15.0
    w_objectness: float = 1.0  #: λ_o
    w_graspness: float = 10.0  #: λ_g
    w_suction: float = 10.0  #: λ_s
    w_view: float = 100.0  #: GSNet
    w_score: float = 15.0
    w_width: float = 10.0
    alpha: float = 1.0
    beta: float = 1.0
    max_grasps: int = 100
    augment_rotation: bool = True  #: random turn about the vertical through the cloud centre (train only)
    seed: int = 0
    calibration_quantiles: int = 1000
    #: observed points (``models.closing``) a grasp's closing region must hold, else it closes on air and is dropped
    #: (0 = no check)
    closing_points: int = 3


SGSIN_PRESETS: dict[str, SGSINConfig] = {
    "lite": SGSINConfig(),
    # paper §III-B: 15 k points, C = 512, M = 1024, 300 views, 12 × 4, cylinder r 0.05 [−0.02, 0.04] × 16
    "full": SGSINConfig(preset="full", num_points=15000, grid_size=0.005, channels=(32, 64, 128, 256),
                        dec_channels=(128, 96, 96), feat_dim=512, attn_levels=(1, 2, 3), pa_window=1024,
                        num_seeds=1024, num_suction_seeds=1024, crop_mlp=(256, 256)),
}


def _t(x: Any, dtype: torch.dtype, dev: torch.device) -> torch.Tensor:
    t = x if isinstance(x, torch.Tensor) else torch.as_tensor(np.asarray(x))
    return t.to(dtype=dtype, device=dev)


def cylinder_group(xyz: torch.Tensor, R: torch.Tensor, radius: float, hmin: float, hmax: float, nsample: int,
                   candidates: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Cylinder query among the seeds (GSNet CylinderQuery, first-found = nearest-first order).

    xyz (B, M, 3) seeds, R (B, M, 3, 3) view frames (z = approach). Neighbour j of seed i is inside when
    its offset in the view frame, l = Rᵢᵀ(p_j − p_i), has l_x² + l_y² < r² and hmin < l_z < hmax. Returns
    (idx (B, M, nsample) int64, local offsets (B, M, nsample, 3) / r); slots beyond the valid ones repeat
    the first (the seed itself)."""
    _, cand = knn(candidates, xyz, xyz)  # (B, M, k), nearest first
    off = index_points(xyz, cand) - xyz.unsqueeze(2)
    local = torch.einsum("bmji,bmkj->bmki", R, off)  # Rᵀ · offset
    valid = (local[..., 0] ** 2 + local[..., 1] ** 2 < radius ** 2) & (local[..., 2] > hmin) & (local[..., 2] < hmax)
    k = cand.shape[-1]
    ar = torch.arange(k, device=xyz.device).expand_as(cand)
    order = torch.argsort(torch.where(valid, ar, ar + k), dim=-1)[..., :nsample]
    if order.shape[-1] < nsample:
        order = torch.cat([order, order[..., :1].expand(*order.shape[:-1], nsample - order.shape[-1])], -1)
    v = valid.gather(-1, order)
    first = order[..., :1].expand_as(order)
    order = torch.where(v, order, first)
    return cand.gather(-1, order), local.gather(2, order.unsqueeze(-1).expand(-1, -1, -1, 3)) / radius


class CropMLP(nn.Module):
    """GSNet CloudCrop's shared MLP [3 + C, h1, h2, ...] on grouped (local xyz, neighbour feature) pairs.

    The first layer is linear in its input, so W·[xyz, f_j] = W_xyz·xyz + (W_f·f)_j: the feature part is
    computed once per seed and gathered (K times fewer multiply-adds, the same result).
    """

    def __init__(self, feat_channels: int, mlp: tuple[int, ...]) -> None:
        super().__init__()
        self.w_xyz = nn.Linear(3, mlp[0], bias=False)
        self.w_feat = nn.Linear(feat_channels, mlp[0], bias=False)
        self.post = nn.Sequential(BatchNormLast(mlp[0]), nn.ReLU(inplace=True))
        self.rest = SharedMLP(list(mlp)) if len(mlp) > 1 else nn.Identity()

    def forward(self, local: torch.Tensor, feats: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """local (B, M, K, 3), feats (B, M, C) of the seeds, idx (B, M, K) → (B, M, K, mlp[-1])."""
        x = self.w_xyz(local) + index_points(self.w_feat(feats), idx)
        return self.rest(self.post(x))


class SGSIN(FastInference, nn.Module):
    name = "sgsin"
    input_kind = InputKind.CLOUD
    outputs = frozenset({"grasps", "suction"})  #: values of ``benchmarks.evaluators.Output``
    trainable = True

    def __init__(self, config: SGSINConfig) -> None:
        super().__init__()
        c = self.config = config
        self.backbone = SparseResUNetPCA(3, c.channels, c.dec_channels, c.feat_dim, c.attn_levels, c.pa_window)
        C = c.feat_dim
        # residual point-wise refinement from [voxel feature, offset in the voxel] (narrow bottleneck)
        hp = min(C, 64)
        self.point_in_feat = nn.Linear(C, hp)  # applied per voxel, then gathered (exact: the layer is linear)
        self.point_in_off = nn.Linear(3, hp, bias=False)
        self.point_mlp = nn.Sequential(nn.LayerNorm(hp), nn.ReLU(inplace=True), nn.Linear(hp, C))
        # GraspableNet + SuctionableNet: one 1×1 conv C → objectness 2, graspness 1, seal / wrench / flatness 3
        self.affordance = nn.Linear(C, 6)
        self.approach1 = nn.Linear(C, C)
        self.approach2 = nn.Linear(C, c.num_views)
        self.crop = CropMLP(C, c.crop_mlp)
        h = c.crop_mlp[-1]
        self.swad = nn.Sequential(nn.Linear(h, h), nn.ReLU(inplace=True), nn.Linear(h, 2 * c.num_angles * c.num_depths))
        self.register_buffer("views", torch.tensor(fibonacci_views(c.num_views), dtype=torch.float32), persistent=False)
        q = c.calibration_quantiles
        self.register_buffer("calib_grasp", torch.linspace(0, 1, q, dtype=torch.float64))
        self.register_buffer("calib_suction", torch.linspace(0, 1, q, dtype=torch.float64))
        self.register_buffer("calibrated", torch.zeros((), dtype=torch.bool))

    # ----------------------------------------------------------------------------- samples
    def record_fields(self) -> frozenset[str]:
        """What :meth:`make_sample` reads: the fused cloud, grasps, suction labels and per-point graspness."""
        return frozenset({"cloud", "grasps", "suction", "point_labels"})

    def make_sample(self, record: SceneRecord, rng: np.random.Generator, train: bool) -> dict[str, np.ndarray]:
        """points (N, 3) float32 world; per point objectness (N,) int64, graspness (N,), suction (N, 3);
        per seed seed_idx (M,) int64, view_idx (M,) int64, view_target (M, V), score_target (M, A, D),
        width_target (M, A, D) m."""
        c = self.config
        if train and c.augment_rotation and len(record.cloud):
            ctr = np.asarray(record.cloud.points, np.float64).mean(0)
            record = rotate_record_z(record, float(rng.uniform(0.0, 2.0 * math.pi)), ctr)
        idx = sample_point_indices(len(record.cloud), c.num_points, rng)
        pts = np.asarray(record.cloud.points, np.float64)[idx]
        anchors = anchor_grasps(pts, record, num_angles=c.num_angles, num_depths=c.num_depths, depth_step=c.depth_step,
                                tip_offset=c.tip_offset, assign_radius=c.assign_radius)
        pt = point_targets(record, idx, anchors, c.suction_radius)
        cand = (pt["objectness"] > 0) & (pt["graspness"] > c.graspness_threshold)
        if not cand.any():
            cand = pt["objectness"] > 0
        if not cand.any():
            cand = np.ones(len(pts), bool)
        start = int(rng.choice(np.flatnonzero(cand)))
        seeds = farthest_point_sample(torch.as_tensor(pts, dtype=torch.float32)[None], c.num_seeds, start=start,
                                      valid=torch.as_tensor(cand)[None])[0].numpy()
        st = seed_targets(anchors, seeds, fibonacci_views(c.num_views), c.num_angles, c.num_depths,
                          math.radians(c.view_sigma_deg))
        return {"points": pts.astype(np.float32), **pt, "seed_idx": seeds.astype(np.int64), **st}

    # ----------------------------------------------------------------------------- network
    def point_features(self, pts: torch.Tensor) -> torch.Tensor:
        """pts (B, N, 3) world → per-point features (B, N, C)."""
        B, N, _ = pts.shape
        x = pts - pts.mean(1, keepdim=True)
        grid, batch, coord, inv = voxelize_points(x, self.config.grid_size)
        v = self.backbone(coord, grid, coord, batch)
        off = (x.reshape(-1, 3) - coord[inv]) / self.config.grid_size
        hid = self.point_in_feat(v).index_select(0, inv) + self.point_in_off(off)
        return (v.index_select(0, inv) + self.point_mlp(hid)).reshape(B, N, -1)

    def grasp_branch(self, pts: torch.Tensor, feats: torch.Tensor, seed_idx: torch.Tensor,
                     view_idx: torch.Tensor | None) -> dict[str, torch.Tensor]:
        c = self.config
        sf = index_points(feats, seed_idx)
        sx = index_points(pts, seed_idx)
        h = sf + F.relu(self.approach1(sf))
        view_score = self.approach2(h)  # (B, M, V)
        if view_idx is None:
            view_idx = view_score.argmax(-1)
        a = self.views[view_idx]  # (B, M, 3)
        R = view_frames(a)
        nidx, local = cylinder_group(sx.detach(), R, c.cylinder_radius, c.cylinder_hmin, c.cylinder_hmax,
                                     c.cylinder_nsample, min(c.cylinder_candidates, sx.shape[1]))
        crop = self.crop(local, h, nidx).max(2).values  # MLP([local xyz / r, neighbour features]) → max over K
        out = self.swad(crop).reshape(*crop.shape[:2], 2, c.num_angles, c.num_depths)
        return {"seed_xyz": sx, "view_score": view_score, "view_idx": view_idx, "grasp_score": out[:, :, 0],
                "grasp_width": out[:, :, 1]}

    def forward(self, batch: dict[str, Any]) -> dict[str, torch.Tensor]:
        """Training forward (seeds and views from the batch) → per-point ``objectness (B, N, 2)``,
        ``graspness (B, N)``, ``suction (B, N, 3)``; per seed ``view_score (B, M, V)``,
        ``grasp_score (B, M, A, D)``, ``grasp_width (B, M, A, D)`` (m × 10)."""
        dev = self.views.device
        pts = _t(batch["points"], torch.float32, dev)
        feats = self.point_features(pts)
        aff = self.affordance(feats)
        out = {"objectness": aff[..., :2], "graspness": aff[..., 2], "suction": aff[..., 3:6], "points": pts,
               "features": feats}
        if "seed_idx" in batch:
            vi = _t(batch["view_idx"], torch.long, dev) if "view_idx" in batch else None
            out.update(self.grasp_branch(pts, feats, _t(batch["seed_idx"], torch.long, dev), vi))
        return out

    def loss(self, outputs: dict[str, torch.Tensor], batch: dict[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        c = self.config
        dev = outputs["graspness"].device
        obj = _t(batch["objectness"], torch.long, dev)
        objf = obj.float()
        nobj = objf.sum().clamp_min(1.0)
        l_o = F.cross_entropy(outputs["objectness"].reshape(-1, 2), obj.reshape(-1))
        l_g = (F.smooth_l1_loss(outputs["graspness"], _t(batch["graspness"], torch.float32, dev), reduction="none")
               * objf).sum() / nobj
        l_s = (F.smooth_l1_loss(outputs["suction"], _t(batch["suction"], torch.float32, dev), reduction="none").sum(-1)
               * objf).sum() / nobj
        l_a = c.w_objectness * l_o + c.w_graspness * l_g + c.w_suction * l_s
        vt = _t(batch["view_target"], torch.float32, dev)
        st = _t(batch["score_target"], torch.float32, dev)
        wt = _t(batch["width_target"], torch.float32, dev)
        l_v = F.smooth_l1_loss(outputs["view_score"], vt)
        l_sc = F.smooth_l1_loss(outputs["grasp_score"], st)
        m = (st > 0).float()
        l_w = (F.smooth_l1_loss(outputs["grasp_width"], 10.0 * wt, reduction="none") * m).sum() / m.sum().clamp_min(1.0)
        l_p = c.w_view * l_v + c.w_score * l_sc + c.w_width * l_w
        total = c.alpha * l_a + c.beta * l_p
        return total, {"loss": total.item(), "objectness": l_o.item(), "graspness": l_g.item(), "suction": l_s.item(),
                       "view": l_v.item(), "score": l_sc.item(), "width": l_w.item()}

    # ----------------------------------------------------------------------------- calibration
    def fit_calibration(self, grasp_affordance: np.ndarray, suction_affordance: np.ndarray) -> None:
        """Fit QT_g, QT_s on foreground affordances of the training set (eq. 26); stored in the state dict."""
        q = self.config.calibration_quantiles
        self.calib_grasp.copy_(torch.as_tensor(fit_quantiles(grasp_affordance, q)))
        self.calib_suction.copy_(torch.as_tensor(fit_quantiles(suction_affordance, q)))
        self.calibrated.fill_(True)

    def fit_calibration_from_records(self, records: Any) -> None:
        """Calibration from the labels of ``records`` (object points' graspness and seal·wrench·flatness)."""
        dg, ds = [], []
        rng = np.random.default_rng(self.config.seed)
        for r in records:
            s = self.make_sample(r, rng, False)
            fg = s["objectness"] > 0
            dg.append(s["graspness"][fg])
            ds.append(np.prod(s["suction"], axis=1)[fg])
        self.fit_calibration(np.concatenate(dg), np.concatenate(ds))

    def calibrate(self, a_g: np.ndarray) -> np.ndarray:
        if not bool(self.calibrated):
            return np.asarray(a_g, np.float64)
        return calibrate_grasp_affordance(a_g, self.calib_grasp.cpu().numpy(), self.calib_suction.cpu().numpy())

    # ----------------------------------------------------------------------------- inference
    @torch.no_grad()
    def predict(self, obs: Observation, precision: str | None = "auto") -> Predictions:
        """Grasps, suction points and the chosen effector; ``precision`` auto | fp32 | bf16 | fp16
        (``models.precision``), recorded in provenance."""
        c = self.config
        rng = np.random.default_rng(c.seed)
        P = np.asarray(obs.points("sgsin").points, np.float32)
        pts_np = P[sample_point_indices(len(P), c.num_points, rng)]
        with self.inference(precision):
            pts = torch.as_tensor(pts_np, device=self.views.device)[None]
            out = to_float32(self.forward({"points": pts}))
            obj = out["objectness"][0].argmax(-1) == 1
            a_g = out["graspness"][0].clamp(0, 1)
            suc = out["suction"][0].clamp(0, 1)
            a_s = suc.prod(-1)
            grasps, best_g = self._grasps(pts, out["features"], obj & (a_g > c.graspness_threshold), a_g)
            suction, best_s = self._suction(pts_np, obs, obj & (a_s > c.suction_threshold), a_s)
        grasps = drop_closing_on_air(grasps, obs, c.closing_points)
        return self.with_provenance(Predictions(grasps=grasps, suction=suction,
                                                chosen_effector=select_effector(best_g, best_s)))

    def _grasps(self, pts: torch.Tensor, feats: torch.Tensor, mask: torch.Tensor,
                a_g: torch.Tensor) -> tuple[GraspPredictions, float | None]:
        c = self.config
        if not bool(mask.any()):
            return GraspPredictions.empty(), None
        cand = torch.nonzero(mask).squeeze(1)
        sub = farthest_point_sample(pts[:, cand], min(c.num_seeds, len(cand)))[0]
        seeds = cand[torch.unique(sub)]
        g = to_float32(self.grasp_branch(pts, feats, seeds[None], None))
        sc = g["grasp_score"][0].reshape(len(seeds), -1)
        best = sc.argmax(-1)
        score = sc.gather(1, best[:, None]).squeeze(1).clamp(0, 1)
        ai, di = best // c.num_depths, best % c.num_depths
        a = self.views[g["view_idx"][0]]
        R = view_frames(a, ai.float() * math.pi / c.num_angles)
        depth = (di.float() + 1.0) * c.depth_step
        centre = g["seed_xyz"][0] + (depth - c.tip_offset).unsqueeze(-1) * a
        width = (g["grasp_width"][0].reshape(len(seeds), -1).gather(1, best[:, None]).squeeze(1) / 10.0)
        width = width.clamp(0.0, c.max_opening)
        o = torch.argsort(score, descending=True)[: c.max_grasps]
        best_aff = float(self.calibrate(a_g[seeds].cpu().numpy()).max())
        return GraspPredictions(position=centre[o].cpu().numpy(), quat_xyzw=matrix_to_quat(R[o].double().cpu().numpy()),
                                width=width[o].cpu().numpy(), score=score[o].cpu().numpy()), best_aff

    def _suction(self, pts: np.ndarray, obs: Observation, mask: torch.Tensor,
                 a_s: torch.Tensor) -> tuple[SuctionPredictions, float | None]:
        c = self.config
        if not bool(mask.any()):
            return SuctionPredictions.empty(), None
        cand = torch.nonzero(mask).squeeze(1)
        sub = farthest_point_sample(torch.as_tensor(pts)[None, cand], min(c.num_suction_seeds, len(cand)))[0]
        seeds = cand[torch.unique(sub)].cpu().numpy()
        cam = None if obs.T_world_cam is None else np.asarray(obs.T_world_cam)[:3, 3]
        # suction direction: the PCA normal of the seed's neighbourhood in the observed cloud
        from scipy.spatial import cKDTree

        tree = cKDTree(pts)
        _, nb = tree.query(pts[seeds], k=min(c.normal_k, len(pts)))
        nb = np.atleast_2d(nb)
        loc = pts[nb] - pts[nb].mean(1, keepdims=True)
        _, vec = np.linalg.eigh(np.einsum("nki,nkj->nij", loc, loc))
        n = vec[:, :, 0]
        towards = cam if cam is not None else pts.mean(0) + np.array([0, 0, 10.0])
        n = np.where((np.sum(n * (towards - pts[seeds]), 1) < 0)[:, None], -n, n)
        s = a_s.cpu().numpy()[seeds]
        o = np.argsort(-s, kind="stable")
        return SuctionPredictions(point=pts[seeds][o], normal=n[o], score=s[o]), float(s.max())


def build_sgsin(config: str | dict[str, Any] | SGSINConfig = "lite") -> SGSIN:
    """Registry builder: ``"lite"`` (4096 points, C = 64, M = 256) or ``"full"`` (paper: 15 k, C = 512, M = 1024)."""
    return SGSIN(resolve_config(SGSINConfig, config, SGSIN_PRESETS))
