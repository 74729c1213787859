"""Inference rewrites equal the networks they replace: fused oneDNN ops, BatchNorm folding, sub-pixel
transposed convolutions, composed convolutions, GR-ConvNet's InferenceResnet, Trans-CNN's fused blocks and
front, pre-packed linear weights, the inference copies."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from graspfactory.models.fused_ops import FusedConv2d, FusedLinear, conv2d_act, linear_act, linear_add
from graspfactory.models.grconvnet.network import (
    GenerativeResnet,
    InferenceResnet,
    SubpixelConvTranspose2d,
    compose_convs,
)
from graspfactory.models.precision import fold_batchnorm

torch.set_num_threads(1)


def _randomise_bn(net: nn.Module, seed: int = 0) -> None:
    g = torch.Generator().manual_seed(seed)
    for m in net.modules():
        if isinstance(m, nn.modules.batchnorm._BatchNorm):
            n = m.num_features
            m.running_mean.copy_(torch.rand(n, generator=g) * 0.4 - 0.2)
            m.running_var.copy_(torch.rand(n, generator=g) * 1.5 + 0.5)
            m.weight.data.copy_(torch.rand(n, generator=g) + 0.5)
            m.bias.data.copy_(torch.rand(n, generator=g) * 0.2 - 0.1)


@pytest.mark.parametrize("act", ["none", "relu", "gelu"])
def test_fused_linear_and_conv_equal_the_plain_ops(act):
    g = torch.Generator().manual_seed(1)
    x, w, b, r = (torch.randn(2, 7, 16, generator=g), torch.randn(12, 16, generator=g), torch.randn(12, generator=g),
                  torch.randn(2, 7, 12, generator=g))
    plain = {"none": lambda y: y, "relu": F.relu, "gelu": F.gelu}[act](F.linear(x, w, b))
    with torch.no_grad():  # oneDNN post-op path on CPU
        assert torch.allclose(linear_act(x, w, b, act), plain, atol=1e-5)
        assert torch.allclose(linear_add(x, w[:12], b, r), r + F.linear(x, w, b), atol=1e-5)
    assert torch.allclose(linear_act(x, w, b, act), plain, atol=1e-6)  # autograd on: plain torch ops
    if act == "gelu":
        return
    xc, wc, bc = torch.randn(1, 5, 11, 13, generator=g), torch.randn(6, 5, 3, 3, generator=g), torch.randn(6, generator=g)
    ref = F.conv2d(xc, wc, bc, (2, 1), (1, 2))
    ref = F.relu(ref) if act == "relu" else ref
    with torch.no_grad():
        got = conv2d_act(xc.contiguous(memory_format=torch.channels_last), wc, bc, (2, 1), (1, 2), act)
        assert torch.allclose(got, ref, atol=1e-5)
        res = torch.randn_like(ref)
        assert torch.allclose(conv2d_act(xc, wc, bc, (2, 1), (1, 2), act, residual=res),
                              (F.relu if act == "relu" else (lambda y: y))(F.conv2d(xc, wc, bc, (2, 1), (1, 2)) + res),
                              atol=1e-5)
    with pytest.raises(ValueError, match=r"allowed values \['none', 'relu', 'gelu'\]"):
        FusedConv2d(nn.Conv2d(2, 2, 3), "tanh")
    lin = nn.Linear(16, 12)
    with torch.no_grad():
        assert torch.allclose(FusedLinear(lin, act)(x), {"none": lambda y: y, "relu": F.relu, "gelu": F.gelu}[act](lin(x)),
                              atol=1e-5)
        assert torch.allclose(FusedLinear(lin)(x, residual=r), r + lin(x), atol=1e-5)


@pytest.mark.parametrize("transposed", [False, True])
def test_batchnorm_folds_into_the_convolution(transposed):
    torch.manual_seed(0)
    conv = (nn.ConvTranspose2d(4, 6, 4, stride=2, padding=1) if transposed else nn.Conv2d(4, 6, 3, padding=1))
    bn = nn.BatchNorm2d(6)
    _randomise_bn(bn)
    x = torch.randn(2, 4, 9, 9)
    with torch.no_grad():
        ref = bn.eval()(conv(x))
        assert torch.allclose(fold_batchnorm(conv, bn)(x), ref, atol=1e-5)


@pytest.mark.parametrize("cin,cout,k,s,p,op,h,w", [(6, 4, 4, 2, 1, 1, 7, 8),   # GR-ConvNet decoder 0
                                                   (5, 3, 4, 2, 2, 1, 9, 6),   # GR-ConvNet decoder 1
                                                   (3, 2, 6, 3, 2, 0, 5, 7), (2, 3, 2, 2, 0, 0, 4, 3)])
def test_subpixel_form_equals_the_transposed_convolution(cin, cout, k, s, p, op, h, w):
    torch.manual_seed(0)
    ct = nn.ConvTranspose2d(cin, cout, k, stride=s, padding=p, output_padding=op)
    x = torch.randn(2, cin, h, w)
    with torch.no_grad():
        ref = ct(x)
        got = SubpixelConvTranspose2d(ct)(x)
        got_cl = SubpixelConvTranspose2d(ct, "relu")(x.contiguous(memory_format=torch.channels_last))
    assert got.shape == ref.shape == ((2, cout, (h - 1) * s - 2 * p + k + op, (w - 1) * s - 2 * p + k + op))
    assert torch.allclose(got, ref, atol=1e-5)
    assert torch.allclose(got_cl, F.relu(ref), atol=1e-5) and got_cl.is_contiguous(memory_format=torch.channels_last)


def test_subpixel_form_rejects_what_it_cannot_express():
    with pytest.raises(ValueError, match="kernel divisible by the stride"):
        SubpixelConvTranspose2d(nn.ConvTranspose2d(2, 2, 3, stride=2))
    with pytest.raises(ValueError, match="output_padding <= padding"):
        SubpixelConvTranspose2d(nn.ConvTranspose2d(2, 2, 4, stride=2, padding=0, output_padding=1))


def test_inference_resnet_equals_the_eval_network():
    torch.manual_seed(0)
    net = GenerativeResnet(4, 8, num_residual=2, dropout=0.1)
    _randomise_bn(net)
    net.eval()
    x = torch.randn(2, 4, 32, 32)
    with torch.no_grad():
        ref = net(x)
        fast = net.inference_form()
        assert isinstance(fast, InferenceResnet) and not any(p.requires_grad for p in fast.parameters())
        got = fast(x)
        got_cl = fast(x.contiguous(memory_format=torch.channels_last))
    for k in ("quality", "cos", "sin", "width"):
        assert got[k].shape == ref[k].shape == (2, 32, 32)
        assert torch.allclose(got[k], ref[k], atol=1e-4), (k, (got[k] - ref[k]).abs().max())
        assert torch.allclose(got_cl[k], ref[k], atol=1e-4)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in fast.modules())


def test_transcnn_inference_blocks_equal_the_layer_path():
    from graspfactory.models.transcnn.model import InferenceBlock, TransformerFront

    torch.manual_seed(0)
    front = TransformerFront(3, 28, 7, 32, 64, 2, 4).eval()
    x = torch.randn(2, 3, 28, 28)
    with torch.no_grad():
        ref = front(x)
        front.blocks = nn.ModuleList([b.inference_form() for b in front.blocks])
        assert all(isinstance(b, InferenceBlock) for b in front.blocks)
        got = front(x)
        cl = front(x.contiguous(memory_format=torch.channels_last))
    assert torch.allclose(got, ref, atol=1e-5), (got - ref).abs().max()
    assert torch.allclose(cl, ref, atol=1e-5)


@pytest.mark.parametrize("name", ["grconvnet", "transcnn"])
def test_inference_copies_are_cached_per_plan_rebuilt_after_training_and_leave_the_model_alone(name):
    from graspfactory.models.registry import build_model

    torch.manual_seed(0)
    m = build_model(name, "lite")
    C = {"depth": 1, "rgb": 3, "rgbd": 4}[m.config.input]
    x = torch.rand(1, C, m.config.input_size, m.config.input_size)
    with torch.no_grad():
        truth = m.eval()({"image": x})  # the trained model's own forward, no rewrites
    ref = m.infer({"image": x}, "fp32")
    fast = m.infer({"image": x}, "bf16")
    bf_plan, fp_plan = m.precision_plan("bf16"), m.precision_plan("fp32")
    copy1, copy32 = m.inference_copy(bf_plan), m.inference_copy(fp_plan)
    assert copy1 is not copy32 and copy1 is not m and copy32 is not m
    assert all(p.dtype == torch.bfloat16 for p in copy1.parameters())
    assert all(p.dtype == torch.float32 for p in copy32.parameters())
    assert all(p.dtype == torch.float32 for p in m.parameters())  # the trained model stays fp32
    for k in ref:
        assert fast[k].dtype == torch.float32
        assert torch.allclose(ref[k], truth[k], atol=1e-5), (k, (ref[k] - truth[k]).abs().max())  # fp32 copy = model
        assert torch.allclose(fast[k], ref[k], atol=0.05), (k, (fast[k] - ref[k]).abs().max())
    m.infer({"image": x}, "bf16")
    m.infer({"image": x}, "fp32")
    assert m.inference_copy(bf_plan) is copy1 and m.inference_copy(fp_plan) is copy32  # one cached copy per plan
    with torch.no_grad():  # an in-place update (as an optimizer step) must reach the next prediction
        m.net.heads[0].bias.add_(1.0)
    after, after32 = m.infer({"image": x}, "bf16"), m.infer({"image": x}, "fp32")
    assert m.inference_copy(bf_plan) is not copy1 and m.inference_copy(fp_plan) is not copy32
    assert np.isclose(float((after["quality"] - fast["quality"]).mean()), 1.0, atol=0.02)
    assert np.isclose(float((after32["quality"] - ref["quality"]).mean()), 1.0, atol=1e-4)


def test_vgn_merged_heads_equal_the_three_heads():
    import copy

    from graspfactory.models.registry import build_model

    torch.manual_seed(0)
    m = build_model("vgn", "lite").eval()
    x = torch.rand(1, 1, 40, 40, 40) * 2 - 1
    fused = copy.deepcopy(m)
    fused.fuse_for_inference()
    assert fused.heads_merged is not None and not hasattr(fused, "head_quality")
    with torch.no_grad():
        ref, got = m({"tsdf": x}), fused({"tsdf": x})
    for k in ref:
        assert torch.allclose(got[k], ref[k], atol=1e-5), k
    bf = m.infer({"tsdf": x}, "bf16")  # the bf16 inference copy (merged heads, channels_last_3d)
    assert torch.allclose(bf["quality"], ref["quality"], atol=0.02)


def test_fold_patches_straight_into_channels_last():
    from graspfactory.models.transcnn.model import fold_patches

    t = torch.randn(2, 16, 3 * 7 * 7)
    a, b = fold_patches(t, 3, 4, 7), fold_patches(t, 3, 4, 7, channels_last=True)
    assert torch.equal(a, b) and b.shape == (2, 3, 28, 28) and b.is_contiguous(memory_format=torch.channels_last)


@pytest.mark.parametrize("k1, p1, k2, bias", [(9, 4, 2, True), (3, 1, 1, False), (3, 0, 3, True), (5, 2, 2, False)])
def test_composed_convolution_equals_the_two(k1, p1, k2, bias):
    torch.manual_seed(0)
    first, second = nn.Conv2d(5, 6, k1, padding=p1, bias=bias), nn.Conv2d(6, 3, k2, bias=True)
    x = torch.randn(2, 5, 13, 11)
    both = compose_convs(first, second)
    assert both.kernel_size == (k1 + k2 - 1,) * 2 and both.padding == (p1, p1) and both.out_channels == 3
    with torch.no_grad():
        ref, got = second(first(x)), both(x)
    assert got.shape == ref.shape
    assert torch.allclose(got, ref, atol=1e-5), (got - ref).abs().max()


def test_composed_convolution_rejects_what_it_cannot_express():
    with pytest.raises(ValueError, match="without padding"):
        compose_convs(nn.Conv2d(2, 3, 3), nn.Conv2d(3, 1, 2, padding=1))
    with pytest.raises(ValueError, match="stride-1"):
        compose_convs(nn.Conv2d(2, 3, 3, stride=2), nn.Conv2d(3, 1, 2))
    with pytest.raises(ValueError, match="without padding"):
        compose_convs(nn.Conv2d(2, 3, 3), nn.Conv2d(4, 1, 2))


@pytest.mark.parametrize("batch", [1, 2])
def test_transcnn_inference_front_equals_the_layer_front(batch):
    from graspfactory.models.transcnn.model import InferenceFront, TransformerFront

    torch.manual_seed(0)
    front = TransformerFront(3, 28, 7, 32, 64, 2, 4).eval()
    x = torch.randn(batch, 3, 28, 28)
    with torch.no_grad():
        ref = front(x)
        fast = front.inference_form()
        assert isinstance(fast, InferenceFront) and not any(p.requires_grad for p in fast.parameters())
        got, cl = fast(x), fast(x.contiguous(memory_format=torch.channels_last))
    assert got.shape == ref.shape == (batch, 3, 28, 28) and got.is_contiguous(memory_format=torch.channels_last)
    assert torch.allclose(got, ref, atol=1e-5), (got - ref).abs().max()
    assert torch.allclose(cl, ref, atol=1e-5)
    with pytest.raises(ValueError, match="built for 3×28²"):
        fast(torch.randn(1, 3, 21, 21))


def test_fused_linear_packs_its_weight_once_and_repacks_after_an_update():
    import copy

    torch.manual_seed(0)
    lin = nn.Linear(64, 48).to(torch.bfloat16)
    f = FusedLinear(lin, "relu")
    x = torch.randn(3, 10, 64).to(torch.bfloat16)
    with torch.no_grad():
        ref = F.relu(F.linear(x.float(), lin.weight.float(), lin.bias.float()))
        got = f(x)
        assert torch.allclose(got.float(), ref, atol=0.05, rtol=0.02)
        if torch.backends.mkldnn.is_available():  # packed once, reused while the weight stays the same
            packed = f._packed
            assert packed is not None and packed[1] is not None and packed[1].is_mkldnn
            f(x)
            assert f._packed is packed
        f.weight.mul_(2.0)  # in place (version bump): repacked, and the result follows the new weight
        assert torch.allclose(f(x).float(), F.relu(2 * F.linear(x.float(), lin.weight.float()) + lin.bias.float()),
                              atol=0.1, rtol=0.02)
        g = copy.deepcopy(f)
        assert g._packed is None and set(g.state_dict()) == {"weight", "bias"}
        assert torch.equal(g(x), f(x))
    assert torch.allclose(f(x.float().to(torch.bfloat16)).float(), f(x).float())  # grad on: plain torch path


@pytest.mark.parametrize("shape, size", [((2, 6, 5, 7, 4), (10, 14, 8)), ((1, 3, 20, 20, 20), (40, 40, 40)),
                                         ((1, 2, 5, 6, 7), (11, 6, 3)), ((1, 1, 1, 3, 2), (4, 5, 2))])
def test_resize_trilinear_equals_interpolate(shape, size):
    """Up, down, odd and unchanged axis sizes: the three matrix products = ``F.interpolate`` (align_corners=False)."""
    from graspfactory.models.vgn.model import resize_trilinear

    x = torch.randn(*shape)
    ref = torch.nn.functional.interpolate(x, size=size, mode="trilinear", align_corners=False)
    got = resize_trilinear(x, size)
    assert got.shape == ref.shape and got.is_contiguous()
    assert torch.allclose(got, ref, atol=1e-6), (got - ref).abs().max()


def test_vgn_inference_copy_runs_heads_before_the_last_upsampling_and_keeps_the_first_conv_fp32():
    from graspfactory.models.registry import build_model

    torch.manual_seed(1)
    m = build_model("vgn", "lite").eval()
    x = torch.rand(1, 1, 40, 40, 40)
    bf = m.infer({"tsdf": x}, "bf16")
    net = m.inference_copy(m.precision_plan("bf16"))
    assert net.encoder[0].weight.dtype == torch.float32  # one input channel: fp32 kernel is the faster one
    assert net.encoder[1].weight.dtype == net.heads_merged.weight.dtype == torch.bfloat16
    ref = m.infer({"tsdf": x}, "fp32")
    assert all(bf[k].shape == ref[k].shape for k in ref)
    assert torch.allclose(bf["quality"], ref["quality"], atol=0.02)
    assert torch.allclose(bf["rotation"].norm(dim=1), torch.ones(1, 40, 40, 40), atol=1e-5)
