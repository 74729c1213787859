"""Contact-GraspNet (Sundermeyer et al., ICRA 2021) in pure PyTorch, and the shared contact-model base.

:class:`ContactModelBase` holds everything Contact-GraspNet and Contact-GraspTransformer share: the
training sample (points + per-point contact labels), the heads, the losses and the decoding into
project-frame grasps. A subclass supplies ``backbone_features(points) → (idx, features)``: the indices of
the prediction points among the input points and their features.

Inputs are world-frame points; the network sees them centred on their mean (translation invariance),
predictions are returned in world coordinates. Grasps are built as ``R = [b, a×b, a]``,
``t = c + (w/2)·b + d·a`` in the project grasp frame (see :mod:`.geometry` for the exact mapping
from CGN's hand-base frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from graspfactory.factory.core.frames import matrix_to_quat
from graspfactory.factory.core.payloads import SceneRecord
from graspfactory.models.augment import rotz, sample_point_indices
from graspfactory.models.base import GraspPredictions, InputKind, Observation, Predictions
from graspfactory.models.closing import drop_closing_on_air
from graspfactory.models.config import ModelConfig, resolve_config
from graspfactory.models.pointnet2 import FeaturePropagation, SetAbstractionMSG, farthest_point_sample, index_points
from graspfactory.models.precision import FastInference

from .geometry import CGN_BIN_WEIGHTS, grasp_frames, width_bin_values
from .heads import ContactHeads
from .losses import adds_loss, cosine_loss, topk_bce, width_loss
from .targets import contact_targets


@dataclass(frozen=True)
class ContactHeadConfig(ModelConfig):
    """Fields shared by Contact-GraspNet and Contact-GraspTransformer (heads, labels, losses, decoding)."""

    preset: str = "lite"
    num_points: int = 2048  #: input points sampled from the cloud
    head_hidden: int = 64
    conf_dropout: float = 0.5
    dir_dropout: float = 0.3
    width_dropout: float = 0.3
    num_width_bins: int = 10
    max_width: float = 0.08  #: m, widest bin edge (Panda opening)
    extra_opening: float = 0.005  #: m, decoded widths ≤ max_width − extra_opening
    contact_depth: float = 0.0  #: m, d in t = c + (w/2)·b + d·a (project frame: 0)
    contact_radius: float = 0.005  #: m, a point is positive within this distance of a GT contact
    topk_confidence: int = 128
    w_bce: float = 1.0
    w_adds: float = 10.0
    w_width: float = 1.0
    w_dir: float = 0.0  #: optional (1 − cos) on b (CGN dir_cosine_loss_weight)
    w_approach: float = 0.0  #: optional (1 − cos) on a
    bin_weights: tuple[float, ...] = CGN_BIN_WEIGHTS
    score_threshold: float = 0.23  #: CGN first_thres
    max_grasps: int = 200  #: CGN num_samples; spread by farthest-point selection
    augment_rotation: bool = True  #: random turn about the vertical through the cloud centre (train only)
    seed: int = 0  #: seed of the point sampling in ``predict``
    #: observed points (``models.closing``) a grasp's closing region must hold, else it closes on air and is dropped
    #: (0 = no check)
    closing_points: int = 3


@dataclass(frozen=True)
class CGNConfig(ContactHeadConfig):
    sa_npoints: tuple[int, ...] = (512, 128, 32)
    sa_radii: tuple[tuple[float, ...], ...] = ((0.02, 0.04, 0.08), (0.04, 0.08, 0.16), (0.08, 0.16, 0.32))
    sa_nsamples: tuple[tuple[int, ...], ...] = ((16, 32, 64), (16, 32, 32), (16, 16, 32))
    sa_mlps: tuple[tuple[tuple[int, ...], ...], ...] = (
        ((16, 16, 32), (32, 32, 64), (32, 48, 64)),
        ((32, 32, 64), (64, 64, 128), (64, 64, 128)),
        ((32, 32, 64), (64, 64, 128), (64, 64, 128)),
    )
    global_mlp: tuple[int, ...] = (128, 256, 512)
    fp_mlps: tuple[tuple[int, ...], ...] = ((128, 128), (128, 64), (64, 64, 64))


CGN_PRESETS: dict[str, CGNConfig] = {
    "lite": CGNConfig(),
    # the paper's configuration (contact_graspnet/config.yaml, models.md §3)
    "full": CGNConfig(
        preset="full", num_points=20000, head_hidden=128, topk_confidence=512,
        sa_npoints=(2048, 512, 128),
        sa_nsamples=((32, 64, 128), (64, 64, 128), (64, 64, 128)),
        sa_mlps=(((32, 32, 64), (64, 64, 128), (64, 96, 128)),
                 ((64, 64, 128), (128, 128, 256), (128, 128, 256)),
                 ((64, 64, 128), (128, 128, 256), (128, 128, 256))),
        global_mlp=(256, 512, 1024), fp_mlps=((256, 256), (256, 128), (128, 128, 128)),
    ),
}


def _to_tensor(x: Any, dtype: torch.dtype = torch.float32, device: torch.device | None = None) -> torch.Tensor:
    t = x if isinstance(x, torch.Tensor) else torch.as_tensor(np.asarray(x))
    return t.to(dtype=dtype, device=device)


class ContactModelBase(FastInference, nn.Module):
    """Shared sample / loss / decoding of the contact-based grasp models (CGN heads)."""

    name = "contact"
    input_kind = InputKind.CLOUD
    outputs = frozenset({"grasps"})  #: values of ``benchmarks.evaluators.Output``
    trainable = True

    def __init__(self, config: ContactHeadConfig, feature_channels: int) -> None:
        super().__init__()
        self.config = config
        c = config
        self.heads = ContactHeads(feature_channels, c.head_hidden, c.num_width_bins, c.conf_dropout,
                                  c.dir_dropout, c.width_dropout)
        if len(c.bin_weights) != c.num_width_bins:
            raise ValueError(f"bin_weights has {len(c.bin_weights)} values, num_width_bins is {c.num_width_bins}")
        self.register_buffer("bin_weights", torch.tensor(c.bin_weights, dtype=torch.float32), persistent=False)
        self.register_buffer("bin_values", torch.tensor(
            width_bin_values(c.num_width_bins, c.max_width, c.extra_opening), dtype=torch.float32), persistent=False)

    # ------------------------------------------------------------------ backbone (subclasses)
    def backbone_features(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """points (B, N, 3) centred → (idx (B, M) int64 prediction points, features (B, M, C)).
        Each subclass (PointNet++ here, PTv3 in ``models.cgt``) supplies its backbone."""
        raise TypeError(f"{type(self).__name__} must implement backbone_features (it is an abstract base)")

    # ------------------------------------------------------------------ protocol
    def record_fields(self) -> frozenset[str]:
        """What :meth:`make_sample` reads: the fused cloud and the grasp table (contacts)."""
        return frozenset({"cloud", "grasps"})

    def make_sample(self, record: SceneRecord, rng: np.random.Generator, train: bool) -> dict[str, np.ndarray]:
        """``points (N, 3)`` float32 m world, per-point ``contact (N,)``, ``dir_b``, ``dir_a (N, 3)``, ``width (N,)``."""
        c = self.config
        pts = np.asarray(record.cloud.points, dtype=np.float64)
        p = pts[sample_point_indices(len(pts), c.num_points, rng)]
        t = contact_targets(p, record.labels.grasps, c.contact_radius)
        b, a = t["dir_b"].astype(np.float64), t["dir_a"].astype(np.float64)
        if train and c.augment_rotation:
            R = rotz(float(rng.uniform(0.0, 2.0 * math.pi)))
            ctr = p.mean(0)
            p = (p - ctr) @ R.T + ctr
            b, a = b @ R.T, a @ R.T
        return {"points": p.astype(np.float32), "contact": t["contact"], "dir_b": b.astype(np.float32),
                "dir_a": a.astype(np.float32), "width": t["width"]}

    def forward(self, batch: dict[str, Any]) -> dict[str, torch.Tensor]:
        """batch["points"] (B, N, 3) → xyz (B, M, 3) world, idx (B, M), logit (B, M), b, a (B, M, 3),
        width_logits (B, M, bins)."""
        dev = self.bin_values.device
        pts = _to_tensor(batch["points"], device=dev)
        ctr = pts.mean(1, keepdim=True)
        idx, feats = self.backbone_features(pts - ctr)
        out = self.heads(feats)
        out["idx"] = idx
        out["xyz"] = index_points(pts, idx)
        return out

    def loss(self, outputs: dict[str, torch.Tensor], batch: dict[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        c = self.config
        dev = outputs["logit"].device
        idx = outputs["idx"]

        def g(key: str) -> torch.Tensor:
            v = _to_tensor(batch[key], device=dev)
            return index_points(v.unsqueeze(-1) if v.dim() == 2 else v, idx).squeeze(-1) if v.dim() == 2 \
                else index_points(v, idx)

        pos, w_gt, b_gt, a_gt = g("contact"), g("width"), g("dir_b"), g("dir_a")
        l_bce = topk_bce(outputs["logit"], pos, c.topk_confidence)
        l_w = width_loss(outputs["width_logits"], w_gt, pos, self.bin_weights, c.max_width)
        w_pred = self.bin_values[outputs["width_logits"].argmax(-1)]
        score = torch.sigmoid(outputs["logit"])
        l_adds = adds_loss(outputs["xyz"], outputs["b"], outputs["a"], w_pred, score, b_gt, a_gt, w_gt, pos,
                           c.contact_depth)
        total = c.w_bce * l_bce + c.w_adds * l_adds + c.w_width * l_w
        metrics = {"bce": l_bce.item(), "adds": l_adds.item(), "width": l_w.item()}
        if c.w_dir:
            l_d = cosine_loss(outputs["b"], b_gt, pos)
            total = total + c.w_dir * l_d
            metrics["dir"] = l_d.item()
        if c.w_approach:
            # CGN orthogonalises the label approach against the predicted baseline first
            a_o = a_gt - (a_gt * outputs["b"]).sum(-1, keepdim=True) * outputs["b"]
            a_o = a_o / a_o.norm(dim=-1, keepdim=True).clamp_min(1e-8)
            l_a = cosine_loss(outputs["a"], a_o, pos)
            total = total + c.w_approach * l_a
            metrics["approach"] = l_a.item()
        with torch.no_grad():
            pred = outputs["logit"] > 0
            metrics["accuracy"] = float((pred == pos.bool()).float().mean())
            metrics["positives"] = float(pos.sum())
        metrics["loss"] = total.item()
        return total, metrics

    def decode(self, xyz: np.ndarray, score: np.ndarray, b: np.ndarray, a: np.ndarray, width: np.ndarray,
               threshold: float | None = None, max_grasps: int | None = None) -> GraspPredictions:
        """Grasps from point-wise outputs of one sample.

        xyz (M, 3) m world contact points, score (M,) in [0, 1], b, a (M, 3) unit, width (M,) m decoded.
        Points with score ≥ threshold are kept; at most ``max_grasps`` of them, spread by farthest-point
        selection over the contact points; sorted by descending score.
        """
        c = self.config
        thr = c.score_threshold if threshold is None else threshold
        k = c.max_grasps if max_grasps is None else max_grasps
        sel = np.flatnonzero(score >= thr)
        if sel.size > k:
            sub = farthest_point_sample(torch.as_tensor(xyz[sel], dtype=torch.float32)[None], k, start=int(
                np.argmax(score[sel])))[0].numpy()
            sel = sel[np.unique(sub)]
        sel = sel[np.argsort(-score[sel], kind="stable")]
        if sel.size == 0:
            return GraspPredictions.empty()
        R, t = grasp_frames(torch.as_tensor(xyz[sel], dtype=torch.float64), torch.as_tensor(b[sel], dtype=torch.float64),
                            torch.as_tensor(a[sel], dtype=torch.float64), torch.as_tensor(width[sel], dtype=torch.float64),
                            c.contact_depth)
        return GraspPredictions(position=t.numpy(), quat_xyzw=matrix_to_quat(R.numpy()), width=width[sel],
                                score=score[sel])

    @torch.no_grad()
    def predict(self, obs: Observation, precision: str | None = "auto") -> Predictions:
        """Grasps from the cloud; ``precision`` auto | fp32 | bf16 | fp16 (``models.precision``), recorded in provenance."""
        pts = np.asarray(obs.points(self.name).points, dtype=np.float32)
        rng = np.random.default_rng(self.config.seed)
        p = pts[sample_point_indices(len(pts), self.config.num_points, rng)]
        out = self.infer({"points": torch.as_tensor(p)[None].to(self._device())}, precision)
        score = torch.sigmoid(out["logit"][0]).cpu().numpy()
        w = self.bin_values[out["width_logits"][0].argmax(-1)].cpu().numpy()
        g = self.decode(out["xyz"][0].cpu().numpy(), score, out["b"][0].cpu().numpy(), out["a"][0].cpu().numpy(), w)
        # a grasp at a table point (the cloud holds the table) whose pads hold no observed object closes on air
        g = drop_closing_on_air(g, obs, self.config.closing_points)
        return self.with_provenance(Predictions(grasps=g))


class PointNet2Backbone(nn.Module):
    """CGN's asymmetric PointNet++: three MSG set abstractions, a global one, feature propagation back to
    the SA1 centroids (the prediction points)."""

    def __init__(self, c: CGNConfig) -> None:
        super().__init__()
        if not (len(c.sa_npoints) == len(c.sa_radii) == len(c.sa_nsamples) == len(c.sa_mlps) == len(c.fp_mlps)):
            raise ValueError("CGNConfig: sa_npoints, sa_radii, sa_nsamples, sa_mlps and fp_mlps need one entry per level")
        self.sa = nn.ModuleList()
        cin = 0
        chans = []
        for npnt, r, k, m in zip(c.sa_npoints, c.sa_radii, c.sa_nsamples, c.sa_mlps, strict=True):
            layer = SetAbstractionMSG(npnt, r, k, cin, m)
            self.sa.append(layer)
            cin = layer.out_channels
            chans.append(cin)
        self.sa_global = SetAbstractionMSG(None, (), (), cin, [c.global_mlp])
        self.fp = nn.ModuleList()
        coarse = self.sa_global.out_channels
        for lvl in range(len(chans) - 1, -1, -1):  # FP3 (SA3 ← global), FP2, FP1
            layer = FeaturePropagation(coarse, chans[lvl], c.fp_mlps[len(chans) - 1 - lvl])
            self.fp.append(layer)
            coarse = layer.out_channels
        self.out_channels = coarse

    def forward(self, xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        xs, fs = [], []
        x, f = xyz, None
        idx0 = None
        for i, sa in enumerate(self.sa):
            x, f, idx = sa(x, f)
            if i == 0:
                idx0 = idx
            xs.append(x)
            fs.append(f)
        xg, fg, _ = self.sa_global(x, f)
        coarse_x, coarse_f = xg, fg
        for j, fp in enumerate(self.fp):
            lvl = len(xs) - 1 - j
            coarse_f = fp(xs[lvl], coarse_x, fs[lvl], coarse_f)
            coarse_x = xs[lvl]
        assert idx0 is not None
        return idx0, coarse_f


class ContactGraspNet(ContactModelBase):
    """Contact-GraspNet: PointNet++ backbone + CGN heads; predictions at the SA1 centroids."""

    name = "contact_graspnet"

    def __init__(self, config: CGNConfig) -> None:
        backbone = PointNet2Backbone(config)
        super().__init__(config, backbone.out_channels)
        self.backbone = backbone

    def backbone_features(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.backbone(points)


def build_contact_graspnet(config: str | dict[str, Any] | CGNConfig = "lite") -> ContactGraspNet:
    """Registry builder: ``"lite"`` (2048 points, 512 prediction points) or ``"full"`` (paper: 20 000 / 2048)."""
    return ContactGraspNet(resolve_config(CGNConfig, config, CGN_PRESETS))
