"""The one trainer: checkpoints (weights_only), round trips, refusing other architectures, exact resume,
schedules, metrics tables, the CLI commands."""

import json

import numpy as np
import pytest
import torch

from graspfactory.factory.core.registry import RegistryError
from graspfactory.factory.core.rng import scene_rng, stream_rng, stream_seed_sequence
from graspfactory.models.base import Observation
from graspfactory.models.data import SceneDataset, sample_rng
from graspfactory.models.metrics_log import read_metrics
from graspfactory.models.registry import build_model
from graspfactory.models.train_config import OPTIMIZERS, SCHEDULES, TrainConfig, lr_at, make_optimizer, parse_stages
from graspfactory.models.trainer import (
    CheckpointError,
    Trainer,
    load_checkpoint,
    load_model,
    load_weights,
    train,
)


def _trainer(records, run_dir, name="vgn", steps=3, config="lite", **kw):
    torch.manual_seed(0)  # same initial weights in every run
    model = build_model(name, config)
    cfg = TrainConfig(steps=steps, batch_size=2, lr=1e-3, checkpoint_every=2, seed=5, **kw)
    return Trainer(model, SceneDataset(records, model, seed=cfg.seed), cfg, run_dir)


def test_checkpoint_round_trip_gives_identical_predictions(tiny_records, tmp_path):
    t = _trainer(tiny_records, tmp_path / "run", steps=3)
    res = t.fit(progress=False)
    assert res.step == 3 and (tmp_path / "run" / "checkpoints" / "last.pt").is_file()
    raw = torch.load(tmp_path / "run" / "checkpoints" / "last.pt", weights_only=True)  # plain data only
    assert raw["model_name"] == "vgn" and raw["step"] == 3 and "optimizer" in raw
    model, ck = load_model(tmp_path / "run")
    assert ck["dataset_hash"] and ck["seed"] == 5 and ck["versions"]["torch"]
    assert ck["model_config"] == t.model.config.to_dict()
    t.model.eval()
    obs = Observation.from_record(tiny_records[0])
    with torch.no_grad():
        x = torch.from_numpy(t.model.make_sample(tiny_records[0], np.random.default_rng(0), False)["tsdf"])[None]
        a, b = t.model({"tsdf": x}), model({"tsdf": x})
    assert all(torch.equal(a[k], b[k]) for k in a)
    p1, p2 = t.model.predict(obs).grasps, model.predict(obs).grasps
    assert p1 == p2
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["model_name"] == "vgn" and run["train_config"]["steps"] == 3


def test_refuses_a_checkpoint_of_another_architecture(tiny_records, tmp_path):
    _trainer(tiny_records, tmp_path / "run", steps=1).fit(progress=False)
    with pytest.raises(CheckpointError, match="holds a 'vgn' model, not 'grconvnet'"):
        _trainer(tiny_records, tmp_path / "run", name="grconvnet")
    with pytest.raises(CheckpointError, match="another config"):
        _trainer(tiny_records, tmp_path / "run", config="full")
    ck = load_checkpoint(tmp_path / "run")
    with pytest.raises(CheckpointError, match="not 'transcnn'"):
        load_weights(build_model("transcnn"), ck)
    with pytest.raises(CheckpointError, match="other data"):
        _trainer(tiny_records[:2], tmp_path / "run")
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "nothing")


def test_resume_continues_from_the_saved_step_exactly(tiny_records, tmp_path):
    straight = _trainer(tiny_records, tmp_path / "a", steps=4)
    straight.fit(progress=False)
    first = _trainer(tiny_records, tmp_path / "b", steps=4)
    assert first.fit(steps=2, progress=False).step == 2
    resumed = _trainer(tiny_records, tmp_path / "b", steps=4)
    assert resumed.step == 2
    res = resumed.fit(progress=False)
    assert (res.start_step, res.step) == (2, 4)
    sa, sb = straight.model.state_dict(), resumed.model.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    m = read_metrics(tmp_path / "b")
    assert m["step"].tolist() == [1, 2, 3, 4]
    assert len(list((tmp_path / "b" / "metrics").glob("*.csv"))) == 2  # one table per session, never appended
    assert np.allclose(m["loss"], read_metrics(tmp_path / "a")["loss"])
    assert {"lr", "grad_norm", "step_s", "bce"} <= set(m.columns)


def test_schedules_and_stages():
    c = TrainConfig(lr=1.0, steps=100, schedule="cosine", warmup_steps=10)
    assert lr_at(c, 0) == pytest.approx(0.1) and lr_at(c, 10) == pytest.approx(1.0) and lr_at(c, 99) < 0.01
    s = TrainConfig(lr=1.0, schedule="step", step_size=10, gamma=0.5)
    assert lr_at(s, 25) == pytest.approx(0.25)
    assert parse_stages("cnn:0.25,transformer:0.25,end_to_end:0.5", 8) == [("cnn", 2), ("transformer", 4),
                                                                           ("end_to_end", 8)]
    assert parse_stages("cnn:3,end_to_end:5", 100) == [("cnn", 3), ("end_to_end", 8)]
    with pytest.raises(ValueError, match="name:fraction"):
        parse_stages("cnn", 10)
    with pytest.raises(ValueError, match="unknown schedule 'linear'; known: constant, cosine, step"):
        lr_at(TrainConfig(schedule="linear"), 0)
    with pytest.raises(ValueError, match="unknown optimizer 'lamb'; known: adam, adamw, sgd"):
        TrainConfig().replace(optimizer="lamb")


def test_optimizers_and_schedules_are_registries():
    assert OPTIMIZERS.names() == ["adam", "adamw", "sgd"] and SCHEDULES.names() == ["constant", "cosine", "step"]
    p = [torch.nn.Parameter(torch.zeros(2))]
    assert isinstance(make_optimizer(p, TrainConfig(optimizer="sgd", momentum=0.5)), torch.optim.SGD)
    with pytest.raises(RegistryError, match="duplicate optimizer name 'adam'"):
        OPTIMIZERS.add("adam", lambda params, cfg: None)


def test_no_two_consumers_of_a_run_share_a_random_stream(tiny_records, tmp_path):
    """Batch order, per-sample augmentation, evaluation sampling, initial weights, dropout and the
    dataset's own scene streams each get a SeedSequence of their own: no two of them share a spawn key
    or a generator state (before, the batch order of epoch e was the augmentation of sample 7 of e)."""
    seed, epochs, samples, steps = 5, 4, 12, 20
    seqs = {("batch_order", e): stream_seed_sequence(seed, "batch_order", e) for e in range(epochs)}
    for e in range(epochs):
        for i in range(samples):
            seqs["train", e, i] = sample_rng(seed, e, i).bit_generator.seed_seq
            seqs["eval", e, i] = sample_rng(seed, e, i, train=False).bit_generator.seed_seq
    seqs["init",] = stream_seed_sequence(seed, "init")
    seqs.update({("dropout", s): stream_seed_sequence(seed, "dropout", s) for s in range(steps)})
    for i in range(samples):  # a dataset generated with the same number as its seed
        for stream in ("scene", "render", "label"):
            seqs[stream, i] = scene_rng(seed, i, stream).bit_generator.seed_seq
    assert all(s.entropy == seed for s in seqs.values())
    keys = [s.spawn_key for s in seqs.values()]
    assert len(set(keys)) == len(keys)
    states = [tuple(s.generate_state(4)) for s in seqs.values()]
    assert len(set(states)) == len(states)
    # the trainer draws its batch order from that stream (and the dataset its samples from theirs)
    t = _trainer(tiny_records, tmp_path / "r", steps=1)
    n = len(t.dataset)
    epoch, idx = t.batch_indices(0)
    assert epoch == 0 and np.array_equal(idx, stream_rng(5, "batch_order", 0).permutation(n)[:2])
    s = t.dataset.sample(1, 0)
    ref = t.model.make_sample(t.dataset.record(1), stream_rng(5, "train", 0, 1), True)
    assert all(np.array_equal(s[k], ref[k]) for k in s)


def test_staged_training_records_stages_and_resumes_the_stage(tiny_records, tmp_path):
    t = _trainer(tiny_records, tmp_path / "t", name="transcnn", steps=4, stages="cnn:0.25,transformer:0.25,end_to_end:0.5")
    t.fit(steps=2, progress=False)
    assert t.model.stage == "transformer"
    assert read_metrics(tmp_path / "t")["stage"].tolist() == ["cnn", "transformer"]
    model, ck = load_model(tmp_path / "t")
    assert ck["stage"] == "transformer" and model.stage == "transformer"
    with pytest.raises(ValueError, match="has no training stages"):
        _trainer(tiny_records, tmp_path / "v", name="vgn", stages="cnn:1")


def test_train_helper_over_a_store_and_set_overrides(tiny_store, tmp_path):
    res = train("grconvnet", tiny_store, tmp_path / "g", overrides={"batch_size": "2", "channels": "8"}, steps=2,
                progress=False)
    assert res.step == 2
    model, ck = load_model(tmp_path / "g")
    assert model.config.channels == 8 and ck["train_config"]["batch_size"] == 2
    assert ck["dataset_spec_hash"] and ck["data_source"] == tiny_store
    with pytest.raises(ValueError, match="unknown key"):
        train("vgn", tiny_store, tmp_path / "x", overrides={"bogus": "1"}, steps=1, progress=False)


def test_cli_models_train_predict(tiny_store, tmp_path, capsys):
    from graspfactory.models.cli import main

    assert main(["models"]) == 0
    out = capsys.readouterr().out
    assert "vgn" in out and "grconvnet" in out and "params full" in out
    run = str(tmp_path / "run")
    assert main(["train", "vgn", "--data", tiny_store, "--out", run, "--steps", "2", "--set", "batch_size=2",
                 "--no-progress"]) == 0
    assert "steps 0 -> 2" in capsys.readouterr().out
    assert main(["train", "vgn", "--data", tiny_store, "--out", run, "--steps", "3", "--set", "batch_size=2",
                 "--no-progress"]) == 0
    assert "steps 2 -> 3" in capsys.readouterr().out
    png = tmp_path / "p.png"
    assert main(["predict", run, "--data", tiny_store, "--scene", "1", "--png", str(png), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == {"grasps", "suction", "rectangles", "chosen_effector", "provenance", "stats"}
    assert png.stat().st_size > 0
    assert data["provenance"]["precision"] in ("fp32", "bf16") and data["provenance"]["requested"] == "auto"
    bf = data["stats"]["between_fingers"]  # the share of proposals that hold an observed object point
    assert bf["proposals"] == len(data["grasps"]) and bf["gripper"] == "franka" and 0.0 <= bf["share"] <= 1.0
    assert main(["predict", "antipodal", "--data", tiny_store, "--scene", "1"]) == 0
    assert "between the fingers:" in capsys.readouterr().out
    assert main(["predict", run, "--data", tiny_store, "--scene", "1", "--precision", "fp32"]) == 0
    assert "precision fp32 (requested fp32" in capsys.readouterr().out
    # bad input: one line on stderr, exit code 2
    assert main(["train", "grconvnet", "--data", tiny_store, "--out", run, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds a 'vgn' model" in err
    assert main(["train", "nomodel", "--data", tiny_store, "--out", str(tmp_path / "z")]) == 2
    assert "unknown model 'nomodel'" in capsys.readouterr().err
    assert main(["predict", run, "--data", tiny_store, "--scene", "99"]) == 2
    assert "out of range" in capsys.readouterr().err
