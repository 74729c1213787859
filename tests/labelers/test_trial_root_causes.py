"""Root causes of the analytic-vs-physics disagreement on vgn-pile (issue 11), each on a tiny scene built in code
with a known answer:

* the trial's timestep (5 ms) did not resolve the lift: a turned, leaning prism in force closure (μ* = tan θ with
  cos θ = cos φ · cos ψ, below the pair μ = 1) fell at 5 ms and is held at the default and at half of it;
* frozen objects (``PhysicsSpec.isolate``) were made heavier at run time without the constants MuJoCo derives from
  masses (``mj_setConst``): a lone free body spinning about a principal axis (a steady rotation) diverged;
* μ* was taken only on the pad lines of the longest chord: a 4 mm ridge on one face hid the antipodal faces
  (μ* = 4/3 from the ridge's facet, μ* = 0 across the faces), and the trial holds the box;
* object contacts slide only (condim 3) while pad contacts keep torsional friction (condim 4).
"""

import dataclasses

import numpy as np
import pytest

from graspfactory.factory.core.payloads import GraspOutcome
from graspfactory.factory.testing.assets import asset_from_mesh, box_asset
from graspfactory.factory.testing.labelers import TOP_DOWN, make_state, resting
from graspfactory.labelers.collision import finger_contacts
from graspfactory.labelers.physics import FROZEN_DERIVED, FROZEN_MASS_SCALE, GraspSimulator, scale_derived
from graspfactory.labelers.quality import min_friction
from graspfactory.labelers.scene import SceneGeometry
from graspfactory.labelers.spec import PhysicsSpec

H, MID = 0.03, 0.045  # prism height and width at mid-height (m)


def _turned_prism(lean_deg: float, yaw_deg: float):
    """A 6 cm long prism whose long faces lean ``lean_deg`` from the vertical (narrowing upwards), resting on the
    table turned ``yaw_deg`` about z, so the pads (closing along world x) meet its faces turned both ways."""
    import trimesh

    d = H * np.tan(np.radians(lean_deg))
    b, t = MID + d, MID - d
    pts = [(sx * w / 2, y, z) for y in (-0.03, 0.03) for (w, z) in ((b, 0.0), (t, H)) for sx in (-1, 1)]
    a = asset_from_mesh(trimesh.convex.convex_hull(np.array(pts)), f"prism{lean_deg}", friction=1.0, density=500.0)
    return make_state([(a, resting(a, 0.15, 0.15, np.radians(yaw_deg)))])


@pytest.mark.sim
@pytest.mark.parametrize("lean, yaw", [(15.0, 35.0), (20.0, 35.0)])
def test_a_turned_leaning_prism_in_force_closure_is_held_at_the_default_timestep(franka, franka_boxes, lean, yaw):
    st = _turned_prism(lean, yaw)
    pos = np.array([0.15, 0.15, 0.02 + franka.tip_offset])  # fingertips 2 cm above the table, 1 cm below the top
    fc = finger_contacts(SceneGeometry(st), franka, pos[None], TOP_DOWN[None])
    mu_star = float(min_friction(fc.points, fc.normals)[0])
    # the face normal is turned φ up and ψ about z from the closing line: cos θ = cos φ cos ψ
    expect = np.tan(np.arccos(np.cos(np.radians(lean)) * np.cos(np.radians(yaw))))
    assert fc.valid[0] and mu_star == pytest.approx(expect, abs=0.02) and mu_star < 1.0  # analytic: held at μ = 1
    p = PhysicsSpec()
    assert p.timestep <= 0.0025
    for dt in (p.timestep, p.timestep / 2):  # the default trial gives the converged outcome
        out = GraspSimulator(st, franka, PhysicsSpec(timestep=dt)).trial(pos, TOP_DOWN, 0)[0]
        assert GraspOutcome(out) == GraspOutcome.SUCCESS, (dt, GraspOutcome(out))
    # the regression, recorded with the box-shaped hand of the time: at the previous 5 ms step the lift loses it
    # (Franka's own wedge-shaped fingers hold the 15° prism even at 5 ms)
    for hand in (franka_boxes,):
        assert GraspOutcome(GraspSimulator(st, hand, PhysicsSpec()).trial(pos, TOP_DOWN, 0)[0]) == GraspOutcome.SUCCESS
        out = GraspSimulator(st, hand, PhysicsSpec(timestep=0.005)).trial(pos, TOP_DOWN, 0)[0]
        assert GraspOutcome(out) != GraspOutcome.SUCCESS


def _spinning_body():
    import mujoco

    xml = """<mujoco><option timestep="0.005" integrator="implicitfast"/><worldbody>
      <body pos="0 0 1" gravcomp="1"><freejoint/><geom type="box" size=".02 .03 .04" mass="0.05"/></body>
      <body pos="1 0 1" gravcomp="1"><freejoint/><geom type="box" size=".02 .03 .04" mass="0.7"/></body>
    </worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    return mujoco, m, mujoco.MjData(m)


@pytest.mark.sim
@pytest.mark.parametrize("fixed", [True, False])
def test_a_frozen_body_spins_as_the_same_body_unscaled_only_with_its_derived_constants(fixed):
    """A torque-free rigid body's motion does not depend on a uniform scale of its mass and inertia."""
    def spin(scale: float, fix: bool) -> np.ndarray:
        mujoco, m, d = _spinning_body()
        m.body_mass[1] *= scale
        m.body_inertia[1] *= scale
        if fix:
            scale_derived(m, 1, 0, scale)
        d.qvel[3:6] = [1.0, 2.0, 3.0]  # rad/s, not about a principal axis: ω precesses (Euler's equations)
        for _ in range(100):
            mujoco.mj_step(m, d)
        return d.qvel[3:6].copy()

    same = np.allclose(spin(FROZEN_MASS_SCALE, fixed), spin(1.0, False), atol=1e-6)
    assert same == fixed  # without the derived constants the scaled spin diverges (MuJoCo resets the state)


@pytest.mark.sim
def test_isolating_keeps_mujocos_mass_constants_consistent(franka):
    """After a trial freezes an object, the model's mass-derived constants equal what mj_setConst computes."""
    import copy

    import mujoco

    a = box_asset((0.04, 0.04, 0.04), friction=1.0)
    far = box_asset((0.03, 0.03, 0.03), friction=1.0, name="far")
    st = make_state([(a, resting(a, 0.15, 0.15)), (far, resting(far, 0.05, 0.25))])
    sim = GraspSimulator(st, franka, PhysicsSpec())
    pos = np.array([0.15, 0.15, 0.02 + franka.tip_offset])
    live = sim._isolate(pos, TOP_DOWN)
    assert live.tolist() == [True, False]
    ref = copy.copy(sim.model)
    mujoco.mj_setConst(ref, mujoco.MjData(ref))
    for f in FROZEN_DERIVED:
        np.testing.assert_allclose(getattr(sim.model, f), getattr(ref, f), rtol=1e-9, err_msg=f)
    # and they are restored when the next trial keeps every object live
    sim._isolate(np.array([0.10, 0.20, 0.02 + franka.tip_offset]), TOP_DOWN)
    fresh = GraspSimulator(st, franka, PhysicsSpec(isolate=0.0))
    sim.spec = PhysicsSpec(isolate=0.0)
    sim._isolate(pos, TOP_DOWN)
    for f in FROZEN_DERIVED:
        np.testing.assert_allclose(getattr(sim.model, f), getattr(fresh.model, f), rtol=1e-12, err_msg=f)
    # a trial next to the frozen box leaves it where it was
    sim.spec = PhysicsSpec()
    out = GraspOutcome(sim.trial(pos, TOP_DOWN, 0)[0])
    moved = np.linalg.norm(sim._obj_pos(sim.data.qpos)[1] - sim._obj_pos(sim.qpos0)[1])
    assert out == GraspOutcome.SUCCESS and moved < 1e-4


def _ridged_box(half_width: float = 0.003, protrusion: float = 0.004):
    """A 4 × 3 × 3 cm box (x × y × z) with a vertical triangular ridge on its −x face as a second convex part: the
    ridge sticks out ``protrusion`` m over ±``half_width`` m of y, so its facets lean atan(protrusion / half_width)
    from the face."""
    import trimesh

    box = box_asset((0.04, 0.03, 0.03), friction=1.0)
    rv = np.array([[x, y, z] for z in (-0.015, 0.015)
                   for (x, y) in ((-0.02, -half_width), (-0.02, half_width), (-0.02 - protrusion, 0.0))])
    ridge = trimesh.convex.convex_hull(rv)
    part = (np.asarray(ridge.vertices, float), np.asarray(ridge.faces, np.int32))
    return dataclasses.replace(box, hulls=(box.hulls[0], part))


@pytest.mark.sim
def test_a_ridge_does_not_hide_the_antipodal_faces(franka):
    a = _ridged_box()
    st = make_state([(a, resting(a, 0.15, 0.15))])
    pos = np.array([[0.15, 0.15, 0.005 + franka.tip_offset]])
    geom = SceneGeometry(st)
    fc = finger_contacts(geom, franka, pos, TOP_DOWN[None])
    assert fc.valid[0] and float(min_friction(fc.points, fc.normals)[0]) == pytest.approx(0.0, abs=1e-6)
    # the previous rule (only the lines within 2 mm of the longest chord: the ridge's) read the ridge's facet
    old = finger_contacts(geom, franka, pos, TOP_DOWN[None], chord_tol=2e-3)
    assert float(min_friction(old.points, old.normals)[0]) == pytest.approx(4 / 3, abs=1e-6)
    # the flat pad presses the ridge's edge, not its facet: the trial holds the box
    sim = GraspSimulator(st, franka, PhysicsSpec())
    for dy in (0.0, 0.004, -0.004):
        out = sim.trial(pos[0] + [0.0, dy, 0.0], TOP_DOWN, 0)[0]
        assert GraspOutcome(out) == GraspOutcome.SUCCESS, (dy, GraspOutcome(out))


@pytest.mark.sim
def test_object_contacts_slide_and_pad_contacts_keep_torsion(franka):
    a = box_asset((0.04, 0.04, 0.04), friction=1.0)
    b = box_asset((0.03, 0.03, 0.03), friction=1.0, name="b")
    st = make_state([(a, resting(a, 0.15, 0.15)), (b, resting(b, 0.15 + 0.0351, 0.15))])  # b touches a's side
    sim = GraspSimulator(st, franka, PhysicsSpec(isolate=0.0))
    sim.trial(np.array([0.15, 0.15, 0.02 + franka.tip_offset]), TOP_DOWN, 0, None)
    d = sim.data
    g = d.contact.geom[:d.ncon]
    pad = (sim.geom_finger[g[:, 0]] > 0) | (sim.geom_finger[g[:, 1]] > 0)
    assert pad.any() and np.all(d.contact.dim[:d.ncon][pad] == 4)
    assert np.all(d.contact.dim[:d.ncon][~pad] == 3)
