"""The checkpoint cache of the benchmark runner: one training run per key, shared by every matrix and cell.

Each learned model is trained once per (model, config, overrides, steps, seed, training-data hash, device) through
the one trainer (``graspfactory.models.trainer.train``) into ``<cache>/checkpoints/<model>-<key[:16]>/``. A finished
run has ``done.json`` (key, steps, checkpoint sha256) and is reused by every matrix and cell that names the same key;
an interrupted one resumes from its last checkpoint.
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import time
from dataclasses import dataclass
from typing import Any

import pandas as pd

from graspfactory.benchmarks.datasets import part_url
from graspfactory.benchmarks.matrix import DataPart, ModelEntry
from graspfactory.factory.executors import note

TRAIN_DONE = "done.json"


@dataclass(frozen=True)
class TrainJob:
    """One training run: ``key`` (content hash of what determines the weights) and where it goes."""

    key: str
    model: str
    config: str
    overrides: tuple[tuple[str, Any], ...]
    steps: int | None
    seed: int
    data_url: str
    data_hash: str
    device: str
    threads: int
    run_dir: str
    #: show the trainer's step bar (step, loss, steps/s, data share, ETA); set when training runs in the driver
    progress: bool = False

    @property
    def checkpoint(self) -> str:
        """The checkpoint cells score: the best by validation loss when the run validated, else the last."""
        ck = pathlib.Path(self.run_dir) / "checkpoints"
        return str(ck / "best.pt" if (ck / "best.pt").is_file() else ck / "last.pt")

    def __str__(self) -> str:  # how executors name the job in notes and errors
        return f"{self.model}-{self.key[:8]}"


def train_key(m: ModelEntry, seed: int, data_hash: str, device: str) -> str:
    """sha256 of (model, config, overrides, steps, seed, training-data spec hash, device)."""
    d = {"model": m.model, "config": m.config, "overrides": [list(kv) for kv in m.overrides], "steps": m.steps,
         "seed": int(seed), "data": data_hash, "device": device}
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()


def train_job(m: ModelEntry, seed: int, part: DataPart, cache: str, device: str, threads: int) -> TrainJob:
    """The training run of model entry ``m`` at ``seed`` on the training part ``part`` (its run folder in ``cache``)."""
    key = train_key(m, seed, part.key, device)
    return TrainJob(key=key, model=m.model, config=m.config, overrides=m.overrides, steps=m.steps, seed=int(seed),
                    data_url=part_url(part, cache), data_hash=part.key, device=device, threads=threads,
                    run_dir=str(pathlib.Path(cache) / "checkpoints" / f"{m.model}-{key[:16]}"))


def file_sha256(path: str | os.PathLike[str]) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def training_done(job: TrainJob) -> dict[str, Any] | None:
    """The ``done.json`` of a finished run of ``job`` (None when it has not finished)."""
    p = pathlib.Path(job.run_dir) / TRAIN_DONE
    if not p.is_file() or not pathlib.Path(job.checkpoint).is_file():
        return None
    try:
        d = json.loads(p.read_text())
    except ValueError:
        return None
    return d if d.get("key") == job.key else None


def run_training(job: TrainJob) -> dict[str, Any]:
    """Train (or resume) ``job`` through the one trainer; write ``done.json`` (key, steps, checkpoint sha256)."""
    import torch

    from graspfactory.models.trainer import train

    done = training_done(job)
    if done is not None:
        return done
    torch.set_num_threads(job.threads)
    note(stage="train", cell=f"{job.model}-{job.key[:8]}")
    over = {k: v for k, v in job.overrides}
    over.setdefault("train.seed", job.seed)
    over.setdefault("train.device", job.device)
    t0 = time.perf_counter()
    res = train(job.model, job.data_url, job.run_dir, config=job.config, overrides=over, steps=job.steps,
                progress=job.progress, leave=False)
    d = {"key": job.key, "model": job.model, "config": job.config, "seed": job.seed, "steps": int(res.step),
         "data_hash": job.data_hash, "checkpoint": job.checkpoint, "checkpoint_sha256": file_sha256(job.checkpoint),
         "last_metrics": res.last_metrics, "train_s": time.perf_counter() - t0,
         "stopped": res.stopped, "best_step": res.best_step, "best_val_loss": res.best_val_loss}
    tmp = pathlib.Path(job.run_dir) / f".{TRAIN_DONE}.tmp-{os.getpid()}"
    tmp.write_text(json.dumps(d, indent=2, sort_keys=True, default=str))
    os.replace(tmp, pathlib.Path(job.run_dir) / TRAIN_DONE)
    return d


def train_metrics(run_dir: str) -> pd.DataFrame:
    """The trainer's per-step metrics of the run that made a cell's checkpoint (``step``, ``loss``, the model's
    loss terms, learning rate, timings), stored with the cell so reports can draw training curves."""
    from graspfactory.models.metrics_log import read_metrics

    df = read_metrics(run_dir)
    return df if len(df.columns) else pd.DataFrame({"step": pd.Series(dtype="int64")})
