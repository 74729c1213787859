"""SGSIN: views, cylinder grouping, targets, calibration policy, shapes, gradients, overfitting, predict."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import graspfactory.models.sgsin as sg
from graspfactory.factory.core.frames import quat_to_matrix
from graspfactory.factory.testing.clouds import box_record
from graspfactory.models.base import MODELS, GraspModel, Observation
from graspfactory.models.data import collate
from graspfactory.models.sgsin.policy import (
    calibrate_grasp_affordance,
    fit_quantiles,
    qt_inverse,
    qt_transform,
    select_effector,
)
from graspfactory.models.sgsin.targets import anchor_grasps
from graspfactory.models.sgsin.views import fibonacci_views, inplane_angle, view_frames

torch.set_num_threads(1)

TINY = {"num_points": 768, "channels": [8, 16, 32, 64], "dec_channels": [32, 16, 16], "feat_dim": 32,
        "crop_mlp": [32, 32], "num_seeds": 32, "num_suction_seeds": 16, "pa_window": 64}


def test_registered_and_configs():
    assert "sgsin" in MODELS
    m = MODELS.get("sgsin")("lite")
    assert isinstance(m, GraspModel) and m.name == "sgsin"
    assert m.config == type(m.config).from_dict(m.config.to_dict())
    full = sg.SGSIN_PRESETS["full"]
    assert (full.num_points, full.feat_dim, full.num_seeds, full.num_views, full.num_angles, full.num_depths) == \
        (15000, 512, 1024, 300, 12, 4)


def test_views_and_frames():
    v = fibonacci_views(300)
    assert v.shape == (300, 3) and np.allclose(np.linalg.norm(v, axis=1), 1)
    assert abs(v.mean(0)).max() < 0.01  # evenly spread
    a = torch.as_tensor(v)
    ang = torch.rand(300, dtype=torch.float64) * math.pi
    R = view_frames(a, ang)
    assert torch.allclose(R.transpose(1, 2) @ R, torch.eye(3, dtype=torch.float64).expand(300, 3, 3), atol=1e-10)
    assert torch.allclose(R[..., 2], a) and torch.allclose(torch.linalg.det(R), torch.ones(300, dtype=torch.float64))
    back = inplane_angle(v, R[..., 0].numpy())
    assert np.allclose(back, ang.numpy(), atol=1e-9)
    # the 180° twin has the same angle mod π
    assert np.allclose(inplane_angle(v, -R[..., 0].numpy()), ang.numpy(), atol=1e-9)


def test_cylinder_group_matches_brute_force():
    g = torch.Generator().manual_seed(0)
    xyz = torch.rand(1, 80, 3, generator=g) * 0.12
    a = torch.nn.functional.normalize(torch.randn(1, 80, 3, generator=g), dim=-1)
    R = view_frames(a)
    idx, local = sg.cylinder_group(xyz, R, 0.05, -0.02, 0.04, 8, 80)
    assert idx.shape == (1, 80, 8) and local.shape == (1, 80, 8, 3)
    for i in range(80):
        off = (xyz[0] - xyz[0, i]) @ R[0, i]
        inside = ((off[:, 0] ** 2 + off[:, 1] ** 2) < 0.05 ** 2) & (off[:, 2] > -0.02) & (off[:, 2] < 0.04)
        d = (xyz[0] - xyz[0, i]).norm(dim=1)
        cand = torch.nonzero(inside).squeeze(1)
        want = cand[torch.argsort(d[cand])][:8].tolist()
        got = idx[0, i].tolist()
        assert got[: len(want)] == want and all(j == i for j in got[len(want):])
        assert torch.allclose(local[0, i, : len(want)], off[want] / 0.05, atol=1e-5)


def test_anchors_rebuild_the_grasps():
    rec = box_record(2048)
    c = sg.SGSIN_PRESETS["lite"]
    pts = np.asarray(rec.cloud.points, np.float64)
    an = anchor_grasps(pts, rec, num_angles=12, num_depths=4, depth_step=0.01, tip_offset=c.tip_offset,
                       assign_radius=0.01)
    assert len(an.point) > 0
    g = rec.labels.grasps
    R = quat_to_matrix(g.quat_xyzw[an.grasp])
    d = (an.depth_bin + 1) * 0.01
    centre = pts[an.point] + (d - c.tip_offset)[:, None] * an.approach
    # rebuilt centres within the assignment radius and half a depth bin of the table's grasps
    assert np.linalg.norm(centre - g.position[an.grasp], axis=1).max() < math.hypot(0.01, 0.005) + 1e-9
    R_bin = view_frames(torch.as_tensor(an.approach), torch.as_tensor(an.angle_bin * math.pi / 12.0)).numpy()
    cosx = np.abs(np.sum(R_bin[:, :, 0] * R[:, :, 0], axis=1))
    assert cosx.min() > math.cos(math.pi / 24) - 1e-9


def test_quantile_calibration_aligns_distributions():
    rng = np.random.default_rng(0)
    d_g = rng.beta(5, 2, 5000)  # grasp affordances high
    d_s = rng.beta(2, 5, 5000)  # suction affordances low
    q_g, q_s = fit_quantiles(d_g, 1000), fit_quantiles(d_s, 1000)
    z = qt_transform(d_g, q_g)
    assert abs(z.mean()) < 0.05 and abs(z.std() - 1) < 0.05
    assert np.allclose(qt_inverse(qt_transform(d_s, q_s), q_s), d_s, atol=2e-3)
    m = calibrate_grasp_affordance(d_g, q_g, q_s)
    assert np.allclose(np.quantile(m, [0.1, 0.5, 0.9]), np.quantile(d_s, [0.1, 0.5, 0.9]), atol=0.01)
    assert np.all(np.diff(calibrate_grasp_affordance(np.linspace(0, 1, 50), q_g, q_s)) >= -1e-12)  # monotone
    assert select_effector(0.4, 0.3) == "gripper" and select_effector(0.2, 0.3) == "suction"
    assert select_effector(None, 0.1) == "suction" and select_effector(None, None) == ""


def test_shapes_dtypes_lite():
    m = sg.build_sgsin("lite")
    c = m.config
    batch = collate([m.make_sample(box_record(5000), np.random.default_rng(i), True) for i in range(2)])
    assert batch["seed_idx"].dtype == torch.int64 and batch["view_target"].shape == (2, c.num_seeds, 300)
    out = m(batch)
    N, M = c.num_points, c.num_seeds
    assert out["objectness"].shape == (2, N, 2) and out["graspness"].shape == (2, N) and out["suction"].shape == (2, N, 3)
    assert out["view_score"].shape == (2, M, 300) and out["grasp_score"].shape == (2, M, 12, 4)
    assert out["grasp_width"].shape == (2, M, 12, 4) and out["grasp_score"].dtype == torch.float32
    loss, metrics = m.loss(out, batch)
    assert torch.isfinite(loss) and {"objectness", "graspness", "suction", "view", "score", "width"} <= set(metrics)


def test_every_parameter_gets_a_gradient(no_gradient):
    assert not no_gradient(sg.build_sgsin(TINY), box_record(1024))


def test_overfits_one_tiny_batch(overfit, between_fingers):
    torch.manual_seed(0)
    m = sg.build_sgsin(TINY)
    rec = box_record(1024)
    batch = collate([m.make_sample(rec, np.random.default_rng(0), True)])
    assert batch["score_target"].gt(0).sum() > 0 and batch["view_target"].max() > 0.5
    first, last, _ = overfit(m, batch, steps=40, lr=3e-3)
    assert last < 0.1 * first, (first, last)
    # trained, its grasp proposals close on the box, not on air (issue 30)
    m.eval()
    seen, true = between_fingers(m.predict(Observation.from_record(rec)), rec)
    assert seen.proposals > 0 and seen.top and true.top and seen.share >= 0.8 and true.share >= 0.8, (seen, true)


def test_predict_grasps_suction_and_choice():
    m = sg.build_sgsin(TINY)
    rec = box_record(1024)
    m.fit_calibration_from_records([rec])
    assert bool(m.calibrated)
    state = m.state_dict()
    assert "calib_grasp" in state and "calibrated" in state
    p = m.predict(Observation.from_record(rec))
    assert p.chosen_effector in ("gripper", "suction", "")
    if len(p.grasps):
        assert np.all(np.diff(p.grasps.score) <= 0) and np.all(p.grasps.width <= m.config.max_opening + 1e-6)
    if len(p.suction):
        assert np.allclose(np.linalg.norm(p.suction.normal, axis=1), 1, atol=1e-5)


@pytest.mark.slow
def test_full_config_builds():
    m = sg.build_sgsin("full")
    n = sum(p.numel() for p in m.parameters())
    assert 5e6 < n < 25e6  # GSNet-scale backbone + heads


def test_runs_on_the_shared_synthetic_scene(tilted_record):

    m = sg.build_sgsin(TINY)
    s = m.make_sample(tilted_record, np.random.default_rng(0), True)
    assert s["objectness"].sum() > 0
    b = collate([s, m.make_sample(tilted_record, np.random.default_rng(1), True)])
    loss, _ = m.loss(m(b), b)
    assert torch.isfinite(loss)
    m.predict(Observation.from_record(tilted_record))


def test_state_dict_round_trip_gives_identical_predictions(round_trip):
    m = sg.build_sgsin(TINY)
    rec = box_record(1024)
    m.fit_calibration_from_records([rec])
    m2 = round_trip(m, sg.build_sgsin)
    obs = Observation.from_record(rec)
    a, b = m.predict(obs), m2.predict(obs)
    assert a.grasps == b.grasps and a.suction == b.suction and a.chosen_effector == b.chosen_effector


def test_rotation_augmentation_turns_labels_with_the_cloud():
    from graspfactory.models.sgsin.targets import rotate_record_z

    rec = box_record(1024)
    ctr = rec.cloud.points.mean(0)
    rot = rotate_record_z(rec, 0.7, ctr)
    assert np.allclose(np.linalg.norm(rot.cloud.points - ctr, axis=1), np.linalg.norm(rec.cloud.points - ctr, axis=1), atol=1e-5)
    assert np.allclose(rot.cloud.points[:, 2], rec.cloud.points[:, 2])
    c = sg.SGSIN_PRESETS["lite"]
    kw = dict(num_angles=12, num_depths=4, depth_step=0.01, tip_offset=c.tip_offset, assign_radius=0.01)
    a0 = anchor_grasps(rec.cloud.points.astype(np.float64), rec, **kw)
    a1 = anchor_grasps(rot.cloud.points.astype(np.float64), rot, **kw)
    # the same (point, grasp) matches and depth bins survive the turn
    assert set(zip(a0.point.tolist(), a0.grasp.tolist(), a0.depth_bin.tolist(), strict=True)) == \
        set(zip(a1.point.tolist(), a1.grasp.tolist(), a1.depth_bin.tolist(), strict=True))
