"""Every registered model trains with its default config on what the shipped specs produce.

The quickstart spec renders depth only (no ``camera.rgb``): TSDF 40³, depth views, masks, a fused cloud. The
store here holds such scenes (``synthetic_records(..., rgb=False)``); each model's default input must work
on it — an RGB model picks depth and says so in the log — and the trained run must predict.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

from graspfactory.factory.testing.scenes import synthetic_library, synthetic_records
from graspfactory.models.base import MODELS, Observation
from graspfactory.models.precision import predict_with_plan
from graspfactory.models.registry import build_model


@pytest.fixture(scope="module")
def depth_only_store(tmp_path_factory):
    store = pytest.importorskip("graspfactory.factory.store")
    recs = synthetic_records(2, seed=5, rgb=False, resolution=40)
    assert all(r.views.rgb is None for r in recs)
    url = str(tmp_path_factory.mktemp("depth-only") / "quickstart-like.zarr")
    store.write_records(url, recs, spec_dict={"name": "quickstart-like", "version": 1},
                        library_assets=synthetic_library(recs), overwrite=True)
    return url, recs


def _learned() -> list[str]:
    return [n for n in MODELS.names() if getattr(build_model(n, "lite"), "trainable", True)]


@pytest.mark.parametrize("name", _learned())
def test_default_config_trains_and_predicts_on_depth_only_data(name, depth_only_store, tmp_path, caplog):
    from graspfactory.models.trainer import load_model, train

    url, recs = depth_only_store
    torch.set_num_threads(1)
    with caplog.at_level(logging.INFO, logger="graspfactory.models.trainer"):
        res = train(name, url, tmp_path / name, steps=1, progress=False, overrides={"train.batch_size": 1})
    assert res.step == 1
    model, _ = load_model(tmp_path / name)
    pred = predict_with_plan(model, Observation.from_record(recs[0]), "auto")
    assert pred.provenance["precision"] in ("fp32", "bf16")
    assert any("training on input" in r.getMessage() for r in caplog.records)
    if name == "transcnn":  # the lite preset keeps the paper's RGB input: it must fall back to depth, loudly
        assert model.config.input == "depth"
        warn = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
        assert any("no RGB images" in w and "'rgb' → 'depth'" in w for w in warn), warn


@pytest.mark.parametrize("name", ["grconvnet", "transcnn"])
def test_full_presets_pick_depth_without_rgb(name, depth_only_store):
    _, recs = depth_only_store
    m = build_model(name, "full")
    assert m.config.input in ("rgb", "rgbd")
    change, why = m.inputs_for(recs[0])
    assert change == {"input": "depth"} and "camera.rgb: true" in why
    adapted = build_model(name, {"preset": "full", **change})
    s = adapted.make_sample(recs[0], np.random.default_rng(0), False)
    assert s["image"].shape == (1, 224, 224)
    assert build_model(name, "full").inputs_for(synthetic_records(1, seed=1)[0]) == ({}, "")  # RGB present: as is


def test_explicit_input_is_respected(depth_only_store, tmp_path):
    from graspfactory.models.trainer import train

    url, _ = depth_only_store
    with pytest.raises(ValueError, match="needs RGB images"):
        train("transcnn", url, tmp_path / "t", steps=1, progress=False, overrides={"input": "rgb"})
