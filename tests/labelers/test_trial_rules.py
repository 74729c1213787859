"""The trial's rules are spec fields: approach clearance, retreat direction, success rule; old specs still read."""

import numpy as np
import pytest

from graspfactory.factory.core.errors import Ctx, SpecError
from graspfactory.factory.core.payloads import GraspOutcome
from graspfactory.factory.testing.labelers import TOP_DOWN, box_asset, make_state, resting
from graspfactory.labelers.physics import GraspSimulator
from graspfactory.labelers.spec import PhysicsSpec, parse_labels

pytestmark = pytest.mark.sim
TOP = 0.06  # the 4 × 10 × 6 cm box's top, m


def _rz(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


@pytest.fixture(scope="module")
def box():
    b = box_asset((0.04, 0.10, 0.06), friction=1.0)
    return make_state([(b, resting(b, 0.15, 0.15))])


def test_rule_fields_parse_with_defaults_and_old_specs_read_the_same():
    old = parse_labels({"grasps": {"physics": {"lift": 0.1}}}, Ctx())
    p = old.grasps.physics
    assert (p.approach_clearance, p.retreat, p.success_rule, p.min_width) == (0.0, "up", "held", 0.1)
    assert set(p.to_dict()) == set(PhysicsSpec().to_dict())  # the defaults stay out of to_dict: the hash is unchanged
    assert "retreat" not in p.to_dict()
    vgn = parse_labels({"grasps": {"physics": {"approach_clearance": 0.0025, "retreat": "vgn",
                                               "success_rule": "contact"}}}, Ctx()).grasps.physics
    assert vgn.to_dict()["retreat"] == "vgn" and vgn.to_dict()["approach_clearance"] == 0.0025
    assert parse_labels({"grasps": vgn and {"physics": vgn.to_dict()}}, Ctx()).grasps.physics == vgn
    with pytest.raises(SpecError, match="retreat"):
        parse_labels({"grasps": {"physics": {"retreat": "down"}}}, Ctx())
    with pytest.raises(SpecError, match="success_rule"):
        parse_labels({"grasps": {"physics": {"success_rule": "lifted"}}}, Ctx())
    with pytest.raises(SpecError, match="approach_clearance"):
        parse_labels({"grasps": {"physics": {"approach_clearance": 0.5}}}, Ctx())


def test_approach_clearance_counts_a_near_miss(box, franka):
    # approached along the box's 10 cm side, the fingertips stop 1.5 mm above its top: no touch, but within 2.5 mm
    p = np.array([0.15, 0.15, TOP + 0.0015 + franka.tip_offset])
    R = TOP_DOWN @ _rz(np.pi / 2)
    touch = GraspSimulator(box, franka, PhysicsSpec()).trial(p, R, 0)[0]
    near = GraspSimulator(box, franka, PhysicsSpec(approach_clearance=0.0025)).trial(p, R, 0)[0]
    assert GraspOutcome(touch) == GraspOutcome.NO_CONTACT
    assert GraspOutcome(near) == GraspOutcome.COLLIDES_ON_APPROACH
    # 4 mm above: clear under either rule
    p4 = np.array([0.15, 0.15, TOP + 0.004 + franka.tip_offset])
    assert GraspOutcome(GraspSimulator(box, franka, PhysicsSpec(approach_clearance=0.0025)).trial(p4, R, 0)[0]) \
        == GraspOutcome.NO_CONTACT


def test_retreat_direction(box, franka):
    up = GraspSimulator(box, franka, PhysicsSpec())
    vgn = GraspSimulator(box, franka, PhysicsSpec(retreat="vgn"))
    tilted = TOP_DOWN @ np.array([[1, 0, 0], [0, np.cos(0.5), -np.sin(0.5)], [0, np.sin(0.5), np.cos(0.5)]])
    side = np.column_stack([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # approach along world −y
    assert np.allclose(up.retreat_direction(tilted), [0, 0, 1])
    assert np.allclose(vgn.retreat_direction(tilted), -tilted[:, 2])  # 29° from straight down: back along it
    assert np.allclose(vgn.retreat_direction(side), [0, 0, 1])  # a side grasp lifts world-up


def test_box_across_its_4cm_side_is_held_under_both_rules(box, franka):
    p = np.array([0.15, 0.15, TOP - 0.02])
    for spec in (PhysicsSpec(), PhysicsSpec(approach_clearance=0.0025, retreat="vgn", success_rule="contact")):
        out, width, held, _ = GraspSimulator(box, franka, spec).trial(p, TOP_DOWN, 0)
        assert GraspOutcome(out) == GraspOutcome.SUCCESS and held == 0
        assert width == pytest.approx(0.04, abs=1.5e-3)


def test_contact_rule_counts_two_objects_between_the_pads(franka):
    # two 2 cm wide boxes side by side, gripped across both: each pad presses another object. Our rule wants one
    # object between both pads (NO_CONTACT); VGN's check_success only asks that the hand still touches something
    a = box_asset((0.02, 0.06, 0.05), friction=1.0)
    st = make_state([(a, resting(a, 0.15 - 0.0101, 0.15)), (a, resting(a, 0.15 + 0.0101, 0.15))])
    p = np.array([0.15, 0.15, 0.03])
    held = GraspSimulator(st, franka, PhysicsSpec()).trial(p, TOP_DOWN, 0)[0]
    contact = GraspSimulator(st, franka, PhysicsSpec(success_rule="contact", retreat="vgn")).trial(p, TOP_DOWN, 0)
    assert GraspOutcome(held) == GraspOutcome.NO_CONTACT
    assert GraspOutcome(contact[0]) == GraspOutcome.SUCCESS and contact[2] == 0


def test_vgn_specs_use_vgn_rules_and_finger_torsion():
    import pathlib

    from graspfactory.factory.spec import load_spec

    root = pathlib.Path(__file__).resolve().parents[2] / "scene_specs"
    for name in ("vgn-pile", "vgn-packed"):
        s = load_spec(root / f"{name}.yaml")
        p = s.labels.grasps.physics
        assert (p.approach_clearance, p.retreat, p.success_rule, p.min_width) == (0.0025, "vgn", "contact", 0.1)
        assert p.contact_margin == 0.0015
        assert s.gripper.shape == "franka_panda" and s.gripper.torsional_friction == 0.1
    q = load_spec(root / "quickstart.yaml").labels.grasps.physics
    assert (q.approach_clearance, q.retreat, q.success_rule, q.contact_margin) == (0.0, "up", "held", 0.0)


def test_finger_torsion_reaches_the_pads(box, franka):
    import dataclasses

    import mujoco

    g = dataclasses.replace(franka, torsional_friction=0.1)
    sim = GraspSimulator(box, g, PhysicsSpec())
    m = sim.model
    pad = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "gf_finger_left")
    assert m.geom_friction[pad][1] == pytest.approx(0.1)
    assert np.all(m.pair_friction[:, 2] == pytest.approx(0.1))  # the pad pairs carry the larger torsion
    from graspfactory.labelers.spec import gripper_to_dict, parse_gripper

    assert parse_gripper(gripper_to_dict(g), Ctx(), ".") == g
    assert "torsional_friction" not in franka.to_dict()


def test_contact_margin_makes_the_object_fatter_to_the_pads(box, franka):
    """A 4 cm box closed on across its width: with ``contact_margin`` m the pads stop before its faces, so the held
    width grows by more than the margin and by at most twice it (one margin per pad), and the grasp still holds;
    the approach sweep's own clearance does not reset it."""
    R = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # closing along x, approach straight down
    widths = {}
    for m in (0.0, 0.0015, 0.003):
        sim = GraspSimulator(box, franka, PhysicsSpec(contact_margin=m, approach_clearance=0.0025))
        res = sim.run(np.array([[0.15, 0.15, 0.04]]), R[None], np.array([0]))  # centre 2 cm below the top
        assert GraspOutcome(res.outcome[0]) == GraspOutcome.SUCCESS, m
        assert np.allclose(sim.model.pair_margin, m)  # the sweep's clearance restored it
        widths[m] = float(res.width[0])
    for m in (0.0015, 0.003):
        assert widths[0.0] + m < widths[m] <= widths[0.0] + 2 * m + 1e-4, widths
