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

The counters, the machine's ceilings and the per-layer table are in :mod:`graspfactory.benchmarks.perf.roofline`;
this module builds the inputs, times forward / predict / training steps and prints the table.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import resource
import statistics
import sys
from typing import Any

from graspfactory.benchmarks.evaluators.latency import time_calls
from graspfactory.benchmarks.perf.roofline import (
    attainable_gflops,
    executed_counts,
    format_layers,
    forward_flops,
    layer_rows,
    matmul_peak_gflops,
    stream_bandwidth,
)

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


def _setup(name: str, preset: str, device: str, threads: int, batch_size: int,
           overrides: dict[str, Any] | None) -> tuple[Any, Any, dict[str, Any], list[dict[str, Any]], dict[str, Any]]:
    """The model built on ``device`` from ``preset`` (+ ``overrides``), the synthetic scene of its input kind,
    the row fields every precision shares, ``batch_size`` training samples and the collated batch of one."""
    import numpy as np
    import torch

    from graspfactory.models.base import InputKind
    from graspfactory.models.data import collate, sample_rng, to_device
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
    samples = [model.make_sample(rec, sample_rng(0, 0, i), True) for i in range(max(1, batch_size))]
    base["input_shape"] = " ".join(f"{k}{list(np.shape(v))}" for k, v in samples[0].items()
                                   if np.ndim(v) >= 2 and k in ("tsdf", "image", "points", "xyz", "cloud"))
    one = to_device(collate(samples[:1]), device)
    return model, rec, base, samples, one


#: the forward and roofline fields of a model without learned weights (an analytic baseline)
NO_FORWARD = dict(forward_ms=float("nan"), forward_min_ms=float("nan"), gflop=0.0, achieved_gflops=float("nan"),
                  roofline=float("nan"), exec_gflop=0.0, mbytes=float("nan"), effective_gflops=float("nan"),
                  effective_roofline=float("nan"), intensity=float("nan"), attainable_gflops=float("nan"),
                  of_attainable=float("nan"), bandwidth_gbs=float("nan"), cache_bandwidth_gbs=float("nan"),
                  attainable_cached_gflops=float("nan"))


def _forward_row(row: dict[str, Any], model: Any, one: dict[str, Any], prec: str, flops: int,
                 bw: dict[str, float], peaks: dict[str, float], device: str, repeats: int, sync: Any,
                 layers: bool) -> dict[str, float]:
    """Time the forward of ``one`` in ``prec`` and fill ``row`` with its latency (ms), the same run's matmul peak
    and STREAM bandwidth (best of before and after), FLOPs, bytes and the roofline shares (optionally the
    per-layer table); returns the best bandwidth seen so far."""
    pname = row["precision"]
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
    return bw


def _train_step_ms(model: Any, samples: list[dict[str, Any]], device: str, repeats: int, sync: Any) -> float:
    """Median milliseconds of one Adam training step on the collated ``samples``."""
    import torch

    from graspfactory.models.data import collate, to_device

    model.train()
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    batch = to_device(collate(samples), device)

    def step() -> None:
        loss, _ = model.loss(model(batch), batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return statistics.median(_times_ms(step, max(3, repeats // 4), warmup=1, sync=sync))


def measure(name: str, preset: str, device: str, repeats: int, threads: int, batch_size: int,
            precisions: list[str], train: bool, overrides: dict[str, Any] | None = None,
            layers: bool = False) -> list[dict[str, Any]]:
    """Rows of one (model, preset), one per precision. Runs in the calling process."""
    import torch

    from graspfactory.models.base import Observation
    from graspfactory.models.precision import predict_with_plan

    model, rec, base, samples, one = _setup(name, preset, device, threads, batch_size, overrides)
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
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
            bw = _forward_row(row, model, one, prec, flops, bw, peaks, device, repeats, sync, layers)
        else:
            row.update(NO_FORWARD)
        tp = _times_ms(lambda p=prec: predict_with_plan(model, obs, p), max(3, repeats // 4), warmup=1, sync=sync)
        row["predict_ms"], row["predict_min_ms"] = statistics.median(tp), min(tp)
        goal = GOALS_MS.get((name, preset)) if not overrides else None
        row["goal_ms"], row["goal_of"] = (goal if goal else (float("nan"), ""))
        rows.append(row)
    if train and learned:
        ms = _train_step_ms(model, samples, device, repeats, sync)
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


def _parser() -> argparse.ArgumentParser:
    """The command line (module docstring)."""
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
    return ap


def _print_header(m: dict[str, Any], threads: int, repeats: int) -> None:
    """The machine, the load and what each column means, then the table header."""
    print(f"CPU {m['cpu']}; {m['cpus']} CPUs; ISA {' '.join(m['isa']) or '-'}; torch {m['torch']} "
          f"(capability {m['torch_capability']}); bf16 units: {m['bf16_units']}" + (f"; GPU {m['gpu']}" if "gpu" in m else ""))
    print(f"load average before: {' '.join(f'{x:.2f}' for x in m['load_before'])}; {threads} threads, batch 1, "
          f"median and fastest of {repeats} repeats; GFLOP = the model's forward, exec = what the network that runs "
          f"computes (inference rewrites); GFLOP/s = exec / fastest forward; %peak = that over the same process's "
          f"{2048}³ matmul peak of the precision, eff% = GFLOP (model) / fastest forward over the peak; MB = bytes "
          f"moved (every op reads its tensor inputs and writes its outputs once: parameters + activations); "
          f"FLOP/B = exec / MB; GB/s = the same process's STREAM copy/triad bandwidth over arrays beyond the "
          f"caches (best of before / after the timings); attain = min(peak, FLOP/B x GB/s); %att = GFLOP/s / attain")
    print(HEADER, flush=True)


def _run_jobs(jobs: list[tuple[str, str, dict[str, Any] | None]], a: argparse.Namespace) -> list[dict[str, Any]]:
    """Each (model, preset, overrides) measured in a fresh spawned process (its peak RSS its own); prints its
    rows (and layer tables) as they come; returns every row."""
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
    return rows


def _print_verdicts(ok: list[dict[str, Any]]) -> None:
    """Per row the latency goal met or not, the roofline share of the image / voxel networks, and CGT / CGN at
    the same input."""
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


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "2")
    a = _parser().parse_args(argv)

    import torch

    import graspfactory.models.families  # noqa: F401
    from graspfactory.models.base import MODELS
    from graspfactory.models.registry import build_model

    if a.device == "cuda" and not torch.cuda.is_available():
        print("CUDA is not available on this machine", file=sys.stderr)
        return 2
    names = a.models or [n for n in MODELS.names() if getattr(build_model(n, "lite"), "trainable", True)]
    m = machine()
    _print_header(m, a.threads, a.repeats)
    jobs: list[tuple[str, str, dict[str, Any] | None]] = [(n, p, None) for n in names for p in a.presets]
    if not a.no_same_input and "cgt" in names and "contact_graspnet" in names and "full" in a.presets:
        n_cgn = build_model("contact_graspnet", "full").config.num_points
        jobs.append(("cgt", "full", {"num_points": n_cgn}))
    rows = _run_jobs(jobs, a)
    ops_rows = [] if a.no_point_ops else point_ops(a.threads)
    for r in ops_rows:
        print(f"point op {r['op']}: library {r['library_ms']:.1f} ms, torch {r['torch_ms']:.1f} ms "
              f"-> {r['speedup']:.1f}x (fastest of 3)")
    m["load_after"] = os.getloadavg()
    print(f"load average after: {' '.join(f'{x:.2f}' for x in m['load_after'])}")
    _print_verdicts([r for r in rows if "error" not in r])
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"machine": m, "rows": rows, "point_ops": ops_rows}, fh, indent=2)
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
