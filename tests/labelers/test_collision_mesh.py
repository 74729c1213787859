"""``collision.geometry: mesh``: the hand against the objects' true meshes (FCL BVHs), for imported objects whose
convex parts overfill thin walls (issue 28, item 2).

Reference: a thin-walled cup whose convex parts are exactly its mesh (the wall's 24 sectors and the bottom), so the
hull check on it is exact. The same cup with one convex hull (an imported ACRONYM asset) calls most of the
collision-free grasps colliding; the mesh check on that cup gives the exact answer, grasp for grasp."""

from __future__ import annotations

import numpy as np
from cup_fixtures import cup_asset

from graspfactory.factory.testing.labelers import TOP_DOWN, box_asset, make_record, make_state, resting
from graspfactory.labelers.collision import SceneCollider, check_collision
from graspfactory.labelers.run import LabelContext, sample_candidates
from graspfactory.labelers.scene import SceneGeometry
from graspfactory.labelers.spec import LabelsSpec, SamplerSpec


def _cup_candidates(franka):
    cup = cup_asset()
    state = make_state([(cup, resting(cup, 0.15, 0.15))])
    ctx = LabelContext(LabelsSpec(), franka, make_record(state, cloud_points=100), SceneGeometry(state))
    return sample_candidates(ctx, SamplerSpec(type="antipodal", pairs=1000), np.random.default_rng(0))


def _collides(asset, franka, c, parts):
    state = make_state([(asset, resting(asset, 0.15, 0.15))])
    return check_collision(SceneCollider(SceneGeometry(state), parts=parts), franka, c.position, c.R, approach=0.05,
                           table=False)


def test_mesh_collision_does_not_overfill_a_thin_wall(franka):
    c = _cup_candidates(franka)
    exact = _collides(cup_asset(), franka, c, "hulls")
    free = ~exact
    assert 50 <= free.sum() < len(c)  # a mix: grasps through the wall, and rim grasps between the fingers
    one = cup_asset(one_hull=True)
    hull = _collides(one, franka, c, "hulls")
    mesh = _collides(one, franka, c, "mesh")
    assert np.mean(hull[free]) > 0.5  # the single hull fills the cup: most free grasps "collide"
    np.testing.assert_array_equal(mesh, exact)  # the true mesh: every grasp as the exact parts say
    np.testing.assert_array_equal(_collides(cup_asset(), franka, c, "mesh"), exact)


def test_mesh_collision_catches_what_a_surface_test_misses(franka):
    big = box_asset((0.2, 0.2, 0.2))  # the hand wholly inside it: no surface crossed
    state = make_state([(big, resting(big, 0.15, 0.15))])
    col = SceneCollider(SceneGeometry(state), parts="mesh")
    assert check_collision(col, franka, np.array([[0.15, 0.15, 0.1]]), TOP_DOWN[None], approach=0.0, table=False)[0]
    tiny = box_asset((0.004, 0.004, 0.004))  # wholly inside the tested box
    state = make_state([(tiny, resting(tiny, 0.15, 0.15))])
    col = SceneCollider(SceneGeometry(state), parts="mesh")
    half, centre = np.array([[0.01, 0.01, 0.01]]), np.zeros((1, 3))
    at = np.array([[0.15, 0.15, 0.002], [0.15, 0.20, 0.002]])
    assert col.check(at, np.stack([TOP_DOWN] * 2), half, centre, table=False).tolist() == [True, False]
