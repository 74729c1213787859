"""Training that knows when it is done: the validation split by scene, early stopping that keeps the best checkpoint,
the wall-clock budget, resuming the count, and the validation rows in the run's metrics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch

from graspfactory.models.config import ModelConfig
from graspfactory.models.data import SceneDataset
from graspfactory.models.metrics_log import read_metrics
from graspfactory.models.train_config import TrainConfig
from graspfactory.models.trainer import Trainer, load_checkpoint, train
from graspfactory.models.validation import EarlyStopping, split_by_scene


@dataclass(frozen=True)
class DriftConfig(ModelConfig):
    pass


class DriftModel(torch.nn.Module):
    """One weight w fit to +1 on training items and scored against −1 on validation items (``train=False``): the
    training loss (w − 1)² falls while the validation loss (w + 1)² rises from the first step on."""

    name = "drift"
    trainable = True

    def __init__(self) -> None:
        super().__init__()
        self.config = DriftConfig()
        self.w = torch.nn.Parameter(torch.zeros(1))

    def make_sample(self, record, rng, train):  # noqa: ANN001, ANN201
        return {"y": np.array([1.0 if train else -1.0], np.float32)}

    def forward(self, batch):  # noqa: ANN001, ANN201
        return {"w": self.w.expand_as(batch["y"])}

    def loss(self, outputs, batch):  # noqa: ANN001, ANN201
        loss = ((outputs["w"] - batch["y"]) ** 2).mean()
        return loss, {"loss": float(loss.detach()), "w": float(self.w.detach())}


def _fit(records, run_dir, **kw):
    cfg = TrainConfig(steps=kw.pop("steps", 50), batch_size=2, lr=0.05, seed=1, val_every=1, checkpoint_every=0, **kw)
    tr, va = split_by_scene(np.arange(len(records)), 0.5, cfg.seed)
    model = DriftModel()
    val = SceneDataset(records, model, train=False, seed=cfg.seed, indices=va)
    return Trainer(model, SceneDataset(records, model, seed=cfg.seed, indices=tr), cfg, run_dir,
                   validation=val).fit(progress=False)


def test_split_by_scene_is_disjoint_seeded_and_complete():
    idx = np.arange(10, 30)
    tr, va = split_by_scene(idx, 0.2, seed=3)
    assert len(va) == 4 and not set(tr) & set(va) and set(tr) | set(va) == set(idx)
    assert np.array_equal(va, split_by_scene(idx, 0.2, seed=3)[1])
    assert not np.array_equal(va, split_by_scene(idx, 0.2, seed=4)[1])
    assert len(split_by_scene(np.arange(3), 0.01, 0)[1]) == 1 and len(split_by_scene(np.arange(3), 0.99, 0)[0]) == 1
    with pytest.raises(ValueError, match="at least 2"):
        split_by_scene(np.arange(1), 0.5, 0)
    with pytest.raises(ValueError, match="0 < val_fraction < 1"):
        split_by_scene(np.arange(4), 1.0, 0)


def test_early_stopping_counts_and_restores():
    s = EarlyStopping(patience=2, min_delta=0.01)
    assert s.update(1, 1.0) and not s.update(2, 0.995) and not s.should_stop
    assert not s.update(3, 1.2) and s.should_stop and (s.best, s.best_step) == (1.0, 1)
    t = EarlyStopping(patience=2)
    t.restore(s.state())
    assert t.should_stop and t.best_step == 1


def test_a_rising_validation_loss_stops_training_and_keeps_the_best_checkpoint(tiny_records, tmp_path):
    res = _fit(tiny_records, tmp_path / "run", patience=3)
    assert res.stopped == "patience" and res.step == 4 and res.best_step == 1  # 3 validations worse than step 1's
    best = load_checkpoint(tmp_path / "run")  # a run directory resolves to its best checkpoint
    assert best["step"] == 1 and res.checkpoint.name == "best.pt"
    assert load_checkpoint(tmp_path / "run" / "checkpoints" / "last.pt")["step"] == 4
    w_best = float(best["state_dict"]["w"])
    assert 0 < w_best < float(load_checkpoint(tmp_path / "run" / "checkpoints" / "last.pt")["state_dict"]["w"])
    m = read_metrics(tmp_path / "run")
    assert list(m["step"]) == [1, 2, 3, 4] and m["val_loss"].is_monotonic_increasing
    assert m["best"].tolist() == [True, False, False, False]
    assert (m["loss"].diff().dropna() < 0).all()  # while the training loss falls
    assert np.allclose(m["val_loss"], (m["val_w"] + 1) ** 2, rtol=1e-5)  # judged against the held-out targets (−1)
    assert (m["val_w"] > m["w"]).all()  # after the step it follows


def test_without_patience_it_runs_every_step_and_a_budget_stops_it(tiny_records, tmp_path):
    res = _fit(tiny_records, tmp_path / "all", steps=6)
    assert res.stopped == "steps" and res.step == 6 and res.best_step == 1
    res = _fit(tiny_records, tmp_path / "budget", steps=10_000, max_minutes=1e-9)
    assert res.stopped == "budget" and res.step == 1  # judged at the step it stopped
    assert read_metrics(tmp_path / "budget")["val_loss"].notna().all()


def test_resume_keeps_the_best_and_the_count(tiny_records, tmp_path):
    _fit(tiny_records, tmp_path / "r", steps=3, patience=3)
    res = _fit(tiny_records, tmp_path / "r", steps=50, patience=3)  # resumes at step 3: two bad validations so far
    assert res.start_step == 3 and res.step == 4 and res.stopped == "patience" and res.best_step == 1


def test_train_holds_whole_scenes_out(tiny_records, tmp_path):
    import json

    res = train("vgn", tiny_records, tmp_path / "v", config="lite", steps=2, progress=False, workers=0,
                overrides={"val_fraction": 0.5, "val_every": 1, "batch_size": 2})
    info = json.loads((res.run_dir / "run.json").read_text())
    val = set(info["validation_scenes"])
    assert len(val) == 2 and info["num_scenes"] == 2 and not val & set(split_by_scene(range(4), 0.5, 0)[0])
    m = read_metrics(res.run_dir)
    assert {"val_loss", "val_accuracy"} <= set(m.columns) and m["val_loss"].notna().all()
