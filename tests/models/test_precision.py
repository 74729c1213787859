"""Inference precision: plan resolution per device, provenance, and the fast path matching fp32 on every model.

The fast path is asked for explicitly (``precision="bf16"``), so the comparison runs on any CPU (where the
CPU lacks bf16 units torch emulates it). Tolerance (``models.precision``): the bf16 top grasp lies within
POSITION_TOLERANCE_M of the fp32 top grasp, or on an fp32 grasp scored within SCORE_TOLERANCE of the fp32
best; the top scores differ by at most SCORE_TOLERANCE.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from graspfactory.factory.testing.scenes import BoxSpec, synthetic_scene
from graspfactory.models.base import MODELS, Observation
from graspfactory.models.data import collate
from graspfactory.models.precision import (
    POSITION_TOLERANCE_M,
    SCORE_TOLERANCE,
    cpu_features,
    predict_with_plan,
    resolve_precision,
)
from graspfactory.models.registry import build_model

# ----------------------------------------------------------------------------------------- plan resolution


def test_auto_on_cpu_with_bf16_units_is_bf16_and_channels_last_for_conv_nets():
    p = resolve_precision("auto", "cpu", conv_net=True, cpu_bf16_units=True)
    assert (p.precision, p.device_type, p.channels_last, p.dtype) == ("bf16", "cpu", True, torch.bfloat16)
    q = resolve_precision("auto", "cpu", conv_net=False, cpu_bf16_units=True)
    assert q.precision == "bf16" and not q.channels_last


def test_auto_on_cpu_without_bf16_units_is_fp32():
    p = resolve_precision("auto", "cpu", conv_net=True, cpu_bf16_units=False)
    assert (p.precision, p.channels_last, p.reduced) == ("fp32", True, False)  # oneDNN's fp32 convs like NHWC too
    assert "no amx_bf16" in p.reason
    q = resolve_precision("fp32", "cpu", conv_net=False, cpu_bf16_units=True)
    assert (q.precision, q.channels_last) == ("fp32", False)


def test_auto_on_cuda_picks_bf16_where_supported_else_fp16():
    p = resolve_precision("auto", "cuda", conv_net=True, cuda_bf16=True)
    assert (p.precision, p.device_type, p.channels_last) == ("bf16", "cuda", True)
    q = resolve_precision("auto", "cuda", conv_net=True, cuda_bf16=False)
    assert (q.precision, q.dtype) == ("fp16", torch.float16)
    assert resolve_precision("fp32", "cuda", cuda_bf16=True).precision == "fp32"


def test_explicit_precisions_and_errors():
    assert resolve_precision("fp32", "cpu", cpu_bf16_units=True).precision == "fp32"
    assert resolve_precision("BF16", "cpu", cpu_bf16_units=False).precision == "bf16"
    with pytest.raises(ValueError, match=r"allowed values \['auto', 'fp32', 'bf16', 'fp16'\]"):
        resolve_precision("int8", "cpu")
    with pytest.raises(ValueError, match="CUDA only"):
        resolve_precision("fp16", "cpu")


def test_environment_overrides_auto(monkeypatch):
    monkeypatch.setenv("GRASPFACTORY_PRECISION", "fp32")
    p = resolve_precision("auto", "cpu", cpu_bf16_units=True)
    assert (p.requested, p.precision) == ("auto", "fp32") and "GRASPFACTORY_PRECISION" in p.reason
    assert resolve_precision("bf16", "cpu", cpu_bf16_units=True).precision == "bf16"  # explicit wins
    monkeypatch.setenv("GRASPFACTORY_PRECISION", "half")
    with pytest.raises(ValueError, match="GRASPFACTORY_PRECISION"):
        resolve_precision("auto", "cpu")


def test_cpu_features_agree_with_proc_cpuinfo():
    f = cpu_features()
    try:
        flags = set(open("/proc/cpuinfo").read().split("flags")[1].split("\n")[0].split())
    except (OSError, IndexError):
        pytest.skip("no /proc/cpuinfo")
    assert f["bf16_units"] == bool({"amx_bf16", "avx512_bf16"} & flags) or "BF16" in f["torch_capability"].upper() \
        or "AMX" in f["torch_capability"].upper()
    assert set(f["flags"]) <= flags and f["model"]


# ----------------------------------------------------------------------------------------- every model

_STEPS = {"grconvnet": 20, "transcnn": 20, "vgn": 20, "contact_graspnet": 10, "cgt": 10, "sgsin": 10}
#: decoding thresholds at 0 and the closing checks off (``closing_points``, VGN's ``min_between``) so that a briefly
#: trained model still predicts (the comparison of the precisions needs grasps, wherever they close)
_NO_CHECK = {"closing_points": 0}
_OPEN = {"grconvnet": {"peak_threshold": 0.0, **_NO_CHECK}, "transcnn": {"peak_threshold": 0.0, **_NO_CHECK},
         "vgn": {"quality_threshold": 0.0, "min_width": -1.0, "min_between": 0, **_NO_CHECK},
         "contact_graspnet": {"score_threshold": 0.0, **_NO_CHECK}, "cgt": {"score_threshold": 0.0, **_NO_CHECK},
         "sgsin": {"graspness_threshold": 0.0, "suction_threshold": 0.0, **_NO_CHECK}}


def _learned() -> list[str]:
    return [n for n in MODELS.names() if getattr(build_model(n, "lite"), "trainable", True)]


@pytest.fixture(scope="module")
def scene():
    return synthetic_scene([BoxSpec((0.05, 0.03, 0.06), (0.15, 0.15), 0.3)], tilt=0.3, resolution=40)


def _trained(name: str, rec):
    """Lite model a few Adam steps into fitting ``rec`` (so its outputs have a clear best grasp)."""
    torch.manual_seed(0)
    m = build_model(name, {"preset": "lite", **_OPEN.get(name, {})})
    batch = collate([m.make_sample(rec, np.random.default_rng(0), False)])
    opt = torch.optim.Adam([p for p in m.parameters() if p.requires_grad], lr=3e-3)
    m.train()
    for _ in range(_STEPS.get(name, 15)):
        loss, _ = m.loss(m(batch), batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    if name == "sgsin":  # ten steps do not yet find the object: open the objectness and suction gates
        with torch.no_grad():
            m.affordance.bias[1] += 10.0
            m.affordance.bias[3:6] += 1.0
    return m


def _same_top(p32, p16) -> None:
    g32, g16 = p32.grasps, p16.grasps
    assert len(g32) > 0 and len(g16) > 0
    d = np.linalg.norm(g32.position - g16.position[0], axis=1)
    near_best = (d <= POSITION_TOLERANCE_M) & (g32.score >= g32.score[0] - SCORE_TOLERANCE)
    assert d[0] <= POSITION_TOLERANCE_M or near_best.any(), (g32.position[0], g16.position[0], d.min())
    assert abs(float(g16.score[0]) - float(g32.score[0])) <= SCORE_TOLERANCE


@pytest.mark.parametrize("name", _learned())
def test_fast_path_matches_fp32(name, scene):
    m = _trained(name, scene)
    obs = Observation.from_record(scene)
    p32 = predict_with_plan(m, obs, "fp32")
    p16 = predict_with_plan(m, obs, "bf16")
    assert p32.provenance["precision"] == "fp32" and p16.provenance["precision"] == "bf16"
    assert p16.provenance["requested"] == "bf16" and p16.provenance["device_type"] == "cpu"
    _same_top(p32, p16)
    if name == "sgsin":  # suction branch too
        assert len(p16.suction) and abs(float(p16.suction.score[0]) - float(p32.suction.score[0])) <= SCORE_TOLERANCE
    convs = [p for p in m.parameters() if p.dim() in (4, 5)]
    if getattr(m, "conv_net", False):
        assert convs and p16.provenance["channels_last"]
        fmt = torch.channels_last if convs[0].dim() == 4 else torch.channels_last_3d
        net = m.inference_copy(m.precision_plan("bf16"))  # the bf16 copy runs channels_last ...
        assert all(p.is_contiguous(memory_format=fmt) for p in net.parameters() if p.dim() in (4, 5))
        assert all(p.is_contiguous() for p in convs)  # ... and the trained model keeps its layout
    else:
        assert not p16.provenance["channels_last"]
    assert m.training  # train mode restored


def test_auto_records_the_resolved_plan(scene):
    m = build_model("grconvnet", "lite")
    pred = predict_with_plan(m, Observation.from_record(scene), "auto")
    want = "bf16" if cpu_features()["bf16_units"] else "fp32"
    assert pred.provenance["precision"] == want and pred.provenance["requested"] == "auto"
    assert pred.provenance["cpu"] == cpu_features()["model"]
    assert m.predict(Observation.from_record(scene)).provenance["precision"] == want  # the default is auto


def test_models_without_a_precision_path_are_recorded_as_fp32(scene):
    m = build_model("random", "lite")
    pred = predict_with_plan(m, Observation.from_record(scene), "auto")
    assert pred.provenance["precision"] == "fp32" and len(pred.grasps)
    with pytest.raises(ValueError, match="no reduced-precision path"):
        predict_with_plan(m, Observation.from_record(scene), "bf16")
