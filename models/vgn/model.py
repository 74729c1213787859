"""VGN: the Volumetric Grasping Network (Breyer et al., CoRL 2020) on graspfactory TSDFs.

Network: three stride-2 Conv3d + ReLU (16/32/64 channels, kernels 5/3/3) down to R/8; three
decoder blocks Conv3d 3³ + ReLU + 2× trilinear upsampling back to R; heads for quality (sigmoid),
orientation (4 channels, L2-normalised quaternion x, y, z, w) and width (linear, voxel units).

Frames. VGN's own hand frame has +z approach and the fingers along ±y with the origin at the
finger root (formats.md §0: x_ours = y_vgn, y_ours = −x_vgn, z_ours = z_vgn). This implementation is
trained on graspfactory labels, so it predicts **the project grasp frame directly** (+z approach,
+x closing, origin at the grasp centre) and needs no conversion. The parallel-jaw symmetry is a
180° turn about the approach axis z in both frames; the symmetric target quaternion is
``q ⊗ (0, 0, 1, 0)`` (= ``R @ FLIP_Z`` of ``labelers.grasp``). Grasps read from VGN/GIGA data by
``factory.converters`` are already in our frame; ``factory.converters.dataset_frames.ours_to_vgn`` maps
predictions back to VGN's TCP convention.

Where grasp centres may be (issue 30). Our grasp centre lies between the pads, usually inside the object's extent;
the labels' centres lie from ``tip_offset`` + 5 mm (1.4 cm, Franka) in front of the surface point they were sampled
on to 4.6 cm behind it. VGN's mask ("near observed free space and not inside", ``mask="vgn"``) is written for its TCP
at the finger roots, 4.1 cm behind our centre: on our labels it keeps the air in front of surfaces. The default
``mask="surface"`` (:func:`grasp_centre_mask`) keeps voxels within half the maximum opening of the observed surface
band but none more than ``reach_out`` (1.5 cm) in front of the observed surface; and training adds
``air_negatives`` per sample, voxels of clear air near the scene labelled 0, so the quality there is learned rather
than whatever an untrained output happens to be. Before both, a trained VGN ranked the air 2–4 cm above the pile
highest and every clutter-removal attempt closed on nothing (``docs/MODELS.md``).

Input encoding (VGN's grid convention): ``(tsdf + 1) / 2`` where observed (weight > 0), 0 where
never observed: values in [0, 1], 0.5 at the surface.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from graspfactory.factory.core.frames import canonical_quat, matrix_to_quat, quat_to_matrix
from graspfactory.factory.core.payloads import SceneRecord, TSDFGrid
from graspfactory.labelers.gripper import PRESETS as GRIPPERS
from graspfactory.labelers.gripper import preset
from graspfactory.models.augment import rot90_grid, rotz, shift_grid_z
from graspfactory.models.base import GraspPredictions, InputKind, Observation, Predictions
from graspfactory.models.closing import TABLE_MARGIN, closing_box, drop_closing_on_air
from graspfactory.models.config import ModelConfig, resolve_config
from graspfactory.models.precision import FastInference


@dataclass(frozen=True)
class VGNConfig(ModelConfig):
    """VGN hyper-parameters. Defaults = the paper (``full``)."""

    encoder_channels: tuple[int, ...] = (16, 32, 64)
    encoder_kernels: tuple[int, ...] = (5, 3, 3)
    decoder_channels: tuple[int, ...] = (64, 32, 16)
    decoder_kernels: tuple[int, ...] = (3, 3, 3)
    head_kernel: int = 1  #: paper: 1×1×1 heads (the public code uses 5)
    upsample: str = "trilinear"  #: "trilinear" (paper) or "nearest" (public code)
    # --- samples
    #: "pairs": a sample is one labelled grasp with its scene's TSDF, class-balanced over the dataset (the paper);
    #: "scenes": a sample is a scene's TSDF with up to ``max_grasps`` of its grasps (one forward pass, many labels)
    sampler: str = "pairs"
    max_grasps: int = 120  #: labelled grasps supervised per scene and sample (padded; sampler "scenes")
    balance: bool = True  #: draw at most as many negatives as positives (VGN balances its data)
    augment_rotate: bool = True  #: random k·90° turns about gravity (train)
    augment_shift: int = 3  #: random vertical offsets in [−n, n] voxels (train)
    # --- loss
    width_weight: float = 0.01  #: weight of the width MSE (voxel units), as in VGN's training script
    #: negatives per sample at voxels of clear air (observed, tsdf >= 0.98: at least the truncation in front of every
    #: observed surface) near the scene (within the ``surface`` mask's reach): a grasp centred there closes on nothing.
    #: Without them no loss term ever reads the quality there and decoding ranks untrained outputs (issue 30)
    air_negatives: int = 16
    # --- inference
    smooth_sigma: float = 1.0  #: Gaussian smoothing of quality (voxels)
    quality_threshold: float = 0.9  #: ε
    nms_size: int = 4  #: max-filter size (voxels)
    min_width: float = 0.01  #: m; VGN keeps widths in [1.33, 9.33] voxels of 7.5 mm
    max_width: float = 0.07  #: m
    mask: str = "surface"  #: "surface" (grasp centres near the observed surface) or "vgn"
    #: m, ``mask="surface"``: farthest a grasp centre may lie in front of the observed surface. The labels' centres
    #: lie at most tip_offset + 5 mm (1.4 cm, Franka) in front of the surface point they were sampled from
    #: (``labelers.samplers``: fingertips 5 mm short of the point at the least); farther out the pads close on air
    reach_out: float = 0.015
    #: observed object voxels a decoded grasp's closing region must hold (``models.closing``; 0 = no check): a grasp
    #: with none between its fingers closes on air whatever its score
    min_between: int = 1
    gripper: str = "franka"  #: the hand of that check and of the air negatives' reach (a ``labelers.gripper`` preset)
    #: observed points (``models.closing``: the cloud, the TSDF just behind a surface) a predicted grasp's closing
    #: region must hold, else ``predict`` drops it (0 = no check) — the check every grasp family's ``predict`` ends
    #: with; stricter than ``min_between``'s lattice, which also counts the 5 mm in front of a surface
    closing_points: int = 3
    min_height: float = 0.0  #: m, world z; voxel centres below (inside the table, top at z = 0) are masked
    max_predictions: int = 64


PRESETS = {
    "full": VGNConfig(),
    "lite": VGNConfig(encoder_channels=(8, 16, 32), decoder_channels=(32, 16, 8), max_grasps=48,
                      quality_threshold=0.5, sampler="scenes", air_negatives=8),
    "repo": VGNConfig(decoder_kernels=(3, 3, 5), head_kernel=5, upsample="nearest"),
}


def encode_tsdf(grid: TSDFGrid) -> np.ndarray:
    """VGN input (R, R, R) float32 in [0, 1]: (tsdf + 1) / 2 where observed, 0 where never observed."""
    t = np.asarray(grid.tsdf, dtype=np.float32)
    w = np.asarray(grid.weight, dtype=np.float32)
    return np.where(w > 0, (t + 1.0) * 0.5, 0.0).astype(np.float32)


def symmetric_quat_torch(q: torch.Tensor) -> torch.Tensor:
    """q ⊗ (0, 0, 1, 0): the grasp turned 180° about its approach axis. (..., 4) xyzw."""
    x, y, z, w = q.unbind(-1)
    return torch.stack([y, -x, w, -z], dim=-1)


class Conv3d(nn.Conv3d):
    """``nn.Conv3d`` that calls oneDNN directly on CPU.

    PyTorch's CPU dispatch picks the slow reference kernel (``slow_conv3d``) for batch-1 inputs, 5–10×
    slower than oneDNN here; the oneDNN op gives the same result (and gradients). Same parameters
    and state-dict keys as ``nn.Conv3d``.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # fp32 only: under autocast (the bf16 fast path) ``F.conv3d`` casts and dispatches to oneDNN itself
        if x.device.type == "cpu" and x.dtype == torch.float32 and torch.backends.mkldnn.is_available() \
                and self.padding_mode == "zeros" and not torch.is_autocast_enabled("cpu"):
            return torch.ops.aten.mkldnn_convolution(x.contiguous(), self.weight, self.bias, list(self.padding),
                                                     list(self.stride), list(self.dilation), self.groups)
        return super().forward(x)


@functools.lru_cache(maxsize=64)
def _linear_resize_matrix(n_in: int, n_out: int, dtype: torch.dtype, device: str) -> torch.Tensor:
    """(n_out, n_in) weights of 1-D linear resampling as ``F.interpolate(mode="linear", align_corners=False)``
    with an output ``size``: output j reads the source coordinate s = (j + 0.5) · n_in / n_out − 0.5 clamped at 0,
    i.e. (1 − λ) · x[⌊s⌋] + λ · x[min(⌊s⌋ + 1, n_in − 1)], λ = s − ⌊s⌋. Rows sum to 1."""
    s = np.maximum((np.arange(n_out) + 0.5) * (n_in / n_out) - 0.5, 0.0)
    i0 = np.minimum(np.floor(s).astype(np.int64), n_in - 1)
    i1 = np.minimum(i0 + 1, n_in - 1)
    lam = s - i0
    U = np.zeros((n_out, n_in))
    np.add.at(U, (np.arange(n_out), i0), 1.0 - lam)
    np.add.at(U, (np.arange(n_out), i1), lam)
    return torch.from_numpy(U).to(dtype=dtype, device=device)


def resize_trilinear(x: torch.Tensor, size: tuple[int, int, int]) -> torch.Tensor:
    """``F.interpolate(x, size, mode="trilinear", align_corners=False)`` of a contiguous (B, C, D, H, W) grid
    as three matrix products, one per axis (trilinear resampling is separable): (B, C, *size), contiguous, same
    dtype. Equal to ``F.interpolate`` up to float rounding; on CPU 5–10× faster for the few-channel grids of VGN's
    heads (6 × 20³ → 40³ fp32: 0.18 ms against 1.0 ms), where ``F.interpolate`` pays per output voxel."""
    B, C, D, H, W = x.shape
    d, h, w = (int(v) for v in size)
    dev = str(x.device)
    Ud, Uh, Uw = (_linear_resize_matrix(a, b, x.dtype, dev) for a, b in ((D, d), (H, h), (W, w)))
    y = torch.matmul(x.reshape(B * C * D * H, W), Uw.T)  # (B·C·D·H, w)
    y = torch.matmul(Uh, y.reshape(B * C * D, H, w))  # (B·C·D, h, w)
    y = torch.matmul(Ud, y.reshape(B * C, D, h * w))  # (B·C, d, h·w)
    return y.reshape(B, C, d, h, w)


def _conv(cin: int, cout: int, k: int, stride: int = 1) -> nn.Conv3d:
    return Conv3d(cin, cout, k, stride=stride, padding=k // 2)


class VGN(FastInference, nn.Module):
    """VGN on a (B, 1, R, R, R) grid; any R (upsampling returns to the encoder's input sizes)."""

    name = "vgn"
    input_kind = InputKind.TSDF
    outputs = frozenset({"grasps"})  #: values of ``benchmarks.evaluators.Output``
    conv_net = True  #: channels_last_3d conv weights and inputs on the fast path (models.precision)
    uses_inference_copy = True  #: predictions run a rewritten copy in the plan's dtype, no autocast (models.precision)
    #: one input channel: oneDNN's bf16 kernel takes 0.50 ms for this layer, its fp32 one 0.16 ms (40³, 2 threads)
    float32_modules = ("encoder.0",)

    def __init__(self, config: VGNConfig) -> None:
        super().__init__()
        c = config
        if not (len(c.encoder_channels) == len(c.encoder_kernels) == len(c.decoder_channels) == len(c.decoder_kernels)):
            raise ValueError("VGNConfig: encoder/decoder channel and kernel tuples must have the same length")
        if c.upsample not in ("trilinear", "nearest"):
            raise ValueError(f"VGNConfig.upsample must be 'trilinear' or 'nearest', got {c.upsample!r}")
        if c.mask not in ("surface", "vgn"):
            raise ValueError(f"VGNConfig.mask must be 'surface' or 'vgn', got {c.mask!r}")
        if not 0 <= c.air_negatives < c.max_grasps:
            raise ValueError(f"VGNConfig.air_negatives must be in [0, max_grasps = {c.max_grasps}), got {c.air_negatives}")
        if not c.reach_out > 0:
            raise ValueError(f"VGNConfig.reach_out must be > 0 m, got {c.reach_out}")
        if c.gripper not in GRIPPERS:
            raise ValueError(f"VGNConfig.gripper: unknown gripper preset {c.gripper!r}; known: {', '.join(sorted(GRIPPERS))}")
        self.config = c
        enc, cin = [], 1
        for ch, k in zip(c.encoder_channels, c.encoder_kernels, strict=True):
            enc.append(_conv(cin, ch, k, stride=2))
            cin = ch
        self.encoder = nn.ModuleList(enc)
        dec = []
        for ch, k in zip(c.decoder_channels, c.decoder_kernels, strict=True):
            dec.append(_conv(cin, ch, k))
            cin = ch
        self.decoder = nn.ModuleList(dec)
        self.head_quality = _conv(cin, 1, c.head_kernel)
        self.head_rotation = _conv(cin, 4, c.head_kernel)
        self.head_width = _conv(cin, 1, c.head_kernel)
        self.heads_merged: nn.Conv3d | None = None  #: inference copy only: the three heads as one conv

    def fuse_for_inference(self) -> None:
        """On the inference copy only (``models.precision``): the quality, rotation and width
        heads as one 6-channel convolution (one pass over the 40³ feature grid instead of three). With 1³ heads
        (the paper's) :meth:`forward` then runs them *before* the last upsampling — a per-voxel linear map
        commutes with trilinear resampling, whose weights sum to 1, so the bias too — on the 20³ grid (8× fewer
        voxels) and upsamples their 6 channels instead of the decoder's 16, in fp32 by :func:`resize_trilinear`."""
        hq, hr, hw = self.head_quality, self.head_rotation, self.head_width
        merged = _conv(hq.in_channels, 6, hq.kernel_size[0])
        with torch.no_grad():
            merged.weight.copy_(torch.cat([hq.weight, hr.weight, hw.weight], 0))
            merged.bias.copy_(torch.cat([hq.bias, hr.bias, hw.bias], 0))
        self.heads_merged = merged
        del self.head_quality, self.head_rotation, self.head_width

    # ------------------------------------------------------------------ network
    def forward(self, batch: dict[str, Any]) -> dict[str, torch.Tensor]:
        """batch["tsdf"] (B, 1, R, R, R) float32 → quality_logit/quality (B, R, R, R), rotation (B, 4, R, R, R)
        (unit quaternions x, y, z, w, world frame), width (B, R, R, R) in voxels."""
        x = batch["tsdf"]
        w0 = self.decoder[0].weight  # (not the encoder's first: with one input channel both layouts test true)
        fmt = (torch.channels_last_3d if w0.is_contiguous(memory_format=torch.channels_last_3d) and not w0.is_contiguous()
               else torch.contiguous_format)  # the layout the convolutions run in (channels_last_3d on the fast path)
        sizes = []
        for conv in self.encoder:  # (the cast is a no-op unless the inference copy keeps a layer in fp32)
            sizes.append(x.shape[-3:])
            x = F.relu(conv(x.to(conv.weight.dtype, memory_format=fmt)))
        heads_first = (self.heads_merged is not None and self.heads_merged.kernel_size[0] == 1
                       and self.config.upsample == "trilinear")
        last = len(self.decoder) - 1
        for i, (conv, size) in enumerate(zip(self.decoder, reversed(sizes), strict=True)):
            x = F.relu(conv(x.to(conv.weight.dtype, memory_format=fmt)))
            if i == last and heads_first:  # heads on the coarse grid, then upsample their 6 channels (see above)
                h = self.heads_merged(x).to(torch.float32, memory_format=torch.contiguous_format)
                x = resize_trilinear(h, tuple(size))
            elif self.config.upsample == "trilinear":  # ~7x faster on CPU in channels-last layout
                x = F.interpolate(x.contiguous(memory_format=torch.channels_last_3d), size=tuple(size),
                                  mode="trilinear", align_corners=False).contiguous(memory_format=fmt)
            else:
                x = F.interpolate(x, size=tuple(size), mode="nearest")
        if heads_first:
            logit, r, width = x[:, 0], x[:, 1:5], x[:, 5]
        elif self.heads_merged is not None:
            h = self.heads_merged(x)
            logit, r, width = h[:, 0], h[:, 1:5], h[:, 5]
        else:
            logit, r, width = self.head_quality(x)[:, 0], self.head_rotation(x), self.head_width(x)[:, 0]
        rot = r * (r * r).sum(1, keepdim=True).clamp_min(1e-16).rsqrt()  # = F.normalize(r, dim=1), faster on CPU
        return {"quality_logit": logit, "quality": torch.sigmoid(logit), "rotation": rot, "width": width}

    # ------------------------------------------------------------------ samples
    def make_sample(self, record: SceneRecord, rng: np.random.Generator, train: bool) -> dict[str, np.ndarray]:
        """tsdf (1, R, R, R) float32; per labelled grasp (padded to ``max_grasps``): index (M, 3) int64 voxel,
        quat (M, 4) float32 world xyzw, width (M,) float32 voxels, label (M,) float32, valid (M,) float32."""
        c = self.config
        grid = record.tsdf
        R, vs = grid.resolution, float(grid.voxel_size)
        x = encode_tsdf(grid)
        g = record.labels.grasps
        pos = np.asarray(g.position, np.float64)
        rot = quat_to_matrix(g.quat_xyzw) if len(g) else np.zeros((0, 3, 3))
        label = np.asarray(g.success, bool)
        if train and c.augment_rotate:
            x, pos, rot = _rotate_about_grid_axis(x, pos, rot, grid, int(rng.integers(4)))
        table_z = -float(np.asarray(grid.origin)[2])  # the table top (world z = 0) above the grid's floor, m
        if train and c.augment_shift > 0:
            dz = int(rng.integers(-c.augment_shift, c.augment_shift + 1))
            if dz:
                x = shift_grid_z(x, dz, 0.0)
                pos = pos + np.array([0.0, 0.0, dz * vs])
                table_z += dz * vs
        ijk = np.floor((pos - np.asarray(grid.origin)) / vs).astype(np.int64)
        inside = np.all((ijk >= 0) & (ijk < R), axis=1)
        rows = np.flatnonzero(inside)
        if train:
            rows = rng.permutation(rows)
        # one label per voxel (positives win): conflicting targets in one voxel cannot be fitted
        rows = rows[np.argsort(~label[rows], kind="stable")]
        _, first = np.unique(np.ravel_multi_index(ijk[rows].T, (R, R, R)), return_index=True) if len(rows) \
            else (None, np.zeros(0, np.int64))
        rows = rows[np.sort(first)]
        pos_rows, neg_rows = rows[label[rows]], rows[~label[rows]]
        M = c.max_grasps
        M_lab = M - c.air_negatives  # label slots; the rest hold air negatives
        if c.balance and len(pos_rows):
            neg_rows = neg_rows[: len(pos_rows)]
        chosen = np.concatenate([pos_rows, neg_rows])
        if len(chosen) > M_lab:
            chosen = rng.choice(chosen, size=M_lab, replace=False) if train else chosen[:M_lab]
        n = len(chosen)
        out_idx = np.zeros((M, 3), np.int64)
        out_q = np.tile(np.array([0, 0, 0, 1], np.float32), (M, 1))
        out_w = np.zeros(M, np.float32)
        out_l = np.zeros(M, np.float32)
        valid = np.zeros(M, np.float32)
        if n:
            out_idx[:n] = ijk[chosen]
            out_q[:n] = matrix_to_quat(rot[chosen])
            out_w[:n] = np.asarray(g.width, np.float64)[chosen] / vs
            out_l[:n] = label[chosen]
            valid[:n] = 1.0
        air = air_voxels(x, vs, c, exclude=ijk[rows], rng=rng, count=min(c.air_negatives, M - n), table_z=table_z)
        if len(air):
            out_idx[n:n + len(air)] = air
            valid[n:n + len(air)] = 1.0  # label 0; orientation and width unsupervised (label-gated in the loss)
        return {"tsdf": x[None].astype(np.float32), "index": out_idx, "quat": out_q, "width": out_w,
                "label": out_l, "valid": valid}

    def record_fields(self) -> frozenset[str]:
        """What :meth:`make_sample` / :meth:`make_pair_sample` read: the TSDF and the grasp table."""
        return frozenset({"tsdf", "grasps"})

    @property
    def sampler(self) -> str:
        """``models.data`` sampler: ``"pairs"`` ((scene, grasp) items, :meth:`make_pair_sample`) or ``"scenes"``."""
        return self.config.sampler

    def make_pair_sample(self, record: SceneRecord, row: int, rng: np.random.Generator,
                         train: bool) -> dict[str, np.ndarray]:
        """The paper's sample: the TSDF and grasp ``row`` of ``record`` — tsdf (1, R, R, R) float32, index (1, 3)
        int64 voxel, quat (1, 4) float32 world xyzw, width (1,) float32 voxels, label (1,), valid (1,) float32
        (0 when the grasp centre lies outside the grid). Augmentation as :meth:`make_sample` (k·90° about the
        grid's vertical axis, a vertical shift), the shift limited so that the grasp stays inside the grid. No air
        negatives (``air_negatives`` applies to scene samples): the paper's pairs carry none, and the decoder's mask
        (``reach_out``) and between-the-fingers check keep the untrained air out of the proposals either way."""
        c = self.config
        grid = record.tsdf
        R, vs = grid.resolution, float(grid.voxel_size)
        x = encode_tsdf(grid)
        g = record.labels.grasps
        pos = np.asarray(g.position[row:row + 1], np.float64)
        rot = quat_to_matrix(g.quat_xyzw[row:row + 1])
        if train and c.augment_rotate:
            x, pos, rot = _rotate_about_grid_axis(x, pos, rot, grid, int(rng.integers(4)))
        if train and c.augment_shift > 0:
            kz = int(np.floor((pos[0, 2] - grid.origin[2]) / vs))
            lo, hi = max(-c.augment_shift, -kz), min(c.augment_shift, R - 1 - kz)
            dz = int(rng.integers(lo, hi + 1)) if lo <= hi else 0
            if dz:
                x = shift_grid_z(x, dz, 0.0)
                pos = pos + np.array([0.0, 0.0, dz * vs])
        ijk = np.floor((pos - np.asarray(grid.origin)) / vs).astype(np.int64)
        inside = bool(np.all((ijk >= 0) & (ijk < R)))
        return {"tsdf": x[None].astype(np.float32), "index": np.clip(ijk, 0, R - 1),
                "quat": matrix_to_quat(rot).astype(np.float32).reshape(1, 4),
                "width": np.array([float(g.width[row]) / vs], np.float32),
                "label": np.array([float(g.success[row])], np.float32), "valid": np.array([float(inside)], np.float32)}

    # ------------------------------------------------------------------ loss
    @staticmethod
    def _gather(volume: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        """volume (B, [C,] R, R, R), index (B, M, 3) → (B, M[, C])."""
        B = volume.shape[0]
        b = torch.arange(B, device=index.device)[:, None].expand(-1, index.shape[1])
        i, j, k = index.unbind(-1)
        if volume.dim() == 4:
            return volume[b, i, j, k]
        return volume.permute(0, 2, 3, 4, 1)[b, i, j, k]

    def loss(self, outputs: dict[str, torch.Tensor], batch: dict[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        """BCE(quality) + label · (symmetric quaternion loss + width_weight · width MSE), mean over valid grasps."""
        index, valid, label = batch["index"].long(), batch["valid"].float(), batch["label"].float()
        logit = self._gather(outputs["quality_logit"], index)
        rot = self._gather(outputs["rotation"], index)
        width = self._gather(outputs["width"], index)
        q1 = batch["quat"].float()
        q2 = symmetric_quat_torch(q1)
        l_rot = torch.minimum(1 - (rot * q1).sum(-1).abs(), 1 - (rot * q2).sum(-1).abs())
        l_w = (width - batch["width"].float()) ** 2
        bce = F.binary_cross_entropy_with_logits(logit, label, reduction="none")
        n = valid.sum().clamp_min(1.0)
        total = (valid * (bce + label * (l_rot + self.config.width_weight * l_w))).sum() / n
        with torch.no_grad():
            npos = (valid * label).sum().clamp_min(1.0)
            acc = (valid * ((logit > 0).float() == label).float()).sum() / n
            metrics = {"loss": float(total), "bce": float((valid * bce).sum() / n),
                       "rot": float((valid * label * l_rot).sum() / npos),
                       "width_mse": float((valid * label * l_w).sum() / npos), "accuracy": float(acc)}
        return total, metrics

    # ------------------------------------------------------------------ inference
    @torch.no_grad()
    def predict(self, obs: Observation, precision: str | None = "auto") -> Predictions:
        """Grasps from the TSDF; ``precision`` auto | fp32 | bf16 | fp16 (``models.precision``), recorded in provenance."""
        if obs.tsdf is None:
            raise ValueError("vgn needs a TSDF grid in the observation (Observation.tsdf is None)")
        x = torch.from_numpy(encode_tsdf(obs.tsdf))[None, None].to(self._device())
        out = self.infer({"tsdf": x}, precision)
        g = decode(out["quality"][0].cpu().numpy(), out["rotation"][0].cpu().numpy(), out["width"][0].cpu().numpy(),
                   obs.tsdf, self.config)
        g = drop_closing_on_air(g, obs, self.config.closing_points, preset(self.config.gripper))
        return self.with_provenance(Predictions(grasps=g))

    def target_maps(self, sample: dict[str, np.ndarray], radius: int = 2) -> dict[str, np.ndarray]:
        """Perfect network outputs for a sample: quality 1 in a (2r+1)³ cube around each positive voxel.

        quality (R, R, R), rotation (4, R, R, R), width (R, R, R) voxels — the inputs of :func:`decode`.
        """
        R = sample["tsdf"].shape[-1]
        q = np.zeros((R, R, R), np.float32)
        rot = np.zeros((4, R, R, R), np.float32)
        rot[3] = 1.0
        w = np.zeros((R, R, R), np.float32)
        for n in np.flatnonzero((sample["valid"] > 0) & (sample["label"] > 0)):
            lo = np.maximum(sample["index"][n] - radius, 0)
            hi = np.minimum(sample["index"][n] + radius + 1, R)
            sl = tuple(slice(a, b) for a, b in zip(lo, hi, strict=True))
            q[sl] = 1.0
            rot[(slice(None),) + sl] = sample["quat"][n][:, None, None, None]
            w[sl] = sample["width"][n]
        return {"quality": q, "rotation": rot, "width": w}


def decode(quality: np.ndarray, rotation: np.ndarray, width: np.ndarray, grid: TSDFGrid,
           config: VGNConfig) -> GraspPredictions:
    """VGN post-processing → grasps in the project frame, world coordinates, sorted by score.

    quality (R, R, R) in [0, 1]; rotation (4, R, R, R) quaternions xyzw; width (R, R, R) voxels.
    Steps: Gaussian smoothing (σ = ``smooth_sigma``), the centre mask (:func:`grasp_centre_mask`), width range,
    threshold ε, max-filter NMS (``nms_size``), voxel centre → world, and (``min_between`` > 0) only grasps whose
    closing region holds observed object voxels (:func:`between_fingers_counts`).
    """
    from scipy import ndimage

    c = config
    vs = float(grid.voxel_size)
    q = ndimage.gaussian_filter(quality.astype(np.float64), sigma=c.smooth_sigma, mode="nearest") \
        if c.smooth_sigma > 0 else quality.astype(np.float64)
    keep = grasp_centre_mask(grid, c)
    R = q.shape[-1]
    z = np.asarray(grid.origin)[2] + (np.arange(R) + 0.5) * vs
    keep = keep & (z >= c.min_height)[None, None, :]
    q = np.where(keep, q, 0.0)
    q = np.where((width >= c.min_width / vs) & (width <= c.max_width / vs), q, 0.0)
    peaks = (q >= c.quality_threshold) & (q > 0)
    if c.nms_size > 1:
        peaks &= q == ndimage.maximum_filter(q, size=c.nms_size)
    ijk = np.argwhere(peaks)
    if len(ijk) == 0:
        return GraspPredictions.empty()
    score = q[tuple(ijk.T)]
    order = np.argsort(-score, kind="stable")
    ijk, score = ijk[order], score[order]
    position = np.asarray(grid.origin) + (ijk + 0.5) * vs
    quat = canonical_quat(rotation[(slice(None),) + tuple(ijk.T)].T.astype(np.float64))
    keep = np.ones(len(ijk), bool)
    if c.min_between > 0:  # a grasp whose closing region holds no observed object closes on air: drop it
        keep = between_fingers_counts(grid, position, quat, c.gripper) >= c.min_between
    sel = np.flatnonzero(keep)[: c.max_predictions]
    return GraspPredictions(position=position[sel], quat_xyzw=quat[sel], width=width[tuple(ijk[sel].T)] * vs,
                            score=score[sel])


def grasp_centre_mask(grid: TSDFGrid, config: VGNConfig) -> np.ndarray:
    """(R, R, R) bool: the voxels decoding may place a grasp centre in.

    ``mask="surface"`` (our centre convention): within ``max_width / 2`` of the observed surface band (|tsdf| < 0.5),
    and not in observed free space more than ``reach_out`` in front of every surface (``tsdf · truncation >
    reach_out``) — the air above and beside the objects, where no label's centre lies and a grasp closes on nothing.
    Unobserved voxels behind or under surfaces (the objects' insides) stay in.

    ``mask="vgn"``: the paper's rule on the paper's input (``factory.fusion.vgn_input``: 0 beyond the truncation):
    the dilation by 2 voxels of the band in front of the surface (0.5 < enc), blocked by the band behind it. It
    places VGN's TCP — the finger roots, ``root_to_centre`` (4.1 cm, Franka) behind our centre — so on our labels it
    keeps centres in front of the surface, where they close on air; kept for comparison only.
    """
    from scipy import ndimage

    c = config
    vs = float(grid.voxel_size)
    t, w = np.asarray(grid.tsdf), np.asarray(grid.weight)
    if c.mask == "vgn":
        from graspfactory.factory.fusion import vgn_input

        enc = vgn_input(grid)
        outside, inside = enc > 0.5, (enc > 1e-3) & (enc < 0.5)
        return ndimage.binary_dilation(outside, iterations=2, mask=~inside)
    surface = (w > 0) & (np.abs(t) < 0.5)
    if not surface.any():
        return surface
    it = max(1, math.ceil(c.max_width / 2.0 / vs))
    near = ndimage.binary_dilation(surface, iterations=it)
    trunc = float(grid.truncation) if grid.truncation > 0 else 4.0 * vs
    return near & ~((w > 0) & (t * trunc > c.reach_out))


def reach(gripper: str) -> float:
    """m: the farthest point of a gripper's closing region from its grasp centre (``models.closing.closing_box``):
    an object farther than this from a centre lies between the fingers of no grasp centred there (Franka 5.8 cm)."""
    half, c = closing_box(preset(gripper))
    return float(np.linalg.norm(np.abs(c) + half))


def _rotate_about_grid_axis(x: np.ndarray, pos: np.ndarray, rot: np.ndarray, grid, k: int
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Turn an encoded grid ``x`` (R, R, R) and its grasps (pos (N, 3) m world, rot (N, 3, 3)) by ``k`` quarter turns
    about the grid's vertical centre axis (the training augmentation); ``k`` = 0 returns them unchanged."""
    if not k:
        return x, pos, rot
    centre = np.asarray(grid.origin) + grid.resolution * float(grid.voxel_size) / 2.0
    Rz = rotz(k * np.pi / 2)
    return rot90_grid(x, k), (pos - centre) @ Rz.T + centre, Rz @ rot


def air_voxels(x: np.ndarray, voxel_size: float, config: VGNConfig, *, exclude: np.ndarray, rng: np.random.Generator,
               count: int, table_z: float = 0.0) -> np.ndarray:
    """(≤ count, 3) int64 voxel indices of air near the scene where a grasp closes on nothing, in an encoded grid
    ``x`` (:func:`encode_tsdf`, (R, R, R), floor at z = 0 of the grid, the table top ``table_z`` m above it):
    observed free space (tsdf > 0) within ``max_width / 2`` of the surface band (where ``mask="surface"`` reaches) that
    is either clear air (tsdf >= 0.98, at least the truncation in front of every observed surface) or farther than the
    gripper's :func:`reach` from every observed object voxel (surface band or just behind it, above the table) — the
    bare table's neighbourhood, which a wide mask reaches too; not a voxel of ``exclude`` ((K, 3) labelled voxels);
    drawn without replacement by ``rng``. Empty when ``count`` is 0 or there is none."""
    if count <= 0:
        return np.zeros((0, 3), np.int64)
    from scipy import ndimage

    surface = (x > 0.25) & (x < 0.75)  # |tsdf| < 0.5, observed
    if not surface.any():
        return np.zeros((0, 3), np.int64)
    it = max(1, math.ceil(config.max_width / 2.0 / voxel_size))
    R = x.shape[2]
    z = (np.arange(R) + 0.5) * voxel_size
    # object voxels: at the observed surface or behind it (tsdf < 0.1), above the table top (not the table slab)
    obj = (x > 0.0) & (x < 0.55) & (z > table_z + 0.003)[None, None, :]
    far = ndimage.distance_transform_edt(~obj) * voxel_size > reach(config.gripper) if obj.any() \
        else np.ones_like(obj)
    near = (x > 0.5) & ndimage.binary_dilation(surface, iterations=it)
    ex = np.asarray(exclude, np.int64).reshape(-1, 3)
    if len(ex):
        near[tuple(ex.T)] = False
    # half from each kind (clear air is most of the grid; the air by the bare table is a thin layer)
    kinds = [np.flatnonzero(near & far & (x < 0.99)), np.flatnonzero(near & (x >= 0.99))]
    picks, left = [], count
    for j, flat in enumerate(kinds):
        want = left if j == len(kinds) - 1 else min(len(flat), count // 2)
        if want and len(flat):
            picks.append(rng.choice(flat, size=min(want, len(flat)), replace=False))
            left -= len(picks[-1])
    if not picks:
        return np.zeros((0, 3), np.int64)
    pick = np.concatenate(picks)
    return np.stack(np.unravel_index(np.sort(pick), x.shape), axis=1).astype(np.int64)


def between_fingers_counts(grid: TSDFGrid, position: np.ndarray, quat_xyzw: np.ndarray, gripper: str) -> np.ndarray:
    """(N,) int64: samples of each grasp's closing region (``models.closing.closing_box``, a lattice at most one
    voxel apart along each axis) that fall in an observed object voxel — at most 5 mm in front of the surface or
    behind it within the truncation, farther above the table top (z = 0) than from that surface, so not the table's
    own band — of ``grid``. 0: nothing observed between the fingers. Grid look-ups only (no KD-tree): well under a
    millisecond for a few dozen grasps at 40³."""
    N = len(position)
    if N == 0:
        return np.zeros(0, np.int64)
    vs = float(grid.voxel_size)
    t, w = np.asarray(grid.tsdf), np.asarray(grid.weight)
    trunc = max(float(grid.truncation), 1e-9)
    occ = (w > 0) & (t < 0.005 / trunc) & (t > -1.0)
    # not the table: a voxel whose nearest observed surface (|tsdf| · truncation away) may be the table top is no
    # object voxel — the table's own surface band reaches up to half a voxel above z = 0 + TABLE_MARGIN, and a
    # lattice sample there would count a grasp that closes on the bare table as holding something (issue 30)
    zc = np.asarray(grid.origin, np.float64)[2] + (np.arange(occ.shape[2]) + 0.5) * vs
    occ &= (zc[None, None, :] - np.abs(t) * trunc) > TABLE_MARGIN
    half, c0 = closing_box(preset(gripper))
    axes = [np.linspace(-h, h, max(2, int(np.ceil(2 * h / vs)) + 1)) for h in half]
    local = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3) + c0  # (S, 3) grasp frame
    R = quat_to_matrix(np.asarray(quat_xyzw, np.float64))
    pts = np.asarray(position, np.float64)[:, None, :] + np.einsum("nij,sj->nsi", R, local)  # (N, S, 3) world
    ijk = np.floor((pts - np.asarray(grid.origin, np.float64)) / vs).astype(np.int64)
    Rg = occ.shape[0]
    inside = np.all((ijk >= 0) & (ijk < Rg), axis=-1) & (pts[..., 2] > TABLE_MARGIN)
    hit = np.zeros(inside.shape, bool)
    hit[inside] = occ[tuple(ijk[inside].T)]
    return hit.sum(axis=1).astype(np.int64)


def build_vgn(config: str | dict | VGNConfig = "lite") -> VGN:
    return VGN(resolve_config(VGNConfig, config, PRESETS))
