"""FCL collision of the open, swept hand with objects and the table; contact-derived widths."""

import numpy as np
import pytest

from graspfactory.factory.testing.labelers import TOP_DOWN, box_asset, make_state, resting
from graspfactory.labelers.collision import SceneCollider, check_collision, finger_contacts
from graspfactory.labelers.oracles import check_collision_loop
from graspfactory.labelers.scene import SceneGeometry

BOX = 0.045


@pytest.fixture(scope="module")
def scene(box_scene):
    geom = SceneGeometry(box_scene)
    return geom, SceneCollider(geom)


def _top_down(x, y, z_centre):
    return np.array([[x, y, z_centre]]), TOP_DOWN[None]


def test_finger_through_the_box_collides(scene, franka):
    geom, col = scene
    # shifted 4 cm along the closing axis: the left finger (x = centre − 4.6 cm) passes through the box
    p, R = _top_down(0.15 + 0.04 + 0.0165, 0.15, BOX - 0.02)
    assert check_collision(col, franka, p, R, approach=0.05)[0]
    assert check_collision_loop(col, franka, p, R, approach=0.05)[0]


def test_centred_open_hand_is_clear_and_closes_to_the_box_width(scene, franka):
    geom, col = scene
    p, R = _top_down(0.15, 0.15, BOX - 0.02)  # fingertips 1.1 cm above the table
    assert not check_collision(col, franka, p, R, approach=0.05)[0]
    assert not check_collision_loop(col, franka, p, R, approach=0.05)[0]
    fc = finger_contacts(geom, franka, p, R)
    assert fc.valid[0] and fc.width[0] == pytest.approx(BOX, abs=1e-5)
    assert np.allclose(fc.points[0, :, 0], [0.15 - BOX / 2, 0.15 + BOX / 2], atol=1e-5)
    assert np.allclose(fc.normals[0], [[-1, 0, 0], [1, 0, 0]], atol=1e-9)
    assert fc.object_index[0] == 0
    # too narrow an opening: the fingers come down on the box
    assert check_collision(col, franka, p, R, width=0.04)[0]
    # an opening beside the box closes on nothing
    fc2 = finger_contacts(geom, franka, np.array([[0.25, 0.25, 0.03]]), R)
    assert not fc2.valid[0] and fc2.width[0] == pytest.approx(franka.max_opening)
    assert np.all(np.isnan(fc2.points[0]))


def test_the_table_counts(scene, franka):
    geom, col = scene
    p, R = _top_down(0.15, 0.25, 0.0)  # 10 cm beside the box, fingertips 8.8 mm below the table top
    assert check_collision(col, franka, p, R)[0]
    assert not check_collision(col, franka, p, R, table=False)[0]
    # beside the table (off its 0.6 m extent) the same depth is free
    p_off, _ = _top_down(0.15 + 0.5, 0.25, 0.0)
    assert not check_collision(col, franka, p_off, R)[0]


def test_the_approach_is_swept(scene, franka):
    geom, col = scene
    # sideways grasp beyond the box on its −x side, approaching along world −x: the hand (Franka's palm spans
    # 3.7–12.9 cm behind the centre, i.e. towards +x; the box starts at x = 12.75 cm) is clear at the pose but
    # sweeps through the box
    R = np.column_stack([[0, 0, -1.0], [0, -1.0, 0], [-1.0, 0, 0]])  # x closing = −z, z approach = −x
    p = np.array([[0.0, 0.15, 0.11]])
    assert not check_collision(col, franka, p, R[None], approach=0.0)[0]
    assert check_collision(col, franka, p, R[None], approach=0.2)[0]


def test_object_inside_the_palm_sweep_is_caught(franka):
    small = box_asset((0.01, 0.01, 0.01))
    state = make_state([(small, resting(small, 0.15, 0.15))])
    col = SceneCollider(SceneGeometry(state))
    # a 1 cm cube wholly inside the palm box (no palm face crosses it): a solid test still reports it
    R = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])  # approach +z: the palm lies below the grasp centre
    p2 = np.array([[0.15, 0.15, 0.005 + 0.0412 + 0.0311]])  # palm box centre on the small box
    assert check_collision(col, franka, p2, R[None], approach=0.0, table=False)[0]


def test_batched_matches_the_loop_on_random_poses(box_scene, franka):
    geom = SceneGeometry(box_scene)
    col = SceneCollider(geom)
    rng = np.random.default_rng(0)
    n = 300
    pos = np.column_stack([rng.uniform(0.05, 0.25, n), rng.uniform(0.05, 0.25, n), rng.uniform(0.0, 0.15, n)])
    from scipy.spatial.transform import Rotation

    R = Rotation.random(n, random_state=1).as_matrix()
    a = check_collision(col, franka, pos, R, approach=0.05)
    b = check_collision_loop(col, franka, pos, R, approach=0.05)
    assert np.array_equal(a, b) and 0 < a.sum() < n


def test_pad_contact_classes_of_a_box_deep_at_the_tips_and_past_the_pad_side(franka):
    """A 4 cm cube gripped top-down across x: deep (pads over its faces) → interior; with only the last 1 mm of
    the fingers below its top edge → tip; a 3 mm plate under the pad's side row only → edge; nothing → none."""
    from graspfactory.factory.testing.assets import box_asset
    from graspfactory.factory.testing.labelers import TOP_DOWN, make_state, resting
    from graspfactory.labelers.collision import PAD_CONTACT_CLASSES, pad_contact_classes
    from graspfactory.labelers.scene import SceneGeometry

    cls = {name: i for i, name in enumerate(PAD_CONTACT_CLASSES)}
    cube = box_asset((0.04, 0.04, 0.04))
    geom = SceneGeometry(make_state([(cube, resting(cube, 0.15, 0.15))]))
    tip_z = franka.tip_offset  # grasp frame: the fingertips lie tip_offset beyond the centre along the approach
    deep = [0.15, 0.15, 0.02]
    tips = [0.15, 0.15, 0.04 + tip_z - 0.002]  # the pad grid's tip row (1 mm short of the tips) 1 mm below the top
    away = [0.15, 0.28, 0.02]
    got = pad_contact_classes(geom, franka, np.array([deep, tips, away]), np.repeat(TOP_DOWN[None], 3, axis=0))
    assert got.shape == (3, 2) and got.dtype == np.int8
    assert got[0].tolist() == [cls["interior"]] * 2
    assert got[1].tolist() == [cls["tip"]] * 2
    assert got[2].tolist() == [cls["none"]] * 2
    plate = box_asset((0.04, 0.003, 0.04), name="plate")  # thin in y: only one row of rays meets it
    geom2 = SceneGeometry(make_state([(plate, resting(plate, 0.15, 0.15))]))
    side = 0.45 * franka.finger_width  # the pad grid's outer row
    # TOP_DOWN maps grasp y to world −y: put the plate under the grid's outer row
    got2 = pad_contact_classes(geom2, franka, np.array([[0.15, 0.15 + side, 0.02], [0.15, 0.15, 0.02]]),
                               np.repeat(TOP_DOWN[None], 2, axis=0))
    assert got2[0].tolist() == [cls["edge"]] * 2
    assert got2[1].tolist() == [cls["interior"]] * 2
