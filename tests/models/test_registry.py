"""The registry and a smoke test of every registered model at lite size (shapes, dtypes, gradients, predict)."""

import numpy as np
import pytest
import torch

import graspfactory.models.families  # noqa: F401  (registers every family)
from graspfactory.factory.core.registry import RegistryError
from graspfactory.models.base import MODELS, GraspModel, InputKind, Observation, Predictions
from graspfactory.models.config import coerce_value
from graspfactory.models.data import collate, sample_rng
from graspfactory.models.registry import build_model, list_models

NAMES = MODELS.names()


def test_the_papers_models_are_registered():
    assert {"vgn", "grconvnet", "transcnn"} <= set(NAMES)
    with pytest.raises(RegistryError, match="known models: .*vgn"):
        build_model("vgm")


def test_list_models_rows():
    rows = {r.name: r for r in list_models(["vgn", "grconvnet", "transcnn"])}
    assert rows["vgn"].input_kind == "tsdf" and rows["grconvnet"].input_kind == "rgbd/depth"
    assert rows["grconvnet"].params_full == 1_900_900
    assert all(r.params_full > r.params_lite > 0 and not r.error for r in rows.values())


def test_config_coercion():
    assert coerce_value(tuple[int, ...], "8,16", "k") == (8, 16)
    assert coerce_value(bool, "false", "k") is False and coerce_value(float, "1e-3", "k") == 1e-3
    with pytest.raises(ValueError, match="expected an int"):
        coerce_value(int, "x", "k")


def _record_for(model, box_record, tilted_record):
    return tilted_record if model.input_kind == InputKind.CLOUD else box_record


@pytest.mark.parametrize("name", NAMES)
def test_lite_model_shapes_gradients_predict(name, box_record, tilted_record):
    torch.manual_seed(0)
    m = build_model(name, "lite")
    assert isinstance(m, GraspModel) and m.name == name and isinstance(m.input_kind, InputKind)
    assert type(m.config).from_dict(m.config.to_dict()) == m.config
    rec = _record_for(m, box_record, tilted_record)
    samples = [m.make_sample(rec, sample_rng(0, 0, i), True) for i in range(2)]
    assert all(isinstance(v, (np.ndarray, np.generic)) for s in samples for v in s.values())
    batch = collate(samples)
    out = m(batch)
    for k, v in out.items():
        if isinstance(v, torch.Tensor) and v.dim() > 0:
            assert v.shape[0] == 2, (k, v.shape)
            if v.is_floating_point():
                assert v.dtype == torch.float32 and torch.isfinite(v).all(), k
    loss, metrics = m.loss(out, batch)
    assert loss.dim() == 0 and torch.isfinite(loss)
    assert all(isinstance(v, float) for v in metrics.values())
    params = [p for p in m.parameters() if p.requires_grad]
    if params:
        loss.backward()
        missing = [n for n, p in m.named_parameters() if p.requires_grad and p.grad is None]
        assert not missing, f"parameters without gradient: {missing[:5]}"
        assert all(torch.isfinite(p.grad).all() for p in params)
    if getattr(m, "uses_ground_truth", False):  # the oracle labels the true scene it is handed
        m.observe_truth(rec)
    pred = m.predict(Observation.from_record(rec))
    assert isinstance(pred, Predictions)
    g = pred.grasps
    assert np.all(np.diff(g.score) <= 1e-6)
    if len(g):
        assert np.allclose(np.linalg.norm(g.quat_xyzw, axis=1), 1, atol=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_full_model_forward_at_paper_size(name):
    """Full presets on a scene at the papers' sizes (40³ TSDF, 640 × 480 view): forward + predict run."""
    from graspfactory.factory.testing.scenes import BoxSpec, synthetic_scene

    m = build_model(name, "full").eval()
    cloud = m.input_kind == InputKind.CLOUD
    rec = synthetic_scene([BoxSpec()], resolution=40, image_size=(640, 480), focal=540.0, tilt=0.3 if cloud else 0.0)
    batch = collate([m.make_sample(rec, sample_rng(0, 0, 0), False)])
    with torch.no_grad():
        out = m(batch)
    assert all(torch.isfinite(v).all() for v in out.values() if isinstance(v, torch.Tensor) and v.is_floating_point())
    if getattr(m, "uses_ground_truth", False):  # the oracle labels the true scene it is shown
        m.observe_truth(rec)
    assert isinstance(m.predict(Observation.from_record(rec)), Predictions)
