"""One trainer for every registered model: optimiser + LR schedule from config, gradient clipping,
checkpoints with provenance, exact resume, a progress bar and a per-run metrics table.

Run directory layout::

    RUN_DIR/run.json                     model name + config, train config, data, spec hash, versions
    RUN_DIR/checkpoints/step-000500.pt   torch.save of plain tensors / dicts (loaded with weights_only=True)
    RUN_DIR/checkpoints/last.pt          the latest checkpoint (written atomically: tmp + rename)
    RUN_DIR/metrics/steps-000000.csv     one CSV per training session of this run (never a shared file)

Determinism: every random consumer of a run draws from its own named stream of the run seed
(:func:`graspfactory.factory.core.rng.stream_rng`): the batch order of epoch e is a permutation drawn
from stream ``"batch_order"`` at (e,) (:class:`~graspfactory.models.data.BatchPlan`); item i of epoch e
(a scene, or a (scene, grasp) pair for a model whose sampler is ``"pairs"``) is made with
``models.data.sample_rng(seed, e, i)`` (stream ``"train"``, or ``"eval"`` without augmentation); the
initial weights come from stream ``"init"``; torch's generator is reseeded from stream ``"dropout"`` at
(step,) before every step. No two consumers share a stream, and a run resumed from a checkpoint
continues exactly as an uninterrupted run would (on the same device and thread count).

Data. Each step's batch depends on its step alone, so it is made ahead, in ``LoaderConfig.workers``
processes (``torch.utils.data.DataLoader``, ``prefetch`` batches each; default one worker on a 2-core
machine, whose trainer keeps its intra-op threads), from records projected to the fields the model declares
and cached by bytes (``models.data``): the weights after N steps are the same for any worker count.

Optimisers and LR schedules are registries (:data:`OPTIMIZERS`, :data:`SCHEDULES`): adding one is one
registration, and :class:`TrainConfig` accepts exactly the registered names.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import logging
import math
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from graspfactory.factory.core.provenance import git_revision, package_versions
from graspfactory.factory.core.rng import stream_seed
from graspfactory.models.config import config_json
from graspfactory.models.data import (
    STATS_KEY,
    BatchPlan,
    LoaderConfig,
    SceneDataset,
    StepBatches,
    collate,
    iterate_batches,
    to_device,
)
from graspfactory.models.metrics_log import MetricsLog
from graspfactory.models.registry import build_model
from graspfactory.models.train_config import (
    TrainConfig,
    lr_at,
    make_optimizer,
    parse_stages,
    stage_at,
    train_config_for,
)
from graspfactory.models.validation import EarlyStopping, Validator, split_by_scene

log = logging.getLogger(__name__)

CHECKPOINT_FORMAT = "graspfactory-checkpoint/1"


class CheckpointError(ValueError):
    """A checkpoint that cannot be used here (another architecture, another dataset, unreadable)."""


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(name)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {name!r} requested but CUDA is not available; use device=cpu or auto")
    return dev


@functools.lru_cache(maxsize=1)
def _versions() -> tuple[tuple[str, str | None], ...]:
    return tuple(sorted({"python": platform.python_version(), **package_versions(),
                         "git_revision": git_revision() or ""}.items()))


def versions() -> dict[str, str | None]:
    """Python and package versions (the project's one collector,
    :func:`graspfactory.factory.core.provenance.package_versions`) and the git revision; cached per process."""
    return dict(_versions())


# ============================================================================================ checkpoints


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """torch.save of plain data, atomically (tmp + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def best_checkpoint(run_dir: str | Path) -> Path:
    """``run_dir/checkpoints/best.pt`` (the lowest validation loss) when the run validated, else ``last.pt``."""
    ck = Path(run_dir) / "checkpoints"
    return ck / "best.pt" if (ck / "best.pt").is_file() else ck / "last.pt"


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """A checkpoint dict (``torch.load(weights_only=True)``). ``path`` may be a run directory: its best checkpoint
    by validation loss (``checkpoints/best.pt``) when it has one, else the last."""
    p = Path(path)
    if p.is_dir():
        p = best_checkpoint(p)
    if not p.is_file():
        raise CheckpointError(f"no checkpoint at {p}")
    try:
        ck = torch.load(p, map_location=map_location, weights_only=True)
    except Exception as e:
        raise CheckpointError(f"cannot read checkpoint {p}: {e}") from e
    if not isinstance(ck, dict) or ck.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{p} is not a graspfactory checkpoint (expected format {CHECKPOINT_FORMAT!r})")
    ck["model_config"] = json.loads(ck["model_config"])
    ck["train_config"] = json.loads(ck["train_config"])
    return ck


def check_architecture(model: Any, ck: dict[str, Any], where: str = "checkpoint") -> None:
    """Raise :class:`CheckpointError` unless ``ck`` holds weights of ``model``'s architecture and config."""
    if ck["model_name"] != model.name:
        raise CheckpointError(f"{where} holds a {ck['model_name']!r} model, not {model.name!r}; "
                              "load it with its own architecture or train into another directory")
    want = json.loads(config_json(model.config))
    # a key added to the config since the checkpoint was written holds its default there
    try:
        defaults = json.loads(config_json(type(model.config)()))
    except Exception:  # noqa: BLE001 - a config class without defaults: nothing to fill in
        defaults = {}
    have = {**{k: v for k, v in defaults.items() if k not in ck["model_config"]}, **ck["model_config"]}
    if have != want:
        diff = sorted(k for k in set(want) | set(have) if want.get(k) != have.get(k))
        raise CheckpointError(f"{where} holds a {model.name!r} model with another config (differs in {diff}); "
                              "use the same config or another run directory")


def load_weights(model: Any, ck: dict[str, Any]) -> None:
    """Checked load of a checkpoint's weights (and training stage) into ``model``."""
    check_architecture(model, ck)
    model.load_state_dict(ck["state_dict"])
    if ck.get("stage") and hasattr(model, "set_stage"):
        model.set_stage(ck["stage"])


def load_model(path: str | Path, device: str | torch.device = "cpu") -> tuple[Any, dict[str, Any]]:
    """Rebuild the model of a checkpoint (or run directory) and load its weights. Returns (model, checkpoint)."""
    ck = load_checkpoint(path, map_location=device)
    model = build_model(ck["model_name"], ck["model_config"])
    load_weights(model, ck)
    model.to(device).eval()
    return model, ck


# ============================================================================================ trainer


@dataclass
class TrainResult:
    """What a fit did. ``checkpoint``: the one to use (the best by validation loss when the run validated);
    ``stopped``: why it ended — "steps", "patience" (early stopping) or "budget" (``max_minutes``)."""

    run_dir: Path
    start_step: int
    step: int
    last_metrics: dict[str, float]
    checkpoint: Path | None
    stopped: str = "steps"
    best_step: int = -1
    best_val_loss: float = float("nan")


def dataset_hash(dataset: Any) -> str:
    """Spec hash of the training data plus the selected indices (so subsets are told apart)."""
    h = getattr(dataset, "spec_hash", "") or ""
    idx = getattr(dataset, "indices", None)
    if idx is None:
        return h
    digest = hashlib.sha256(np.asarray(idx, np.int64).tobytes()).hexdigest()[:12]
    return f"{h}:{len(idx)}:{digest}"


class Trainer:
    """Train ``model`` on ``dataset`` (a :class:`~models.data.SceneDataset`) into ``run_dir``.

    With ``resume`` (default) an existing ``run_dir/checkpoints/last.pt`` is continued; it must hold the
    same architecture/config and the same data, else :class:`CheckpointError`.
    """

    def __init__(self, model: Any, dataset: SceneDataset, config: TrainConfig, run_dir: str | Path, *,
                 resume: bool = True, data_source: str = "", loader: LoaderConfig | None = None,
                 validation: SceneDataset | None = None) -> None:
        if not getattr(model, "trainable", True) or not any(True for _ in model.parameters()):
            raise ValueError(f"model {model.name!r} has no learned parameters (an analytic baseline): nothing to "
                             f"train; use it directly with `graspfactory predict` / the benchmark runner")
        self.model = model
        self.dataset = dataset
        self.config = config
        self.run_dir = Path(run_dir)
        self.data_source = data_source
        self.loader = LoaderConfig() if loader is None else loader
        self.device = resolve_device(config.device)
        self.model.to(self.device)
        self.stages = parse_stages(config.stages, config.steps)
        if self.stages and not hasattr(model, "set_stage"):
            raise ValueError(f"train config sets stages but model {model.name!r} has no training stages")
        self.optimizer = make_optimizer([p for p in model.parameters()], config)
        self.step = 0
        self.data_hash = dataset_hash(dataset)
        self.validator = None if validation is None else Validator(validation, config.batch_size,
                                                                     max_items=config.val_items, seed=config.seed)
        self.stopping = EarlyStopping(config.patience, config.min_delta)
        last = self.run_dir / "checkpoints" / "last.pt"
        if resume and last.is_file():
            self._resume(last)

    # ------------------------------------------------------------------ state
    def _resume(self, path: Path) -> None:
        ck = load_checkpoint(path, map_location=self.device)
        check_architecture(self.model, ck, where=f"run directory {self.run_dir}")
        if ck.get("dataset_hash", "") != self.data_hash:
            raise CheckpointError(f"run directory {self.run_dir} was trained on other data (dataset hash "
                                  f"{ck.get('dataset_hash')!r}, now {self.data_hash!r}); use another --out")
        load_weights(self.model, ck)
        self.optimizer.load_state_dict(ck["optimizer"])
        self.step = int(ck["step"])
        self.stopping.restore(ck.get("validation"))
        log.info("resuming %s from step %d", self.run_dir, self.step)

    def checkpoint_payload(self) -> dict[str, Any]:
        return {"format": CHECKPOINT_FORMAT, "model_name": self.model.name,
                "model_config": config_json(self.model.config),
                "train_config": config_json(self.config), "dataset_hash": self.data_hash,
                "dataset_spec_hash": getattr(self.dataset, "spec_hash", ""), "data_source": self.data_source,
                "seed": self.config.seed, "versions": versions(), "step": self.step,
                "stage": getattr(self.model, "stage", ""), "validation": self.stopping.state(),
                "state_dict": {k: v.detach().cpu() for k, v in self.model.state_dict().items()},
                "optimizer": _to_cpu(self.optimizer.state_dict())}

    def save(self) -> Path:
        payload = self.checkpoint_payload()
        ckdir = self.run_dir / "checkpoints"
        path = ckdir / f"step-{self.step:06d}.pt"
        save_checkpoint(path, payload)
        save_checkpoint(ckdir / "last.pt", payload)
        return path

    def write_run_json(self) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        info = {"model_name": self.model.name, "model_config": self.model.config.to_dict(),
                "train_config": self.config.to_dict(), "data_source": self.data_source,
                "dataset_hash": self.data_hash, "dataset_spec_hash": getattr(self.dataset, "spec_hash", ""),
                "num_scenes": int(getattr(self.dataset, "num_scenes", len(self.dataset))),
                "sampler": getattr(self.dataset, "sampler", "scenes"), "items_per_epoch": len(self.dataset),
                "record_fields": sorted(getattr(self.dataset, "fields", ())),
                "loader": {"workers": self.loader.resolved_workers(), "prefetch": self.loader.prefetch,
                           "cache_bytes": int(getattr(getattr(self.dataset, "cache", None), "max_bytes", 0))},
                "versions": versions(), "device": str(self.device),
                "validation_scenes": self.validator.scenes if self.validator is not None else []}
        tmp = self.run_dir / f".run.json.tmp-{os.getpid()}"
        tmp.write_text(json.dumps(info, indent=2, sort_keys=True, default=str))
        os.replace(tmp, self.run_dir / "run.json")

    # ------------------------------------------------------------------ batches
    @property
    def plan(self) -> BatchPlan:
        """Items of each step's batch (``models.data.BatchPlan``: a seeded permutation per epoch)."""
        return BatchPlan(len(self.dataset), self.config.batch_size, self.config.seed)

    def batch_indices(self, step: int) -> tuple[int, np.ndarray]:
        """(epoch, dataset items) of the batch of ``step``; epochs are seeded permutations."""
        return self.plan(step)

    def make_batch(self, step: int) -> dict[str, Any]:
        """The batch of ``step``, made in this process, on the trainer's device."""
        epoch, idx = self.batch_indices(step)
        return to_device(collate([self.dataset.sample(int(i), epoch) for i in idx]), self.device)

    # ------------------------------------------------------------------ loop
    def _enter_step(self) -> tuple[str | None, float]:
        """Enter the training stage of the current step (models trained in stages) and set its learning rate on
        every parameter group; returns (stage or None, lr)."""
        stage = stage_at(self.stages, self.step)
        if stage is not None and getattr(self.model, "stage", None) != stage:
            self.model.set_stage(stage)
            self.model.train()
        lr = lr_at(self.config, self.step)
        for g in self.optimizer.param_groups:
            g["lr"] = lr
        return stage, lr

    def _optimise(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float], float]:
        """One optimiser update on ``batch`` (tensors on the device): the forward under the step's dropout seed
        (stream ``"dropout"`` at the current step), the loss (a non-finite one raises), backward, gradient
        clipping when ``grad_clip`` > 0; returns (loss, the model's metrics, the gradient norm or NaN)."""
        torch.manual_seed(stream_seed(self.config.seed, "dropout", self.step))
        outputs = self.model(batch)
        loss, metrics = self.model.loss(outputs, batch)
        if not torch.isfinite(loss):
            raise FloatingPointError(f"non-finite loss {float(loss)} at step {self.step}; "
                                     "lower the learning rate (--set lr=...) or enable grad_clip")
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        gnorm = float("nan")
        params = [p for p in self.model.parameters() if p.grad is not None]
        if self.config.grad_clip > 0 and params:
            gnorm = float(torch.nn.utils.clip_grad_norm_(params, self.config.grad_clip))
        self.optimizer.step()
        return loss, metrics, gnorm

    def _train_step(self, batches: Any) -> tuple[dict[str, Any], float, float, float]:
        """One step on the next batch: (its metrics row, the loss, seconds of the step, seconds waiting for data)."""
        stage, lr = self._enter_step()
        t0 = time.perf_counter()
        batch = next(batches)  # made before the reseed: data never touches torch's generator
        info = batch.pop(STATS_KEY, {})
        batch = to_device(batch, self.device)
        t1 = time.perf_counter()
        loss, metrics, gnorm = self._optimise(batch)
        self.step += 1
        t2 = time.perf_counter()
        row = {"step": self.step, "lr": lr, "grad_norm": gnorm, "stage": stage or "", "data_s": t1 - t0,
               "step_s": t2 - t1, "read_s": info.get("read_s", float("nan")), "make_s": info.get("make_s", float("nan")),
               "cache_bytes": info.get("bytes", 0), "cache_hits": info.get("hits", 0),
               "cache_misses": info.get("misses", 0), **{k: float(v) for k, v in metrics.items()}}
        return row, float(row.get("loss", float(loss.detach()))), t2 - t0, t1 - t0

    def _validate(self, log: MetricsLog) -> None:
        """One validation pass at the current step: its row in ``metrics/val-*.csv``; ``best.pt`` when it improved."""
        val = self.validator(self.model, self.device)
        improved = self.stopping.update(self.step, val["loss"])
        log.val({"step": self.step, **{f"val_{k}": v for k, v in val.items()}, "best": improved})
        if improved:
            save_checkpoint(self.run_dir / "checkpoints" / "best.pt", self.checkpoint_payload())

    def fit(self, steps: int | None = None, *, progress: bool = True, leave: bool = True) -> TrainResult:
        """Train until ``steps`` total steps (default ``config.steps``), early stopping (``patience``) or the
        wall-clock budget (``max_minutes``), whichever comes first; checkpoints every ``checkpoint_every`` steps and
        at the end; with a validation set, validates every ``val_every`` steps and after the last, keeping
        ``best.pt``. Batches come from :func:`models.data.iterate_batches` (``self.loader``: worker processes with
        prefetch); the bar shows step, loss, validation loss, steps/s, the share of the step spent waiting for data
        and the ETA (``leave=False``: it disappears when done, for nested bars)."""
        from tqdm.auto import tqdm

        cfg = self.config
        total, start = (cfg.steps if steps is None else int(steps)), self.step
        self.write_run_json()
        every = cfg.val_every or 100
        deadline = time.monotonic() + 60.0 * cfg.max_minutes if cfg.max_minutes > 0 else math.inf
        stopped, last_metrics, ckpt, validated = "steps", {}, None, -1
        self.model.train()
        batches = iterate_batches(StepBatches(self.dataset, self.plan), range(start, total), self.loader)
        ema_step = ema_data = None
        fmt = "{desc}: {percentage:3.0f}%|{bar}| step {n_fmt}/{total_fmt} [{elapsed}<{remaining}{postfix}]"
        with MetricsLog(self.run_dir / "metrics", start) as log, \
                tqdm(total=total, initial=start, disable=not progress, desc=f"train {self.model.name}",
                     unit="step", dynamic_ncols=True, bar_format=fmt, leave=leave) as bar:
            try:
                while self.step < total:
                    row, loss, dt, dt_data = self._train_step(batches)
                    last_metrics = {k: v for k, v in row.items() if k not in MetricsLog.TIMING}
                    if self.step % max(cfg.log_every, 1) == 0 or self.step == total:
                        log.step(row)
                    if self.validator is not None and (self.step % every == 0 or self.step == total):
                        self._validate(log)
                        validated = self.step
                    a = 0.1 if ema_step is not None else 1.0
                    ema_step = (1 - a) * (ema_step or 0.0) + a * dt
                    ema_data = (1 - a) * (ema_data or 0.0) + a * dt_data
                    val = f", val {self.stopping.best:.4g}" if math.isfinite(self.stopping.best) else ""
                    bar.set_postfix_str(f"loss {loss:.4g}{val}, {1.0 / max(ema_step, 1e-9):.3g} steps/s, "
                                        f"data {100.0 * ema_data / max(ema_step, 1e-9):.0f}%", refresh=False)
                    bar.update(1)
                    if self.step == total:
                        bar.refresh()  # the last step is always drawn (tqdm skips draws within its min interval)
                    if self.stopping.should_stop or time.monotonic() > deadline:
                        stopped = "patience" if self.stopping.should_stop else "budget"
                        log_stop(self.model.name, stopped, self.step, self.stopping)
                        break
                    if cfg.checkpoint_every > 0 and self.step % cfg.checkpoint_every == 0 and self.step < total:
                        ckpt = self.save()
            finally:
                batches.close()  # stops the loader's workers
            if self.validator is not None and self.step > start and validated != self.step:
                self._validate(log)  # a run cut short by its budget is judged at the step it stopped
        if self.step > start or not (self.run_dir / "checkpoints" / "last.pt").exists():
            ckpt = self.save()
        best = self.run_dir / "checkpoints" / "best.pt"
        return TrainResult(self.run_dir, start, self.step, last_metrics, best if best.is_file() else ckpt, stopped,
                           self.stopping.best_step, self.stopping.best if math.isfinite(self.stopping.best)
                           else float("nan"))


def log_stop(model: str, why: str, step: int, stopping: EarlyStopping) -> None:
    if why == "patience":
        log.info("%s: stopped at step %d: no validation improvement in %d evaluations (best %.5g at step %d)",
                 model, step, stopping.bad, stopping.best, stopping.best_step)
    else:
        log.info("%s: stopped at step %d: the wall-clock budget (max_minutes) is spent", model, step)


def _to_cpu(obj: Any) -> Any:
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, dict):
        return {k: _to_cpu(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_to_cpu(v) for v in obj)
    return obj


def train(model_name: str, data: Any, run_dir: str | Path, *, config: str | dict = "lite",
          overrides: dict[str, Any] | None = None, steps: int | None = None, progress: bool = True,
          resume: bool = True, indices: Any = None, workers: int = -1, cache: str | int | None = "auto",
          prefetch: int = 2, leave: bool = True) -> TrainResult:
    """Build ``model_name`` (preset or dict ``config``; ``overrides`` split between model and train
    configs by key; ``model.k`` / ``train.k`` disambiguate) and train it on ``data``.

    ``workers`` data-loading processes (-1 = ``models.data.default_workers()``, 0 = in this process) with
    ``prefetch`` batches each; ``cache`` the byte budget of the projected-record cache (``models.data.cache_budget``:
    ``"auto"``, ``"off"``, ``"2G"``). Neither changes the trained weights. ``val_fraction`` > 0 in the train config
    holds that share of the scenes out for validation (``models.validation``: early stopping, ``best.pt``)."""
    model_over, train_over = split_overrides(model_name, config, overrides or {})
    preset = config if isinstance(config, str) else str(dict(config).get("preset", "lite"))
    mcfg: Any = config if not model_over else ({"preset": config, **model_over} if isinstance(config, str)
                                               else {**dict(config), **model_over})
    tcfg = train_config_for(model_name, preset, train_over)
    if steps is not None:
        tcfg = tcfg.replace(steps=int(steps))
    torch.manual_seed(stream_seed(tcfg.seed, "init"))  # initial weights follow the run seed
    model = build_model(model_name, mcfg)
    ds = SceneDataset(data, model, train=True, seed=tcfg.seed, indices=indices, cache=cache)
    val = None
    if tcfg.val_fraction > 0:  # whole scenes held out of the training data (models/validation.py)
        tr, va = split_by_scene(ds.indices, tcfg.val_fraction, tcfg.seed)
        ds = SceneDataset(ds.records, model, train=True, seed=tcfg.seed, indices=tr, cache=cache)
        val = SceneDataset(ds.records, model, train=False, seed=tcfg.seed, indices=va, cache="off")
    model = _fit_inputs_to_data(model_name, model, mcfg, model_over, ds, tcfg.seed)
    ds.model = model
    if val is not None:
        val.model = model
    return Trainer(model, ds, tcfg, run_dir, resume=resume, loader=LoaderConfig(workers=int(workers), prefetch=prefetch),
                   data_source=str(data) if isinstance(data, (str, Path)) else "",
                   validation=val).fit(progress=progress, leave=leave)


def _fit_inputs_to_data(model_name: str, model: Any, mcfg: Any, model_over: dict[str, Any], ds: SceneDataset,
                        seed: int) -> Any:
    """The model rebuilt with the inputs the dataset holds when its configured ones are missing there
    (``model.inputs_for(record)``, e.g. an RGB model on a depth-only dataset → depth), unless the user set
    those keys with ``--set``; logs the input used either way."""
    adapt = getattr(model, "inputs_for", None)
    if adapt is not None:
        change, why = adapt(ds.record(0))
        change = {k: v for k, v in change.items() if k not in model_over}
        if change:
            base = {"preset": mcfg} if isinstance(mcfg, str) else dict(mcfg)
            torch.manual_seed(stream_seed(seed, "init"))
            model = build_model(model_name, {**base, **change})
            log.warning("%s: %s", model_name, why)
    inp = getattr(model.config, "input", None)
    kind = getattr(model, "input_kind", "")
    log.info("%s: training on input %s", model_name,
             f"{inp!r} ({getattr(kind, 'value', kind)})" if inp is not None else repr(getattr(kind, "value", kind)))
    return model


def split_overrides(model_name: str, config: Any, overrides: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split ``--set`` overrides into (model config keys, train config keys)."""
    probe = build_model(model_name, config)
    model_keys = {f.name for f in dataclasses.fields(probe.config)}
    train_keys = {f.name for f in dataclasses.fields(TrainConfig)}
    m, t = {}, {}
    for k, v in overrides.items():
        if k.startswith("model."):
            m[k[6:]] = v
        elif k.startswith("train."):
            t[k[6:]] = v
        elif k in model_keys and k in train_keys:
            raise ValueError(f"--set {k}: both a model and a train config key; write model.{k} or train.{k}")
        elif k in model_keys:
            m[k] = v
        elif k in train_keys:
            t[k] = v
        else:
            raise ValueError(f"--set {k}: unknown key; model keys: {sorted(model_keys)}; "
                             f"train keys: {sorted(train_keys)}")
    return m, t
