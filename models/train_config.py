"""Optimisation settings of the one trainer: :class:`TrainConfig`, the optimiser and learning-rate schedule
registries, training stages, and the per-model presets (``full``: the paper's recipe; ``lite``: quick CPU runs)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from graspfactory.factory.core.registry import Registry
from graspfactory.models.config import ModelConfig, resolve_config


@dataclass(frozen=True)
class TrainConfig(ModelConfig):
    """Optimisation settings. ``stages`` (Trans-CNN) is ``"name:fraction,..."`` or ``"name:steps,..."``."""

    steps: int = 1000
    batch_size: int = 8
    optimizer: str = "adam"  #: adam | adamw | sgd
    lr: float = 1e-3
    momentum: float = 0.9  #: sgd only
    weight_decay: float = 0.0
    schedule: str = "constant"  #: constant | cosine | step
    warmup_steps: int = 0
    step_size: int = 1000  #: step schedule: multiply by ``gamma`` every ``step_size`` steps
    gamma: float = 0.1
    min_lr_ratio: float = 0.0  #: cosine floor as a fraction of lr
    grad_clip: float = 1.0  #: max global gradient norm; 0 disables
    seed: int = 0
    log_every: int = 1  #: metrics row every n steps
    checkpoint_every: int = 500
    device: str = "auto"  #: auto (CUDA when present) | cpu | cuda | cuda:N
    stages: str = ""  #: e.g. "cnn:0.25,transformer:0.25,end_to_end:0.5" for models with set_stage()
    # when it is done (models/validation.py): a validation split by scene, early stopping, a wall-clock budget
    val_fraction: float = 0.0  #: share of the training scenes held out for validation; 0: no validation
    val_every: int = 0  #: validate every n steps (and after the last); 0 with val_fraction > 0: every 100
    val_items: int = 0  #: validation items per pass (a fixed seeded choice); 0: all
    patience: int = 0  #: stop after this many validations without improvement; 0: run to ``steps``
    min_delta: float = 0.0  #: an improvement must lower the validation loss by more than this
    max_minutes: float = 0.0  #: wall-clock budget of one fit (minutes); 0: none

    def __post_init__(self) -> None:
        for what, registry, name in (("optimizer", OPTIMIZERS, self.optimizer), ("schedule", SCHEDULES, self.schedule)):
            if name not in registry:
                raise ValueError(f"TrainConfig.{what}: unknown {registry.kind} {name!r}; "
                                 f"known: {', '.join(registry.names())}")


#: ``OPTIMIZERS.get(name)(params, cfg)`` → a torch optimiser.
OPTIMIZERS: Registry[Callable[[list, TrainConfig], torch.optim.Optimizer]] = Registry("optimizer")
#: ``SCHEDULES.get(name)(cfg, step)`` → the learning rate of step ``step`` after warm-up.
SCHEDULES: Registry[Callable[[TrainConfig, int], float]] = Registry("schedule")


@OPTIMIZERS.register("adam")
def _adam(params: list, cfg: TrainConfig) -> torch.optim.Optimizer:
    return torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)


@OPTIMIZERS.register("adamw")
def _adamw(params: list, cfg: TrainConfig) -> torch.optim.Optimizer:
    return torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)


@OPTIMIZERS.register("sgd")
def _sgd(params: list, cfg: TrainConfig) -> torch.optim.Optimizer:
    return torch.optim.SGD(params, lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay)


@SCHEDULES.register("constant")
def _constant(cfg: TrainConfig, step: int) -> float:
    return cfg.lr


@SCHEDULES.register("step")
def _step(cfg: TrainConfig, step: int) -> float:
    return cfg.lr * cfg.gamma ** (step // max(cfg.step_size, 1))


@SCHEDULES.register("cosine")
def _cosine(cfg: TrainConfig, step: int) -> float:
    t = min(max(step - cfg.warmup_steps, 0) / max(cfg.steps - cfg.warmup_steps, 1), 1.0)
    lo = cfg.min_lr_ratio * cfg.lr
    return lo + 0.5 * (cfg.lr - lo) * (1 + math.cos(math.pi * t))


#: Per-model training defaults (presets "full" = the paper's recipe, "lite" = quick CPU runs).
TRAIN_PRESETS: dict[str, dict[str, TrainConfig]] = {
    "vgn": {"full": TrainConfig(lr=3e-4, batch_size=32, steps=60000),
            "lite": TrainConfig(lr=1e-3, batch_size=4, steps=2000)},
    "grconvnet": {"full": TrainConfig(lr=1e-3, batch_size=8, steps=50000),
                  "lite": TrainConfig(lr=1e-3, batch_size=8, steps=2000)},
    "transcnn": {"full": TrainConfig(optimizer="sgd", lr=1e-3, momentum=0.9, batch_size=16, steps=40000,
                                     schedule="step", step_size=20000, gamma=0.1,
                                     stages="cnn:0.25,transformer:0.25,end_to_end:0.5"),
                 "lite": TrainConfig(lr=1e-3, batch_size=8, steps=2000,
                                     stages="cnn:0.25,transformer:0.25,end_to_end:0.5")},
}


def train_config_for(model_name: str, preset: str = "lite", overrides: dict[str, Any] | None = None) -> TrainConfig:
    """The training defaults of ``model_name`` for ``preset`` (generic defaults for unknown models) + overrides."""
    base = TRAIN_PRESETS.get(model_name, {}).get(preset, TrainConfig())
    return resolve_config(TrainConfig, {"preset": "x", **(overrides or {})}, {"x": base})


def parse_stages(spec: str, total_steps: int) -> list[tuple[str, int]]:
    """``"a:0.25,b:0.75"`` (fractions) or ``"a:100,b:300"`` (steps) → [(name, end_step), ...]."""
    if not spec:
        return []
    parts = []
    for item in spec.split(","):
        name, _, amount = item.strip().partition(":")
        if not name or not amount:
            raise ValueError(f"bad stages entry {item!r}: expected name:fraction or name:steps, e.g. 'cnn:0.25'")
        parts.append((name.strip(), float(amount)))
    fractional = all(a <= 1.0 for _, a in parts)
    out, end = [], 0
    for i, (name, amount) in enumerate(parts):
        n = int(round(amount * total_steps)) if fractional else int(amount)
        end = total_steps if (i == len(parts) - 1 and fractional) else end + n
        out.append((name, end))
    return out


def stage_at(stages: list[tuple[str, int]], step: int) -> str | None:
    for name, end in stages:
        if step < end:
            return name
    return stages[-1][0] if stages else None


def lr_at(cfg: TrainConfig, step: int) -> float:
    """Learning rate of step ``step`` (0-based)."""
    if cfg.warmup_steps > 0 and step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    return SCHEDULES.get(cfg.schedule)(cfg, step)


def make_optimizer(params: list[torch.nn.Parameter], cfg: TrainConfig) -> torch.optim.Optimizer:
    return OPTIMIZERS.get(cfg.optimizer)(params, cfg)
