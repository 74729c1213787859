"""The latency benchmark's FLOP counter counts the fused oneDNN ops and CPU attention exactly; its byte counter,
STREAM probe and roofline give the hand-computed answers on tiny cases; its per-layer table covers the network
that the fast path runs."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from graspfactory.benchmarks.perf.roofline import (
    attainable_gflops,
    byte_counter,
    flop_counter,
    layer_rows,
    stream_bandwidth,
)
from graspfactory.models.fused_ops import conv2d_act, linear_act, linear_add

torch.set_num_threads(1)


def _flops(fn) -> int:
    c = flop_counter()
    with torch.no_grad(), c:
        fn()
    return int(c.get_total_flops())


def test_flop_counter_counts_fused_ops_and_cpu_attention():
    x, w = torch.randn(1, 8, 16, 16), torch.randn(4, 8, 3, 3)
    conv = 2 * 16 * 16 * 4 * 8 * 9  # 2 · outputs · C_in · k²
    assert _flops(lambda: conv2d_act(x, w, None, (1, 1), (1, 1), "relu")) == conv
    assert _flops(lambda: conv2d_act(x, w, None, (1, 1), (1, 1), residual=torch.randn(1, 4, 16, 16))) == conv
    assert _flops(lambda: linear_act(torch.randn(5, 7, 8), torch.randn(6, 8), None, "gelu")) == 2 * 35 * 6 * 8
    assert _flops(lambda: linear_add(torch.randn(5, 8), torch.randn(6, 8), None, torch.randn(5, 6))) == 2 * 5 * 6 * 8
    q = torch.randn(1, 2, 10, 4)
    assert _flops(lambda: F.scaled_dot_product_attention(q, q, q)) == 4 * 2 * 10 * 10 * 4  # q kᵀ and p v


def _bytes(fn) -> tuple[int, int]:
    c = byte_counter()
    with torch.no_grad(), c:
        fn()
    return c.read, c.written


def test_byte_counter_on_a_linear_a_conv_and_views():
    lin = torch.nn.Linear(8, 6)
    x = torch.randn(5, 8)
    # addmm(bias, x, Wᵀ): reads 6 + 5·8 + 8·6 floats, writes 5·6 (the transpose is a view: nothing)
    assert _bytes(lambda: lin(x)) == (4 * (6 + 40 + 48), 4 * 30)
    conv = torch.nn.Conv2d(2, 3, 3, padding=1)
    xc = torch.randn(1, 2, 5, 5)
    assert _bytes(lambda: conv(xc)) == (4 * (50 + 54 + 3), 4 * 75)  # input + weight + bias; output 3·5·5
    xb = xc.to(torch.bfloat16)
    assert _bytes(lambda: xb.view(2, 25).t()) == (0, 0)  # views move nothing
    assert _bytes(lambda: torch.ops.aten._unsafe_view(xb, [50])) == (0, 0)  # nor one the schema leaves unmarked
    assert _bytes(lambda: xb.permute(0, 2, 3, 1).contiguous()) == (2 * 50, 2 * 50)  # copy: 2 bytes each way
    y = torch.randn(4, 4)
    assert _bytes(lambda: y.add_(y)) == (4 * 16, 4 * 16)  # the same tensor read once, written once


def test_stream_probe_counts_its_traffic_and_the_roofline():
    r = stream_bandwidth(array_bytes=2 ** 20, repeats=2)
    assert r["array_mib"] == 1.0 and r["copy_bytes"] == 2 * 2 ** 20 and r["triad_bytes"] == 3 * 2 ** 20
    assert r["copy_gbs"] > 0 and r["triad_gbs"] > 0 and r["gbs"] == max(r["copy_gbs"], r["triad_gbs"])
    # 1 GFLOP over 100 MB is 10 FLOP/B: at 20 GB/s the memory bound is 200 GFLOP/s, under a 1000 GFLOP/s peak
    assert attainable_gflops(1e9, 1e8, 1000.0, 20.0) == pytest.approx(200.0)
    assert attainable_gflops(1e9, 1e6, 1000.0, 20.0) == pytest.approx(1000.0)  # 1000 FLOP/B: compute bound
    assert attainable_gflops(1e9, 1e8, float("nan"), 20.0) == pytest.approx(200.0)


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_layer_table_of_the_fast_path(precision):
    from graspfactory.models.registry import build_model

    torch.manual_seed(0)
    m = build_model("grconvnet", "lite")
    x = torch.rand(1, 1, m.config.input_size, m.config.input_size)
    rows = layer_rows(m, {"image": x}, precision, peak_gflops=100.0, rounds=2, bandwidth_gbs=10.0)
    layers = [r for r in rows if not r["layer"].startswith("(")]
    names = {r["layer"] for r in layers}
    # the inference copy of either precision: BatchNorm folded, heads merged, weights in the plan's dtype
    assert "net.heads" in names and not any(r["type"] == "BatchNorm2d" for r in layers)
    assert all(r["dtype"] == ("bfloat16" if precision == "bf16" else "float32") for r in layers)
    total = sum(r["gflop"] for r in layers)
    with m.inference(precision) as plan:
        net, inp, _ = m.inference_target(plan, {"image": x})
        c = flop_counter()
        with c:
            net(inp)
    assert total == pytest.approx(c.get_total_flops() / 1e9, rel=1e-6)  # every FLOP of the forward is in a layer
    assert rows[-3]["layer"].startswith("(sum") and rows[-2]["ms"] > 0
    size = 2 if precision == "bf16" else 4
    for r in layers:  # every layer reads at least its parameters and input and writes its output
        mod = dict(net.named_modules())[r["layer"]]
        params = sum(p.numel() for p in mod.parameters()) * size
        assert r["mbytes"] * 1e6 >= params + size * int(np.prod([int(d) for d in r["shape"].split("x")]))
        assert r["attainable_gflops"] <= 100.0 + 1e-9 and r["intensity"] == pytest.approx(r["gflop"] * 1e3 / r["mbytes"])
    assert rows[-2]["mbytes"] >= rows[-3]["mbytes"] > 0  # the whole forward moves what its layers do, and more
