"""Contact-GraspNet prediction heads (shared by Contact-GraspNet and Contact-GraspTransformer).

Four point-wise branches on (B, M, C) features, each Linear → BN → ReLU → Dropout → Linear (CGN's
1×1 Conv1d heads; CGT paper table 1): contact-confidence logit (1), z1 (3), z2 (3), width-bin logits.
z1, z2 go through Gram–Schmidt to the unit baseline b and approach a.
"""

from __future__ import annotations

import torch
from torch import nn

from graspfactory.models.pointnet2.modules import BatchNormLast

from .geometry import gram_schmidt


def _branch(cin: int, hidden: int, cout: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(nn.Linear(cin, hidden, bias=False), BatchNormLast(hidden), nn.ReLU(inplace=True),
                         nn.Dropout(dropout), nn.Linear(hidden, cout))


class ContactHeads(nn.Module):
    def __init__(self, in_channels: int, hidden: int, num_bins: int, conf_dropout: float = 0.5,
                 dir_dropout: float = 0.3, width_dropout: float = 0.3) -> None:
        super().__init__()
        self.conf = _branch(in_channels, hidden, 1, conf_dropout)
        self.z1 = _branch(in_channels, hidden, 3, dir_dropout)
        self.z2 = _branch(in_channels, hidden, 3, dir_dropout)
        self.width = _branch(in_channels, hidden, num_bins, width_dropout)

    def forward(self, f: torch.Tensor) -> dict[str, torch.Tensor]:
        """f (B, M, C) → logit (B, M), b (B, M, 3), a (B, M, 3), width_logits (B, M, num_bins)."""
        b, a = gram_schmidt(self.z1(f), self.z2(f))
        return {"logit": self.conf(f).squeeze(-1), "b": b, "a": a, "width_logits": self.width(f)}
