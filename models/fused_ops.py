"""Fused inference ops: a convolution or linear layer with its activation / residual add in one kernel.

On CPU tensors (bf16 or fp32, oneDNN available) these call oneDNN's post-op fusion
(``torch.ops.mkldnn._convolution_pointwise`` / ``_linear_pointwise``, the kernels ``torch.compile``'s CPU
back end emits), which write the activated output once instead of running a separate ReLU / GELU / add
pass over a full-size tensor; anywhere else (CUDA, other dtypes) they run the plain ``torch.nn.functional``
ops, with the same result up to float rounding. Inference only: no autograd through the oneDNN ops.

Shapes as the ``torch.nn.functional`` counterparts: conv input (B, C, H, W) (channels_last is kept),
linear input (..., in_features).
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["ACTIVATIONS", "FusedConv2d", "FusedLinear", "conv2d_act", "linear_act", "linear_add", "pack_linear_weight"]

#: activations the fused ops take
ACTIVATIONS = ("none", "relu", "gelu")


def _onednn(*ts: torch.Tensor | None) -> bool:
    if not torch.backends.mkldnn.is_available() or torch.is_grad_enabled():
        return False
    return all(t is None or (t.device.type == "cpu" and t.dtype in (torch.bfloat16, torch.float32)
                             and t.dtype == ts[0].dtype) for t in ts)  # type: ignore[union-attr]


def _act(y: torch.Tensor, act: str) -> torch.Tensor:
    if act == "relu":
        return torch.relu_(y)
    if act == "gelu":
        return F.gelu(y)
    if act != "none":
        raise ValueError(f"activation {act!r}: allowed values {list(ACTIVATIONS)}")
    return y


def conv2d_act(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, stride: tuple[int, int],
               padding: tuple[int, int], act: str = "none", residual: torch.Tensor | None = None) -> torch.Tensor:
    """act(conv2d(x) [+ residual]): x (B, C_in, H, W), weight (C_out, C_in, kh, kw), residual (B, C_out, H', W')."""
    if _onednn(x, weight, bias, residual):
        C = torch.ops.mkldnn._convolution_pointwise
        if residual is None:
            return C(x, weight, bias, list(padding), list(stride), [1, 1], 1, act, [], "")
        return C.binary(x, residual, weight, bias, list(padding), list(stride), [1, 1], 1, "add", None,
                        None if act == "none" else act, [], None)
    y = F.conv2d(x, weight, bias, stride, padding)
    return _act(y if residual is None else y + residual, act)


def linear_act(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, act: str = "none",
               packed: torch.Tensor | None = None) -> torch.Tensor:
    """act(x Wᵀ + b); ``gelu`` is the exact (erf) GELU, as ``nn.GELU()``. ``packed``: ``weight`` pre-reordered
    by :func:`pack_linear_weight` (used on the oneDNN path only)."""
    if _onednn(x, weight, bias):
        w = weight if packed is None else packed
        return torch.ops.mkldnn._linear_pointwise(x, w, bias, act, [], "none" if act == "gelu" else "")
    return _act(F.linear(x, weight, bias), act)


def linear_add(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, residual: torch.Tensor,
               packed: torch.Tensor | None = None) -> torch.Tensor:
    """residual + x Wᵀ + b (a residual connection fused into the linear layer); ``packed`` as :func:`linear_act`."""
    if _onednn(x, weight, bias, residual) and residual.is_contiguous():
        w = weight if packed is None else packed
        return torch.ops.mkldnn._linear_pointwise.binary(x, residual, w, bias, "add")
    return residual + F.linear(x, weight, bias)


def pack_linear_weight(weight: torch.Tensor, rows: int) -> torch.Tensor | None:
    """``weight`` (out, in) reordered once into oneDNN's blocked layout for a matmul of ``rows`` input rows (an
    opaque ``torch._mkldnn`` tensor that ``_linear_pointwise`` takes instead of the plain weight: it then skips
    the per-call repacking, about 10 % of a 1024 × 256 × 768 bf16 linear here), or None where oneDNN does not run
    (no oneDNN, not a CPU bf16 / fp32 tensor) or cannot reorder it."""
    if not _onednn(weight) or weight.dim() != 2:
        return None
    try:
        return torch.ops.mkldnn._reorder_linear_weight(weight.detach(), rows)
    except (RuntimeError, AttributeError):
        return None


class FusedConv2d(nn.Module):
    """Inference form of Conv2d (+ folded BatchNorm) + activation (+ a residual added before it).

    Built from a ``nn.Conv2d`` (groups 1, dilation 1, zero padding); ``forward(x, residual=None)``.
    """

    def __init__(self, conv: nn.Conv2d, act: str = "none") -> None:
        super().__init__()
        if conv.groups != 1 or tuple(conv.dilation) != (1, 1) or conv.padding_mode != "zeros" \
                or isinstance(conv.padding, str):
            raise ValueError("FusedConv2d takes convolutions with groups 1, dilation 1 and numeric zero padding")
        if act not in ACTIVATIONS:
            raise ValueError(f"FusedConv2d activation {act!r}: allowed values {list(ACTIVATIONS)}")
        self.weight = nn.Parameter(conv.weight.detach().clone(), requires_grad=False)
        self.bias = None if conv.bias is None else nn.Parameter(conv.bias.detach().clone(), requires_grad=False)
        self.stride, self.padding, self.act = tuple(conv.stride), tuple(conv.padding), act

    def forward(self, x: torch.Tensor, residual: torch.Tensor | None = None) -> torch.Tensor:
        return conv2d_act(x, self.weight, self.bias, self.stride, self.padding, self.act, residual)  # type: ignore[arg-type]

    def extra_repr(self) -> str:
        return f"{tuple(self.weight.shape)}, stride={self.stride}, padding={self.padding}, act={self.act}"


class FusedLinear(nn.Module):
    """Inference form of Linear + activation, or of ``residual + Linear(x)`` (``forward(x, residual)``).

    Built from a ``nn.Linear``; x (..., in_features) → (..., out_features). On the oneDNN path the weight is
    reordered once into oneDNN's blocked layout (:func:`pack_linear_weight`) at the first call and kept until the
    weight (storage, in-place version, dtype) or the number of input rows changes; the packed copy is a plain
    attribute, not a parameter (``state_dict``, ``.to()`` and ``deepcopy`` see only ``weight`` and ``bias``).
    """

    def __init__(self, linear: nn.Linear, act: str = "none") -> None:
        super().__init__()
        if act not in ACTIVATIONS:
            raise ValueError(f"FusedLinear activation {act!r}: allowed values {list(ACTIVATIONS)}")
        self.weight = nn.Parameter(linear.weight.detach().clone(), requires_grad=False)
        self.bias = None if linear.bias is None else nn.Parameter(linear.bias.detach().clone(), requires_grad=False)
        self.act = act
        self._packed: tuple[tuple, torch.Tensor | None] | None = None

    def packed_weight(self, x: torch.Tensor) -> torch.Tensor | None:
        """The oneDNN-packed weight for inputs like ``x`` (None where the plain weight is used)."""
        if not _onednn(x, self.weight, self.bias):
            return None
        w = self.weight
        key = (w.data_ptr(), w._version, w.dtype, x.numel() // max(1, x.shape[-1]))
        if self._packed is None or self._packed[0] != key:
            self._packed = (key, pack_linear_weight(w, key[3]))
        return self._packed[1]

    def __deepcopy__(self, memo: dict) -> FusedLinear:
        new = FusedLinear.__new__(FusedLinear)
        memo[id(self)] = new
        for k, v in self.__dict__.items():
            new.__dict__[k] = None if k == "_packed" else copy.deepcopy(v, memo)
        return new

    def forward(self, x: torch.Tensor, residual: torch.Tensor | None = None) -> torch.Tensor:
        packed = self.packed_weight(x)
        if residual is not None:
            if self.act != "none":
                raise ValueError("FusedLinear: a residual add takes no activation")
            return linear_add(x, self.weight, self.bias, residual, packed)
        return linear_act(x, self.weight, self.bias, self.act, packed)

    def extra_repr(self) -> str:
        return f"{self.weight.shape[1]} -> {self.weight.shape[0]}, act={self.act}"
