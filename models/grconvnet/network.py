"""The generative residual convolutional network of GR-ConvNet (Kumra et al., IROS 2020, "grconvnet3").

Stem: conv 9×9 (C_in → c) then two 4×4 stride-2 convs (c → 2c → 4c), each conv + BN + ReLU;
five residual blocks at 4c (conv3-BN-ReLU-conv3-BN + identity); decoder ConvTranspose 4×4 s2
(4c → 2c), ConvTranspose 4×4 s2 (2c → c), ConvTranspose 9×9 s1 (c → c), BN + ReLU after the first
two; four heads Conv2d k = 2 (S + 1 → S): quality, cos 2θ, sin 2θ, width. Dropout before the heads.
Any input size S divisible by 4 (224 in the paper). c = 32 with RGB-D input has 1,900,900 parameters.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class ResidualBlock(nn.Module):
    def __init__(self, ch: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(ch, ch, 3, padding=1)
        self.bn1 = nn.BatchNorm2d(ch)
        self.conv2 = nn.Conv2d(ch, ch, 3, padding=1)
        self.bn2 = nn.BatchNorm2d(ch)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        return x + self.bn2(self.conv2(y))


class GenerativeResnet(nn.Module):
    """(B, C_in, S, S) → four maps (B, S, S): quality, cos 2θ, sin 2θ, width (linear outputs)."""

    def __init__(self, in_channels: int, channels: int = 32, num_residual: int = 5, dropout: float = 0.1) -> None:
        super().__init__()
        c = channels
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, c, 9, padding=4), nn.BatchNorm2d(c), nn.ReLU(inplace=True),
            nn.Conv2d(c, 2 * c, 4, stride=2, padding=1), nn.BatchNorm2d(2 * c), nn.ReLU(inplace=True),
            nn.Conv2d(2 * c, 4 * c, 4, stride=2, padding=1), nn.BatchNorm2d(4 * c), nn.ReLU(inplace=True),
        )
        self.body = nn.Sequential(*[ResidualBlock(4 * c) for _ in range(num_residual)])
        self.decoder = nn.Sequential(
            nn.ConvTranspose2d(4 * c, 2 * c, 4, stride=2, padding=1, output_padding=1), nn.BatchNorm2d(2 * c),
            nn.ReLU(inplace=True),
            nn.ConvTranspose2d(2 * c, c, 4, stride=2, padding=2, output_padding=1), nn.BatchNorm2d(c),
            nn.ReLU(inplace=True),
            nn.ConvTranspose2d(c, c, 9, stride=1, padding=4),
        )
        self.dropout = nn.Dropout(p=dropout) if dropout > 0 else nn.Identity()
        self.heads = nn.ModuleList([nn.Conv2d(c, 1, 2) for _ in range(4)])
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
                nn.init.xavier_uniform_(m.weight, gain=1)

    def inference_form(self) -> InferenceResnet:
        """This network (eval statistics) as an :class:`InferenceResnet` with the same outputs."""
        return InferenceResnet(self)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        if x.shape[-1] % 4 or x.shape[-2] % 4:
            raise ValueError(f"GR-ConvNet needs image sides divisible by 4, got {tuple(x.shape[-2:])}")
        y = self.decoder(self.body(self.stem(x)))
        y = self.dropout(y)
        q, cos, sin, width = (h(y)[:, 0] for h in self.heads)
        return {"quality": q, "cos": cos, "sin": sin, "width": width}


def _transposed_as_conv(ct: nn.ConvTranspose2d) -> nn.Conv2d:
    """A stride-1 ConvTranspose2d as the Conv2d it equals: weight (C_in, C_out, k, k) → (C_out, C_in, k, k)
    flipped in both spatial axes, padding k − 1 − p."""
    if tuple(ct.stride) != (1, 1) or tuple(ct.output_padding) != (0, 0) or ct.groups != 1 or tuple(ct.dilation) != (1, 1):
        raise ValueError("only stride-1 transposed convolutions without output padding equal a plain convolution")
    k = ct.kernel_size
    conv = nn.Conv2d(ct.in_channels, ct.out_channels, k, padding=(k[0] - 1 - ct.padding[0], k[1] - 1 - ct.padding[1]),
                     bias=ct.bias is not None)
    with torch.no_grad():
        conv.weight.copy_(ct.weight.transpose(0, 1).flip(-1, -2))
        if ct.bias is not None:
            conv.bias.copy_(ct.bias)
    return conv


def compose_convs(first: nn.Conv2d, second: nn.Conv2d) -> nn.Conv2d:
    """``second(first(x))`` as one convolution, exact up to float rounding, for two linear stride-1 convolutions
    with nothing between them and no padding on the second (its input is ``first``'s full output).

    second(first(x))[j] = Σ_b w₂[b]·(Σ_a w₁[a]·x_p[j + a + b] + b₁) + b₂, so the kernel is the full 2-D
    convolution of the two kernels, summed over the middle channels: W[o, i] = Σ_m w₂[o, m] ∗ w₁[m, i]
    (size k₁ + k₂ − 1, ``first``'s padding), and the bias b₂ + Σ_{m, b} w₂[o, m, b]·b₁[m]. Computed in float64
    from the given weights. Raises ``ValueError`` for strides, dilations, groups or padding it cannot express."""
    for c in (first, second):
        if tuple(c.stride) != (1, 1) or tuple(c.dilation) != (1, 1) or c.groups != 1 or c.padding_mode != "zeros" \
                or isinstance(c.padding, str):
            raise ValueError("compose_convs takes stride-1 convolutions with dilation 1, groups 1 and numeric zero padding")
    if tuple(second.padding) != (0, 0) or second.in_channels != first.out_channels:
        raise ValueError("compose_convs: the second convolution must read the first's output without padding")
    w1, w2 = first.weight.detach().double(), second.weight.detach().double()  # (M, I, k1, k1), (O, M, k2, k2)
    # full convolution: conv_transpose2d(input (I, M, k1, k1), weight (M, O, k2, k2)) → (I, O, k1 + k2 − 1, ...)
    w = F.conv_transpose2d(w1.transpose(0, 1), w2.transpose(0, 1)).transpose(0, 1)
    b = torch.zeros(second.out_channels, dtype=torch.float64)
    if second.bias is not None:
        b += second.bias.detach().double()
    if first.bias is not None:
        b += (w2.sum((2, 3)) @ first.bias.detach().double())
    conv = nn.Conv2d(first.in_channels, second.out_channels, tuple(w.shape[-2:]), padding=tuple(first.padding))
    with torch.no_grad():
        conv.weight.copy_(w.to(first.weight.dtype))
        conv.bias.copy_(b.to(first.weight.dtype))
    return conv


class SubpixelConvTranspose2d(nn.Module):
    """A ConvTranspose2d of stride s and kernel k (k divisible by s, output_padding ≤ padding) as one plain
    convolution + pixel shuffle + crop, with an optional fused activation: inference only.

    Output row o of the transposed convolution is z[o + p] of its unpadded form z[s·m + r] =
    Σ_j x[m − j]·w[r + s·j] (j < t = k / s): per output phase r a t-tap convolution of x padded by t − 1.
    The s² phases become the channels of one convolution (channel (r_y·s + r_x)·C_out + c), which oneDNN
    runs as a dense convolution instead of the transposed kernel (several times faster in bf16 here; same
    FLOPs as the transposed convolution's useful ones); each phase is then copied once into its rows and
    columns of the cropped output, in channels-last order (faster than ``F.pixel_shuffle`` there, and no
    second copy for the crop).
    """

    def __init__(self, ct: nn.ConvTranspose2d, act: str = "none") -> None:
        super().__init__()
        from graspfactory.models.fused_ops import FusedConv2d

        s, k = ct.stride[0], ct.kernel_size[0]
        p, op = ct.padding[0], ct.output_padding[0]
        if tuple(ct.stride) != (s, s) or tuple(ct.kernel_size) != (k, k) or tuple(ct.padding) != (p, p) \
                or tuple(ct.output_padding) != (op, op) or k % s or op > p or ct.groups != 1 \
                or tuple(ct.dilation) != (1, 1):
            raise ValueError("SubpixelConvTranspose2d takes square transposed convolutions with kernel divisible "
                             "by the stride, output_padding <= padding, groups 1, dilation 1")
        t = k // s
        w = ct.weight.detach()  # (C_in, C_out, k, k)
        cin, cout = w.shape[:2]
        # taps a, b < t read x[m − (t − 1) + a]: kernel index r + s·(t − 1 − a)
        idx = torch.arange(t - 1, -1, -1)
        phases = [w[:, :, ry + s * idx][:, :, :, rx + s * idx] for ry in range(s) for rx in range(s)]
        wc = torch.stack(phases, 0)  # (s², C_in, C_out, t, t) → (s²·C_out, C_in, t, t), channel phase·C_out + c
        wc = wc.transpose(1, 2).reshape(s * s * cout, cin, t, t)
        conv = nn.Conv2d(cin, cout * s * s, t, padding=t - 1, bias=ct.bias is not None)
        with torch.no_grad():
            conv.weight.copy_(wc)
            if ct.bias is not None:
                conv.bias.copy_(ct.bias.detach().repeat(s * s))
        self.conv = FusedConv2d(conv, act)
        self.stride, self.kernel, self.padding, self.output_padding = s, k, p, op

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, _, H, W = x.shape
        s, k, p, op = self.stride, self.kernel, self.padding, self.output_padding
        y = self.conv(x)  # (B, s²·C, h, w), h = H + t − 1
        h, w, c = y.shape[-2], y.shape[-1], y.shape[1] // (s * s)
        Ho, Wo = (H - 1) * s - 2 * p + k + op, (W - 1) * s - 2 * p + k + op
        phases = y.permute(0, 2, 3, 1).reshape(B, h, w, s, s, c)  # a view when y is channels_last
        out = torch.empty(B, Ho, Wo, c, dtype=y.dtype, device=y.device)
        # output row o = s·m + r − p of phase r = (o + p) mod s: each phase copied once, straight into the crop
        for ry in range(s):
            oy = (ry - p) % s
            my, ny = (oy + p - ry) // s, len(range(oy, Ho, s))
            for rx in range(s):
                ox = (rx - p) % s
                mx, nx = (ox + p - rx) // s, len(range(ox, Wo, s))
                out[:, oy::s, ox::s].copy_(phases[:, my:my + ny, mx:mx + nx, ry, rx])
        z = out.permute(0, 3, 1, 2)  # (B, C, Ho, Wo) in channels_last memory
        cl = x.is_contiguous(memory_format=torch.channels_last) and not x.is_contiguous()
        return z if cl else z.contiguous()


class InferenceResnet(nn.Module):
    """:class:`GenerativeResnet` rewritten for inference (same outputs up to float rounding).

    Every BatchNorm folded into the convolution before it (eval statistics); ReLUs and the residual blocks'
    identity adds fused into the convolutions (``models.fused_ops``: oneDNN post-ops on CPU); the two stride-2
    transposed convolutions as sub-pixel convolutions (:class:`SubpixelConvTranspose2d`); the last 9×9 stride-1
    transposed convolution as the plain convolution it equals, composed with the four 1-channel 2×2 heads
    (nothing nonlinear lies between them at eval) into one 10×10 convolution to 4 channels (:func:`compose_convs`).
    Built by :meth:`GenerativeResnet.inference_form`; no training (the weights do not require grad).
    """

    def __init__(self, net: GenerativeResnet) -> None:
        super().__init__()
        from graspfactory.models.fused_ops import FusedConv2d
        from graspfactory.models.precision import fold_batchnorm

        s, d = net.stem, net.decoder
        self.stem = nn.ModuleList([FusedConv2d(fold_batchnorm(s[i], s[i + 1]), "relu") for i in (0, 3, 6)])
        self.body = nn.ModuleList([nn.ModuleList([FusedConv2d(fold_batchnorm(b.conv1, b.bn1), "relu"),
                                                  FusedConv2d(fold_batchnorm(b.conv2, b.bn2), "none")])
                                   for b in net.body])
        self.up = nn.ModuleList([SubpixelConvTranspose2d(fold_batchnorm(d[i], d[i + 1]), "relu") for i in (0, 3)])
        h0 = net.heads[0]
        heads = nn.Conv2d(h0.in_channels, len(net.heads), h0.kernel_size, bias=True)
        with torch.no_grad():
            heads.weight.copy_(torch.cat([h.weight for h in net.heads], 0))
            heads.bias.copy_(torch.cat([h.bias for h in net.heads], 0))
        # the last (linear) 9×9 convolution, the (eval: identity) dropout and the 2×2 heads: one 10×10 convolution
        # to 4 channels (1.3 instead of 8.5 GFLOP at 224²; the same function)
        self.heads = FusedConv2d(compose_convs(_transposed_as_conv(d[6]), heads), "none")
        self.requires_grad_(False)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """(B, C_in, S, S) → quality, cos, sin, width (B, S, S), as :meth:`GenerativeResnet.forward`."""
        if x.shape[-1] % 4 or x.shape[-2] % 4:
            raise ValueError(f"GR-ConvNet needs image sides divisible by 4, got {tuple(x.shape[-2:])}")
        for conv in self.stem:
            x = conv(x)
        for conv1, conv2 in self.body:
            x = conv2(conv1(x), residual=x)  # the identity added in the kernel
        for up in self.up:
            x = up(x)
        y = self.heads(x).contiguous()  # (B, 4, S, S): each map a contiguous plane
        return {"quality": y[:, 0], "cos": y[:, 1], "sin": y[:, 2], "width": y[:, 3]}
