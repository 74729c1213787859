"""Suction labels as SuctionNet-1Billion defines them (suctionnetAPI ``eval_utils``), on shapes with known answers:
a flat face seals, an edge / a small sphere do not, a step gives the exact fit · deform value, a point over the
centroid resists gravity better than one near an edge, a blocked approach is flagged; suction points sampled on the
observed surface are the ones a camera sees."""

import numpy as np
import pytest

from graspfactory.factory.testing.assets import asset_from_mesh
from graspfactory.factory.testing.labelers import box_asset, cylinder_asset, make_state, pose, resting, sphere_asset
from graspfactory.labelers.gripper import SuctionCupSpec
from graspfactory.labelers.oracles import approach_collision_reference, suction_scores_loop, suction_scores_reference
from graspfactory.labelers.scene import SceneGeometry
from graspfactory.labelers.suction import (
    GRAVITY,
    SEAL_FIT_GAIN,
    SEAL_PROTRUDE,
    approach_collision,
    approach_offsets,
    flatness_columns,
    flatness_knn,
    seal_heights,
    suction_scores,
    table_collision,
    tangent_frames,
    visible_mask,
    visible_surface_points,
)

S = 0.06  # cube side
STEP_H = 0.003  # a 3 mm step (below SuctionNet's 5 mm protrusion limit)


def _step_asset():
    """A 6 x 6 x 3 cm slab with a 3 mm high plate over its x > 0 half (one object)."""
    import trimesh

    a = trimesh.creation.box(extents=(0.06, 0.06, 0.03))
    b = trimesh.creation.box(extents=(0.03, 0.06, STEP_H))
    b.apply_translation([0.015, 0.0, 0.015 + STEP_H / 2])
    return asset_from_mesh(trimesh.util.concatenate([a, b]), "step")


@pytest.fixture(scope="module")
def geom():
    cube = box_asset((S, S, S), density=300.0)
    small = sphere_asset(0.008)
    big = sphere_asset(0.02, subdivisions=6)
    lid = box_asset((0.05, 0.05, 0.01))
    base = box_asset((0.05, 0.05, 0.02))
    step = _step_asset()
    return SceneGeometry(make_state([
        (cube, resting(cube, 0.15, 0.15)),
        (small, resting(small, 0.05, 0.05)),
        (big, resting(big, 0.25, 0.05)),
        (base, resting(base, 0.05, 0.25)),
        (lid, pose([0.05, 0.25, 0.02 + 0.03 + 0.005])),  # floats 3 cm above the base: blocks its top face
        (step, pose([0.25, 0.25, 0.015])),
    ]))


CUP = SuctionCupSpec()


def _score(geom, pts, nrm, obj, cup=CUP):
    return suction_scores(geom, np.asarray(pts, float), np.asarray(nrm, float), np.asarray(obj), cup)


def test_cup_is_suctionnets():
    assert CUP.rim_points == 72 and CUP.radius == 0.01
    assert CUP.max_torque == pytest.approx(15.6 * 0.01 * np.pi)
    assert CUP.approach_clearance == 0.01 and CUP.approach_length == 0.1


def test_flat_face_seals(geom):
    s = _score(geom, [[0.15, 0.15, S], [0.15 + 0.01, 0.15 - 0.012, S], [0.15, 0.15 - S / 2, S / 2]],
               [[0, 0, 1], [0, 0, 1], [0, -1, 0]], [0, 0, 0])
    assert np.allclose(s.seal, 1.0, atol=1e-6) and np.all(s.flatness > 0.99) and not s.collision.any()
    assert s.score[0] == pytest.approx(1.0)  # centroid right below: no torque


def _rim_xy(n):
    """World positions (M, 3) of the rim bin centres around the origin for normal n, in the labeler's tangent frame."""
    M, r = CUP.rim_points, CUP.radius
    u, v = tangent_frames(np.asarray([n], float))
    th = 2 * np.pi * np.arange(M) / M - np.pi + np.pi / M
    return r * np.cos(th)[:, None] * u + r * np.sin(th)[:, None] * v


def _seal(z):
    """SuctionNet's seal of rim heights z (M,): exp(-1e5 var) * min ideal / real edge length."""
    M, r = CUP.rim_points, CUP.radius
    l0 = 2 * r * np.sin(np.pi / M)
    dz = np.abs(z - np.roll(z, -1)).max()
    return np.exp(-SEAL_FIT_GAIN * z.var()) * l0 / np.hypot(l0, dz)


def test_edge_and_sphere_smaller_than_cup_do_not_seal(geom):
    h = S / 2
    # on the top edge with the normal between the faces, the rim heights are -|w . e| (e: across the edge): the
    # exact SuctionNet value is about 0.27, far below a face's 1
    n_e = np.array([np.sqrt(0.5), 0, np.sqrt(0.5)])
    w = _rim_xy(n_e)
    e = np.array([np.sqrt(0.5), 0, -np.sqrt(0.5)])
    edge = _score(geom, [[0.15 + h, 0.15, S]], [n_e], [0])
    assert edge.seal[0] == pytest.approx(_seal(-np.abs(w @ e)), rel=1e-3)
    assert edge.seal[0] < 0.3
    pts = [[0.15 + h, 0.15, S],  # on the top edge (normal between the faces)
           [0.15 + h - 0.004, 0.15, S],  # 4 mm from the edge: part of the rim hangs over, those bins are empty
           [0.15 + h, 0.15 + h, S],  # corner
           [0.05, 0.05, 0.016]]  # top of a 16 mm sphere (smaller than the 2 cm cup)
    nrm = [[np.sqrt(0.5), 0, np.sqrt(0.5)], [0, 0, 1], [1 / np.sqrt(3)] * 3, [0, 0, 1]]
    s = _score(geom, pts, nrm, [0, 0, 0, 1])
    assert np.all(s.seal < 0.45), s.seal
    assert s.seal[1] == 0.0 and s.seal[3] == 0.0  # empty rim bins: no seal
    # a sphere larger than the cup: every rim bin is at the same height, so SuctionNet's seal is 1
    big = _score(geom, [[0.25, 0.05, 0.04]], [[0, 0, 1]], [2])
    assert big.seal[0] > 0.97


def test_step_gives_the_exact_fit_times_deform(geom):
    v = np.asarray(geom.state.assets[5].vertices)  # the asset is centred on its centre of mass: find its step
    top = v[:, 2].max() - STEP_H
    edge_x = v[v[:, 2] > top + STEP_H / 2, 0].min()
    for x0 in (0.0, 0.004, -0.006):  # the step edge lies x0 m from the point (x > x0 is 3 mm higher)
        s = _score(geom, [[0.25 + edge_x - x0, 0.25, 0.015 + top]], [[0, 0, 1]], [5])
        z = np.where(_rim_xy([0, 0, 1])[:, 0] > x0, STEP_H, 0.0)
        expect = _seal(z)
        assert 0 < expect < 1
        assert s.seal[0] == pytest.approx(expect, rel=1e-3, abs=1e-6), (x0, s.seal[0], expect)
    # a step higher than 5 mm inside the rim fails outright: the lid 3 cm above the base is another object, so the
    # base's own seal is perfect but the approach collides
    blocked = _score(geom, [[0.05, 0.25, 0.02]], [[0, 0, 1]], [3])
    assert blocked.seal[0] == pytest.approx(1.0) and blocked.collision[0] and blocked.score[0] == 0.0


def test_wrench_centre_of_mass_beats_edge(geom):
    # top face, n = +z: SuctionNet's frame gives tau_y = g dx, tau_z = g dy (unit mass)
    xs = [0.0, 0.01, 0.02, 0.028]
    s = _score(geom, [[0.15 + d, 0.15, S] for d in xs], [[0, 0, 1]] * 4, [0] * 4)
    expect = 1 - np.minimum(GRAVITY * np.array(xs) / CUP.max_torque, 1)
    assert np.allclose(s.wrench, expect, atol=1e-6)
    assert np.all(np.diff(s.wrench) < 0)  # over the centre of mass best, near the edge worst
    # side face: the centroid hangs 3 cm off the horizontal cup axis, torque g * 0.03 about the frame's z axis
    side = _score(geom, [[0.15, 0.15 - S / 2, S / 2]], [[0, -1, 0]], [0])
    assert side.wrench[0] == pytest.approx(1 - GRAVITY * S / 2 / CUP.max_torque, abs=1e-6)


def test_blocked_approach_is_flagged(geom):
    s = _score(geom, [[0.15, 0.15, S]], [[0, 0, 1]], [0])
    assert not s.collision[0]
    # a cup approaching the underside or a side face within a cup radius of the table hits the table
    s2 = _score(geom, [[0.15, 0.15, 0.0], [0.15, 0.15 - S / 2, 0.005], [0.15, 0.15 - S / 2, 0.015]],
                [[0, 0, -1], [0, -1, 0], [0, -1, 0]], [0, 0, 0])
    assert s2.collision.tolist() == [True, True, False]
    assert s2.score[0] == 0.0 and s2.score[1] == 0.0


def test_batched_matches_per_point_loop_and_cloud_flatness(geom):
    rng = np.random.default_rng(0)
    p, n, o = geom.sample_surface(150, rng)
    a = suction_scores(geom, p, n, o, CUP)
    b = suction_scores_loop(geom, p, n, o, CUP)
    for f in ("seal", "wrench", "flatness", "score"):
        assert np.allclose(getattr(a, f), getattr(b, f))
    assert np.array_equal(a.collision, b.collision)
    assert np.allclose(a.score, np.where(a.collision, 0, a.seal * a.wrench))
    xy = rng.uniform(-0.02, 0.02, size=(400, 2))
    pts = np.column_stack([xy, np.zeros(400)])
    f = flatness_knn(pts, np.tile([0, 0, 1.0], (400, 1)), np.arange(10))
    assert np.allclose(f, 1.0)


def _mixed_scene():
    """Box, spheres larger and smaller than the cup, a standing and a lying cylinder, a yawed box with a rod
    floating 2 cm over its top 7 mm off a known point (blocks the approach rings, not the axis), packed close."""
    box = box_asset((0.05, 0.04, 0.03))
    yawed = box_asset((0.04, 0.04, 0.02))
    rod = box_asset((0.004, 0.06, 0.004))
    objs = [(box, resting(box, 0.08, 0.08)), (sphere_asset(0.008), resting(sphere_asset(0.008), 0.125, 0.08)),
            (sphere_asset(0.025, subdivisions=5), resting(sphere_asset(0.025, subdivisions=5), 0.08, 0.15)),
            (cylinder_asset(0.02, 0.07), resting(cylinder_asset(0.02, 0.07), 0.15, 0.15))]
    lying = cylinder_asset(0.015, 0.06)
    Rx = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # axis along world y
    objs.append((lying, pose([0.20, 0.08, 0.015], Rx)))
    objs.append((yawed, resting(yawed, 0.22, 0.22, yaw=0.3)))
    objs.append((rod, pose([0.22 + 0.007, 0.22, 0.02 + 0.02])))
    return SceneGeometry(make_state(objs))


def test_fast_path_equals_every_ray_reference_on_a_mixed_scene():
    """The staged path (21 seal rays first, the other 60 rim bins only where they can matter; table, axis, then
    rings for the approach) gives the same seal / wrench / flatness / collision / score as casting every ray."""
    g = _mixed_scene()
    rng = np.random.default_rng(3)
    p, n, o = g.sample_surface(3000, rng)
    # edge and corner points of the box with normals between the faces, the small sphere's top, the ring-blocked
    # point on the yawed box, a table row
    hx, hy, hz = 0.025, 0.02, 0.03
    e = np.sqrt(0.5)
    extra_p = [[0.08 + hx, 0.08, hz], [0.08, 0.08 + hy, hz], [0.08 + hx, 0.08 + hy, hz], [0.08 + hx - 0.003, 0.08, hz],
               [0.125, 0.08, 0.016], [0.22, 0.22, 0.02], [0.15, 0.15, 0.0]]
    extra_n = [[e, 0, e], [0, e, e], [1 / np.sqrt(3)] * 3, [0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 0, 1]]
    p = np.concatenate([p, extra_p])
    n = np.concatenate([n, extra_n])
    o = np.concatenate([o, [0, 0, 0, 0, 1, 5, -1]])
    fast = suction_scores(g, p, n, o, CUP)
    ref = suction_scores_reference(g, p, n, o, CUP)
    for f in ("seal", "wrench", "flatness", "score"):
        assert np.array_equal(getattr(fast, f), getattr(ref, f)), f
    assert np.array_equal(fast.collision, ref.collision)
    # the mix exercises every branch: seals rejected by the cheap stage, by the full rim only, and passed
    nn = n / np.linalg.norm(n, axis=1, keepdims=True)
    s, _ = seal_heights(g, p, nn, o, CUP)
    M, sub = CUP.rim_points, flatness_columns(CUP)
    cheap_fail = ~np.isfinite(s[:, sub[sub < M]]).all(axis=1) | (s[:, sub] > SEAL_PROTRUDE).any(axis=1)
    full_fail = ~np.isfinite(s[:, :M]).all(axis=1) | (s > SEAL_PROTRUDE).any(axis=1)
    assert np.all(full_fail[cheap_fail])  # the cheap test only rejects what the full test rejects
    late = full_fail & ~cheap_fail & (o >= 0)
    assert cheap_fail.sum() > 100 and late.sum() > 0 and (ref.seal > 0.5).sum() > 100
    assert np.all(fast.seal[cheap_fail | late] == 0.0)
    # collisions by the table, by the axis ray and by the rings alone (axis free)
    cs, sn = approach_offsets(CUP)
    table = table_collision(g, p, nn, CUP)
    from graspfactory.labelers.suction import tangent_frames as tf
    u, _ = tf(nn)
    t_axis, _ = g.cast_t(p + CUP.approach_clearance * nn, nn, CUP.approach_length - CUP.approach_clearance)
    axis = np.isfinite(t_axis)
    rings_only = ref.collision & ~table & ~axis
    assert table.sum() > 50 and (axis & ~table).sum() > 50 and rings_only.sum() > 0
    assert ref.collision[-2] and not axis[-2]  # the rod 7 mm off the axis blocks the rings only
    assert approach_collision(g, p, nn, CUP).tolist() == approach_collision_reference(g, p, nn, CUP).tolist()
    assert ref.seal[-1] == 0 and ref.score[-1] == 0  # a table row scores nothing
    assert ref.seal[4] == 0.0 and ref.seal[0] < 0.3  # small sphere, box edge


def _look_at(eye, target):
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, 0, 1.0]) if abs(z[2]) < 0.99 else np.array([1.0, 0, 0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = eye
    return T


def test_observed_surface_is_what_a_camera_sees():
    cube = box_asset((S, S, S))
    g = SceneGeometry(make_state([(cube, resting(cube, 0.15, 0.15))]))
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    T = _look_at(np.array([0.15, 0.15 - 0.5, 0.5]), [0.15, 0.15, 0.03])[None]  # from −y, 45° above
    pts = [[0.15, 0.15, S], [0.15, 0.15 - S / 2, 0.03], [0.15, 0.15 + S / 2, 0.03], [0.15 + S / 2, 0.15, 0.03],
           [0.15, 0.15, 0.0]]
    nrm = [[0, 0, 1], [0, -1, 0], [0, 1, 0], [1, 0, 0], [0, 0, -1]]
    vis = visible_mask(g, np.array(pts), np.array(nrm, float), T, K, (480, 640))
    assert vis.tolist() == [True, True, False, False, False]
    # top-down stand-in when there are no views: only the top face
    assert visible_mask(g, np.array(pts), np.array(nrm, float), np.zeros((0, 4, 4)), K, (480, 640)).tolist() == \
        [True, False, False, False, False]
    p, n, o = visible_surface_points(g, 300, np.random.default_rng(0), T, K, (480, 640))
    assert len(p) == 300 and np.all(o == 0)
    faces = np.round(n).astype(int)
    assert {tuple(f) for f in faces} == {(0, 0, 1), (0, -1, 0)}  # only the two faces the camera sees
    frac_top = np.mean(faces[:, 2] == 1)
    assert 0.35 < frac_top < 0.65  # equal areas, area-uniform sampling
