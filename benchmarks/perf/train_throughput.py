# ruff: noqa: T201  (a benchmark prints its table)
"""Training throughput per model at its preset size: seconds per step, the share spent waiting for data,
samples/s, and the forward + backward time of the same batch alone.

For each model (``--models``, default every learned one) at ``--config`` (default ``full``: the paper's model and
its training preset's batch size, ``models.trainer.TRAIN_PRESETS``) on the dataset ``--data``:

* ``ref``  — the path before issue 27 (reference, measured in the same run): every record decoded whole
  (``factory.store.fields.ALL_FIELDS``), no cache, samples made in the trainer's process, and VGN sampling
  scenes (``sampler=scenes``, its former only sampler). ``--ref-steps`` steps (0 skips it).
* ``cold`` — the shipped path from an empty cache: records projected to the model's fields, a cache of
  ``--cache`` bytes, ``--workers`` loader processes with prefetch, the model's own sampler; the first
  ``--cold-steps`` steps of the first epoch.
* ``warm`` — the same loader ``--warm-steps`` steps later, after every scene has been read once (the
  warm-up steps in between are not counted; ``miss`` says how many records warm steps still read).
* ``fb``   — forward + loss + backward + optimiser step of one batch alone, repeated (``--repeats``), the floor
  a step can reach;
* per precision (fp32, and bf16 under ``torch.autocast`` where the CPU has native bf16: AVX-512-BF16 or AMX; issue
  25): that step (``step``) and the forward alone without gradients (``fwd``, what inference pays), s per batch and
  samples/s, printed as a second table with the ratio step / forward.

Columns: ``s/step`` (median), ``data%`` (median share of the step spent waiting for the batch), ``samples/s``
(batch size / s/step), ``x fb`` (s/step over the forward + backward alone), ``read/b`` and ``make/b`` (seconds a
worker spent reading records / making samples per batch). Goal (issue 27): warm data% ≤ 10, cold ≤ 30, warm
step within ~1.1× of fb. The header names the CPU, its ISA flags, torch's threads and the load before and after;
on a shared machine compare rows of one run. Usage::

    python benchmarks/perf/train_throughput.py --data data/pile.zarr [--models vgn grconvnet] [--config full]
        [--workers -1] [--cache auto] [--threads 2] [--cold-steps 8] [--warm-steps 8] [--ref-steps 4]
        [--scenes 0-19] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from typing import Any

import numpy as np
import torch

from graspfactory.factory.core.rng import stream_seed
from graspfactory.factory.store.fields import ALL_FIELDS
from graspfactory.models.data import (
    STATS_KEY,
    BatchPlan,
    LoaderConfig,
    SceneDataset,
    StepBatches,
    iterate_batches,
    to_device,
)
from graspfactory.models.registry import build_model, list_models
from graspfactory.models.train_config import make_optimizer, train_config_for


def _parse_scenes(text: str | None) -> list[int] | None:
    if not text:
        return None
    out: list[int] = []
    for part in text.split(","):
        a, sep, b = part.partition("-")
        out.extend(range(int(a), int(b) + 1) if sep else [int(a)])
    return out


class _Legacy:
    """The model seen by a dataset the way the pre-issue-27 loader saw it: every field, scenes as items."""

    def __init__(self, model: Any) -> None:
        self._m = model
        self.name = model.name
        self.config = model.config
        self.sampler = "scenes"

    def record_fields(self) -> frozenset[str]:
        return ALL_FIELDS

    def make_sample(self, record: Any, rng: np.random.Generator, train: bool) -> dict[str, np.ndarray]:
        return self._m.make_sample(record, rng, train)


def _step(model: Any, opt: torch.optim.Optimizer, batch: dict[str, Any], seed: int, step: int) -> float:
    torch.manual_seed(stream_seed(seed, "dropout", step))
    loss, _ = model.loss(model(batch), batch)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return float(loss.detach())


def _summ(rows: list[dict[str, float]], batch_size: int) -> dict[str, float]:
    if not rows:
        return {}
    step = statistics.median(r["data_s"] + r["compute_s"] for r in rows)
    return {"steps": len(rows), "s_per_step": step,
            "data_share": statistics.median(r["data_s"] / max(r["data_s"] + r["compute_s"], 1e-12) for r in rows),
            "samples_per_s": batch_size / step, "read_per_batch_s": statistics.median(r["read_s"] for r in rows),
            "make_per_batch_s": statistics.median(r["make_s"] for r in rows),
            "misses": int(sum(r["misses"] for r in rows))}


def _run_loader(ds: SceneDataset, model: Any, opt: torch.optim.Optimizer, batch_size: int, seed: int, steps: range,
                loader: LoaderConfig, device: torch.device) -> list[dict[str, float]]:
    rows = []
    last: dict[int, int] = {}  # misses are running counts per worker process
    it = iterate_batches(StepBatches(ds, BatchPlan(len(ds), batch_size, seed)), steps, loader)
    try:
        for s in steps:
            t0 = time.perf_counter()
            batch = next(it)
            info = batch.pop(STATS_KEY, {})
            batch = to_device(batch, device)
            t1 = time.perf_counter()
            _step(model, opt, batch, seed, s)
            t2 = time.perf_counter()
            pid, misses = int(info.get("pid", 0)), int(info.get("misses", 0))
            rows.append({"step": s, "data_s": t1 - t0, "compute_s": t2 - t1, "read_s": float(info.get("read_s", 0.0)),
                         "make_s": float(info.get("make_s", 0.0)), "misses": misses - last.get(pid, 0), "pid": pid})
            last[pid] = misses
    finally:
        it.close()
    return rows


def measure(name: str, data: str, config: str, *, workers: int, cache: str, cold_steps: int, warm_steps: int,
            ref_steps: int, repeats: int, indices: list[int] | None, device: str) -> dict[str, Any]:
    """One model's rows (see the module docstring)."""
    dev = torch.device(device)
    tcfg = train_config_for(name, config)
    B, seed = tcfg.batch_size, tcfg.seed
    torch.manual_seed(0)
    model = build_model(name, config)
    adapt = getattr(model, "inputs_for", None)  # as `graspfactory train` does: e.g. RGB input on depth-only data
    if adapt is not None:
        from graspfactory.factory.store import open_dataset

        change, why = adapt(open_dataset(data)[indices[0] if indices else 0])
        if change:
            torch.manual_seed(0)
            model = build_model(name, {"preset": config, **change})
            print(f"# {name}: {why}")
    model = model.to(dev)
    model.train()
    opt = make_optimizer(list(model.parameters()), tcfg)
    out: dict[str, Any] = {"model": name, "config": config, "batch_size": B, "sampler": getattr(model, "sampler", "scenes")}
    # ---- reference: the former path
    if ref_steps > 0:
        ref = SceneDataset(data, _Legacy(model), seed=seed, indices=indices, cache="off")
        out["ref"] = _summ(_run_loader(ref, model, opt, B, seed, range(ref_steps), LoaderConfig(workers=0), dev), B)
        out["ref"]["items"] = len(ref)
    # ---- the shipped path, cold then warm, on one loader (its workers keep their caches)
    ds = SceneDataset(data, model, seed=seed, indices=indices, cache=cache)
    out["items"], out["scenes"] = len(ds), ds.num_scenes
    out["fields"] = sorted(ds.fields)
    plan = BatchPlan(len(ds), B, seed)
    loader = LoaderConfig(workers=workers)
    nw = max(loader.resolved_workers(), 1)
    # enough warm-up that every worker has read every scene it will meet (scenes: one epoch per worker)
    warmup = max(plan.steps_per_epoch * nw, cold_steps) if out["sampler"] == "scenes" else max(cold_steps, 4 * nw)
    t0 = time.perf_counter()
    rows = _run_loader(ds, model, opt, B, seed, range(warmup + warm_steps), loader, dev)
    out["wall_s"] = time.perf_counter() - t0
    out["cold"] = _summ(rows[:min(cold_steps, plan.steps_per_epoch)], B)
    out["warm"] = _summ(rows[warmup:], B)
    out["workers"] = loader.resolved_workers()
    out["cache_bytes"] = ds.cache.max_bytes
    # ---- forward + backward of one batch alone
    batch = to_device(StepBatches(ds, plan)[0], dev)
    batch.pop(STATS_KEY, None)
    times = []
    for r in range(repeats + 1):
        t = time.perf_counter()
        _step(model, opt, batch, seed, r)
        if dev.type == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t)
    out["fb_s"] = statistics.median(times[1:])
    out["precision"] = precision_rows(model, opt, batch, seed, repeats, dev)
    for k in ("ref", "cold", "warm"):
        if out.get(k):
            out[k]["x_fb"] = out[k]["s_per_step"] / out["fb_s"]
    return out


def _timed(fn: Any, repeats: int, dev: torch.device) -> float:
    """Median seconds of ``fn()`` over ``repeats`` runs after one warm-up."""
    times = []
    for _ in range(repeats + 1):
        t = time.perf_counter()
        fn()
        if dev.type == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t)
    return statistics.median(times[1:])


def precision_rows(model: Any, opt: torch.optim.Optimizer, batch: dict[str, Any], seed: int, repeats: int,
                   dev: torch.device) -> dict[str, dict[str, float]]:
    """{precision: {"step_s", "fwd_s"}}: one training step (forward + loss + backward + update) and the forward
    alone (no gradients) on ``batch``, in fp32 and, where the CPU has native bf16, under bf16 autocast."""
    from graspfactory.models.precision import cpu_features

    flags = set(cpu_features()["flags"])
    precisions = ["fp32"] + (["bf16"] if dev.type == "cuda" or {"avx512_bf16", "amx_bf16"} & flags else [])
    out = {}
    for p in precisions:
        def ctx(p: str = p) -> Any:
            return torch.autocast(dev.type, dtype=torch.bfloat16, enabled=p == "bf16")

        def step(ctx: Any = ctx) -> None:
            with ctx():
                _step(model, opt, batch, seed, 0)

        def fwd(ctx: Any = ctx) -> None:
            with torch.no_grad(), ctx():
                model(batch)

        out[p] = {"step_s": _timed(step, repeats, dev), "fwd_s": _timed(fwd, repeats, dev)}
    return out


def machine() -> dict[str, Any]:
    from graspfactory.models.precision import cpu_features

    f = cpu_features()
    return {"cpu": f["model"], "isa": list(f["flags"]), "torch": torch.__version__, "threads": torch.get_num_threads(),
            "cpus": os.cpu_count(), "load_before": os.getloadavg()}


def format_rows(r: dict[str, Any]) -> list[str]:
    lines = []
    for k in ("ref", "cold", "warm"):
        s = r.get(k)
        if not s:
            continue
        lines.append(f"{r['model']:<17} {r['config']:<5} {k:<5} {r['batch_size']:>3} "
                     f"{(r['sampler'] if k != 'ref' else 'scenes'):<7} {s['s_per_step']:8.3f} {100 * s['data_share']:6.1f} "
                     f"{s['samples_per_s']:9.1f} {r['fb_s']:8.3f} {s['x_fb']:5.2f} {s['read_per_batch_s']:7.3f} "
                     f"{s['make_per_batch_s']:7.3f} {s['misses']:>5} {s['steps']:>4}")
    return lines


def format_precision(r: dict[str, Any]) -> list[str]:
    B = r["batch_size"]
    return [f"{r['model']:<17} {r['config']:<5} {p:<5} {B:>3} {v['step_s']:8.3f} {B / v['step_s']:9.1f} "
            f"{v['fwd_s']:8.4f} {B / v['fwd_s']:9.1f} {v['step_s'] / v['fwd_s']:6.1f}"
            for p, v in r.get("precision", {}).items()]


PRECISION_HEADER = (f"{'model':<17} {'cfg':<5} {'prec':<5} {'B':>3} {'step s':>8} {'samples/s':>9} {'fwd s':>8} "
                    f"{'fwd sm/s':>9} {'x fwd':>6}")
HEADER = (f"{'model':<17} {'cfg':<5} {'path':<5} {'B':>3} {'sampler':<7} {'s/step':>8} {'data%':>6} {'samples/s':>9} "
          f"{'fb s':>8} {'x fb':>5} {'read/b':>7} {'make/b':>7} {'miss':>5} {'n':>4}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="dataset URL / path (e.g. a small vgn-pile dataset)")
    ap.add_argument("--models", nargs="*", default=None, help="registered names (default: every learned model)")
    ap.add_argument("--config", default="full", help="model + training preset (default full: the paper's sizes)")
    ap.add_argument("--workers", type=int, default=-1, help="loader processes (-1: the trainer's default)")
    ap.add_argument("--cache", default="auto", help="record cache budget (auto, off, 2G, ...)")
    ap.add_argument("--threads", type=int, default=2, help="torch intra-op threads of the trainer")
    ap.add_argument("--cold-steps", type=int, default=8)
    ap.add_argument("--warm-steps", type=int, default=8)
    ap.add_argument("--ref-steps", type=int, default=4, help="steps of the former path (0: skip it)")
    ap.add_argument("--repeats", type=int, default=5, help="forward + backward repeats of one batch")
    ap.add_argument("--scenes", default=None, help="scene indices to use, e.g. 0-19 (default all)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    names = args.models or [r.name for r in list_models() if r.params_lite > 0]
    info = machine()
    print(f"# {info['cpu']} | ISA {' '.join(info['isa']) or '-'} | torch {info['torch']} {info['threads']} threads | "
          f"{info['cpus']} cpus | load {' '.join(f'{x:.1f}' for x in info['load_before'])}")
    print(f"# data {args.data} | config {args.config} | workers {args.workers} | cache {args.cache}")
    print(HEADER)
    rows = []
    for name in names:
        try:
            r = measure(name, args.data, args.config, workers=args.workers, cache=args.cache,
                        cold_steps=args.cold_steps, warm_steps=args.warm_steps, ref_steps=args.ref_steps,
                        repeats=args.repeats, indices=_parse_scenes(args.scenes), device=args.device)
        except Exception as e:  # noqa: BLE001 - one model's failure is a row, not the end of the table
            print(f"{name:<17} {args.config:<5} failed: {type(e).__name__}: {e}")
            rows.append({"model": name, "config": args.config, "error": f"{type(e).__name__}: {e}"})
            continue
        rows.append(r)
        for line in format_rows(r):
            print(line)
        sys.stdout.flush()
    print("\n# one batch: a training step and the forward alone, per precision")
    print(PRECISION_HEADER)
    for r in rows:
        for line in format_precision(r):
            print(line)
    info["load_after"] = os.getloadavg()
    print(f"# load after {' '.join(f'{x:.1f}' for x in info['load_after'])}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": info, "args": vars(args), "rows": rows}, fh, indent=2, default=str)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
