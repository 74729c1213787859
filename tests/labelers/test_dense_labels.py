"""GraspNet-style dense labels (``labelers.dense``): analytic answers on a box, a sphere and a cylinder built in code,
the grid against GraspNet's formulas, the batched collision test against FCL, scene masks, and the export → import
round trip (``export graspnet --dense-labels`` read back by our GraspNet importer)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspfactory.factory.core.payloads import SceneState
from graspfactory.factory.testing.assets import box_asset, cylinder_asset, random_convex, sphere_asset
from graspfactory.factory.testing.labelers import TOP_DOWN, pose
from graspfactory.labelers import dense, oracles
from graspfactory.labelers.dense.config import cell_rotations
from graspfactory.labelers.dense.labels import asset_parts, single_object_geometry
from graspfactory.labelers.gripper import preset

pytest.importorskip("embreex")

LEVELS = np.array(dense.GRASPNET_MU_LEVELS)


@pytest.fixture(scope="module")
def gn():
    return preset("graspnet")


def _rotz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _cells(asset, gripper, p, R0, angles=(0.0,), depths=dense.GRASPNET_DEPTHS, **cfg):
    c = dense.DenseConfig(**cfg)
    geom = single_object_geometry(asset)
    obs = dense.Obstacles.from_parts(asset_parts(asset), c.sample_spacing)
    return dense.label_cells(geom, obs, gripper, np.asarray(p, float), np.asarray(R0, float)[None] if np.ndim(R0) == 2
                             else np.asarray(R0, float), np.asarray(angles, float), depths, c)


def _level(mu: float) -> float:
    return float(LEVELS[np.searchsorted(LEVELS, mu - 1e-9)])


# ------------------------------------------------------------------------------------------------------ grid


def test_views_are_graspnets_fibonacci_lattice_and_frames_its_view_matrix():
    from graspfactory.factory.converters import dataset_frames as frames

    V, A = 300, 12
    i = np.arange(V)
    z = (2 * i + 1) / V - 1
    phi = (np.sqrt(5) - 1) / 2
    views = np.stack([np.sqrt(1 - z**2) * np.cos(2 * np.pi * i * phi), np.sqrt(1 - z**2) * np.sin(2 * np.pi * i * phi),
                      z], axis=1)
    angles = np.arange(A) * np.pi / A
    R = dense.grid_frames(V, angles).reshape(V, A, 3, 3)
    np.testing.assert_allclose(R[:, 0, :, 2], -views, atol=1e-12)  # approach = −view
    np.testing.assert_allclose(dense.DenseConfig().angle_values, angles)
    # graspnetAPI batch_viewpoint_params_to_matrix(−view, angle), mapped to our axes (x = GN y, y = GN z, z = GN x)
    vv, aa = np.meshgrid(np.arange(V), np.arange(A), indexing="ij")
    Rg = frames.graspnet_view_matrix(-views[vv.ravel()], angles[aa.ravel()]) @ frames.M_GRASPNET
    np.testing.assert_allclose(R.reshape(-1, 3, 3), Rg, atol=1e-12)
    # and the float32 lattice GraspNet's own loader decodes with (frames.graspnet_views) agrees within its rounding
    np.testing.assert_allclose(frames.graspnet_views(V), views, atol=2e-4)


def test_cell_poses_put_the_fingertips_depth_past_the_point(gn):
    box = box_asset((0.04, 0.04, 0.04))
    lab = dense.dense_object_labels(box, gn, points=np.array([[0.0, 0.0, 0.02]]))
    assert lab.shape == (1, 300, 12, 4) and lab.offsets.shape == (1, 300, 12, 4, 3)
    flat = np.arange(0, 14400, 997)
    T = lab.poses(flat)
    _, v, a, d = np.unravel_index(flat, lab.shape)
    tips = T[:, :3, 3] + gn.tip_offset * T[:, :3, 2]
    np.testing.assert_allclose(tips, lab.points[0] + lab.depths[d][:, None] * T[:, :3, 2], atol=1e-6)
    np.testing.assert_allclose(lab.offsets[0, v, a, d, 0], a * np.pi / 12, atol=1e-6)
    np.testing.assert_allclose(lab.offsets[0, v, a, d, 1], [0.01, 0.02, 0.03, 0.04][0] + 0.01 * d, atol=1e-7)
    arrs = lab.npz_arrays()
    assert set(arrs) == {"points", "offsets", "collision", "scores"} and arrs["collision"].dtype == bool
    assert arrs["scores"].dtype == np.float32 and set(np.unique(arrs["scores"])) <= {-1.0, *np.float32(LEVELS)}


def test_object_points_are_a_voxel_sample_of_the_true_surface():
    box = box_asset((0.04, 0.06, 0.02))
    pts = dense.object_points(box.vertices, box.faces, 0.005)
    half = np.array([0.02, 0.03, 0.01])
    on_face = np.isclose(np.abs(pts), half, atol=1e-9).any(axis=1) & np.all(np.abs(pts) <= half + 1e-9, axis=1)
    assert on_face.all()
    keys = np.floor(pts / 0.005).astype(int)
    assert len(np.unique(keys, axis=0)) == len(pts)  # one point per voxel
    area = 2 * (0.04 * 0.06 + 0.04 * 0.02 + 0.06 * 0.02)
    assert 0.8 * area / 0.005**2 < len(pts) < 2.5 * area / 0.005**2


# ------------------------------------------------------------------------------------------------------ box


def test_box_across_two_parallel_faces_is_the_smallest_level_and_the_box_width(gn):
    box = box_asset((0.04, 0.04, 0.04))
    out = _cells(box, gn, [0.0, 0.0, 0.02], TOP_DOWN)  # top-face centre, straight down, closing along x
    assert not out["collision"].any()
    np.testing.assert_array_equal(out["scores"], np.float32(0.1))
    np.testing.assert_allclose(out["mu_star"], 0.0, atol=1e-6)
    np.testing.assert_allclose(out["width"], 0.04, atol=1e-5)
    wide = _cells(box, gn, [0.0, 0.0, 0.02], TOP_DOWN, width_clearance=0.005)
    np.testing.assert_allclose(wide["width"], 0.05, atol=1e-5)
    # off centre by 5 mm along the closing axis: the symmetric pads first touch at 2 × 25 mm
    off = _cells(box, gn, [0.005, 0.0, 0.02], TOP_DOWN)
    np.testing.assert_array_equal(off["scores"], np.float32(0.1))
    np.testing.assert_allclose(off["width"], 0.05, atol=1e-5)


@pytest.mark.parametrize("deg", [10.0, 20.0, 35.0])
def test_closing_line_at_angle_phi_to_the_faces_scores_the_first_level_above_tan_phi(gn, deg):
    box = box_asset((0.04, 0.10, 0.04))  # long in y: every pad line crosses the two x faces
    phi = np.deg2rad(deg)
    out = _cells(box, gn, [0.0, 0.0, 0.02], TOP_DOWN, angles=(phi,))
    assert not out["collision"].any()
    np.testing.assert_allclose(out["mu_star"], np.tan(phi), atol=1e-4)
    np.testing.assert_array_equal(out["scores"], np.float32(_level(np.tan(phi))))


def test_a_finger_inside_the_object_is_collision(gn):
    big = box_asset((0.12, 0.04, 0.04))  # 12 cm across the closing axis: the 10 cm open fingers start inside it
    out = _cells(big, gn, [0.0, 0.0, 0.02], TOP_DOWN)
    assert out["collision"].all()
    np.testing.assert_array_equal(out["scores"], np.float32(-1.0))
    # turned 90° the 4 cm side is grasped and the hand is clear
    ok = _cells(big, gn, [0.0, 0.0, 0.02], TOP_DOWN, angles=(np.pi / 2,))
    assert not ok["collision"].any() and np.all(ok["scores"] == np.float32(0.1))


def test_empty_closing_volume_and_depth_beyond_the_object_are_invalid(gn):
    box = box_asset((0.04, 0.04, 0.04))
    beside = _cells(box, gn, [0.0, 0.05, 0.02], TOP_DOWN)  # the pads' strip passes 2 cm beside the box
    assert not beside["collision"].any()
    np.testing.assert_array_equal(beside["scores"], np.float32(-1.0))
    np.testing.assert_array_equal(beside["width"], 0.0)
    # fingertips 11 cm past the top of a 4 cm box: the whole hand (6 cm pads, the palm behind them) is past it
    deep = _cells(box, gn, [0.0, 0.0, 0.02], TOP_DOWN, depths=(0.11,))
    assert not deep["collision"].any() and np.all(deep["scores"] == np.float32(-1.0))
    assert np.isinf(deep["mu_star"]).all()
    # 9 cm: the pads' roots still reach the box's lower centimetre, the palm sits inside it
    mid = _cells(box, gn, [0.0, 0.0, 0.02], TOP_DOWN, depths=(0.09,), score_colliding=True)
    assert mid["collision"].all() and np.all(mid["scores"] == np.float32(0.1))


def test_batched_collision_matches_fcl(gn):
    """The sample-based box test agrees with FCL (box vs the convex part) on every cell of a few points, except
    where FCL's penetration is shallower than the sample spacing."""
    pytest.importorskip("fcl")
    from graspfactory.labelers.collision import SceneCollider, swept_boxes

    obj = random_convex(np.random.default_rng(3), size=0.07)
    pts = dense.object_points(obj.vertices, obj.faces, 0.005)[::40][:4]
    cfg = dense.DenseConfig(views=60)
    geom = single_object_geometry(obj)
    obs = dense.Obstacles.from_parts(asset_parts(obj), cfg.sample_spacing)
    R0 = dense.grid_frames(cfg.views, np.zeros(1))
    Rva = cell_rotations(R0, cfg.angle_values).reshape(-1, 3, 3)
    boxes = dense.HandBoxes.of(gn)
    half, centre = swept_boxes(gn, gn.max_opening, 0.0)
    col = SceneCollider(geom)
    agree, total = 0, 0
    cut = 0.6 * cfg.sample_spacing  # every surface point lies within this of a sample
    for p in pts:
        mine = dense.hand_hits(p, R0, cfg.angle_values, np.array(cfg.depths), boxes, obs)
        for k, d in enumerate(cfg.depths):
            pos = p + (d - gn.tip_offset) * Rva[:, :, 2]
            ref = col.check(pos, Rva, half, centre, table=False).reshape(cfg.views, cfg.angles)
            deep = col.check(pos, Rva, half - cut, centre, table=False).reshape(cfg.views, cfg.angles)
            m = mine[:, :, k]
            agree += int(np.sum(m == ref))
            total += m.size
            assert not np.any(m & ~ref)  # a sample inside a box is a real overlap
            assert not np.any(deep & ~m)  # an overlap deeper than the sample cover is always found
    assert agree / total > 0.97


def _three_part_asset():
    """A CoACD-like object: three overlapping convex parts (the hull of random points each), true mesh = part 0."""
    import dataclasses

    rng = np.random.default_rng(11)
    parts = []
    for off in ([0.0, 0.0, 0.0], [0.045, 0.01, 0.0], [0.02, -0.04, 0.015]):
        c = random_convex(rng, size=0.06)
        parts.append((c.hulls[0][0] + np.array(off), c.hulls[0][1]))
    base = random_convex(rng, size=0.06)
    return dataclasses.replace(base, hulls=tuple(parts))


@pytest.mark.parametrize("shape", ["convex", "three_parts", "box"])
def test_fast_hand_hits_equal_the_reference(gn, shape):
    """The culled hand test (coarse samples, grids, cube culling, angle windows) gives exactly the reference's
    answer, cell by cell: on surface points, a point inside the object, one far from it, an uneven angle set,
    unsorted depths, and with cells already known."""
    obj = {"convex": lambda: random_convex(np.random.default_rng(5), size=0.09), "three_parts": _three_part_asset,
           "box": lambda: box_asset((0.12, 0.06, 0.04))}[shape]()
    cfg = dense.DenseConfig(views=60)
    obs = dense.Obstacles.from_parts(asset_parts(obj), cfg.sample_spacing)
    R0 = dense.grid_frames(cfg.views, np.zeros(1))
    boxes = dense.HandBoxes.of(gn)
    surf = dense.object_points(obj.vertices, obj.faces, 0.005)
    pts = np.concatenate([surf[np.linspace(0, len(surf) - 1, 6).astype(int)], [[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]]])
    settings = [(cfg.angle_values, np.array(cfg.depths)), (np.array([0.1, 0.7, 2.9]), np.array([0.03, 0.0, 0.05]))]
    n_hit = 0
    for p in pts:
        for ang, dep in settings:
            ref = oracles.hand_hits_reference(p, R0, ang, dep, boxes, obs)
            fast = dense.hand_hits(p, R0, ang, dep, boxes, obs)
            np.testing.assert_array_equal(fast, ref)
            n_hit += int(ref.sum())
            known = np.random.default_rng(0).random(ref.shape) < 0.5
            np.testing.assert_array_equal(dense.hand_hits(p, R0, ang, dep, boxes, obs, known=known), ref | known)
    assert n_hit > 0


def test_fast_labels_and_scene_masks_equal_the_reference(gn):
    a = box_asset((0.04, 0.04, 0.04), name="a")
    b = random_convex(np.random.default_rng(2), size=0.06, name="b")
    cfg = dense.DenseConfig(voxel=0.02)
    labs = [dense.dense_object_labels(x, gn, cfg) for x in (a, b)]
    refs = [oracles.dense_object_labels_reference(x, gn, cfg) for x in (a, b)]
    for lab, ref in zip(labs, refs, strict=True):
        np.testing.assert_array_equal(lab.collision, ref.collision)
        np.testing.assert_array_equal(lab.scores, ref.scores)
        np.testing.assert_array_equal(lab.width, ref.width)
    st = SceneState(assets=(a, b), T_world_obj=np.stack([pose([0.15, 0.15, 0.02]), pose([0.2, 0.16, 0.03])]),
                    workspace_min=np.array([0.0, 0.0, -0.05]), workspace_max=np.array([0.3, 0.3, 0.25]),
                    table_size=np.array([0.6, 0.6]))
    for m, r in zip(dense.scene_collision_masks(labs, st, gn), oracles.scene_collision_masks_reference(labs, st, gn),
                    strict=True):
        np.testing.assert_array_equal(m, r)


# ------------------------------------------------------------------------------------------------------ curved


def test_sphere_through_its_centre_and_off_centre(gn):
    r = 0.03
    sph = sphere_asset(r, subdivisions=5)
    # straight down onto the north pole, the closing line (one pad line: dex-net's) 3 cm below it: through the centre
    through = _cells(sph, gn, [0.0, 0.0, r], TOP_DOWN, depths=(0.03 + gn.tip_offset,), pad_rows=1, pad_levels=1)
    assert not through["collision"].any()
    np.testing.assert_array_equal(through["scores"], np.float32(0.1))
    np.testing.assert_allclose(through["width"], 2 * r, atol=2e-4)
    # the same line 1 cm off the centre (along y, across the closing axis): normals at asin(h/r) to the line
    h = 0.0105
    off = _cells(sph, gn, [0.0, h, r], TOP_DOWN, depths=(0.03 + gn.tip_offset,), pad_rows=1, pad_levels=1)
    mu = np.tan(np.arcsin(h / r))
    np.testing.assert_allclose(off["mu_star"], mu, atol=0.03)
    np.testing.assert_array_equal(off["scores"], np.float32(_level(mu)))
    np.testing.assert_allclose(off["width"], 2 * np.sqrt(r * r - h * h), atol=3e-4)


def test_cylinder_across_its_axis(gn):
    r = 0.02
    cyl = cylinder_asset(r, 0.08, sections=128)  # axis along z
    side = np.array([[0.0, 0, -1], [1.0, 0, 0], [0, -1.0, 0]])  # columns: closing +y, y = z × x, approach −x
    # the closing line through the axis: antipodal, width = the diameter
    d_axis = r + gn.tip_offset
    out = _cells(cyl, gn, [r, 0.0, 0.0], side, depths=(d_axis,), pad_rows=1, pad_levels=1)
    assert not out["collision"].any()
    np.testing.assert_array_equal(out["scores"], np.float32(0.1))
    np.testing.assert_allclose(out["width"], 2 * r, atol=1e-4)
    # shallower: the line crosses the circle at x = r sin φ from the axis, normals at φ to it
    phi = np.arctan(0.45)
    d = gn.tip_offset + r - r * np.sin(phi)
    out = _cells(cyl, gn, [r, 0.0, 0.0], side, depths=(d,), pad_rows=1, pad_levels=1)
    np.testing.assert_allclose(out["mu_star"], 0.45, atol=0.03)
    np.testing.assert_array_equal(out["scores"], np.float32(0.5))


# ------------------------------------------------------------------------------------------------------ scene


def test_scene_mask_flags_a_grasp_blocked_by_a_second_box_and_the_table(gn):
    a = box_asset((0.04, 0.04, 0.04), name="a")
    b = box_asset((0.04, 0.04, 0.04), name="b")
    la = dense.dense_object_labels(a, gn, points=np.array([[0.0, 0.0, 0.02]]))
    lb = dense.dense_object_labels(b, gn, points=np.array([[0.0, 0.0, 0.02]]))
    st = SceneState(assets=(a, b), T_world_obj=np.stack([pose([0.15, 0.15, 0.02]), pose([0.215, 0.15, 0.02])]),
                    workspace_min=np.array([0.0, 0.0, -0.05]), workspace_max=np.array([0.3, 0.3, 0.25]),
                    table_size=np.array([0.6, 0.6]))
    ma, mb = dense.scene_collision_masks([la, lb], st, gn)
    assert ma.shape == la.shape and mb.shape == lb.shape
    assert np.all(ma >= la.collision) and np.all(mb >= lb.collision)  # own collision included
    R = dense.grid_frames(300, dense.DenseConfig().angle_values).reshape(300, 12, 3, 3)
    v = 299  # nearly straight down
    a_x = int(np.argmax(np.abs(R[v, :, 0, 0])))  # closing along world x: a finger lands in box b (1 cm gap + 2.5 cm)
    a_y = int(np.argmax(np.abs(R[v, :, 1, 0])))  # closing along world y: clear
    assert not la.collision[0, v, a_x].any() and not la.collision[0, v, a_y].any()
    assert ma[0, v, a_x].all() and not ma[0, v, a_y, :3].any()  # depth 0.04: the tilted fingertips reach the table
    # the same cells of b, whose neighbour a is on the other side: blocked the same way
    assert mb[0, v, a_x].all() and not mb[0, v, a_y, :3].any()
    assert ma[0, v, a_y, 3] and mb[0, v, a_y, 3]
    # from below (view 0 points down, so the approach points up): under the table
    assert ma[0, 0].all() and mb[0, 0].all()
    # without the table and the other box: only the own collision
    alone = SceneState(assets=(a,), T_world_obj=st.T_world_obj[:1], workspace_min=st.workspace_min,
                       workspace_max=st.workspace_max, table_size=st.table_size)
    (m0,) = dense.scene_collision_masks([la], alone, gn, table=False)
    np.testing.assert_array_equal(m0, la.collision)


# ------------------------------------------------------------------------------------------------------ export


def test_export_dense_labels_round_trips_through_the_importer(tmp_path, gn):
    """``export_graspnet(dense_labels=True)`` writes GraspNet's files; our importer reads back exactly the positive
    cells (0 < μ <= 0.4, no scene collision) at the poses, widths and μ the labels give."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "converters"))
    from formats_fixtures import two_box_record

    from graspfactory.factory.converters import graspnet

    cfg = dense.DenseConfig(voxel=0.03)  # a few points per box: the grid itself stays GraspNet's
    recs = [two_box_record(0, size=1.0)]
    counts = graspnet.export_graspnet(recs, tmp_path / "out", fit_width=False, dense_labels=True, dense_config=cfg,
                                      progress=False, graspnet_rule=False)
    root = tmp_path / "out"
    assert counts["dense_objects"] == 2 and counts["dense_scenes"] == 1
    info = json.loads((root / "graspfactory_export.json").read_text())
    assert info["dense_labels"]["gripper"] == "graspnet"
    assert info["dense_labels"]["tip_offset"] == pytest.approx(gn.tip_offset)
    st = recs[0].scene
    labs = [dense.dense_object_labels(a, gn, cfg) for a in st.assets]
    masks = dense.scene_collision_masks(labs, st, gn)
    with np.load(root / "collision_label" / "scene_0000" / "collision_labels.npz") as z:
        assert sorted(z.files) == ["arr_0", "arr_1"]
        for k in range(2):
            np.testing.assert_array_equal(z[f"arr_{k}"], masks[k])
    for k, lab in enumerate(labs):
        with np.load(root / "grasp_label" / f"{k:03d}_labels.npz") as z:
            assert z["offsets"].shape == (len(lab.points), 300, 12, 4, 3) and z["collision"].dtype == bool
            np.testing.assert_array_equal(z["scores"], lab.scores)
            np.testing.assert_array_equal(z["collision"], lab.collision)
            np.testing.assert_allclose(z["offsets"], lab.offsets)
    (back,) = list(graspnet.import_graspnet(root, grasp_source="labels", fric_max=0.4, suction=False))
    g = back.labels.grasps
    exp_T, exp_w, exp_mu, exp_k = [], [], [], []
    for k, lab in enumerate(labs):
        flat = np.flatnonzero((lab.scores > 0) & (lab.scores <= 0.4) & ~lab.collision & ~masks[k])
        exp_T.append(np.asarray(st.T_world_obj[k])[None] @ lab.poses(flat))
        exp_w.append(lab.width.reshape(-1)[flat])
        exp_mu.append(lab.scores.reshape(-1)[flat])
        exp_k.append(np.full(len(flat), k))
    exp_T = np.concatenate(exp_T)
    assert len(g) == len(exp_T) > 0
    from graspfactory.factory.core.frames import grasp_poses

    T = grasp_poses(g)
    np.testing.assert_allclose(T[:, :3, 3], exp_T[:, :3, 3], atol=2e-5)
    np.testing.assert_allclose(T[:, :3, :3], exp_T[:, :3, :3], atol=2e-4)
    np.testing.assert_allclose(g.width, np.concatenate(exp_w), atol=1e-6)
    np.testing.assert_allclose(g.min_mu, np.concatenate(exp_mu), atol=1e-6)
    np.testing.assert_array_equal(g.object_index, np.concatenate(exp_k))
    assert g.success.all() and not g.collision.any()
