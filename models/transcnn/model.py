"""Trans-CNN (Niu et al., Appl. Sci. 2023, 13(17), 9655): a ViT-style transformer, the feature fusion
bridge, then GR-ConvNet.

* Patch embedding: the image (C, S, S) cut into P × P patches (P = 7 in the paper), each projected to
  D (a stride-P convolution) plus a learned position embedding.
* L transformer blocks with post-norm as the paper's eq. (6): x' = LN(MHA(x) + x), x'' = LN(FFN(x') + x');
  MHA via ``scaled_dot_product_attention``; FFN = Linear(D, M) – GELU – Linear(M, D).
* Feature fusion bridge: a Linear D → P²·C per token, each token's output placed back at its patch
  position → a (C, S, S) map of the input's resolution and channel count (the paper's Fig. 4).
* GR-ConvNet (``GenerativeResnet``) on that map → quality, cos 2θ, sin 2θ, width. Smooth-L1 loss.

Paper configurations (its Table 1): P / hidden D / MLP M / layers L = 7/256/512/{3, 6, 9}, 7/512/1024/9,
7/1024/2048/6, 16/1024/2048/6. ``full`` = 7/256/512/6 with the 2-D Gaussian quality labels (97.7 % on
Cornell in its Table 4) on RGB at 224 px; change ``layers`` / ``hidden`` / ``mlp`` with ``--set``.

Three-stage training (paper §5.1) through ``TrainConfig.stages``, e.g. ``"cnn:0.25,transformer:0.25,end_to_end:0.5"``:
``cnn`` trains GR-ConvNet alone on the raw image (transformer and bridge bypassed and frozen);
``transformer`` freezes GR-ConvNet (BN statistics too) and trains transformer + bridge;
``end_to_end`` trains everything. The current stage is saved in checkpoints.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from graspfactory.models.config import resolve_config
from graspfactory.models.grconvnet.model import INPUT_CHANNELS, PlanarConfig, PlanarGraspModel
from graspfactory.models.grconvnet.network import GenerativeResnet

STAGES = ("cnn", "transformer", "end_to_end")


@dataclass(frozen=True)
class TransCNNConfig(PlanarConfig):
    """Trans-CNN. Defaults = the paper's 7/256/512/6 configuration on RGB, 224 px, Gaussian labels."""

    input: str = "rgb"
    gaussian_quality: bool = True
    patch: int = 7
    hidden: int = 256
    mlp: int = 512
    layers: int = 6
    heads: int = 4
    attn_dropout: float = 0.0
    # GR-ConvNet part
    channels: int = 32
    num_residual: int = 5
    dropout: float = 0.1


PRESETS = {
    "full": TransCNNConfig(),
    "lite": TransCNNConfig(input_size=84, hidden=64, mlp=128, layers=2, heads=2, channels=16, dropout=0.0,
                           peak_min_distance=7),
}


class ScaledDotProductAttention(nn.Module):
    """softmax(q kᵀ / √d) v by ``F.scaled_dot_product_attention`` (a module so that profilers and the
    per-layer latency table see it): q, k, v (B, H, N, d) → (B, H, N, d). No parameters."""

    def forward(self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, dropout_p: float = 0.0) -> torch.Tensor:
        return F.scaled_dot_product_attention(q, k, v, dropout_p=dropout_p)


class TransformerBlock(nn.Module):
    """Post-norm block: x' = LN(MHA(x) + x); x'' = LN(FFN(x') + x'). Tokens (B, N, D)."""

    def __init__(self, dim: int, mlp: int, heads: int, attn_dropout: float = 0.0) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"hidden size {dim} is not divisible by the number of heads {heads}")
        self.heads = heads
        self.attn_dropout = attn_dropout
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.norm1 = nn.LayerNorm(dim)
        self.ffn = nn.Sequential(nn.Linear(dim, mlp), nn.GELU(), nn.Linear(mlp, dim))
        self.norm2 = nn.LayerNorm(dim)
        self.sdpa = ScaledDotProductAttention()

    def attention(self, x: torch.Tensor) -> torch.Tensor:
        B, N, D = x.shape
        q, k, v = self.qkv(x).reshape(B, N, 3, self.heads, D // self.heads).permute(2, 0, 3, 1, 4)
        y = self.sdpa(q, k, v, dropout_p=self.attn_dropout if self.training else 0.0)
        return self.proj(y.transpose(1, 2).reshape(B, N, D))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.norm1(self.attention(x) + x)
        return self.norm2(self.ffn(x) + x)

    def inference_form(self) -> InferenceBlock:
        """This block (eval) with the residual adds and the GELU fused into its linear layers."""
        return InferenceBlock(self)


class InferenceBlock(nn.Module):
    """:class:`TransformerBlock` for inference (same result up to float rounding): qkv, the output projection
    + residual add, FFN-in + GELU and FFN-out + residual add each one oneDNN kernel on CPU (``models.fused_ops``);
    the attention reads q, k, v as strided views of the qkv output and writes (B, N, H, d), so the head merge
    is a view. Tokens (B, N, D)."""

    def __init__(self, blk: TransformerBlock) -> None:
        super().__init__()
        from graspfactory.models.fused_ops import FusedLinear

        self.heads = blk.heads
        self.qkv, self.proj = FusedLinear(blk.qkv), FusedLinear(blk.proj)
        self.fc1, self.fc2 = FusedLinear(blk.ffn[0], "gelu"), FusedLinear(blk.ffn[2])
        self.norm1, self.norm2, self.sdpa = blk.norm1, blk.norm2, ScaledDotProductAttention()
        self.requires_grad_(False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, N, D = x.shape
        q, k, v = self.qkv(x).reshape(B, N, 3, self.heads, D // self.heads).permute(2, 0, 3, 1, 4)
        y = self.sdpa(q, k, v).transpose(1, 2).reshape(B, N, D)
        x = self.norm1(self.proj(y, residual=x))
        return self.norm2(self.fc2(self.fc1(x), residual=x))


def fold_patches(tokens: torch.Tensor, channels: int, grid: int, patch: int, channels_last: bool = False) -> torch.Tensor:
    """Bridge layout: tokens (B, g·g, C·P·P), row-major over patches, features ordered (C, P, P) as
    ``F.unfold`` orders them → image (B, C, g·P, g·P) with each token's features at its patch.

    channels_last : return the image in ``torch.channels_last`` memory (one copy straight into the layout
    the following convolutions run in, instead of a contiguous copy they would convert again)."""
    B = tokens.shape[0]
    y = tokens.reshape(B, grid, grid, channels, patch, patch)
    if channels_last:  # (B, g, P, g, P, C) → (B, S, S, C) contiguous, viewed as (B, C, S, S)
        return y.permute(0, 1, 4, 2, 5, 3).reshape(B, grid * patch, grid * patch, channels).permute(0, 3, 1, 2)
    return y.permute(0, 3, 1, 4, 2, 5).reshape(B, channels, grid * patch, grid * patch)


class TransformerFront(nn.Module):
    """Patch embedding + transformer blocks + feature fusion bridge: (B, C, S, S) → (B, C, S, S)."""

    def __init__(self, in_channels: int, size: int, patch: int, hidden: int, mlp: int, layers: int, heads: int,
                 attn_dropout: float = 0.0) -> None:
        super().__init__()
        if size % patch:
            raise ValueError(f"input size {size} is not divisible by the patch size {patch}")
        self.patch, self.grid, self.channels = patch, size // patch, in_channels
        self.embed = nn.Conv2d(in_channels, hidden, patch, stride=patch)
        self.pos = nn.Parameter(torch.zeros(1, self.grid * self.grid, hidden))
        nn.init.trunc_normal_(self.pos, std=0.02)
        self.blocks = nn.ModuleList([TransformerBlock(hidden, mlp, heads, attn_dropout) for _ in range(layers)])
        self.bridge = nn.Linear(hidden, patch * patch * in_channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, C, H, W = x.shape
        g, p = self.grid, self.patch
        if H != g * p or W != g * p:
            raise ValueError(f"Trans-CNN was built for {g * p}² px inputs, got {H}×{W}")
        t = self.embed(x).flatten(2).transpose(1, 2) + self.pos  # a view when x is channels_last
        for blk in self.blocks:
            t = blk(t)
        cl = self.embed.weight.is_contiguous(memory_format=torch.channels_last) and not self.embed.weight.is_contiguous()
        return fold_patches(self.bridge(t), C, g, p, channels_last=cl)

    def inference_form(self) -> InferenceFront:
        """This front (eval) as an :class:`InferenceFront` with the same output."""
        return InferenceFront(self)


class InferenceFront(nn.Module):
    """:class:`TransformerFront` for inference (same result up to float rounding), built by
    :meth:`TransformerFront.inference_form`: (B, C, S, S) → (B, C, S, S) in channels_last memory.

    * patch embedding as one linear layer on the patches (a stride-P convolution with a P × P kernel is a
      matrix product with each patch's C·P·P values), its weight columns ordered (P, P, C) so the patches are
      read straight out of a channels_last image, with the position embedding added in the kernel;
    * the blocks as :class:`InferenceBlock`;
    * the bridge's weight rows ordered (P, P, C) instead of ``F.unfold``'s (C, P, P), so the fold back to the
      image copies runs of P·C values (a row of a patch, all channels) instead of single pixels' C values.
    """

    def __init__(self, front: TransformerFront) -> None:
        super().__init__()
        from graspfactory.models.fused_ops import FusedLinear

        p, c = front.patch, front.channels
        self.patch, self.grid, self.channels = p, front.grid, c
        emb = nn.Linear(c * p * p, front.embed.out_channels)
        bridge = nn.Linear(front.bridge.in_features, front.bridge.out_features)
        with torch.no_grad():  # conv weight (D, C, P, P) → (D, P·P·C); bridge rows (C, P, P) → (P, P, C)
            emb.weight.copy_(front.embed.weight.permute(0, 2, 3, 1).reshape(emb.weight.shape))
            emb.bias.copy_(front.embed.bias)
            bridge.weight.copy_(front.bridge.weight.reshape(c, p, p, -1).permute(1, 2, 0, 3).reshape(bridge.weight.shape))
            bridge.bias.copy_(front.bridge.bias.reshape(c, p, p).permute(1, 2, 0).reshape(-1))
        self.embed, self.bridge = FusedLinear(emb), FusedLinear(bridge)
        self.pos = nn.Parameter(front.pos.detach().clone(), requires_grad=False)
        self.blocks = nn.ModuleList([b if isinstance(b, InferenceBlock) else b.inference_form() for b in front.blocks])
        self.requires_grad_(False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, C, H, W = x.shape
        g, p = self.grid, self.patch
        if H != g * p or W != g * p or C != self.channels:
            raise ValueError(f"Trans-CNN was built for {self.channels}×{g * p}² inputs, got {C}×{H}×{W}")
        patches = x.permute(0, 2, 3, 1).reshape(B, g, p, g, p, C).transpose(2, 3).reshape(B, g * g, p * p * C)
        t = self.embed(patches, residual=self.pos if B == 1 else self.pos.expand(B, -1, -1).contiguous())
        for blk in self.blocks:
            t = blk(t)
        y = self.bridge(t).reshape(B, g, g, p, p * C).transpose(2, 3)  # (B, g, P, g, P·C)
        return y.reshape(B, H, W, C).permute(0, 3, 1, 2)  # channels_last (B, C, S, S)


class TransCNN(PlanarGraspModel):
    name = "transcnn"

    def __init__(self, config: TransCNNConfig) -> None:
        super().__init__()
        self.config = config
        self._check()
        c = config
        cin = INPUT_CHANNELS[c.input]
        self.front = TransformerFront(cin, c.input_size, c.patch, c.hidden, c.mlp, c.layers, c.heads, c.attn_dropout)
        self.net = GenerativeResnet(cin, c.channels, c.num_residual, c.dropout)
        self.stage = "end_to_end"

    def set_stage(self, stage: str) -> None:
        """Select the training stage (``cnn``, ``transformer`` or ``end_to_end``): sets ``requires_grad``."""
        if stage not in STAGES:
            raise ValueError(f"unknown Trans-CNN training stage {stage!r}; known: {', '.join(STAGES)}")
        self.stage = stage
        for p in self.front.parameters():
            p.requires_grad_(stage != "cnn")
        for p in self.net.parameters():
            p.requires_grad_(stage != "transformer")
        self.train(self.training)

    def train(self, mode: bool = True) -> TransCNN:
        super().train(mode)
        if mode and getattr(self, "stage", "end_to_end") == "transformer":
            self.net.eval()  # frozen CNN: keep its BatchNorm statistics
        return self

    def net_forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        return self.net(x if self.stage == "cnn" else self.front(x))

    def fuse_for_inference(self) -> None:
        """On the inference copy only: GR-ConvNet → its InferenceResnet, the transformer front → its
        :class:`InferenceFront` (see ``models.precision.FastInference.uses_inference_copy``)."""
        super().fuse_for_inference()
        self.front = self.front.inference_form()


def build_transcnn(config: str | dict | TransCNNConfig = "lite") -> TransCNN:
    return TransCNN(resolve_config(TransCNNConfig, config, PRESETS))
