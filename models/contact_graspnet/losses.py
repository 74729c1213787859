"""Contact-GraspNet losses (formats.md §2): top-k confidence BCE, binned width BCE, symmetric ADD-S."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .geometry import control_points, grasp_frames, width_to_bins


def topk_bce(logit: torch.Tensor, label: torch.Tensor, k: int) -> torch.Tensor:
    """Mean of the k largest per-point BCE terms of each sample. logit, label (B, M)."""
    per = F.binary_cross_entropy_with_logits(logit, label, reduction="none")
    k = max(1, min(k, per.shape[1]))
    return per.topk(k, dim=1).values.mean()


def width_loss(width_logits: torch.Tensor, width: torch.Tensor, pos: torch.Tensor, bin_weights: torch.Tensor,
               max_width: float) -> torch.Tensor:
    """Sigmoid BCE against the multi-hot bin of the label width, weighted per bin, mean over bins, summed
    over positive points and divided by their count (at least 1)."""
    tgt = width_to_bins(width, width_logits.shape[-1], max_width)
    per = F.binary_cross_entropy_with_logits(width_logits, tgt, reduction="none") * bin_weights
    return (per.mean(-1) * pos).sum() / pos.sum().clamp_min(1.0)


def adds_loss(xyz: torch.Tensor, b_pred: torch.Tensor, a_pred: torch.Tensor, w_pred: torch.Tensor, score: torch.Tensor,
              b_gt: torch.Tensor, a_gt: torch.Tensor, w_gt: torch.Tensor, pos: torch.Tensor,
              depth: float = 0.0) -> torch.Tensor:
    """Symmetric ADD-S, pred → gt (CGN ``pred_grasps_adds``).

    For every positive point the predicted grasp's five control points are compared with the GT grasps of
    all positive points of the same sample (both finger orders): d = min_j sqrt(Σ_k |p_k − g_jk|²).
    The result is weighted by the predicted confidence ``score`` (B, M), summed over positives and divided
    by their count. xyz, b, a, b_gt, a_gt (B, M, 3); w_pred, w_gt, pos (B, M).
    """
    B, M, _ = xyz.shape
    posb = pos.bool()
    total = xyz.new_zeros(())
    for b in range(B):  # only positive rows enter the sum and the min: a P × P problem per sample, P ≪ M
        sel = torch.nonzero(posb[b]).squeeze(1)
        if sel.numel() == 0:
            continue
        Rp, tp = grasp_frames(xyz[b, sel], b_pred[b, sel], a_pred[b, sel], w_pred[b, sel], depth)
        Rg, tg = grasp_frames(xyz[b, sel], b_gt[b, sel], a_gt[b, sel], w_gt[b, sel], depth)
        pp = control_points(Rp, tp).reshape(-1, 15)
        g1 = control_points(Rg, tg).reshape(-1, 15)
        g2 = control_points(Rg, tg, symmetric=True).reshape(-1, 15)
        dmin = torch.minimum(torch.cdist(pp, g1), torch.cdist(pp, g2)).min(-1).values
        total = total + (score[b, sel] * dmin).sum()
    return total / pos.sum().clamp_min(1.0)


def cosine_loss(v: torch.Tensor, v_gt: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
    """(1 − cos) averaged over positives."""
    return ((1.0 - (v * v_gt).sum(-1)) * pos).sum() / pos.sum().clamp_min(1.0)
