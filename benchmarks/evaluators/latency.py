"""``latency``: forward and end-to-end predict time of one model at batch 1, with the machine's matmul peak.

Protocol (per cell):

1. the first ``scenes`` stored scenes of the test dataset (default 1), observation of view ``view`` —
   ``Observation.from_record`` — and the model's own ``make_sample(record, rng, train=False)`` collated into a
   batch of 1 on the cell's device;
2. ``forward``: ``model(batch)`` under ``torch.no_grad``, ``warmup`` untimed calls then ``repeats`` timed ones
   (CUDA synchronised); analytic baselines have no forward pass (no learned parameters) and report predict only;
3. ``predict``: ``model.predict(obs)`` (with ``precision=`` where the model takes it) — network, decoding and
   NMS, i.e. what a robot waits for — timed the same way;
4. in the same run, the machine's matmul peak: a square ``gemm_size`` GEMM in fp32 and in bf16 (best of
   ``gemm_repeats``; ``2 n³ / t``), so the latencies can be read against what the device could do.

Metrics (ms unless stated): ``forward_ms`` and ``predict_ms`` with ``split`` = ``median`` and ``p90``;
``matmul_gflops`` with ``split`` = ``fp32`` / ``bf16`` (GFLOP/s); ``threads`` (torch intra-op threads).
The raw table ``latency`` holds every timed call (``what``, ``repeat``, ``ms``) plus the device, CPU model, ISA
and threads in each row. Times are wall-clock on whatever else the machine runs: the shared 2-core box is noisy,
so compare models measured in the same run, and use ``benchmarks/perf/models_latency.py`` for isolated figures.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pandas as pd

from graspfactory.benchmarks.device import cpu_info, device_label
from graspfactory.benchmarks.evaluators.base import (
    EVALUATORS,
    EvalContext,
    EvalResult,
    MetricInfo,
    MetricValue,
    Output,
)

if TYPE_CHECKING:
    from graspfactory.models.base import GraspModel, Observation, Predictions


def percentile(values: list[float], q: float) -> float:
    """The ``q``-th percentile (linear interpolation, numpy's default)."""
    return float(np.percentile(np.asarray(values, np.float64), q))


def time_calls(fn: Callable[[], Any], repeats: int, warmup: int, sync: Callable[[], None] = lambda: None) -> list[float]:
    """Milliseconds of ``repeats`` calls of ``fn`` after ``warmup`` untimed ones (``sync`` after each)."""
    for _ in range(warmup):
        fn()
    sync()
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        sync()
        out.append((time.perf_counter() - t) * 1e3)
    return out


def matmul_gflops(dtype: str, n: int = 512, repeats: int = 5, device: str = "cpu") -> float:
    """GFLOP/s of an ``n × n`` by ``n × n`` GEMM in ``dtype`` (``"fp32"`` | ``"bf16"``), best of ``repeats``."""
    import torch

    dt = {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}[dtype]
    g = torch.Generator(device="cpu").manual_seed(0)
    a = torch.rand((n, n), generator=g).to(device=device, dtype=dt)
    b = torch.rand((n, n), generator=g).to(device=device, dtype=dt)
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    ms = min(time_calls(lambda: torch.mm(a, b), repeats, 1, sync))
    return 2.0 * n ** 3 / (ms * 1e-3) / 1e9


def _predict(model: GraspModel, obs: Observation, precision: str) -> Predictions:
    from graspfactory.models.precision import predict_with_plan
    return predict_with_plan(model, obs, precision)


@EVALUATORS.register("latency")
class Latency:
    """Forward / predict latency at batch 1 and the device's matmul peak (see the module docstring)."""

    name: ClassVar[str] = "latency"
    needs: ClassVar[frozenset[Output]] = frozenset({Output.FORWARD})

    @dataclass(frozen=True)
    class Params:
        repeats: int = 10       #: timed calls per measurement
        warmup: int = 2         #: untimed calls first
        scenes: int = 1         #: test scenes timed (each ``repeats`` times)
        view: int = 0           #: camera view of the observation
        gemm_size: int = 512    #: side of the square GEMM of the matmul peak
        gemm_repeats: int = 5

        def __post_init__(self) -> None:
            for k in ("repeats", "scenes", "gemm_size", "gemm_repeats"):
                if getattr(self, k) < 1:
                    raise ValueError(f"latency.{k} must be >= 1, got {getattr(self, k)}")
            if self.warmup < 0 or self.view < 0:
                raise ValueError("latency.warmup and latency.view must be >= 0")

    metrics: ClassVar[tuple[MetricInfo, ...]] = (
        MetricInfo("forward_ms", "ms", False, "network forward at batch 1; split median | p90"),
        MetricInfo("predict_ms", "ms", False, "end-to-end predict (forward + decoding); split median | p90"),
        MetricInfo("matmul_gflops", "GFLOP/s", True, "square GEMM peak of the device; split fp32 | bf16"),
        MetricInfo("threads", "", True, "torch intra-op threads the times were taken with"),
        MetricInfo("params_m", "M", False, "learned parameters of the model, millions (0 for analytic baselines)"),
    )

    def run(self, ctx: EvalContext) -> EvalResult:
        import torch

        from graspfactory.models.base import Observation
        from graspfactory.models.data import collate, to_device
        from graspfactory.models.registry import count_parameters

        p: Latency.Params = ctx.params
        model, ds = ctx.model, ctx.dataset
        if len(ds) == 0:
            raise ValueError("latency: the test dataset holds no scenes")
        dev = ctx.device
        sync = torch.cuda.synchronize if str(dev).startswith("cuda") else (lambda: None)
        learned = bool(getattr(model, "trainable", True)) and any(True for _ in model.parameters())
        times: dict[str, list[float]] = {"forward": [], "predict": []}
        raw = []
        for s in range(min(p.scenes, len(ds))):
            rec = ds[s]
            view = min(p.view, rec.views.num_views - 1)
            obs = Observation.from_record(rec, view)
            if getattr(model, "uses_ground_truth", False):  # the oracle labels the true scene it is shown
                model.observe_truth(rec, getattr(ctx.scene_spec, "gripper", None))
            with torch.no_grad():
                if learned:
                    batch = to_device(collate([model.make_sample(rec, ctx.rng, False)]), dev)
                    # the network in the precision predict runs it in (models.precision), else plain forward
                    infer = getattr(model, "infer", None)
                    fwd = (lambda: infer(batch, ctx.precision)) if infer is not None else (lambda: model(batch))  # noqa: B023 - called at once
                    t = time_calls(fwd, p.repeats, p.warmup, sync)
                    times["forward"] += t
                    raw += [("forward", s, i, ms) for i, ms in enumerate(t)]
                t = time_calls(lambda: _predict(model, obs, ctx.precision), p.repeats, p.warmup, sync)  # noqa: B023
                times["predict"] += t
                raw += [("predict", s, i, ms) for i, ms in enumerate(t)]
        peaks = {"fp32": matmul_gflops("fp32", p.gemm_size, p.gemm_repeats, dev)}
        try:
            peaks["bf16"] = matmul_gflops("bf16", p.gemm_size, p.gemm_repeats, dev)
        except RuntimeError:  # a device without bf16 GEMM: no row, said in the raw table
            peaks["bf16"] = float("nan")
        out = []
        for what, t in times.items():
            if t:
                out += [MetricValue(f"{what}_ms", statistics.median(t), "median", len(t)),
                        MetricValue(f"{what}_ms", percentile(t, 90), "p90", len(t))]
        out += [MetricValue("matmul_gflops", v, k, p.gemm_repeats) for k, v in peaks.items() if v == v]
        threads = torch.get_num_threads()
        out.append(MetricValue("threads", float(threads)))
        out.append(MetricValue("params_m", count_parameters(model) / 1e6))
        info = cpu_info()
        df = pd.DataFrame(raw, columns=["what", "scene", "repeat", "ms"])
        df["device"] = device_label(str(dev))
        df["cpu_model"] = info["model"]
        df["isa"] = ",".join(info["isa"])
        df["threads"] = threads
        df["precision"] = ctx.precision
        peak = pd.DataFrame({"dtype": list(peaks), "gflops": list(peaks.values()), "gemm_size": p.gemm_size,
                             "device": device_label(str(dev)), "cpu_model": info["model"], "isa": ",".join(info["isa"]),
                             "threads": threads})
        return EvalResult(metrics=tuple(out), raw={"latency": df, "matmul_peak": peak})
