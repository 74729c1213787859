"""ACRONYM's trial protocol as spec fields (``labels.grasps.physics``): a free-floating object (no gravity, no table),
the hand placed at the grasp, closed to the force limit, shaken along the approach and then turned about the finger
axis; success = both fingers still touch the object; VGN's gap rule (``min_width``) off.

Analytic expectations on objects made in code: a thin-walled cup (4 mm wall) held by its rim holds without gravity,
and fails VGN's 8 mm gap rule; fingers that miss the wall close on nothing; a bar turned about the finger axis is held
near its centre of mass and drops when grasped 9 cm from it (the inertial torque grows with the lever arm)."""

from __future__ import annotations

import numpy as np
import pytest

from graspfactory.factory.core.errors import Ctx, SpecError
from graspfactory.factory.core.frames import frame_from_axes
from graspfactory.factory.core.payloads import GraspOutcome
from graspfactory.factory.testing.labelers import box_asset, make_state, resting
from graspfactory.labelers.physics import grasp_trials
from graspfactory.labelers.spec import PhysicsSpec, parse_labels
from graspfactory.labelers.trial_motion import shake_path

ACRONYM = {"gravity": False, "retreat": "none", "success_rule": "both_fingers", "min_width": 0.0, "shake": True,
           "shake_motion": "acronym"}
DOWN = np.array([0.0, 0.0, -1.0])
X, Y = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])


def _cup_grasps():
    c = np.array([0.15, 0.15, 0.0])
    # rim: closing radially across the 4 mm wall, 1 cm below the rim; miss: closing tangentially 1.5 cm outside it
    P = np.array([c + [0.038, 0, 0.07], c + [0.059, 0, 0.07]])
    R = np.array([frame_from_axes(DOWN, X), frame_from_axes(DOWN, Y)])
    return P, R


def test_rim_grasp_holds_free_floating_and_a_miss_fails(cup_scene, franka):
    P, R = _cup_grasps()
    r = grasp_trials(cup_scene, franka, PhysicsSpec(**ACRONYM), P, R, np.zeros(2, int))
    assert r.outcome.tolist() == [GraspOutcome.SUCCESS, GraspOutcome.NO_CONTACT]
    assert abs(r.width[0] - 0.004) < 0.0015  # the wall's thickness, measured between the pads
    vgn_gap = grasp_trials(cup_scene, franka, PhysicsSpec(**{**ACRONYM, "min_width": 0.1}), P[:1], R[:1], [0])
    assert vgn_gap.outcome[0] != GraspOutcome.SUCCESS  # 4 mm < 10 % of the 8 cm opening: VGN's rule drops it


def test_rotation_about_the_finger_axis_tests_the_lever_arm(franka):
    """Turning about the finger axis needs a torque that grows with the grasp's distance from the centre of mass
    (I + m d²): over a few grip forces and amplitudes, grasps within 1 cm of it hold far more often than grasps 8–9 cm
    from it (each trial is deterministic; stick-slip makes single ones erratic, so the test counts)."""
    bar = box_asset((0.2, 0.03, 0.03), density=150.0, friction=1.0)
    state = make_state([(bar, resting(bar, 0.15, 0.15))])
    off = np.array([-0.09, -0.08, -0.01, 0.0, 0.005, 0.01, 0.08, 0.09])
    P = np.column_stack([0.15 + off, np.full(8, 0.15), np.full(8, 0.015)])
    R = np.array([frame_from_axes(DOWN, Y)] * 8)
    near, far = np.abs(off) <= 0.01, np.abs(off) >= 0.08
    held_near = held_far = 0
    for force in (5.0, 6.0, 8.0):
        for angle in (0.7, 1.0):
            spec = PhysicsSpec(**{**ACRONYM, "grip_force": force, "shake_angle": angle})
            ok = grasp_trials(state, franka, spec, P, R, np.zeros(8, int)).outcome == GraspOutcome.SUCCESS
            held_near += int(ok[near].sum())
            held_far += int(ok[far].sum())
    assert held_near >= 0.75 * 24 and held_far <= 0.5 * 24
    calm = grasp_trials(state, franka, PhysicsSpec(**{**ACRONYM, "grip_force": 5.0, "shake_angle": 0.0}), P, R,
                        np.zeros(8, int))
    assert np.all(calm.outcome == GraspOutcome.SUCCESS)  # the translation alone keeps every one


def test_acronym_shake_path_moves_along_the_approach_then_turns_about_the_finger_axis():
    R = frame_from_axes(DOWN, X)
    start = np.array([0.1, 0.2, 0.3])
    spec = PhysicsSpec(shake=True, shake_motion="acronym", shake_distance=0.01, shake_angle=0.5, shake_time=0.2)
    path = list(shake_path(spec, start, R, 0.0025))
    assert len(path) == 160
    d = np.array([p for p, _ in path[:80]]) - start
    assert np.allclose(np.cross(d, R[:, 2]), 0, atol=1e-12) and abs(np.abs(d).max() - 0.01) < 1e-4
    assert all(np.allclose(p, start) for p, _ in path[80:])
    from graspfactory.factory.core.frames import quat_wxyz_to_matrix

    Rs = np.array([quat_wxyz_to_matrix(q) for _, q in path[80:]])
    assert np.allclose(Rs[:, :, 0], R[:, 0], atol=1e-9)  # the finger axis stays put
    ang = np.arccos(np.clip(np.einsum("ij,j->i", Rs[:, :, 2], R[:, 2]), -1, 1))
    assert abs(ang.max() - 0.5) < 1e-3


def test_protocol_fields_parse_and_leave_old_specs_unchanged():
    default = PhysicsSpec()
    assert set(default.to_dict()) == set(PhysicsSpec(lift=0.1).to_dict())
    for k in ("gravity", "shake_motion", "shake_distance", "shake_angle", "grip_force"):
        assert k not in default.to_dict()  # absent at their defaults: the hashes of existing specs stay
    spec = parse_labels({"grasps": {"collision": {"table": False}, "physics": ACRONYM}}, Ctx(file="s.yaml"))
    ph = spec.grasps.physics
    assert (ph.gravity, ph.retreat, ph.success_rule, ph.shake_motion) == (False, "none", "both_fingers", "acronym")
    assert spec.grasps.collision.table is False and spec.to_dict()["grasps"]["collision"] == {"approach": 0.05,
                                                                                              "table": False}
    with pytest.raises(SpecError, match="shake_motion"):
        parse_labels({"grasps": {"physics": {"shake_motion": "wobble"}}}, Ctx(file="s.yaml"))


def test_placed_hand_skips_the_approach(cup_scene, franka):
    """``approach_check: false`` (ACRONYM places the hand at the grasp): on the exact cup the same outcomes; on the
    cup as one convex hull (an imported object) the hull's overfill no longer fails the grasp on the approach — the
    trial runs (and the overfill pushes the cup away instead)."""
    from cup_fixtures import cup_asset

    P, R = _cup_grasps()
    placed = PhysicsSpec(**ACRONYM, approach_check=False)
    r = grasp_trials(cup_scene, franka, placed, P, R, np.zeros(2, int))
    assert r.outcome.tolist() == [GraspOutcome.SUCCESS, GraspOutcome.NO_CONTACT]
    one = cup_asset(one_hull=True)
    state = make_state([(one, resting(one, 0.15, 0.15))])
    swept = grasp_trials(state, franka, PhysicsSpec(**ACRONYM), P[:1], R[:1], [0])
    assert swept.outcome[0] == GraspOutcome.COLLIDES_ON_APPROACH
    assert grasp_trials(state, franka, placed, P[:1], R[:1], [0]).outcome[0] != GraspOutcome.COLLIDES_ON_APPROACH
