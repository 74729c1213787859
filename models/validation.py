"""Training that knows when it is done: a validation split by scene, the validation loss, and early stopping.

The trainer (:mod:`models.trainer`) holds out ``TrainConfig.val_fraction`` of the *training* scenes (never the
test split: the benchmark's test data is a dataset of its own) — whole scenes, so no view or grasp of a validation
scene is trained on — and every ``val_every`` steps evaluates the model on them without augmentation: the mean loss
and the model's own metrics (e.g. VGN's per-voxel quality accuracy) over a fixed set of validation items. The best
validation loss so far keeps its checkpoint (``checkpoints/best.pt``, which :func:`models.trainer.load_model` and the
benchmark load); training stops when ``patience`` validations in a row did not improve it by more than
``min_delta``, or when the wall-clock budget ``max_minutes`` is spent, or at ``steps``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from graspfactory.factory.core.rng import stream_seed
from graspfactory.models.data import SceneDataset, collate, to_device

#: key of the validation split under the "split" random stream (the scene-level train/test split uses none)
VALIDATION_KEY = 7


def split_by_scene(indices: Sequence[int], fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, validation) scene indices (int64, sorted): a seeded ``fraction`` of ``indices`` (at least one scene,
    and at least one left to train on) for validation. Raises ``ValueError`` when there are fewer than 2 scenes."""
    idx = np.asarray(indices, np.int64)
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"val_fraction: got {fraction}; allowed: 0 < val_fraction < 1 (or 0 for no validation)")
    if len(idx) < 2:
        raise ValueError(f"val_fraction={fraction}: {len(idx)} training scene(s); a validation split needs at least 2")
    n_val = min(max(1, int(round(fraction * len(idx)))), len(idx) - 1)
    perm = np.random.default_rng(stream_seed(seed, "split", VALIDATION_KEY)).permutation(len(idx))
    return np.sort(idx[perm[n_val:]]), np.sort(idx[perm[:n_val]])


class Validator:
    """The validation pass: mean loss and metrics of ``model`` over a fixed set of items of ``dataset`` (built with
    ``train=False``: no augmentation), in batches of ``batch_size``. ``max_items`` > 0 caps the items (a seeded
    choice, the same at every validation)."""

    def __init__(self, dataset: SceneDataset, batch_size: int, *, max_items: int = 0, seed: int = 0) -> None:
        self.dataset = dataset
        self.batch_size = max(1, int(batch_size))
        n = len(dataset)
        items = np.arange(n)
        if 0 < max_items < n:
            rng = np.random.default_rng(stream_seed(seed, "split", VALIDATION_KEY, 1))
            items = np.sort(rng.choice(n, size=int(max_items), replace=False))
        self.items = items

    @property
    def scenes(self) -> list[int]:
        return [int(i) for i in self.dataset.indices]

    @torch.no_grad()
    def __call__(self, model: torch.nn.Module, device: torch.device) -> dict[str, float]:
        """{"loss": mean, <metric>: mean, ...} weighted by batch size; the model's train/eval mode is restored."""
        was_training = model.training
        model.eval()
        sums: dict[str, float] = {}
        count = 0
        try:
            for s in range(0, len(self.items), self.batch_size):
                chunk = self.items[s:s + self.batch_size]
                batch = to_device(collate([self.dataset.sample(int(i), 0) for i in chunk]), device)
                loss, metrics = model.loss(model(batch), batch)
                for k, v in {"loss": loss, **metrics}.items():
                    sums[k] = sums.get(k, 0.0) + float(v) * len(chunk)
                count += len(chunk)
        finally:
            model.train(was_training)
        return {k: v / max(count, 1) for k, v in sums.items()}


@dataclass
class EarlyStopping:
    """Tracks the best validation loss. ``update`` returns whether the new loss improved on the best by more than
    ``min_delta``; ``should_stop`` once ``patience`` (> 0) validations in a row did not."""

    patience: int = 0
    min_delta: float = 0.0
    best: float = math.inf
    best_step: int = -1
    bad: int = 0
    history: list[tuple[int, float]] = field(default_factory=list)

    def update(self, step: int, loss: float) -> bool:
        self.history.append((int(step), float(loss)))
        if math.isfinite(loss) and loss < self.best - self.min_delta:
            self.best, self.best_step, self.bad = float(loss), int(step), 0
            return True
        self.bad += 1
        return False

    @property
    def should_stop(self) -> bool:
        return self.patience > 0 and self.bad >= self.patience

    def state(self) -> dict[str, float | int]:
        """What a checkpoint stores so that a resumed run keeps counting."""
        return {"best": self.best, "best_step": self.best_step, "bad": self.bad}

    def restore(self, state: dict[str, float | int] | None) -> None:
        if state:
            self.best, self.best_step, self.bad = float(state["best"]), int(state["best_step"]), int(state["bad"])
