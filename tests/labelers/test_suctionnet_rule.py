"""SuctionNet's judge on boxes with answers known by hand: seal of a flat face, of a rim over an edge, of a protrusion;
the wrench of an off-centre cup; suctionnetAPI's gravity direction; the approach cylinder; the ranked view."""

from __future__ import annotations

import numpy as np
import pytest

from graspfactory.factory.camera import look_at
from graspfactory.factory.core.frames import translate
from graspfactory.factory.testing.assets import box_asset
from graspfactory.factory.testing.labelers import make_state, resting
from graspfactory.labelers import suctionnet_rule as sn

pytest.importorskip("open3d")

CUBE = box_asset((0.1, 0.1, 0.1), name="cube")
T_WORLD_TABLE = translate([0.15, 0.15, 0.0])  # the export's table frame: the workspace centre of a 0.3 m scene
EYE = np.array([0.45, -0.05, 0.5])  # an oblique camera: no suction direction lies along its optical axis


def _scene(objects):
    st = make_state(objects)
    return st, sn.SuctionNetScene(st, look_at(EYE, np.array([0.15, 0.15, 0.05])), T_WORLD_TABLE)


def test_dense_cloud_is_area_uniform_and_repeatable():
    p, n = sn.dense_cloud(CUBE.vertices, CUBE.faces)
    assert len(p) == pytest.approx(0.06 * sn.DENSE_DENSITY, rel=1e-3)  # 6 faces of 0.01 m²
    assert np.allclose(np.abs(p).max(axis=1), 0.05, atol=1e-6)  # every sample on a face
    top = n[:, 2] > 0.5
    assert top.mean() == pytest.approx(1 / 6, abs=0.01) and np.allclose(p[top, 2], 0.05, atol=1e-6)
    assert np.allclose(np.linalg.norm(n, axis=1), 1, atol=1e-6)
    q, _ = sn.dense_cloud(CUBE.vertices.copy(), CUBE.faces.copy())
    assert np.array_equal(p, q)


def test_seal_of_a_flat_face_is_one_and_of_a_rim_over_the_edge_zero():
    st, sc = _scene([(CUBE, resting(CUBE, 0.15, 0.15))])
    up = np.array([[0.0, 0.0, 1.0]])
    p, d = sc.to_camera(np.array([[0.15, 0.15, 0.1]]), up)
    assert sn.seal_score(p[0], d[0], sc.dense[0]) == pytest.approx(1.0, abs=1e-9)
    # 5 mm from the edge the 1 cm rim hangs 5 mm over it: those bins hold no point
    p, d = sc.to_camera(np.array([[0.195, 0.15, 0.1]]), up)
    assert sn.seal_score(p[0], d[0], sc.dense[0]) == 0.0


def test_seal_fails_when_the_object_rises_more_than_5_mm_inside_the_rim():
    base = box_asset((0.1, 0.1, 0.02), name="slab")
    peg = box_asset((0.004, 0.004, 0.008), name="peg")
    T = resting(base, 0.15, 0.15)
    st, sc = _scene([(base, T), (peg, resting(peg, 0.154, 0.15) @ translate([0, 0, 0.02]))])
    p, d = sc.to_camera(np.array([[0.15, 0.15, 0.02]]), np.array([[0.0, 0.0, 1.0]]))
    assert sn.seal_score(p[0], d[0], sc.dense[0]) == pytest.approx(1.0, abs=1e-9)  # the slab alone is flat
    assert sn.seal_score(p[0], d[0], np.concatenate([sc.dense[0], sc.dense[1]])) == 0.0  # 8 mm peg 4 mm away


def test_a_direction_along_the_optical_axis_scores_zero_as_in_suctionnetapi():
    assert sn.seal_frame(np.array([0.0, 0.0, -1.0])) is None
    assert sn.seal_score(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.random.default_rng(0).random((100, 3))) == 0.0
    assert np.isnan(sn.wrench_scores(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), np.ones(3), np.array([1.0, 0, 0])))


def test_wrench_of_an_off_centre_cup():
    # suction frame = camera frame (d = +x): centroid 5 cm in, 2 cm aside; gravity straight into the surface
    w = sn.wrench_scores(np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]]), np.array([-0.05, 0.02, 0.0]),
                         np.array([-1.0, 0.0, 0.0]))
    assert w[0] == pytest.approx(1 - 9.8 * 0.02 / (15.6 * 0.01 * np.pi), abs=1e-12)  # 0.600
    centred = sn.wrench_scores(np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]]), np.array([-0.05, 0.0, 0.0]),
                               np.array([-1.0, 0.0, 0.0]))
    assert centred[0] == pytest.approx(1.0)


def test_gravity_is_the_moved_point_not_the_moved_direction():
    T_world_cam = look_at(EYE, np.array([0.15, 0.15, 0.0]))  # the table origin on the optical axis
    T_cam_table = np.linalg.inv(T_world_cam) @ T_WORLD_TABLE
    down = T_cam_table[:3, :3] @ np.array([0.0, 0.0, -1.0])
    dist = np.linalg.norm(EYE - [0.15, 0.15, 0.0])
    want = down + np.array([0.0, 0.0, dist])
    assert np.allclose(sn.gravity_direction(T_cam_table), want / np.linalg.norm(want))
    assert np.degrees(np.arccos(sn.gravity_direction(T_cam_table) @ down)) > 10  # 13.5° off the true down here


def test_approach_cylinder_meets_a_neighbour_and_the_table():
    tall = box_asset((0.04, 0.04, 0.2), name="tall")
    st, sc = _scene([(CUBE, resting(CUBE, 0.15, 0.15)), (tall, resting(tall, 0.225, 0.15))])
    P, D = sc.to_camera(np.array([[0.15, 0.15, 0.1], [0.197, 0.15, 0.05]]), np.array([[0, 0, 1.0], [1.0, 0, 0]]))
    col = sn.approach_collisions(P, D, sc.models[0], sc.scene_points)
    assert not col[0]  # straight up from the top face: free
    assert col[1]  # out of the side face towards the tall box, 8 mm away
    # 5 mm above the table out of a side face: the 1 cm cylinder dips into the table's point lattice
    P, D = sc.to_camera(np.array([[0.15, 0.2, 0.005], [0.15, 0.2, 0.05]]), np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]))
    assert sn.approach_collisions(P, D, sc.models[0], sc.scene_points).tolist() == [True, False]


def test_rank_view_keeps_ten_per_object_and_counts_missing_as_wrong():
    st, sc = _scene([(CUBE, resting(CUBE, 0.15, 0.15))])
    rng = np.random.default_rng(0)
    xy = 0.15 + rng.uniform(-0.03, 0.03, (12, 2))
    P, D = sc.to_camera(np.column_stack([xy, np.full(12, 0.1)]), np.tile([0, 0, 1.0], (12, 1)))
    r = sn.rank_view(sc, P, D, np.linspace(1, 0.1, 12))
    assert len(r.index) == 10 and np.array_equal(r.index, np.arange(10))
    assert np.all(r.verdict.seal > 0.99) and not r.verdict.collision.any()
    right = r.verdict.quality[:, None] >= np.array([0.2, 0.4, 0.6, 0.8])  # (10, 4), ranked
    hits = np.concatenate([np.cumsum(right, axis=0), np.repeat(right.sum(axis=0)[None], 40, axis=0)])
    assert np.allclose(r.accuracy, hits / np.arange(1, 51)[:, None])  # k > 10: the missing 40 count as wrong
    assert 0 < right.sum() < right.size  # the wrench (at the tilted gravity) sorts them, not all right
