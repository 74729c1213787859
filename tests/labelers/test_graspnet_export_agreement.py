"""An exported positive lands where GraspNet's own gripper model says a grasp is good (issue 11): graspnetAPI's
evaluator (``eval_utils.collision_detection``) sees the model PLY voxel-sampled at 8 mm and GraspNet's finger boxes
(x ∈ (−0.02, depth) along the approach, |y| ∈ (w/2, w/2 + 0.01), |z| < 0.01); a grasp is good when >= 10 points lie
between the fingers and none in a finger or the bottom plate. Scene: one 6 × 4 × 5 cm box, a top-down grasp across
its 6 cm side whose stored contact width reads 5 cm (as when the contacts were found on a convex part inside the true
mesh): the export widens it to the true surface plus the clearance, so GraspNet's fingers clear the box."""

import dataclasses
import json

import numpy as np
import pytest

from graspfactory.factory.camera import look_at
from graspfactory.factory.converters import graspnet
from graspfactory.factory.core.frames import matrix_to_quat
from graspfactory.factory.core.payloads import DepthViews, GraspOutcome, GraspTable, LabelSet
from graspfactory.factory.testing.assets import box_asset
from graspfactory.factory.testing.labelers import TOP_DOWN, make_record, make_state, resting

pytest.importorskip("open3d")


def _record(width: float):
    box = box_asset((0.06, 0.04, 0.05), friction=1.0)
    st = make_state([(box, resting(box, 0.15, 0.15))])
    rec = make_record(st, cloud_points=200)
    T = look_at(np.array([0.15, 0.15, 0.6]), np.array([0.15, 0.15, 0.0]), up=(0, 1, 0))[None]
    views = DepthViews(K=np.array([[50.0, 0, 16], [0, 50.0, 12], [0, 0, 1]]), T_world_cam=T,
                       depth=np.full((1, 24, 32), 0.6, np.float32), mask=np.full((1, 24, 32), -1, np.int16))
    centre = np.array([[0.15, 0.15, 0.03]])  # pads' centre 3 cm up a 5 cm box: fingertips 2.1 cm above the table
    g = GraspTable(position=centre, quat_xyzw=matrix_to_quat(TOP_DOWN[None]), width=[width], object_index=[0],
                   collision=[False], min_mu=[0.2], physics=[GraspOutcome.SUCCESS], sampler=[0],
                   contacts=np.stack([centre - [width / 2, 0, 0], centre + [width / 2, 0, 0]], axis=1),
                   success=[True])
    return dataclasses.replace(rec, views=views, labels=LabelSet(grasps=g))


def test_an_exported_box_grasp_is_good_by_graspnets_gripper(tmp_path, franka):
    from graspfactory.benchmarks.perf.label_studies import graspnet_export_check

    graspnet.export_graspnet([_record(0.05)], tmp_path / "fit")
    arr = np.load(tmp_path / "fit" / "grasps" / "scene_0000" / "realsense" / "0000.npy")
    info = json.loads((tmp_path / "fit" / "graspfactory_export.json").read_text())
    # depth spans our fingers (Franka: 5 cm fingers → 0.03), width = the box's 6 cm + 2 × 5 mm clearance
    assert arr[0, 3] == pytest.approx(franka.finger_length - 0.02) and info["depth"] == pytest.approx(0.03)
    assert arr[0, 1] == pytest.approx(0.06 + 2 * graspnet.WIDTH_CLEARANCE, abs=1e-3)
    # GraspNet's fingertips (t + depth · approach) sit at ours: pads' centre + tip_offset along the approach
    T_cw = np.linalg.inv(look_at(np.array([0.15, 0.15, 0.6]), np.array([0.15, 0.15, 0.0]), up=(0, 1, 0)))
    tips_world = np.array([0.15, 0.15, 0.03 - franka.tip_offset])
    tips_cam = T_cw[:3, :3] @ tips_world + T_cw[:3, 3]
    approach = arr[0, 4:13].reshape(3, 3)[:, 0]
    np.testing.assert_allclose(arr[0, 13:16] + arr[0, 3] * approach, tips_cam, atol=1e-6)
    res = graspnet_export_check(tmp_path / "fit")
    assert res["grasps"] == 1 and res["ok"] == 1 and res["empty"] == 0 and res["collision"] == 0
    # the contact width alone (no fit to the true surface): GraspNet's fingers cut into the box
    graspnet.export_graspnet([_record(0.05)], tmp_path / "raw", fit_width=False, graspnet_rule=False)
    res = graspnet_export_check(tmp_path / "raw")
    assert res["collision"] == 1 and res["ok"] == 0
