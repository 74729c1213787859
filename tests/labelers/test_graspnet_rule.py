"""GraspNet's grasp rule (labelers.graspnet_rule) on a 4 cm box built in code, with hand-computed answers."""

import numpy as np
import pytest

from graspfactory.factory.testing.labelers import TOP_DOWN, box_asset, make_state, resting
from graspfactory.labelers import graspnet_rule as gr
from graspfactory.labelers.gripper import preset

pytest.importorskip("open3d")
pytest.importorskip("embreex")

B, C = 0.04, 0.15


def _rot_z(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


@pytest.fixture(scope="module")
def box():
    a = box_asset((B, B, B), friction=1.0)
    st = make_state([(a, resting(a, C, C))])
    T = np.asarray(st.T_world_obj[0], float)
    return gr.MeshCaster(np.asarray(a.vertices, float) @ T[:3, :3].T + T[:3, 3], a.faces)


def test_frame_conversion_puts_graspnets_tips_at_ours():
    g = preset("graspnet")
    R = _rot_z(0.3) @ TOP_DOWN
    gg = gr.to_graspnet(np.array([[0.1, 0.2, 0.05]]), R[None], np.array([0.04]), g)
    assert gr.graspnet_depth(g) == pytest.approx(0.04) and gr.graspnet_depth(preset("franka")) == pytest.approx(0.03)
    np.testing.assert_allclose(gg.tip_centre[0], [0.1, 0.2, 0.05] + g.tip_offset * R[:, 2])
    np.testing.assert_allclose(gg.R[0][:, 0], R[:, 2])  # approach = our z, closing = our x, height = our y
    np.testing.assert_allclose(gg.R[0][:, 1], R[:, 0])
    assert gg.width[0] == pytest.approx(0.04 + 2 * gr.WIDTH_CLEARANCE)
    assert gr.to_graspnet(np.zeros((1, 3)), R[None], np.array([0.5]), g).width[0] == pytest.approx(0.1)  # max width


def test_hand_point_boxes_are_graspnets():
    # identity grasp frame at the origin, width 0.04, depth 0.03: probe one point per region
    g = gr.GNGrasps(np.zeros((1, 3)), np.eye(3)[None], np.array([0.04]), np.array([0.03]))
    probe = {"inner": [0.0, 0.0, 0.0], "left": [0.0, -0.025, 0.0], "right": [0.01, 0.025, 0.005],
             "bottom": [-0.025, 0.0, 0.0], "past_tips": [0.035, 0.0, 0.0], "above": [0.0, 0.025, 0.011]}
    out = {k: gr.hand_point_test(np.array([p]), g) for k, p in probe.items()}
    assert out["inner"] == (False, 1) or (not out["inner"][0][0] and out["inner"][1][0] == 1)
    for k in ("left", "right", "bottom"):
        assert out[k][0][0], k
    for k in ("past_tips", "above"):
        assert not out[k][0][0] and out[k][1][0] == 0, k


def test_fingertip_line_on_a_box(box):
    g = preset("graspnet")
    # across the box at mid-height: contacts on the ±x faces, normals along the line: α = 0, score 0.2
    gg = gr.to_graspnet(np.array([[C, C, 0.03]]), TOP_DOWN[None], np.array([B]), g)
    tc = gr.fingertip_contacts(box, gg)
    assert tc.found[0]
    np.testing.assert_allclose(np.sort(tc.points[0, :, 0]), [C - B / 2, C + B / 2], atol=1e-6)
    assert tc.points[0, 0, 2] == pytest.approx(0.03 - g.tip_offset)  # the line runs at the fingertips
    a = gr.contact_angle(tc.points, tc.normals)
    assert a[0] == pytest.approx(0.0, abs=1e-6) and gr.quality_from_angle(a)[0] == 0.2
    # closing turned 40° about the vertical: α = 40° on both faces → least listed μ >= tan 40° = 0.839 is 1.0
    gg = gr.to_graspnet(np.array([[C, C, 0.03]]), (_rot_z(np.deg2rad(40)) @ TOP_DOWN)[None], np.array([0.07]), g)
    a = gr.contact_angle(*(lambda t: (t.points, t.normals))(gr.fingertip_contacts(box, gg)))
    assert np.rad2deg(a[0]) == pytest.approx(40.0, abs=1e-4)
    assert gr.quality_from_angle(a)[0] == 1.0 and gr.min_friction_gn(a)[0] == pytest.approx(np.tan(np.deg2rad(40)))
    # 55°: tan 55° = 1.43 > 1.2 → −1; fingertips above the box (centre 6 cm up): no contact → inf → −1
    assert gr.quality_from_angle(np.array([np.deg2rad(55)]))[0] == -1.0
    gg = gr.to_graspnet(np.array([[C, C, 0.07]]), TOP_DOWN[None], np.array([B]), g)
    tc = gr.fingertip_contacts(box, gg)
    assert not tc.found[0] and np.isinf(gr.contact_angle(tc.points, tc.normals)[0])


def test_a_jaw_starting_inside_meets_the_far_side(box):
    # dex-net's line search from a jaw inside the object stops at the surface it leaves through (use_abs_value):
    # the caster sees faces from both sides, so a ray from inside the box meets the face it leaves through
    t, n = box.cast(np.array([[C + 0.005, C, 0.02]]), np.array([[1.0, 0, 0]]), np.array([0.03]))
    assert t[0] == pytest.approx(0.015, abs=1e-6) and abs(n[0, 0]) == pytest.approx(1.0)
    # ... but not beyond its travel (w/2): the jaw stops at the grasp centre
    t, _ = box.cast(np.array([[C + 0.005, C, 0.02]]), np.array([[1.0, 0, 0]]), np.array([0.01]))
    assert np.isinf(t[0])


def test_quality_follows_get_grasp_score():
    mu = np.tan(np.deg2rad([0.0, 11.3, 11.4, 30.0, 45.0, 50.1, 51.0, 90.0]))
    q = gr.quality_from_angle(np.arctan(mu))
    assert q.tolist() == [0.2, 0.2, 0.4, 0.6, 1.0, 1.2, -1.0, -1.0]
    assert gr.quality_from_angle(np.array([np.inf]))[0] == -1.0


def test_table_lattice_and_voxels():
    P = gr.table_points(np.eye(4))
    assert P.shape == (125 * 125 * 6, 3)
    np.testing.assert_allclose(P.min(0), [-0.5, -0.5, -0.05]) and np.testing.assert_allclose(P.max(0), [0.5, 0.5, 0])
    pts = np.array([[0.0, 0, 0], [0.001, 0, 0], [0.02, 0, 0]])
    v = gr.voxel_down_sample(pts, 0.008)
    assert len(v) == 2 and np.any(np.all(np.isclose(v, [0.0005, 0, 0]), axis=1))


def test_force_closure_rule_in_the_labels_spec():
    from graspfactory.factory.core.errors import Ctx, SpecError
    from graspfactory.labelers.spec import parse_labels

    s = parse_labels({"grasps": {"force_closure": {"rule": "graspnet"}}}, Ctx())
    assert s.grasps.force_closure.rule == "graspnet" and s.grasps.force_closure.to_dict()["rule"] == "graspnet"
    assert parse_labels(s.to_dict(), Ctx()) == s
    d = parse_labels({"grasps": {}}, Ctx()).grasps.force_closure
    assert d.rule == "pad_lines" and "rule" not in d.to_dict()  # the default keeps older specs' hashes
    with pytest.raises(SpecError, match="pad_lines"):
        parse_labels({"grasps": {"force_closure": {"rule": "dexnet"}}}, Ctx())


def test_labels_with_graspnets_rule_on_a_box():
    """Top-down grasps across a 4 cm box labelled by GraspNet's rule: the fingertip line meets two faces square on
    (μ* = 0 → stored 0.2) when the closing axis is a face normal, tan 30° (→ 0.6) when turned 30°."""
    from graspfactory.factory.testing.labelers import make_record

    a = box_asset((B, B, B), friction=1.0)
    st = make_state([(a, resting(a, C, C))])
    g = preset("graspnet")
    P = np.array([[C, C, 0.03], [C, C, 0.03]])
    R = np.stack([TOP_DOWN, _rot_z(np.deg2rad(30)) @ TOP_DOWN])
    contacts = np.full((2, 2, 3), np.nan)
    mu = gr.graspnet_min_friction(make_record(st, cloud_points=100).scene, g, P, R, np.array([B, 0.05]), contacts,
                                  np.array([0, 0]))
    assert mu[0] == pytest.approx(0.0, abs=1e-3) and mu[1] == pytest.approx(np.tan(np.deg2rad(30)), abs=0.02)
    assert gr.graspnet_min_friction(st, g, P[:1], R[:1], np.array([B]), contacts[:1], np.array([-1]))[0] == np.inf
