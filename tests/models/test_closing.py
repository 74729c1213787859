"""models.closing: the between-the-fingers check on boxes with known answers, and its report in predict."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from graspfactory.factory.core.frames import frame_from_axes
from graspfactory.factory.testing.labelers import box_asset, make_state, resting
from graspfactory.labelers.gripper import preset
from graspfactory.models.base import GraspPredictions, Observation, Predictions
from graspfactory.models.closing import (
    closes_on_something,
    closing_box,
    closing_stats,
    dataset_gripper,
    drop_closing_on_air,
    observed_points,
    points_between_fingers,
    true_points,
    with_closing_stats,
)

G = preset("franka")
DOWN = np.array([0.0, 0.0, -1.0])


@pytest.fixture(scope="module")
def box_points():
    """Dense surface of a 4 × 4 × 4 cm box resting at (0.15, 0.15): top face at z = 0.04."""
    a = box_asset((0.04, 0.04, 0.04))
    return true_points(make_state([(a, resting(a, 0.15, 0.15))]))


def _count(points, p, approach, closing, **kw):
    return int(points_between_fingers(points, np.array([p]), frame_from_axes(approach, closing)[None], G, **kw)[0])


def test_closing_box_is_the_pads_sweep():
    half, c = closing_box(G)
    assert np.allclose(half, [0.04, G.finger_width / 2, G.finger_length / 2])
    assert np.isclose(c[2] - half[2], G.palm_face_z) and np.isclose(c[2] + half[2], G.tip_offset)
    assert np.isclose(closing_box(G, 0.02)[0][0], 0.01)


def test_a_box_between_the_fingers_and_air(box_points):
    x = np.array([1.0, 0.0, 0.0])
    assert _count(box_points, [0.15, 0.15, 0.03], DOWN, x) > 50  # 1 cm below the top face: pads on two faces
    # tips 8.8 mm ahead of the centre: a centre 9 mm above the top reaches nothing, 8 mm above touches the top
    assert _count(box_points, [0.15, 0.15, 0.04 + 0.0095], DOWN, x) == 0
    assert _count(box_points, [0.15, 0.15, 0.04 + 0.0080], DOWN, x) > 0
    assert _count(box_points, [0.15, 0.15, 0.07], DOWN, x) == 0  # 3 cm above the top: air
    assert _count(box_points, [0.15 + 0.065, 0.15, 0.02], DOWN, x) == 0  # beside, the box beyond the open pad
    # beside along y: the box is 2.5 cm off the 2.1 cm wide pads
    assert _count(box_points, [0.15, 0.15 + 0.031, 0.03], DOWN, x) == 0
    assert _count(box_points, [0.15, 0.15 + 0.029, 0.03], DOWN, x) > 0
    # a side grasp at mid height approaching along -x, closing along y: the box is between
    assert _count(box_points, [0.15, 0.15, 0.02], -x, np.array([0.0, 1.0, 0.0])) > 50
    # a narrower opening: a centre 2.5 cm beside the box's centre holds its face only when open 1 cm+ wider
    assert _count(box_points, [0.15 + 0.025, 0.15, 0.03], DOWN, x, opening=0.008) == 0
    assert _count(box_points, [0.15 + 0.025, 0.15, 0.03], DOWN, x, opening=0.02) > 0


def test_no_points_or_no_grasps():
    R = frame_from_axes(DOWN, np.array([1.0, 0, 0]))[None]
    assert points_between_fingers(np.zeros((0, 3)), np.zeros((1, 3)), R, G).tolist() == [0]
    assert points_between_fingers(np.ones((5, 3)), np.zeros((0, 3)), np.zeros((0, 3, 3)), G).shape == (0,)


def _grasps(positions, scores):
    from graspfactory.factory.core.frames import matrix_to_quat

    n = len(positions)
    q = matrix_to_quat(np.repeat(frame_from_axes(DOWN, np.array([1.0, 0, 0]))[None], n, 0))
    return GraspPredictions(position=np.asarray(positions, np.float32), quat_xyzw=q.astype(np.float32),
                            width=np.full(n, 0.04, np.float32), score=np.asarray(scores, np.float32))


def test_stats_share_and_top(box_points):
    g = _grasps([[0.15, 0.15, 0.03], [0.15, 0.15, 0.08], [0.15, 0.15, 0.09]], [0.5, 0.9, 0.1])
    st = closing_stats(g, box_points, source="true")
    assert (st.proposals, st.closing, st.top, st.gripper) == (3, 1, False, "franka")  # the best-scored is in the air
    assert st.share == pytest.approx(1 / 3)
    assert closing_stats(GraspPredictions.empty(), box_points).to_dict()["top"] is None


def test_observed_points_use_cloud_and_tsdf_and_drop_the_table(box_record):
    obs = Observation.from_record(box_record)
    pts, src = observed_points(obs)
    assert src == "cloud+tsdf" and len(pts) and pts[:, 2].min() > 0.003
    assert len(pts) < len(box_record.cloud) + int((box_record.tsdf.weight > 0).sum())
    pts2, src2 = observed_points(dataclasses.replace(obs, cloud=None))
    assert src2 == "tsdf" and 0 < len(pts2) < len(pts)
    assert observed_points(Observation())[1] == "none"


def test_observed_points_fall_back_to_the_depth_image(box_record):
    """An image model's observation (depth, K, pose; no cloud, no TSDF): the back-projected depth, the box's top
    face at z = 0.06 among it, the table dropped."""
    obs = Observation.from_record(box_record)
    pts, src = observed_points(dataclasses.replace(obs, cloud=None, tsdf=None))
    assert src == "depth" and len(pts) and pts[:, 2].min() > 0.003
    assert np.isclose(pts[:, 2].max(), 0.06, atol=1e-6)


def test_drop_closing_on_air_keeps_what_holds_the_box(box_record):
    """The 5 × 3 × 6 cm box at (0.15, 0.15): a grasp 1 cm below its top is kept, one 3 cm above the top and one on
    the bare table 8 cm beside it are dropped (order kept); the same on the depth image alone; min_points 0 keeps
    all; an observation with nothing to judge by keeps all."""
    g = _grasps([[0.15, 0.15, 0.08], [0.15, 0.15, 0.05], [0.23, 0.15, 0.005], [0.15, 0.15, 0.045]],
                [0.9, 0.8, 0.7, 0.6])
    obs = Observation.from_record(box_record)
    assert closes_on_something(g, obs).tolist() == [False, True, False, True]
    kept = drop_closing_on_air(g, obs)
    assert kept.score.tolist() == pytest.approx([0.8, 0.6])
    depth_only = dataclasses.replace(obs, cloud=None, tsdf=None)
    assert closes_on_something(g, depth_only).tolist() == [False, True, False, True]
    assert len(drop_closing_on_air(g, obs, min_points=0)) == 4
    assert len(drop_closing_on_air(g, Observation())) == 4
    assert len(drop_closing_on_air(GraspPredictions.empty(), obs)) == 0


def test_labels_of_the_synthetic_box_scene_agree_with_the_check(box_record):
    """Every positive label holds observed box points between the fingers; every air / table negative none."""
    g = box_record.labels.grasps
    pred = Predictions(grasps=GraspPredictions(position=g.position, quat_xyzw=g.quat_xyzw, width=g.width,
                                               score=np.linspace(1, 0, len(g))))
    from graspfactory.factory.core.frames import quat_to_matrix

    pts, _ = observed_points(Observation.from_record(box_record))
    counts = points_between_fingers(pts, g.position, quat_to_matrix(g.quat_xyzw), G)
    succ = np.asarray(g.success, bool)
    assert np.all(counts[succ] >= 3)
    assert counts[~succ].tolist() == [0, 0, 0]  # the negatives: 6 cm beside, 3 cm above, on the table
    st = with_closing_stats(pred, Observation.from_record(box_record)).stats["between_fingers"]
    assert st["top"] is True and st["closing"] == int((counts >= 3).sum())


def test_precision_predict_attaches_the_stats_for_every_model(box_record):
    from graspfactory.models.precision import predict_with_plan
    from graspfactory.models.registry import build_model

    obs = Observation.from_record(box_record)
    for name in ("antipodal", "random"):
        pred = predict_with_plan(build_model(name), obs, "auto", stats=True, gripper=G)
        st = pred.stats["between_fingers"]
        assert st["proposals"] == len(pred.grasps) > 0 and 0.0 <= st["share"] <= 1.0
        assert predict_with_plan(build_model(name), obs, "auto").stats == {}  # off for timing loops


def test_dataset_gripper():
    class D:
        spec_dict = {"gripper": "robotiq_2f85"}

    class Custom:
        spec_dict = {"gripper": {"preset": "franka", "max_opening": 0.06}}

    assert dataset_gripper(D()).name == "robotiq_2f85"
    assert dataset_gripper(Custom()).max_opening == 0.06
    assert dataset_gripper([]).name == "franka"


@pytest.mark.parametrize("name,config,threshold", [
    ("vgn", "lite", {"quality_threshold": 0.0, "min_width": -1.0}),
    ("grconvnet", "lite", {"peak_threshold": -1e9}),
    ("transcnn", "lite", {"peak_threshold": -1e9}),
    ("contact_graspnet", {"preset": "lite", "num_points": 512, "sa_npoints": [128, 32, 8]}, {"score_threshold": 0.0}),
    ("cgt", {"preset": "lite", "num_points": 512}, {"score_threshold": 0.0}),
    ("sgsin", {"preset": "lite", "num_points": 512, "graspness_threshold": -1.0}, {}),
])
def test_every_family_predict_drops_grasps_that_close_on_air(name, config, threshold, tilted_record):
    """Untrained, thresholds off: whatever a family's decoder ranks, its ``predict`` proposes no grasp whose pads
    hold nothing the observation saw (``models.closing``, the stats ``predict_with_plan`` reports); with the check
    off (``closing_points=0``) the contact models propose such grasps (at the table's points). (Untrained, the image
models' flat maps give at most a peak and SGSIN's objectness no seed; ``test_closes_on_something.py`` trains them.)"""
    import torch

    from graspfactory.models.registry import build_model

    torch.manual_seed(0)
    m = build_model(name, config).eval()
    obs = Observation.from_record(tilted_record)
    m.config = m.config.replace(**threshold)
    pts, _ = observed_points(obs)
    g = m.predict(obs).grasps
    assert closing_stats(g, pts).closing == len(g)
    m.config = m.config.replace(closing_points=0, **({"min_between": 0} if name == "vgn" else {}))
    raw = m.predict(obs).grasps
    assert len(raw) >= len(g)
    if name in ("vgn", "contact_graspnet", "cgt"):  # VGN: air near the box; contact models: the table's points
        assert len(raw) > len(g) and closing_stats(raw, pts).closing == len(g)
        assert name == "vgn" or len(g) > 0
