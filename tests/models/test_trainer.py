"""The one trainer: checkpoints (weights_only), round trips, refusing other architectures, exact resume,
schedules, metrics tables, the CLI commands."""

import json

import numpy as np
import pytest
import torch

from models.base import Observation
from models.data import SceneDataset
from models.registry import build_model
from models.trainer import (
    CheckpointError,
    TrainConfig,
    Trainer,
    load_checkpoint,
    load_model,
    load_weights,
    lr_at,
    parse_stages,
    read_metrics,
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
    with pytest.raises(ValueError, match="unknown schedule"):
        lr_at(TrainConfig(schedule="linear"), 0)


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
    from models.cli import main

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
    assert set(data) == {"grasps", "suction", "rectangles", "chosen_effector"} and png.stat().st_size > 0
    # bad input: one line on stderr, exit code 2
    assert main(["train", "grconvnet", "--data", tiny_store, "--out", run, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds a 'vgn' model" in err
    assert main(["train", "nomodel", "--data", tiny_store, "--out", str(tmp_path / "z")]) == 2
    assert "unknown model 'nomodel'" in capsys.readouterr().err
    assert main(["predict", run, "--data", tiny_store, "--scene", "99"]) == 2
    assert "out of range" in capsys.readouterr().err
