"""The roofline side of the model latency benchmark (``models_latency.py``): the machine's ceilings measured in
the same process (matmul peak :func:`matmul_peak_gflops`, STREAM bandwidth :func:`stream_bandwidth`), what one
forward computes and moves (:func:`flop_counter`, :func:`byte_counter` / :func:`op_bytes`,
:func:`executed_counts`), the attainable GFLOP/s under them (:func:`attainable_gflops`) and the per-layer table
(:func:`layer_rows`, :func:`format_layers`).
"""

from __future__ import annotations

import time
from typing import Any

from graspfactory.benchmarks.evaluators.latency import matmul_gflops, time_calls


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
    copy_ms = min(time_calls(lambda: b.copy_(a), repeats, 1, sync))
    triad_ms = min(time_calls(lambda: torch.add(b, c, alpha=3.0, out=a), repeats, 1, sync))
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
