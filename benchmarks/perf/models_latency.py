"""Per registered model, preset and precision: batch-1 forward latency against the machine's roofline.

For each (model, preset) — the ``full`` presets are the papers' input sizes — and each precision asked for
(``--precision fp32 auto`` by default; ``auto`` is what ``predict`` runs, see ``models.precision``), it prints:

* the resolved precision plan (fp32 / bf16 autocast, channels_last),
* forward latency (median and fastest of ``--repeats``) and full ``predict`` latency (forward + decoding),
* FLOPs of one forward (``torch.utils.flop_counter.FlopCounterMode``: matmuls, convolutions, attention) of the
  model (``GFLOP``) and of the network that runs (``exec``: the bf16 inference copy's rewrites, e.g. GR-ConvNet's
  last convolution composed with its heads, compute fewer), the achieved GFLOP/s (exec / fastest forward), the
  matmul peak of that precision measured in the same process (a 2048³ ``torch.mm`` in fp32, and in bf16 for
  bf16 rows; best of before and after the timings) and their ratio (``%peak``; ``eff%`` counts the model's FLOPs),
* the memory side of the roofline: the bytes one forward moves (:func:`op_bytes` over every op: each reads its
  tensor inputs — parameters and activations — and writes its outputs once, no reuse through the caches), the
  arithmetic intensity (FLOP per byte), the same process's STREAM copy / triad bandwidth over fp32 arrays
  beyond the last-level cache (:func:`stream_bandwidth`), the attainable GFLOP/s = min(peak, intensity ×
  bandwidth) and the achieved share of it (``%att``); the summary lines add the bandwidth from 4 MiB arrays
  (last-level cache) and the attainable GFLOP/s under it — the ceiling where a forward's working set stays
  cached, which the streaming byte count does not credit,
* optionally (``--train``) the training-step time at ``--batch``; peak RSS.

Inputs are analytic synthetic scenes (``factory.testing.scenes.synthetic_scene``: a 40³ TSDF, one 640 × 480 view
with f = 540 px, its cloud) turned into samples by each model's own ``make_sample``; point models sample their
configured ``num_points`` (CGN 20,000, SGSIN 15,000). ``--same-input`` (default on) adds a CGT row at
Contact-GraspNet's point count, the comparison the CGT paper makes.

The header names the CPU, its ISA flags (AMX / AVX-512-BF16 ...), torch's CPU capability and the load average
(before and after the run): on a shared machine medians are noisy, the fastest repeat is the better estimate
of the uncontended latency, and the table should be rerun when the load is lowest. Each (model, preset) runs
in a fresh subprocess so its peak RSS belongs to it. Usage::

    python benchmarks/perf/models_latency.py [--models vgn grconvnet] [--presets full] [--precision fp32 auto]
        [--repeats 20] [--threads 2] [--device cpu|cuda] [--train] [--layers] [--json out.json]

``--layers`` adds, per model and precision, a table of every leaf layer of the network that runs (the bf16
inference copy on the fast path): input shape, fastest time, FLOPs, GFLOP/s and share of the matmul peak,
bytes moved, intensity, attainable GFLOP/s and the share of it, then the sum over the layers and the remainder
between them — where a roofline gap comes from.

Goals (CPU with bf16 matrix units, 2 threads, batch 1, the papers' sizes; reported, never asserted):
GR-ConvNet ≤ 25 ms, Trans-CNN ≤ 25 ms, VGN ≤ 10 ms, Contact-GraspNet ≤ 400 ms at 20,000 points, CGT faster than
CGN on the same input, SGSIN predict ≤ 300 ms at 15k points; image / voxel networks ≥ 60 % of the measured
matmul peak of their precision.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import resource
import statistics
import sys
import time
from typing import Any

from graspfactory.benchmarks.evaluators.latency import matmul_gflops, time_calls

#: (model, preset) → (goal ms, "forward" | "predict")
GOALS_MS = {("vgn", "full"): (10.0, "forward"), ("grconvnet", "full"): (25.0, "forward"),
            ("transcnn", "full"): (25.0, "forward"), ("contact_graspnet", "full"): (400.0, "forward"),
            ("sgsin", "full"): (300.0, "predict")}
ROOFLINE_GOAL = 0.60  #: image / voxel networks: achieved / matmul peak of their precision


def _scene(kind: str):
    from graspfactory.factory.testing.scenes import BoxSpec, synthetic_scene

    boxes = [BoxSpec((0.05, 0.03, 0.06), (0.13, 0.15), 0.3), BoxSpec((0.04, 0.06, 0.04), (0.19, 0.18), -0.8),
             BoxSpec((0.03, 0.03, 0.08), (0.15, 0.09), 0.0)]
    return synthetic_scene(boxes, resolution=40, image_size=(640, 480), focal=540.0, tilt=0.3 if kind == "cloud" else 0.0)


def _times_ms(fn, repeats: int, warmup: int = 2, sync=lambda: None) -> list[float]:
    """Milliseconds of ``repeats`` calls after ``warmup`` (the latency evaluator's timer)."""
    return time_calls(fn, repeats, warmup, sync)


def matmul_peak_gflops(dtype_name: str, device: str = "cpu", n: int = 2048, repeats: int = 8) -> float:
    """Best GFLOP/s of an n³ ``torch.mm`` in ``dtype_name`` ("fp32" / "bf16" / "fp16") on ``device`` (the latency
    evaluator's GEMM probe, at the size that saturates this CPU)."""
    return matmul_gflops(dtype_name, n, repeats, device)


#: aten ops that allocate without touching memory (the op that fills the buffer is counted)
_ALLOC_OPS = frozenset({"empty", "empty_like", "empty_strided", "new_empty", "new_empty_strided", "resize_"})


def tensor_bytes(t: Any) -> int:
    """Bytes of the elements a tensor (view) holds: numel × element size (a view's, not its storage's)."""
    return int(t.numel()) * int(t.element_size())


def op_bytes(func: Any, args: tuple, kwargs: dict, out: Any) -> tuple[int, int]:
    """(bytes read, bytes written) of one aten / oneDNN op: every tensor argument read once (the same tensor
    passed twice counts once), every tensor output written once. The streaming model of a roofline: no reuse
    between ops through the caches. Views (outputs that alias an input without writing it) and allocations
    move nothing: (0, 0). ``copy_(dst, src)`` reads ``src`` and writes ``dst``; an in-place op (``add_``) reads
    its operands and writes its output; an op whose outputs all share an input's storage without the schema
    saying it writes (``_unsafe_view``) is a view too. A oneDNN-packed weight counts its numel × element size."""
    import torch
    from torch.utils._pytree import tree_leaves

    name = func.overloadpacket.__name__
    rets = func._schema.returns
    if name in _ALLOC_OPS or (rets and all(r.alias_info is not None and not r.alias_info.is_write for r in rets)):
        return 0, 0
    if name == "copy_":
        return tensor_bytes(args[1]), tensor_bytes(args[0])
    ins = [t for t in tree_leaves((args, {k: v for k, v in (kwargs or {}).items() if k != "out"}))
           if isinstance(t, torch.Tensor)]
    outs = [t for t in tree_leaves(out) if isinstance(t, torch.Tensor)]
    if outs and not func._schema.is_mutable:  # views the schema does not mark (``_unsafe_view``, ``_reshape_alias``)
        try:
            ptrs = {t.untyped_storage().data_ptr() for t in ins if not t.is_mkldnn}
            if all(not o.is_mkldnn and o.untyped_storage().data_ptr() in ptrs for o in outs):
                return 0, 0
        except RuntimeError:  # tensors without storage
            pass
    seen: set[int] = set()
    read = 0
    for t in ins:
        if id(t) not in seen:
            seen.add(id(t))
            read += tensor_bytes(t)
    return read, sum(tensor_bytes(t) for t in outs)


def byte_counter() -> Any:
    """A ``TorchDispatchMode`` that adds up :func:`op_bytes` over every op run inside it: ``.read``,
    ``.written`` (bytes) and ``.total`` (their sum)."""
    from torch.utils._python_dispatch import TorchDispatchMode

    class ByteCounter(TorchDispatchMode):
        def __init__(self) -> None:
            super().__init__()
            self.read = self.written = 0

        @property
        def total(self) -> int:
            return self.read + self.written

        def __torch_dispatch__(self, func, types, args=(), kwargs=None):  # noqa: ANN001
            kwargs = kwargs or {}
            out = func(*args, **kwargs)
            r, w = op_bytes(func, args, kwargs, out)
            self.read += r
            self.written += w
            return out

    return ByteCounter()


def cache_bytes() -> dict[int, int]:
    """Per cache level (1, 2, 3), the largest data / unified cache size of CPU 0 in bytes (Linux sysfs; empty
    elsewhere)."""
    import glob

    out: dict[int, int] = {}
    for d in glob.glob("/sys/devices/system/cpu/cpu0/cache/index*"):
        try:
            with open(f"{d}/level") as fh:
                level = int(fh.read())
            with open(f"{d}/type") as fh:
                if fh.read().strip() == "Instruction":
                    continue
            with open(f"{d}/size") as fh:
                txt = fh.read().strip()
        except (OSError, ValueError):
            continue
        mult = {"K": 1024, "M": 1024 ** 2, "G": 1024 ** 3}.get(txt[-1:], 1)
        size = int(txt[:-1] if txt[-1:] in "KMG" else txt) * mult
        out[level] = max(out.get(level, 0), size)
    return out


def stream_array_bytes() -> int:
    """STREAM array size: twice the last-level cache, at least 256 MiB, at most 1 GiB per array (fp32)."""
    llc = max(cache_bytes().values(), default=0)
    return int(min(max(2 * llc, 256 * 2 ** 20), 2 ** 30))


def stream_bandwidth(array_bytes: int | None = None, repeats: int = 4, device: str = "cpu") -> dict[str, float]:
    """STREAM-like memory bandwidth with torch ops on fp32 arrays of ``array_bytes`` each (default
    :func:`stream_array_bytes`, beyond the caches): ``copy`` b ← a (``copy_``: reads a, writes b, 2 arrays of
    traffic) and ``triad`` a ← b + s·c (``torch.add(..., alpha=s, out=a)``: 3 arrays), best of ``repeats``,
    in GB/s (10⁹ bytes/s; write-allocate traffic not counted, as STREAM). Returns ``{"array_mib",
    "copy_bytes", "triad_bytes", "copy_gbs", "triad_gbs", "gbs"}`` with ``gbs`` the larger of the two."""
    import torch

    nb = int(array_bytes or stream_array_bytes())
    n = max(1, nb // 4)
    a = torch.ones(n, device=device)
    b, c = torch.full_like(a, 2.0), torch.full_like(a, 0.5)
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    nbytes = n * 4
    copy_ms = min(_times_ms(lambda: b.copy_(a), repeats, warmup=1, sync=sync))
    triad_ms = min(_times_ms(lambda: torch.add(b, c, alpha=3.0, out=a), repeats, warmup=1, sync=sync))
    res = {"array_mib": nbytes / 2 ** 20, "copy_bytes": 2.0 * nbytes, "triad_bytes": 3.0 * nbytes,
           "copy_gbs": 2.0 * nbytes / (copy_ms * 1e-3) / 1e9, "triad_gbs": 3.0 * nbytes / (triad_ms * 1e-3) / 1e9}
    res["gbs"] = max(res["copy_gbs"], res["triad_gbs"])
    return res


def attainable_gflops(flops: float, nbytes: float, peak_gflops: float, bandwidth_gbs: float) -> float:
    """The roofline: min(peak, arithmetic intensity × bandwidth), GFLOP/s, with intensity = flops / nbytes
    (FLOP per byte moved); the bandwidth bound alone where the peak is unknown (nan)."""
    if nbytes <= 0:
        return peak_gflops
    mem = flops / nbytes * bandwidth_gbs
    return mem if peak_gflops != peak_gflops else min(peak_gflops, mem)


def flop_counter() -> Any:
    """``FlopCounterMode`` that also counts the ops torch's table leaves out: oneDNN's direct convolution
    (VGN's fp32 Conv3d), the fused convolution / linear post-op kernels of ``models.fused_ops`` and the CPU
    flash-attention kernel of ``scaled_dot_product_attention``."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode, conv_flop_count, sdpa_flop_count

    def conv(x_shape, w_shape, *args, out_shape=None, **kw) -> int:
        return conv_flop_count(list(x_shape), list(w_shape), list(out_shape), transposed=False)

    def conv_pointwise(x_shape, *args, out_shape=None, **kw) -> int:
        # default (X, W, B, padding, stride, dilation, groups, attr, scalars, algorithm): 10 arguments;
        # binary (X, other, W, B, ...): 13 arguments
        w_shape = args[1] if len(args) >= 12 else args[0]
        return conv_flop_count(list(x_shape), list(w_shape), list(out_shape), transposed=False)

    def linear_pointwise(x_shape, *args, out_shape=None, **kw) -> int:
        # default (X, W, B, attr, scalars, algorithm): 6 arguments; binary (X, other, W, B, attr): 5
        w_shape = args[1] if len(args) == 4 else args[0]
        rows = 1
        for d in x_shape[:-1]:
            rows *= d
        return 2 * rows * w_shape[0] * w_shape[1]

    def sdpa_cpu(q_shape, k_shape, v_shape, *args, out_shape=None, **kw) -> int:
        return sdpa_flop_count(list(q_shape), list(k_shape), list(v_shape))

    mkl = torch.ops.mkldnn
    mapping = {torch.ops.aten.mkldnn_convolution: conv, mkl._convolution_pointwise: conv_pointwise,
               mkl._linear_pointwise: linear_pointwise,
               torch.ops.aten._scaled_dot_product_flash_attention_for_cpu: sdpa_cpu}
    return FlopCounterMode(display=False, custom_mapping=mapping)


def forward_flops(model: Any, batch: dict[str, Any]) -> int:
    """FLOPs of one forward (mm/addmm/bmm, convolutions, attention, the fused oneDNN ops), counted in fp32."""
    import torch

    counter = flop_counter()
    with torch.no_grad(), counter:
        model(batch)
    return int(counter.get_total_flops())


def executed_counts(model: Any, batch: dict[str, Any], precision: str) -> dict[str, int]:
    """FLOPs and bytes moved (:func:`op_bytes` summed) of one forward of the network ``infer`` runs for
    ``precision`` (the model's inference copy in that precision, with its rewrites), on the inputs as cast
    for it: ``{"flops", "bytes_read", "bytes_written", "bytes"}``."""
    import torch

    with model.inference(precision) as plan:
        net, inp, native = model.inference_target(plan, batch)
        ctx = torch.autocast(plan.device_type, enabled=False) if native else plan.autocast()
        with ctx:
            net(inp)  # first call outside the counters (packs weights, builds caches)
            fc, bc = flop_counter(), byte_counter()
            with fc:
                net(inp)
            with bc:
                net(inp)
    return {"flops": int(fc.get_total_flops()), "bytes_read": bc.read, "bytes_written": bc.written, "bytes": bc.total}


def layer_rows(model: Any, batch: dict[str, Any], precision: str, peak_gflops: float, rounds: int = 10,
               bandwidth_gbs: float = float("nan")) -> list[dict[str, Any]]:
    """Per leaf module of the network ``infer`` runs for ``precision`` (the inference copy in that precision):
    its input shape, fastest time, FLOPs and achieved GFLOP/s, and the share of ``peak_gflops``; the bytes it
    moves (:func:`op_bytes`: parameters and activations read, activations written), its arithmetic intensity,
    the attainable GFLOP/s under the roofline of ``peak_gflops`` and ``bandwidth_gbs``
    (:func:`attainable_gflops`) and the achieved share of that.

    Each leaf is called on the inputs it saw in one forward (captured by hooks); the leaves are timed round
    robin, ``rounds`` times each, fastest kept (a burst of load on a shared machine then hits every leaf
    alike instead of all repeats of one). The last rows give the sum over the leaves, the whole forward and
    their difference (the functional ops between modules: residual adds, reshapes and layout copies)."""
    import torch

    from graspfactory.models.precision import to_float32

    rows: list[dict[str, Any]] = []
    with model.inference(precision) as plan:
        net, inp, native = model.inference_target(plan, batch)
        ctx = torch.autocast(plan.device_type, enabled=False) if native else torch.autocast(plan.device_type, enabled=plan.reduced, dtype=plan.dtype)
        with ctx:
            calls: list[tuple[str, Any, tuple, dict]] = []
            leaves = [(n, m) for n, m in net.named_modules() if not list(m.children())
                      and not isinstance(m, (torch.nn.Identity, torch.nn.Dropout))]
            hooks = [m.register_forward_hook(lambda mod, a, kw, out, n=n: calls.append((n, mod, a, kw)), with_kwargs=True)
                     for n, m in leaves]
            try:
                net(inp)
            finally:
                for h in hooks:
                    h.remove()
            best = [float("inf")] * len(calls)
            whole = float("inf")
            for _ in range(rounds):
                for i, (_, mod, a, kw) in enumerate(calls):
                    t = time.perf_counter()
                    mod(*a, **kw)
                    best[i] = min(best[i], (time.perf_counter() - t) * 1e3)
                t = time.perf_counter()
                to_float32(net(inp))
                whole = min(whole, (time.perf_counter() - t) * 1e3)
            for (n, mod, a, kw), ms in zip(calls, best, strict=True):
                counter, bytes_ = flop_counter(), byte_counter()
                with counter:
                    mod(*a, **kw)
                with bytes_:
                    mod(*a, **kw)
                fl = counter.get_total_flops()
                x0 = next((v for v in a if isinstance(v, torch.Tensor)), None)
                rows.append(_roof_row({"layer": n, "type": type(mod).__name__, "ms": ms, "gflop": fl / 1e9,
                                       "mbytes": bytes_.total / 1e6,
                                       "shape": "" if x0 is None else "x".join(str(d) for d in x0.shape),
                                       "dtype": "" if x0 is None else str(x0.dtype).replace("torch.", "")},
                                      peak_gflops, bandwidth_gbs))
            whole_counts = executed_counts(model, batch, precision)
    total = sum(r["ms"] for r in rows)
    fl = sum(r["gflop"] for r in rows)
    mb = sum(r["mbytes"] for r in rows)
    rows.append(_roof_row({"layer": "(sum of the layers above)", "type": "", "ms": total, "gflop": fl, "mbytes": mb,
                           "shape": "", "dtype": ""}, peak_gflops, bandwidth_gbs))
    rows.append(_roof_row({"layer": "(whole forward, same rounds)", "type": "", "ms": whole,
                           "gflop": whole_counts["flops"] / 1e9, "mbytes": whole_counts["bytes"] / 1e6,
                           "shape": "", "dtype": ""}, peak_gflops, bandwidth_gbs))
    rows.append(_roof_row({"layer": "(between layers: adds, reshapes, layout copies)", "type": "", "ms": whole - total,
                           "gflop": whole_counts["flops"] / 1e9 - fl, "mbytes": whole_counts["bytes"] / 1e6 - mb,
                           "shape": "", "dtype": ""}, peak_gflops, bandwidth_gbs))
    return rows


def _roof_row(r: dict[str, Any], peak_gflops: float, bandwidth_gbs: float) -> dict[str, Any]:
    """``r`` (ms, gflop, mbytes) with gflops, of_peak, intensity (FLOP/B), attainable_gflops and of_attainable."""
    nan = float("nan")
    fl, ms, mb = r["gflop"] * 1e9, r["ms"], r["mbytes"] * 1e6
    fl = fl if fl >= 1.0 else 0.0  # (differences of sums: float dust)
    r["gflops"] = fl / (ms * 1e-3) / 1e9 if fl > 0 and ms > 0 else nan
    r["of_peak"] = r["gflops"] / peak_gflops if fl > 0 and ms > 0 else nan
    r["intensity"] = fl / mb if mb > 0 else nan
    if ms > 0 and mb > 0 and bandwidth_gbs == bandwidth_gbs:
        att = attainable_gflops(fl, mb, peak_gflops, bandwidth_gbs)
        r["attainable_gflops"] = att
        # a layer without FLOPs (LayerNorm, a copy): its time against the time its bytes take at the bandwidth
        r["of_attainable"] = (r["gflops"] / att) if fl > 0 else (mb / (bandwidth_gbs * 1e9)) / (ms * 1e-3)
    else:
        r["attainable_gflops"] = r["of_attainable"] = nan
    return r


def format_layers(model: str, precision: str, rows: list[dict[str, Any]]) -> str:
    def f(x: float, w: int, d: int) -> str:
        return f"{x:>{w}.{d}f}" if x == x else f"{'-':>{w}}"

    out = [f"  layers of {model} ({precision}; fastest of the rounds; %peak against the same run's matmul peak; MB "
           "= parameters + activations read + written; FLOP/B = intensity; attain = min(peak, FLOP/B x bandwidth); "
           "%att = achieved / attain, for a layer without FLOPs its bytes' time at the bandwidth / its time)",
           f"  {'layer':<40} {'type':<26} {'input':<18} {'dtype':<8} {'ms':>7} {'GFLOP':>7} {'GFLOP/s':>8} {'%peak':>6} "
           f"{'MB':>7} {'FLOP/B':>7} {'attain':>7} {'%att':>5}"]
    for r in rows:
        out.append(f"  {r['layer'][:40]:<40} {r['type'][:26]:<26} {r['shape'][:18]:<18} {r['dtype']:<8} {f(r['ms'], 7, 3)} "
                   f"{f(r['gflop'], 7, 3)} {f(r['gflops'], 8, 0)} {f(100 * r['of_peak'], 6, 0)} "
                   f"{f(r.get('mbytes', float('nan')), 7, 2)} {f(r.get('intensity', float('nan')), 7, 0)} "
                   f"{f(r.get('attainable_gflops', float('nan')), 7, 0)} {f(100 * r.get('of_attainable', float('nan')), 5, 0)}")
    return "\n".join(out)


def measure(name: str, preset: str, device: str, repeats: int, threads: int, batch_size: int,
            precisions: list[str], train: bool, overrides: dict[str, Any] | None = None,
            layers: bool = False) -> list[dict[str, Any]]:
    """Rows of one (model, preset), one per precision. Runs in the calling process."""
    import numpy as np
    import torch

    from graspfactory.models.base import InputKind, Observation
    from graspfactory.models.data import collate, sample_rng, to_device
    from graspfactory.models.precision import predict_with_plan
    from graspfactory.models.registry import build_model, count_parameters

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    cfg: Any = {"preset": preset, **overrides} if overrides else preset
    model = build_model(name, cfg).to(device)
    kind = model.input_kind.value if isinstance(model.input_kind, InputKind) else str(model.input_kind)
    rec = _scene(kind)
    label = preset + ("@" + ",".join(f"{k}={v}" for k, v in overrides.items()) if overrides else "")
    base: dict[str, Any] = {"model": name, "preset": label, "device": device, "input": kind,
                            "params": count_parameters(model), "threads": threads}
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    samples = [model.make_sample(rec, sample_rng(0, 0, i), True) for i in range(max(1, batch_size))]
    base["input_shape"] = " ".join(f"{k}{list(np.shape(v))}" for k, v in samples[0].items()
                                   if np.ndim(v) >= 2 and k in ("tsdf", "image", "points", "xyz", "cloud"))
    one = to_device(collate(samples[:1]), device)
    learned = any(p.requires_grad for p in model.parameters())
    model.eval()
    flops = forward_flops(model, one) if learned else 0
    obs = Observation.from_record(rec)
    peaks: dict[str, float] = {}
    bw = stream_bandwidth(device=device) if learned else {"gbs": float("nan"), "array_mib": 0.0}
    rows = []
    for prec in precisions:
        row = dict(base)
        plan = model.precision_plan(prec) if hasattr(model, "precision_plan") else None
        pname = plan.precision if plan is not None else "fp32"
        row.update(precision=pname, requested=prec, channels_last=bool(plan and plan.channels_last and
                                                                          getattr(model, "conv_net", False)))
        if pname not in peaks:
            peaks[pname] = matmul_peak_gflops(pname, device)
        row["peak_gflops"] = peaks[pname]
        if learned:
            t = _times_ms(lambda p=prec: model.infer(one, p), repeats, sync=sync)
            # peak = the best of before and after the timings (a shared machine lowers either)
            row["peak_gflops"] = peaks[pname] = max(peaks[pname], matmul_peak_gflops(pname, device))
            row["forward_ms"], row["forward_min_ms"] = statistics.median(t), min(t)
            # the same run's memory bandwidth: best of before and after the timings
            got = stream_bandwidth(device=device)
            if got["gbs"] > bw["gbs"]:
                bw = got
            row["bandwidth_gbs"], row["stream_array_mib"] = bw["gbs"], bw["array_mib"]
            # and from the last-level cache: arrays of 4 MiB (12 MiB in all, beyond the L2s): the ceiling when
            # a forward's working set stays cached, which the streaming byte count ignores
            row["cache_bandwidth_gbs"] = max(stream_bandwidth(4 * 2 ** 20, repeats=20, device=device)["gbs"]
                                             for _ in range(2))
            c = executed_counts(model, one, prec) if hasattr(model, "inference_target") else \
                {"flops": flops, "bytes": float("nan")}
            row["gflop"] = flops / 1e9  # the model's (fp32 layer path) FLOPs
            row["exec_gflop"] = c["flops"] / 1e9  # what the network that runs computes (rewrites included)
            row["mbytes"] = c["bytes"] / 1e6
            row["achieved_gflops"] = c["flops"] / (min(t) * 1e-3) / 1e9
            row["effective_gflops"] = flops / (min(t) * 1e-3) / 1e9
            row["roofline"] = row["achieved_gflops"] / row["peak_gflops"]
            row["effective_roofline"] = row["effective_gflops"] / row["peak_gflops"]
            row["intensity"] = c["flops"] / c["bytes"] if c["bytes"] == c["bytes"] and c["bytes"] > 0 else float("nan")
            row["attainable_gflops"] = attainable_gflops(c["flops"], c["bytes"], row["peak_gflops"], bw["gbs"]) \
                if row["intensity"] == row["intensity"] else float("nan")
            row["of_attainable"] = row["achieved_gflops"] / row["attainable_gflops"]
            row["attainable_cached_gflops"] = attainable_gflops(c["flops"], c["bytes"], row["peak_gflops"],
                                                                row["cache_bandwidth_gbs"]) \
                if row["intensity"] == row["intensity"] else float("nan")
            if layers:
                row["layers"] = layer_rows(model, one, prec, row["peak_gflops"], rounds=max(5, repeats // 2),
                                           bandwidth_gbs=bw["gbs"])
        else:
            row.update(forward_ms=float("nan"), forward_min_ms=float("nan"), gflop=0.0, achieved_gflops=float("nan"),
                       roofline=float("nan"), exec_gflop=0.0, mbytes=float("nan"), effective_gflops=float("nan"),
                       effective_roofline=float("nan"), intensity=float("nan"), attainable_gflops=float("nan"),
                       of_attainable=float("nan"), bandwidth_gbs=float("nan"), cache_bandwidth_gbs=float("nan"),
                       attainable_cached_gflops=float("nan"))
        tp = _times_ms(lambda p=prec: predict_with_plan(model, obs, p), max(3, repeats // 4), warmup=1, sync=sync)
        row["predict_ms"], row["predict_min_ms"] = statistics.median(tp), min(tp)
        goal = GOALS_MS.get((name, preset)) if not overrides else None
        row["goal_ms"], row["goal_of"] = (goal if goal else (float("nan"), ""))
        rows.append(row)
    if train and learned:
        model.train()
        opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-4)
        batch = to_device(collate(samples), device)

        def step() -> None:
            loss, _ = model.loss(model(batch), batch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

        ms = statistics.median(_times_ms(step, max(3, repeats // 4), warmup=1, sync=sync))
        for r in rows:
            r["train_step_ms"], r["batch"] = ms, batch_size
    peak = (torch.cuda.max_memory_allocated() / 2**20 if device.startswith("cuda")
            else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    for r in rows:
        r["peak_mem_mb"] = peak
    return rows


def _child(q: Any, args: tuple, layers: bool = False) -> None:
    try:
        q.put(measure(*args, layers=layers))
    except Exception as e:  # reported in the table, never dropped
        q.put([{"model": args[0], "preset": args[1], "device": args[2], "error": f"{type(e).__name__}: {e}"}])


def point_ops(threads: int, repeats: int = 3) -> list[dict[str, Any]]:
    """Library (fpsample, cKDTree) vs torch back end of the point ops at CGN's first layer: FPS 2048 of 20k
    points, ball query of 2048 centres (k = 128) — fastest of ``repeats``, ms, and the ratio."""
    import torch

    from graspfactory.models.pointnet2.ops import ball_query_multi, farthest_point_sample

    torch.set_num_threads(threads)
    xyz = torch.rand(1, 20000, 3, generator=torch.Generator().manual_seed(0)) * 0.3
    centres = xyz[:, :2048]
    cases = {"FPS 2048 of 20000": lambda b: farthest_point_sample(xyz, 2048, backend=b),
             "ball query 2048 x (32, 64, 128) in 20000": lambda b: ball_query_multi([0.02, 0.04, 0.08], [32, 64, 128],
                                                                                      xyz, centres, backend=b)}
    out = []
    for name, fn in cases.items():
        lib = min(_times_ms(lambda f=fn: f("library"), repeats, warmup=1))
        ref = min(_times_ms(lambda f=fn: f("torch"), repeats, warmup=1))
        out.append({"op": name, "library_ms": lib, "torch_ms": ref, "speedup": ref / lib})
    return out


def machine() -> dict[str, Any]:
    import torch

    from graspfactory.models.precision import cpu_features

    f = cpu_features()
    out = {"cpu": f["model"], "isa": list(f["flags"]), "torch_capability": f["torch_capability"],
           "bf16_units": f["bf16_units"], "torch": torch.__version__, "cpus": os.cpu_count(),
           "load_before": os.getloadavg()}
    if torch.cuda.is_available():
        out["gpu"] = torch.cuda.get_device_name()
    return out


HEADER = (f"{'model':<17} {'preset':<22} {'dev':<4} {'prec':<5} {'CL':<2} {'params':>10} {'GFLOP':>7} {'exec':>7} "
          f"{'fwd ms':>8} {'fwd min':>8} {'GFLOP/s':>8} {'peak':>7} {'%peak':>6} {'eff%':>5} {'MB':>7} {'FLOP/B':>7} "
          f"{'GB/s':>6} {'attain':>7} {'%att':>5} {'pred ms':>8} {'goal':>9}  input")


def _format_row(r: dict[str, Any]) -> str:
    if "error" in r:
        return f"{r['model']:<17} {r['preset']:<22} {r['device']:<4} ERROR {r['error']}"

    def f(x: float, w: int, d: int = 1) -> str:
        return f"{x:>{w}.{d}f}" if x == x else f"{'-':>{w}}"

    nan = float("nan")
    goal = f"{r['goal_ms']:.0f} {r['goal_of'][:4]}" if r["goal_ms"] == r["goal_ms"] else "-"
    return (f"{r['model']:<17} {r['preset']:<22} {r['device']:<4} {r['precision']:<5} {'y' if r['channels_last'] else '':<2} "
            f"{r['params']:>10,} {f(r['gflop'], 7, 2)} {f(r.get('exec_gflop', nan), 7, 2)} {f(r['forward_ms'], 8)} "
            f"{f(r['forward_min_ms'], 8)} {f(r['achieved_gflops'], 8, 0)} {f(r['peak_gflops'], 7, 0)} "
            f"{f(100 * r['roofline'], 6, 0)} {f(100 * r.get('effective_roofline', nan), 5, 0)} "
            f"{f(r.get('mbytes', nan), 7, 1)} {f(r.get('intensity', nan), 7, 0)} {f(r.get('bandwidth_gbs', nan), 6, 1)} "
            f"{f(r.get('attainable_gflops', nan), 7, 0)} {f(100 * r.get('of_attainable', nan), 5, 0)} "
            f"{f(r['predict_ms'], 8)} {goal:>9}  {r.get('input_shape', '')}"
            + (f"  train {r['train_step_ms']:.0f} ms" if "train_step_ms" in r else ""))


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "2")
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", nargs="*", default=None, help="registered names (default: every learned model)")
    ap.add_argument("--presets", nargs="*", default=["full"])
    ap.add_argument("--precision", nargs="*", default=["fp32", "auto"], choices=["fp32", "bf16", "fp16", "auto"])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=2, help="batch size of the training step (--train)")
    ap.add_argument("--train", action="store_true", help="also time one training step")
    ap.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    ap.add_argument("--no-same-input", action="store_true", help="skip the CGT row at CGN's point count")
    ap.add_argument("--no-point-ops", action="store_true", help="skip the library-vs-torch point-op timings")
    ap.add_argument("--layers", action="store_true",
                    help="per-layer time, FLOPs and GFLOP/s of each model's forward (where the roofline gap comes from)")
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
    a = ap.parse_args(argv)

    import torch

    import graspfactory.models.families  # noqa: F401
    from graspfactory.models.base import MODELS
    from graspfactory.models.registry import build_model

    if a.device == "cuda" and not torch.cuda.is_available():
        print("CUDA is not available on this machine", file=sys.stderr)
        return 2
    names = a.models or [n for n in MODELS.names() if getattr(build_model(n, "lite"), "trainable", True)]
    m = machine()
    print(f"CPU {m['cpu']}; {m['cpus']} CPUs; ISA {' '.join(m['isa']) or '-'}; torch {m['torch']} "
          f"(capability {m['torch_capability']}); bf16 units: {m['bf16_units']}" + (f"; GPU {m['gpu']}" if "gpu" in m else ""))
    print(f"load average before: {' '.join(f'{x:.2f}' for x in m['load_before'])}; {a.threads} threads, batch 1, "
          f"median and fastest of {a.repeats} repeats; GFLOP = the model's forward, exec = what the network that runs "
          f"computes (inference rewrites); GFLOP/s = exec / fastest forward; %peak = that over the same process's "
          f"{2048}³ matmul peak of the precision, eff% = GFLOP (model) / fastest forward over the peak; MB = bytes "
          f"moved (every op reads its tensor inputs and writes its outputs once: parameters + activations); "
          f"FLOP/B = exec / MB; GB/s = the same process's STREAM copy/triad bandwidth over arrays beyond the "
          f"caches (best of before / after the timings); attain = min(peak, FLOP/B x GB/s); %att = GFLOP/s / attain")
    print(HEADER, flush=True)
    jobs = [(n, p, None) for n in names for p in a.presets]
    if not a.no_same_input and "cgt" in names and "contact_graspnet" in names and "full" in a.presets:
        n_cgn = build_model("contact_graspnet", "full").config.num_points
        jobs.append(("cgt", "full", {"num_points": n_cgn}))
    ctx = mp.get_context("spawn")
    rows: list[dict[str, Any]] = []
    for name, preset, over in jobs:
        q = ctx.Queue()
        p = ctx.Process(target=_child, args=(q, (name, preset, a.device, a.repeats, a.threads, a.batch,
                                                 list(a.precision), a.train, over), a.layers))
        p.start()
        got = q.get()
        p.join()
        for r in got:
            print(_format_row(r), flush=True)
        for r in got:
            if r.get("layers"):
                print(format_layers(r["model"], r["precision"], r["layers"]), flush=True)
        rows.extend(got)
    ops_rows = [] if a.no_point_ops else point_ops(a.threads)
    for r in ops_rows:
        print(f"point op {r['op']}: library {r['library_ms']:.1f} ms, torch {r['torch_ms']:.1f} ms "
              f"-> {r['speedup']:.1f}x (fastest of 3)")
    m["load_after"] = os.getloadavg()
    print(f"load average after: {' '.join(f'{x:.2f}' for x in m['load_after'])}")
    ok = [r for r in rows if "error" not in r]
    for r in ok:
        if r["goal_ms"] == r["goal_ms"]:
            got = r["forward_min_ms"] if r["goal_of"] == "forward" else r["predict_min_ms"]
            print(f"goal {r['model']} {r['preset']} {r['precision']}: {r['goal_of']} {got:.1f} ms (fastest) vs "
                  f"{r['goal_ms']:.0f} ms -> {'met' if got <= r['goal_ms'] else 'NOT met'}")
    for r in ok:
        if r["input"] in ("tsdf", "depth", "rgbd", "rgb") and r["roofline"] == r["roofline"]:
            eff = r.get("effective_roofline", float("nan"))
            print(f"roofline {r['model']} {r['preset']} {r['precision']}: {100 * r['roofline']:.0f} % of the "
                  f"{r['precision']} matmul peak executed ({r['achieved_gflops']:.0f} / {r['peak_gflops']:.0f} GFLOP/s; "
                  f"{100 * eff:.0f} % counting the model's {r['gflop']:.1f} GFLOP) -> "
                  f"{'met' if r['roofline'] >= ROOFLINE_GOAL else 'NOT met'} (goal {100 * ROOFLINE_GOAL:.0f} %); "
                  f"memory roofline: {r.get('mbytes', float('nan')):.1f} MB moved, {r.get('intensity', float('nan')):.0f} "
                  f"FLOP/B x {r.get('bandwidth_gbs', float('nan')):.1f} GB/s -> attainable "
                  f"{r.get('attainable_gflops', float('nan')):.0f} GFLOP/s, achieved "
                  f"{100 * r.get('of_attainable', float('nan')):.0f} % of it (= {100 * r.get('attainable_gflops', float('nan')) / r['peak_gflops']:.0f} % "
                  f"of the peak at best); from the cache ({r.get('cache_bandwidth_gbs', float('nan')):.0f} GB/s, 4 MiB "
                  f"arrays) attainable {r.get('attainable_cached_gflops', float('nan')):.0f} GFLOP/s")
    cgn = [r for r in ok if r["model"] == "contact_graspnet" and r["preset"] == "full"]
    cgt = [r for r in ok if r["model"] == "cgt" and r["preset"].startswith("full@")]
    for a_, b_ in zip(cgn, cgt, strict=False):
        print(f"CGT / CGN forward at the same {a_['input_shape']} ({a_['precision']}): "
              f"{b_['forward_min_ms'] / a_['forward_min_ms']:.2f} (CGT paper: 0.59)")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"machine": m, "rows": rows, "point_ops": ops_rows}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
