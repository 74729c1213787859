"""Inference precision: which numeric fast path a model's ``predict`` runs in, chosen from the device.

``auto`` resolves per device:

* CUDA: bf16 autocast where the GPU supports bf16 (``torch.cuda.is_bf16_supported()``), else fp16
  autocast; image and voxel networks run with their conv weights and inputs in ``channels_last``.
* CPU with bf16 matrix units (Intel AMX ``amx_bf16`` or ``avx512_bf16`` in the CPU flags): bf16 autocast
  (``torch.autocast("cpu", dtype=torch.bfloat16)``, oneDNN kernels) + ``channels_last`` for the image and
  voxel networks.
* any other CPU: fp32 (bf16 would be emulated and slower), + ``channels_last`` for the image and voxel networks
  (oneDNN's fp32 convolutions too run faster in it: GR-ConvNet 76 → 64 ms; Trans-CNN the same; VGN 3.9 → 4.0 ms).

Models with ``uses_inference_copy`` (the image and voxel networks) run every plan on a cached copy rewritten
for inference (BatchNorm folded, activations fused, layers composed) whose weights are in the plan's dtype —
for a reduced plan instead of autocast; see :class:`FastInference`.

``fp32`` / ``bf16`` / ``fp16`` force a path (``fp16`` only on CUDA). The resolved :class:`PrecisionPlan`
is recorded in the predictions' provenance (``Predictions.provenance``) so a benchmark row says what ran.

Models get the machinery from :class:`FastInference` (a mixin of ``nn.Module`` models): ``infer(batch,
precision)`` runs ``forward`` in eval mode under the plan and returns float32 outputs;
``inference(precision)`` is the same as a context manager for models whose decoding runs more network
parts. :func:`predict_with_plan` is the entry point for callers that hold any :class:`~graspfactory.models.base.GraspModel`
(the benchmark runner, the CLI): it passes ``precision`` to models that take it and records fp32 for the
others.

Tolerance of the fast path (tested on every model in ``tests/models/test_precision.py``): the bf16 top
grasp is one that the fp32 run scores within :data:`SCORE_TOLERANCE` of its best, lying within
:data:`POSITION_TOLERANCE_M` of the fp32 top grasp, and the top scores differ by at most
:data:`SCORE_TOLERANCE`.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import inspect
import os
import platform
import weakref
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypedDict

import torch

if TYPE_CHECKING:
    from graspfactory.labelers.gripper import GripperSpec
    from graspfactory.models.base import GraspModel, Observation, Predictions

__all__ = ["PRECISIONS", "POSITION_TOLERANCE_M", "SCORE_TOLERANCE", "CpuFeatures", "FastInference", "PrecisionPlan",
           "cpu_features", "fold_batchnorm", "predict_with_plan", "resolve_precision", "to_float32"]

#: accepted values of ``--precision`` / ``precision=``
PRECISIONS = ("auto", "fp32", "bf16", "fp16")
#: bound on |score(fast) − score(fp32)| of the top grasp, and on how much worse than the fp32 best the
#: fast path's top grasp may score under fp32 (scores are sigmoid / clamped confidences in [0, 1])
SCORE_TOLERANCE = 0.05
#: the fast path's top grasp lies within this distance of the fp32 top grasp, m
POSITION_TOLERANCE_M = 0.01

_DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}
#: CPU flags (``/proc/cpuinfo``) that mean hardware bf16 matrix / dot-product units
BF16_FLAGS = ("amx_bf16", "avx512_bf16")
#: flags reported by :func:`cpu_features` (the ISA a benchmark row names)
ISA_FLAGS = ("avx2", "fma", "avx512f", "avx512_vnni", "avx512_bf16", "avx512_fp16", "avx_vnni", "amx_tile",
             "amx_bf16", "amx_int8", "amx_fp16")


class CpuFeatures(TypedDict):
    """What :func:`cpu_features` reads of the CPU."""

    model: str
    flags: tuple[str, ...]
    torch_capability: str
    bf16_units: bool


@functools.lru_cache(maxsize=1)
def cpu_features() -> CpuFeatures:
    """The CPU's model name, its ISA flags of interest and torch's CPU capability.

    Returns ``{"model": str, "flags": tuple[str, ...] (subset of ISA_FLAGS present), "torch_capability": str,
    "bf16_units": bool}``. Read from ``/proc/cpuinfo`` (Linux); elsewhere the flags are empty and
    ``bf16_units`` is inferred from torch's capability string (``AVX512_BF16``/``AMX``) when it says so.
    """
    model, flags = platform.processor() or platform.machine(), set()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                key, _, val = line.partition(":")
                key = key.strip()
                if key == "model name" and model in ("", platform.machine(), platform.processor()):
                    model = val.strip()
                elif key == "flags" and not flags:
                    flags = set(val.split())
    except OSError:
        pass
    try:
        cap = str(torch.backends.cpu.get_cpu_capability())
    except Exception:  # older torch
        cap = ""
    have = tuple(f for f in ISA_FLAGS if f in flags)
    bf16 = any(f in flags for f in BF16_FLAGS) or ("AMX" in cap.upper() or "BF16" in cap.upper())
    return CpuFeatures(model=model, flags=have, torch_capability=cap, bf16_units=bool(bf16))


@dataclass(frozen=True)
class PrecisionPlan:
    """A resolved precision: what ``predict`` runs in.

    requested : what was asked ("auto", "fp32", "bf16", "fp16").  precision : what runs ("fp32", "bf16",
    "fp16").  device_type : "cpu" or "cuda".  channels_last : conv weights and inputs in channels_last
    (2-D) / channels_last_3d (3-D) memory format.  reason : one line saying why.
    """

    requested: str
    precision: str
    device_type: str
    channels_last: bool
    reason: str

    @property
    def dtype(self) -> torch.dtype:
        return _DTYPES[self.precision]

    @property
    def reduced(self) -> bool:
        return self.precision != "fp32"

    def autocast(self) -> contextlib.AbstractContextManager:
        """``torch.autocast`` for a reduced precision, a null context for fp32."""
        if not self.reduced:
            return contextlib.nullcontext()
        return torch.autocast(self.device_type, dtype=self.dtype)

    def provenance(self) -> dict[str, Any]:
        """JSON-able record for ``Predictions.provenance`` / benchmark results."""
        d = dataclasses.asdict(self)
        if self.device_type == "cpu":
            f = cpu_features()
            d["cpu"], d["cpu_flags"] = f["model"], list(f["flags"])
        return d


def resolve_precision(requested: str | None = "auto", device: str | torch.device = "cpu", *, conv_net: bool = True,
                      cpu_bf16_units: bool | None = None, cuda_bf16: bool | None = None) -> PrecisionPlan:
    """The plan for ``requested`` on ``device``.

    conv_net : the model is an image / voxel convolutional network (gets channels_last on CPU and on CUDA's reduced paths).
    cpu_bf16_units / cuda_bf16 : override what the hardware reports (``None`` = ask it); for tests and
    for a user who knows better. Environment ``GRASPFACTORY_PRECISION`` replaces ``auto`` when set.
    Raises ``ValueError`` naming the allowed values for an unknown precision, and for fp16 on a CPU.
    """
    req = "auto" if requested is None else str(requested).strip().lower()
    if req == "auto":
        req_env = os.environ.get("GRASPFACTORY_PRECISION", "").strip().lower()
        if req_env and req_env != "auto":
            if req_env not in PRECISIONS:
                raise ValueError(f"environment GRASPFACTORY_PRECISION={req_env!r}: allowed values {list(PRECISIONS)}")
            plan = resolve_precision(req_env, device, conv_net=conv_net, cpu_bf16_units=cpu_bf16_units,
                                     cuda_bf16=cuda_bf16)
            return dataclasses.replace(plan, requested="auto", reason=f"GRASPFACTORY_PRECISION={req_env}; {plan.reason}")
    if req not in PRECISIONS:
        raise ValueError(f"precision {requested!r}: allowed values {list(PRECISIONS)}")
    dev = torch.device(device)
    kind = dev.type
    if kind not in ("cpu", "cuda"):
        if req in ("auto", "fp32"):
            return PrecisionPlan(req, "fp32", kind, False, f"device {kind}: fp32 only")
        raise ValueError(f"precision {req!r} on device {kind!r}: only fp32 / auto are supported there")
    if kind == "cuda":
        bf16_ok = (torch.cuda.is_available() and torch.cuda.is_bf16_supported()) if cuda_bf16 is None else cuda_bf16
        if req == "auto":
            p = "bf16" if bf16_ok else "fp16"
            return PrecisionPlan("auto", p, "cuda", conv_net, f"CUDA: {p} autocast"
                                 + (" (bf16 supported)" if bf16_ok else " (no bf16 on this GPU)"))
        if req == "fp32":
            return PrecisionPlan("fp32", "fp32", "cuda", False, "fp32 requested")
        return PrecisionPlan(req, req, "cuda", conv_net, f"{req} autocast requested")
    units = cpu_features()["bf16_units"] if cpu_bf16_units is None else bool(cpu_bf16_units)
    if req == "fp16":
        raise ValueError("precision 'fp16' runs on CUDA only; on a CPU use bf16, fp32 or auto")
    if req == "auto":
        if units:
            return PrecisionPlan("auto", "bf16", "cpu", conv_net, "CPU has bf16 matrix units (AMX / AVX-512-BF16): "
                                 "bf16 autocast" + (" + channels_last" if conv_net else ""))
        return PrecisionPlan("auto", "fp32", "cpu", conv_net, "CPU without bf16 units (no amx_bf16 / avx512_bf16): fp32"
                             + (" + channels_last" if conv_net else ""))
    if req == "fp32":
        return PrecisionPlan("fp32", "fp32", "cpu", conv_net, "fp32 requested" + (" + channels_last" if conv_net else ""))
    return PrecisionPlan("bf16", "bf16", "cpu", conv_net, "bf16 autocast requested"
                         + ("" if units else " (this CPU has no bf16 units: emulated, slow)"))


def to_float32(obj: Any) -> Any:
    """Floating tensors of a nested dict / list / tuple → float32 (others unchanged)."""
    if isinstance(obj, torch.Tensor):
        return obj.float() if obj.is_floating_point() and obj.dtype != torch.float32 else obj
    if isinstance(obj, Mapping):
        return {k: to_float32(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(to_float32(v) for v in obj)
    return obj


def _memory_format(ndim: int, channels_last: bool) -> torch.memory_format:
    if not channels_last:
        return torch.contiguous_format
    return torch.channels_last if ndim == 4 else torch.channels_last_3d


def fold_batchnorm(conv: torch.nn.Module, bn: torch.nn.Module) -> torch.nn.Module:
    """``bn(conv(x))`` as one convolution (eval statistics): a new ``Conv{1,2,3}d`` / ``ConvTranspose{1,2,3}d``
    with W' = γ/σ·W (per output channel: dim 0, or dim 1 of a transposed convolution's weight) and
    b' = β + γ/σ·(b − μ). ``conv`` and ``bn`` are not changed."""
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    transpose = isinstance(conv, torch.nn.modules.conv._ConvTransposeNd)
    return fuse_conv_bn_eval(conv.eval(), bn.eval(), transpose=transpose)


#: model → {(precision, device type, channels_last): (key of its parameters' storage and versions, the inference
#: copy)}; see FastInference
_INFERENCE_COPIES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _weights_key(module: torch.nn.Module, plan: PrecisionPlan) -> tuple:
    """Changes whenever a parameter or buffer is replaced or updated in place (optimizer step, load_state_dict)."""
    ts = [*module.parameters(), *module.buffers()]
    return (plan.precision, plan.device_type, plan.channels_last,
            tuple((t.data_ptr(), t._version, t.device.type) for t in ts))


class FastInference:
    """Mixin of ``nn.Module`` grasp models: precision plans, memory formats and autocast for ``predict``.

    ``conv_net`` (class attribute): True for image / voxel networks, which get ``channels_last`` conv
    weights and inputs on the fast path. ``last_plan`` holds the plan of the latest ``infer`` / ``inference``.

    ``uses_inference_copy`` (class attribute): :meth:`infer` runs a cached copy of the model rewritten by
    :meth:`fuse_for_inference` (BatchNorm folded into the convolutions, activations and residual adds fused,
    layers composed) whose weights *are* in the plan's dtype (and layout), on inputs cast to that dtype, without
    autocast — one copy per plan (fp32 too: the rewrites alone make the fp32 path 1.3–2.8× faster on CPU).
    Autocast would recast every weight on every call and round-trip the activations through fp32 around the ops
    it keeps in fp32 (LayerNorm, BatchNorm, residual adds); the copy does neither. A copy is rebuilt when any
    parameter or buffer changes (storage or in-place version), so training between predictions is seen.
    """

    conv_net: bool = False
    uses_inference_copy: bool = False
    #: submodules (``get_submodule`` names, after :meth:`fuse_for_inference`) the inference copy keeps in float32:
    #: layers whose reduced-precision kernel is slower than the fp32 one (VGN's one-channel first convolution)
    float32_modules: tuple[str, ...] = ()
    last_plan: PrecisionPlan | None = None

    def _device(self) -> torch.device:
        for p in self.parameters():  # type: ignore[attr-defined]
            return p.device
        for b in self.buffers():  # type: ignore[attr-defined]
            return b.device
        return torch.device("cpu")

    def precision_plan(self, precision: str | None = None) -> PrecisionPlan:
        """The plan ``precision`` resolves to on the device the model's parameters live on."""
        return resolve_precision(precision, self._device(), conv_net=self.conv_net)

    def _set_memory_format(self, channels_last: bool) -> None:
        want = bool(channels_last and self.conv_net)
        if getattr(self, "_channels_last", False) == want:
            return
        for p in self.parameters():  # type: ignore[attr-defined]
            if p.dim() in (4, 5):
                p.data = p.data.contiguous(memory_format=_memory_format(p.dim(), want))
        self._channels_last = want

    def fuse_for_inference(self) -> None:
        """Rewrite this (eval, no-grad) copy for inference in place: fold BatchNorm into the convolutions
        (see :func:`fold_batchnorm`). Called on the inference copy only, never on the trained model.
        The default does nothing; models with ``uses_inference_copy`` override it."""

    def inference_copy(self, plan: PrecisionPlan) -> torch.nn.Module:
        """The cached inference copy for ``plan`` (see the class doc): eval, no grad, rewritten by
        :meth:`fuse_for_inference`, floating parameters and buffers in ``plan.dtype`` (but
        :attr:`float32_modules`), conv weights in channels_last when the plan says so."""
        key = _weights_key(self, plan)  # type: ignore[arg-type]
        copies = _INFERENCE_COPIES.setdefault(self, {})
        got = copies.get(key[:3])
        if got is not None and got[0] == key:
            return got[1]
        net = copy.deepcopy(self)
        net.eval()  # type: ignore[attr-defined]
        net.requires_grad_(False)  # type: ignore[attr-defined]
        net.fuse_for_inference()  # type: ignore[attr-defined]
        net.to(plan.dtype)  # type: ignore[attr-defined]
        for name in self.float32_modules:
            net.get_submodule(name).float()  # type: ignore[attr-defined]
        for p in net.parameters():  # type: ignore[attr-defined]
            if p.dim() in (4, 5):
                p.data = p.data.contiguous(memory_format=_memory_format(p.dim(), plan.channels_last and self.conv_net))
        copies[key[:3]] = (key, net)
        return net

    @contextlib.contextmanager
    def inference(self, precision: str | None = None) -> Iterator[PrecisionPlan]:
        """Eval mode, no grad, the plan's memory format and autocast; the previous train mode afterwards."""
        plan = self.precision_plan(precision)
        was = self.training  # type: ignore[attr-defined]
        self.eval()  # type: ignore[attr-defined]
        if not self.uses_inference_copy:  # (a copy has its own layout; converting the model would rebuild it)
            self._set_memory_format(plan.channels_last)
        self.last_plan = plan
        try:
            with torch.no_grad(), plan.autocast():
                yield plan
        finally:
            self.train(was)  # type: ignore[attr-defined]

    def inference_target(self, plan: PrecisionPlan, batch: dict[str, Any]) -> tuple[torch.nn.Module, dict[str, Any], bool]:
        """What :meth:`infer` runs for ``plan`` (inside :meth:`inference`): ``(module, batch, native)`` — the
        inference copy and the inputs cast for it (``native`` True, to run with autocast off), or this
        model and the inputs in the plan's memory format. For benchmarks that time the parts of a forward."""
        cl = plan.channels_last and self.conv_net
        if self.uses_inference_copy:
            net = self.inference_copy(plan)
            batch = {k: (v.to(plan.dtype, memory_format=_memory_format(v.dim(), cl) if v.dim() in (4, 5)
                              else torch.preserve_format)
                         if isinstance(v, torch.Tensor) and v.is_floating_point() else v) for k, v in batch.items()}
            return net, batch, True
        if cl:
            batch = {k: (v.contiguous(memory_format=_memory_format(v.dim(), True))
                         if isinstance(v, torch.Tensor) and v.dim() in (4, 5) else v) for k, v in batch.items()}
        return self, batch, False  # type: ignore[return-value]

    def infer(self, batch: dict[str, Any], precision: str | None = None) -> dict[str, Any]:
        """``forward(batch)`` under the plan of ``precision``; outputs as float32 tensors."""
        with self.inference(precision) as plan:
            net, batch, native = self.inference_target(plan, batch)
            if not native:
                return to_float32(net.forward(batch))
            self.last_plan = dataclasses.replace(plan, reason=f"{plan.reason}; weights held in {plan.precision} "
                                                 "(inference copy, BatchNorm folded, activations fused)")
            with torch.autocast(plan.device_type, enabled=False):
                return to_float32(net.forward(batch))

    def with_provenance(self, pred: Predictions) -> Predictions:
        """``pred`` (Predictions) with the latest plan recorded in ``provenance``."""
        plan = self.last_plan
        if plan is None:
            return pred
        return dataclasses.replace(pred, provenance={**pred.provenance, **plan.provenance()})


def _takes_precision(model: GraspModel) -> bool:
    try:
        return "precision" in inspect.signature(model.predict).parameters
    except (TypeError, ValueError):
        return False


def predict_with_plan(model: GraspModel, obs: Observation, precision: str | None = "auto", *, stats: bool = False,
                      gripper: GripperSpec | None = None) -> Predictions:
    """``model.predict(obs)`` in ``precision`` (see module doc), the resolved plan recorded in ``provenance`` —
    what this adds to the model's own ``predict``.

    A model whose ``predict`` takes no ``precision`` (an analytic baseline, a third-party model) runs as it is,
    recorded as fp32; asking such a model for bf16 / fp16 explicitly raises ``ValueError``.

    ``stats``: also record in ``Predictions.stats["between_fingers"]`` what share of the grasp proposals hold any
    observed object point between the fingers of ``gripper`` (a ``labelers.gripper.GripperSpec``, default the
    Franka hand; :func:`graspfactory.models.closing.with_closing_stats`). The CLI's ``predict`` and the benchmark
    evaluators ask for it; timing loops leave it off (it is not part of a model's latency).
    """
    pred = _predict_in_plan(model, obs, precision)
    if stats:
        from graspfactory.models.closing import with_closing_stats

        pred = with_closing_stats(pred, obs, gripper)
    return pred


def _predict_in_plan(model: GraspModel, obs: Observation, precision: str | None) -> Predictions:
    """``model.predict`` with ``precision`` when it takes one; else the plain call, recorded as fp32."""
    if _takes_precision(model):
        return model.predict(obs, precision=precision)
    req = "auto" if precision is None else str(precision).lower()
    if req not in PRECISIONS:
        raise ValueError(f"precision {precision!r}: allowed values {list(PRECISIONS)}")
    if req not in ("auto", "fp32"):
        raise ValueError(f"{getattr(model, 'name', type(model).__name__)}: has no reduced-precision path; "
                         f"use precision 'fp32' or 'auto'")
    pred = model.predict(obs)
    prov = {"requested": req, "precision": "fp32", "device_type": "cpu", "channels_last": False,
            "reason": "model has no reduced-precision path"}
    if dataclasses.is_dataclass(pred) and hasattr(pred, "provenance"):
        return dataclasses.replace(pred, provenance={**pred.provenance, **prov})
    return pred
