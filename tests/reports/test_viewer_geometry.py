"""The viewer's pure geometry against analytic answers: the gripper's boxes at a pose, outcome classes, colours,
subsets, the TSDF surface of a sphere, frusta, cups, the camera projection; and the scene model's filters/rows."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from graspfactory.factory.core.frames import quat_to_matrix, quat_wxyz_to_matrix
from graspfactory.factory.core.payloads import GraspOutcome
from graspfactory.factory.testing.scenes import BoxSpec, grasp_table, synthetic_scene
from graspfactory.labelers.gripper import preset
from graspfactory.reports.viewer import geometry as G
from graspfactory.reports.viewer.scene import prediction_layer, scene_model

TOP_DOWN = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # x closing along world x, z approach down


@pytest.mark.parametrize("name", ["franka", "graspnet", "robotiq_2f85"])
@pytest.mark.parametrize("width", [0.0, 0.03, 0.08])
def test_gripper_boxes_match_the_spec_at_identity(name, width) -> None:
    g = preset(name)
    inst = G.gripper_instances(g, np.zeros((1, 3)), [[0, 0, 0, 1]], [width])
    want = g.boxes(width)
    assert len(inst) == 3 and list(inst.part) == [0, 1, 2] and list(inst.owner) == [0, 0, 0]
    for j, (_, half, centre) in enumerate(want):
        np.testing.assert_allclose(inst.positions[j], centre, atol=1e-7)
        np.testing.assert_allclose(inst.sizes[j], 2 * half, atol=1e-7)
    # the pads (inner finger faces) sit at x = ±width / 2
    left, right = inst.positions[1, 0] + inst.sizes[1, 0] / 2, inst.positions[2, 0] - inst.sizes[2, 0] / 2
    assert left == pytest.approx(-width / 2, abs=1e-7) and right == pytest.approx(width / 2, abs=1e-7)


def test_gripper_boxes_follow_the_pose() -> None:
    g = preset("franka")
    rng = np.random.default_rng(0)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    p = rng.uniform(-0.3, 0.3, size=(5, 3))
    w = rng.uniform(0, 0.08, size=5)
    inst = G.gripper_instances(g, p, q, w)
    R = quat_to_matrix(q)
    for n in range(5):
        for j, (_, _half, centre) in enumerate(g.boxes(w[n])):
            np.testing.assert_allclose(inst.positions[3 * n + j], R[n] @ centre + p[n], atol=1e-6)
            np.testing.assert_allclose(quat_wxyz_to_matrix(inst.wxyz[3 * n + j]), R[n], atol=1e-6)
    # a top-down grasp: the fingers reach down past the centre, the palm is above it
    top = G.gripper_instances(g, [[0.1, 0.2, 0.05]], [[1.0, 0, 0, 0]], [0.04])  # quat x-half-turn = TOP_DOWN
    np.testing.assert_allclose(quat_to_matrix(np.array([1.0, 0, 0, 0])), TOP_DOWN, atol=1e-12)
    assert top.positions[0, 2] > 0.05 + g.root_to_centre  # palm above the finger roots
    # the left finger sits on the -x side of the centre, where the spec's box (here Franka's finger mesh) puts it
    assert top.positions[1, 0] == pytest.approx(0.1 + g.boxes(0.04)[1][2][0], abs=1e-6) and top.positions[1, 0] < 0.08
    with pytest.raises(ValueError, match="must match"):
        G.gripper_instances(g, np.zeros((2, 3)), np.zeros((1, 4)), np.zeros(2))


def test_unit_box_is_a_closed_outward_cube() -> None:
    v, f = G.unit_box()
    m = trimesh.Trimesh(v, f, process=False)
    assert m.is_watertight and m.volume == pytest.approx(1.0)
    centres = v[f].mean(1)
    normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert ((normals * centres).sum(1) > 0).all()


def test_outcome_classes_and_reasons() -> None:
    O = GraspOutcome  # noqa: E741
    physics = np.array([O.SUCCESS, O.SLIPPED, O.DROPPED_ON_LIFT, O.NOT_RUN, O.NOT_RUN, O.COLLIDES_ON_APPROACH,
                        O.SUCCESS, O.SIM_UNSTABLE], np.uint8)
    collision = np.array([0, 0, 0, 0, 1, 0, 1, 0], bool)
    got = G.grasp_outcomes(collision, physics)
    assert [G.OUTCOMES[i] for i in got] == ["held", "dropped", "dropped", "not run", "collision", "collision",
                                            "collision", "dropped"]
    assert G.grasp_reason(False, O.SLIPPED, 0.4) == "physics trial: slipped; force closure from μ = 0.40"
    assert G.grasp_reason(False, O.NOT_RUN, math.inf) == "no physics trial; never in force closure"
    assert G.grasp_reason(True, O.NOT_RUN, 0.2).startswith("collision:")


def test_colormap_ends_and_missing_values() -> None:
    c = G.colormap(np.array([0.0, 1.0, 2.0, np.inf, np.nan, -5.0]), 0.0, 2.0)
    assert c.dtype == np.uint8 and c.shape == (6, 3)
    np.testing.assert_array_equal(c[0], [68, 1, 84])
    np.testing.assert_array_equal(c[2], [253, 231, 37])
    np.testing.assert_array_equal(c[3], G.NO_VALUE_COLOR)
    np.testing.assert_array_equal(c[4], G.NO_VALUE_COLOR)
    np.testing.assert_array_equal(c[5], c[0])  # clipped
    assert (G.colormap(np.array([0.0, 1.0]), 0, 1, scale="prediction")[1] == [255, 200, 240]).all()
    with pytest.raises(ValueError, match="known: score, prediction"):
        G.colormap(np.zeros(1), 0, 1, scale="rainbow")


def test_subsets() -> None:
    np.testing.assert_array_equal(G.subsample(5, 10), np.arange(5))
    np.testing.assert_array_equal(G.subsample(10, 5), [0, 2, 4, 6, 8])
    assert len(G.subsample(184320, 3000)) == 3000 and len(G.subsample(10, 0)) == 0
    c = np.array([2] * 970 + [3] * 30)  # 97 % collisions, as on a dense grid
    i = G.stratified_subsample(c, 100)
    assert len(i) == 100 and np.bincount(c[i], minlength=4)[3] == 30  # the rare class survives whole
    i = G.stratified_subsample(np.repeat([0, 1, 2], 1000), 300)
    np.testing.assert_array_equal(np.bincount(np.repeat([0, 1, 2], 1000)[i]), [100, 100, 100])
    with pytest.raises(ValueError):
        G.subsample(-1, 3)


def test_z_to_axis() -> None:
    rng = np.random.default_rng(1)
    a = np.concatenate([rng.normal(size=(20, 3)), [[0, 0, 1], [0, 0, -1], [1e-9, 0, -1]]])
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    R = quat_wxyz_to_matrix(G.z_to_axis_wxyz(a))
    np.testing.assert_allclose(R[:, :, 2], a, atol=1e-6)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)


def test_cup_frustum_and_projection() -> None:
    v, f = G.cup_mesh(0.01, 0.01, segments=12)
    assert v.shape == (24, 3) and f.shape == (24, 3)
    np.testing.assert_allclose(np.linalg.norm(v[:12, :2], axis=1), 0.01, rtol=1e-6)
    assert (v[:12, 2] == 0).all() and np.allclose(v[12:, 2], 0.01)
    fov, aspect = G.frustum_params(np.array([[500.0, 0, 320], [0, 400.0, 240], [0, 0, 1]]), 640, 480)
    assert fov == pytest.approx(2 * math.atan(240 / 400)) and aspect == pytest.approx(4 / 3)
    # projection: the target lands at the viewport centre; a point up the screen lands above it
    eye, tgt = np.array([0.0, -1.0, 1.0]), np.zeros(3)
    px = G.project_look_at([tgt, [0, 0, 0.1], [0.1, 0, 0], [0, -3, 3]], eye, tgt, [0, 0, 1], math.radians(60), 800, 600)
    np.testing.assert_allclose(px[0], [400, 300], atol=1e-9)
    assert px[1, 1] < 300 and px[2, 0] > 400 and np.isnan(px[3]).all()


def test_surface_nets_of_a_sphere() -> None:
    R, size, r = 48, 0.2, 0.06
    vs = size / R
    x = (np.arange(R) + 0.5) * vs
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    sd = np.sqrt((X - 0.1) ** 2 + (Y - 0.1) ** 2 + (Z - 0.1) ** 2) - r
    v, f = G.surface_nets(np.clip(sd / (4 * vs), -1, 1).astype(np.float32), np.ones_like(sd), np.zeros(3), vs)
    d = np.linalg.norm(v - 0.1, axis=1)
    assert np.abs(d - r).max() < 0.5 * vs
    m = trimesh.Trimesh(v, f, process=False)
    assert m.is_watertight
    assert m.volume == pytest.approx(4 / 3 * math.pi * r ** 3, rel=0.03)  # positive: normals point outwards
    # unobserved voxels take part in no cell: hide one half, the surface stays on the other
    w = np.ones_like(sd)
    w[: R // 2] = 0
    v2, f2 = G.surface_nets(np.clip(sd / (4 * vs), -1, 1), w, np.zeros(3), vs)
    assert len(f2) and (v2[:, 0] > (R // 2) * vs).all()
    assert G.surface_nets(np.ones((4, 4, 4)), np.ones((4, 4, 4)), np.zeros(3), 0.01)[1].shape == (0, 3)


def test_scene_model_of_one_box() -> None:
    box = BoxSpec(size=(0.05, 0.03, 0.06), center_xy=(0.15, 0.15))
    gt = grasp_table([[0.15, 0.15, 0.05], [0.15, 0.15, 0.03]], [TOP_DOWN, TOP_DOWN], [0.05, 0.04], [True, False])
    rec = synthetic_scene((box,), grasps=gt)
    m = scene_model(rec, preset("franka"), max_points=1000)
    assert len(m.objects) == 1 and m.objects[0].name == rec.scene.assets[0].asset_id
    np.testing.assert_allclose(m.objects[0].position, [0.15, 0.15, 0.03])
    assert m.table_center[2] + m.table_size[2] / 2 == pytest.approx(0.0)  # table top at z = 0
    assert len(m.cloud_points) == 1000 and any("point cloud: showing 1,000" in n for n in m.notes)
    assert len(m.cameras) == 1 and len(m.tsdf_faces) > 0
    lab = m.labels
    assert len(lab) == 2 and list(lab.outcome) == [G.NOT_RUN, G.NOT_RUN]
    np.testing.assert_array_equal(lab.select(max_mu=0.3), [0])
    np.testing.assert_array_equal(lab.select(max_mu=math.inf), [0, 1])
    np.testing.assert_array_equal(lab.select(objects=[1]), [])
    row = lab.row(0, m.object_names)
    assert row["position_m"] == [0.15, 0.15, 0.05] and row["width_m"] == 0.05 and row["min_mu"] == 0.3
    assert row["approach"] == [0.0, 0.0, -1.0] and row["outcome"] == "not run"
    assert row["reason"] == "no physics trial; force closure from μ = 0.30" and row["object"].startswith("0: ")
    assert lab.row(1)["min_mu"].startswith("inf")
    pred = prediction_layer([[0.15, 0.15, 0.05]], [[1.0, 0, 0, 0]], [0.05], [0.9])
    assert pred.select(min_score=0.95).size == 0 and pred.row(0)["score"] == 0.9
