"""Labels a physicist would sign: the grasp trial tests a hold (no tunnelling, no creep, pads' softness wins),
widths are measured object widths, analytic contacts are judged on the convex parts at the simulated friction,
and the VGN sampler's yaw is VGN's yaw. Every scene is a few boxes with answers known analytically."""

import dataclasses

import numpy as np
import pytest

from graspfactory.factory.core.frames import frame_from_axes
from graspfactory.factory.core.payloads import GraspOutcome
from graspfactory.factory.testing.labelers import TOP_DOWN, box_asset, clutter_state, make_record, make_state, resting
from graspfactory.labelers.collision import SceneCollider, check_collision, finger_contacts
from graspfactory.labelers.hand_model import PAD_SOLREF
from graspfactory.labelers.oracles import PreviousTrialSimulator
from graspfactory.labelers.physics import GraspSimulator, grasp_trials
from graspfactory.labelers.quality import min_friction
from graspfactory.labelers.samplers import sample_surface_normal
from graspfactory.labelers.scene import SceneGeometry
from graspfactory.labelers.spec import PhysicsSpec

BOX = 0.04
PLATE = 0.01


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


@pytest.fixture(scope="module")
def scene():
    """A 4 cm cube (60 g at density ~940) at (0.15, 0.15) and a standing 10 mm × 6 cm × 6 cm plate at (0.15, 0.06)."""
    box = box_asset((BOX, BOX, BOX), friction=1.0, density=937.5)
    plate = box_asset((PLATE, 0.06, 0.06), friction=1.0)
    return make_state([(box, resting(box, 0.15, 0.15)), (plate, resting(plate, 0.15, 0.06))])


@pytest.fixture(scope="module")
def sim(scene, franka):
    return GraspSimulator(scene, franka, PhysicsSpec())


def _top(franka, x, y, tip_z):
    """Top-down grasp whose fingertips reach height ``tip_z`` (m)."""
    return np.array([x, y, tip_z + franka.tip_offset])


@pytest.mark.sim
def test_defaults_test_a_hold(sim):
    p = sim.spec
    assert p.lift_time >= 0.5 and p.hold_time >= 0.25 and p.noslip >= 10 and p.close_time >= 0.3
    assert sim.model.opt.noslip_iterations == p.noslip
    m = sim.model
    # one explicit pair per pad and table/object geom, with the pads' softness
    others = np.flatnonzero(sim.geom_object >= -1)
    assert m.npair == 2 * len(others)
    pads = set(np.flatnonzero(sim.geom_finger > 0))
    pairs = {frozenset((int(a), int(b))) for a, b in zip(m.pair_geom1, m.pair_geom2, strict=True)}
    assert pairs == {frozenset((p, o)) for p in pads for o in others.tolist()}
    assert np.allclose(m.pair_solref, PAD_SOLREF)


@pytest.mark.sim
def test_thin_plate_and_a_grasp_3mm_below_the_top_edge_hold(sim, scene, franka):
    # a 10 mm standing plate: the fingers close 0.67 mm per step, they cannot pass through it
    out, w, held, _ = sim.trial(_top(franka, 0.15, 0.06, 0.03), TOP_DOWN, target=1)
    assert GraspOutcome(out) == GraspOutcome.SUCCESS and held == 1
    assert w == pytest.approx(PLATE, abs=1e-3)
    # the 4 cm box gripped with the fingertips only 3 mm below its top edge
    out, w, held, _ = sim.trial(_top(franka, 0.15, 0.15, BOX - 0.003), TOP_DOWN, target=0)
    assert GraspOutcome(out) == GraspOutcome.SUCCESS and held == 0
    assert w == pytest.approx(BOX, abs=1e-3)  # measured gap between the pressed faces, not the soft pad opening
    # the previous trial (fast slammed close) loses that grasp: the regression this test guards
    prev = PreviousTrialSimulator(scene, franka)
    assert GraspOutcome(prev.trial(_top(franka, 0.15, 0.15, BOX - 0.003), TOP_DOWN, 0)[0]) \
        != GraspOutcome.SUCCESS


@pytest.mark.sim
def test_a_held_60g_box_does_not_creep_over_a_2s_hold(scene, franka):
    sim = GraspSimulator(scene, franka, PhysicsSpec(hold_time=2.0))
    assert scene.assets[0].mass == pytest.approx(0.06, rel=1e-3)
    out, w, held, steps = sim.trial(_top(franka, 0.15, 0.15, 0.01), TOP_DOWN, target=0)
    assert GraspOutcome(out) == GraspOutcome.SUCCESS and w == pytest.approx(BOX, abs=1e-3)
    assert steps >= (0.5 + 2.0) / sim.spec.timestep  # it really held for 2 s after a >= 0.5 s lift
    # μ = 1 and 2 × 20 N against 0.6 N of weight: it rose with the hand the whole lift (no creep)
    rise = sim._obj_pos(sim.data.qpos)[0, 2] - sim.obj_z0[0]
    assert rise == pytest.approx(sim.spec.lift, abs=1.5e-3)


@pytest.mark.sim
def test_pads_solref_is_not_averaged_away(sim, franka):
    sim.trial(_top(franka, 0.15, 0.15, 0.01), TOP_DOWN, target=0)
    d = sim.data
    g = d.contact.geom[:d.ncon]
    pad = np.flatnonzero((sim.geom_finger[g[:, 0]] > 0) | (sim.geom_finger[g[:, 1]] > 0))
    assert len(pad)
    # the pad pairs carry the pads' 0.008, not MuJoCo's average with the objects' 0.02 (0.014)
    assert np.allclose(d.contact.solref[pad, 0], 0.008, atol=1e-5)
    # and the friction MuJoCo's dynamic rule gives (the larger of pad and object: the box's 1.0), at condim 4
    assert np.allclose(d.contact.friction[pad, :2], 1.0) and np.all(d.contact.dim[pad] == 4)


@pytest.mark.sim
def test_outcomes_do_not_change_when_the_hold_doubles(franka):
    rng = np.random.default_rng(5)
    st = clutter_state(rng, 5)
    geom = SceneGeometry(st)
    p, n, o = geom.sample_surface(400, rng)
    c = sample_surface_normal(p, n, rng, n_points=60, yaws=3, tip_offset=franka.tip_offset, object_index=o)
    c = c.take(np.flatnonzero(~check_collision(SceneCollider(geom), franka, c.position, c.R))[:24])
    a = grasp_trials(st, franka, PhysicsSpec(), c.position, c.R, c.object_index)
    b = grasp_trials(st, franka, PhysicsSpec(hold_time=0.5), c.position, c.R, c.object_index)
    assert (a.outcome == GraspOutcome.SUCCESS).sum() >= 3 and (a.outcome != GraspOutcome.SUCCESS).sum() >= 3
    assert not (a.outcome == GraspOutcome.SIM_UNSTABLE).any()
    assert np.array_equal(a.outcome, b.outcome)
    assert np.array_equal(a.width[a.closed], b.width[b.closed])  # widths are measured at the end of closing


@pytest.mark.sim
def test_failed_trials_keep_a_measured_width(franka):
    """A box too slippery to lift: its stored width is the box width, never the opening after it fell."""
    box = box_asset((BOX, BOX, BOX), friction=0.02, density=2000.0)
    st = make_state([(box, resting(box, 0.15, 0.15))])
    r = grasp_trials(st, franka, PhysicsSpec(), _top(franka, 0.15, 0.15, 0.01)[None], TOP_DOWN[None], np.array([0]))
    assert GraspOutcome(r.outcome[0]) in (GraspOutcome.DROPPED_ON_LIFT, GraspOutcome.SLIPPED) and r.closed[0]
    assert r.width[0] == pytest.approx(BOX, abs=1e-3)
    from graspfactory.factory.core.errors import Ctx
    from graspfactory.labelers import run_labels
    from graspfactory.labelers.spec import parse_labels

    labels = parse_labels({"grasps": {"sampler": {"type": "surface_normal", "points": 30, "yaws": 6},
                                      "physics": True}, "suction": False}, Ctx())
    G = run_labels(labels, franka, make_record(st), np.random.default_rng(0)).grasps
    failed = np.isin(G.physics, [GraspOutcome.DROPPED_ON_LIFT, GraspOutcome.SLIPPED])
    assert failed.any() and np.all(G.width[failed] > 0.03)  # no ≈ 0 widths from a post-failure opening


@pytest.mark.sim
@pytest.mark.parametrize("deg", [10, 20, 30])
def test_box_turned_about_the_approach_mu_star_on_matched_pad_lines(franka, deg):
    """Flat pads on a box turned θ about the approach: matched pad lines cross two faces at θ to the closing axis,
    so μ* = tan θ (the per-finger centroid model paired opposite corners: 0.66 / 0.87 / 1.12); physics holds."""
    box = box_asset((BOX, BOX, BOX), friction=1.0)
    st = make_state([(box, resting(box, 0.15, 0.15, np.deg2rad(deg)))])
    pos = _top(franka, 0.15, 0.15, 0.01)[None]
    fc = finger_contacts(SceneGeometry(st), franka, pos, TOP_DOWN[None])
    assert fc.valid[0]
    assert min_friction(fc.points, fc.normals)[0] == pytest.approx(np.tan(np.deg2rad(deg)), abs=1e-3)
    r = grasp_trials(st, franka, PhysicsSpec(), pos, TOP_DOWN[None], np.array([0]))
    assert GraspOutcome(r.outcome[0]) == GraspOutcome.SUCCESS


def test_contacts_are_cast_on_the_convex_parts(franka):
    """An asset whose convex part is 1 cm wider than its mesh: contacts (and widths) follow the part, as FCL and
    MuJoCo do; ``parts="mesh"`` still reads the mesh."""
    box = box_asset((BOX, BOX, BOX))
    big = box_asset((BOX + 0.01, BOX, BOX))
    a = dataclasses.replace(box, hulls=((big.vertices, big.faces[:, ::-1]),))  # a part wound inward on purpose
    st = make_state([(a, resting(box, 0.15, 0.15))])
    geom = SceneGeometry(st)
    pos = _top(franka, 0.15, 0.15, 0.01)[None]
    hull = finger_contacts(geom, franka, pos, TOP_DOWN[None])
    mesh = finger_contacts(geom, franka, pos, TOP_DOWN[None], parts="mesh")
    assert hull.width[0] == pytest.approx(BOX + 0.01, abs=1e-5) and mesh.width[0] == pytest.approx(BOX, abs=1e-5)
    # outward normals on the re-wound part: an antipodal pair (μ* = 0)
    assert min_friction(hull.points, hull.normals)[0] == pytest.approx(0.0, abs=1e-6)


def test_surface_normal_yaw_is_vgns_yaw(franka):
    """VGN: x from world x (orthogonalised), y = z × x, fingers along y, R·Rz(yaw). Our closing axis at yaw j is
    VGN's finger axis at yaw j."""
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(40, 3))
    normals[:, 2] = np.abs(normals[:, 2])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normals[0] = [1.0, 0.0, 0.0]  # approach parallel to world x: VGN switches to world y
    c = sample_surface_normal(np.zeros((40, 3)), normals, rng, n_points=40, yaws=6)
    angles = np.linspace(0, np.pi, 6)
    for row in range(len(c)):
        z = -normals[c.point_index[row]]
        xr = np.array([0.0, 1.0, 0.0]) if np.isclose(abs(z[0]), 1.0, rtol=1e-4) else np.array([1.0, 0.0, 0.0])
        y = np.cross(z, xr)
        x = np.cross(y, z)
        R_vgn = np.column_stack([x, y, z]) / np.linalg.norm(np.column_stack([x, y, z]), axis=0)
        R_vgn = R_vgn @ _rz(angles[c.yaw_index[row]])
        assert np.allclose(c.R[row][:, 0], R_vgn[:, 1], atol=1e-9)  # our closing x = VGN's finger axis y
        assert np.allclose(c.R[row][:, 2], R_vgn[:, 2], atol=1e-9)
    # yaw 0 of a top-down grasp closes along world ∓y (VGN's yaw 0), not along world x
    R0 = frame_from_axes(np.array([0, 0, -1.0]), np.cross([0, 0, -1.0], [1.0, 0, 0]))
    assert np.allclose(np.abs(R0[:, 0]), [0, 1, 0])
