from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from formats_fixtures import GN_CELLS, grasp_T, two_box_record, write_graspnet_fixture

from graspfactory.factory.converters import dataset_frames, graspnet
from graspfactory.factory.core.frames import grasp_poses


def _views_reference(n: int = 300) -> np.ndarray:
    i = np.arange(n)
    z = (2 * i + 1) / n - 1
    phi = (np.sqrt(5) - 1) / 2
    return np.stack([np.sqrt(1 - z**2) * np.cos(2 * i * np.pi * phi), np.sqrt(1 - z**2) * np.sin(2 * i * np.pi * phi), z], 1)


def test_views_and_view_matrix() -> None:
    v = dataset_frames.graspnet_views()
    # graspnetAPI computes the lattice in float32 (cos of angles up to ~1160 rad): ~5e-5 from float64
    assert v.dtype == np.float32
    np.testing.assert_allclose(v, _views_reference(), atol=2e-4)
    R = dataset_frames.graspnet_view_matrix(-v[[17, 299]], np.array([np.pi / 4, 0.0]))
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), (2, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(R[:, :, 0], -v[[17, 299]] / np.linalg.norm(v[[17, 299]], axis=1, keepdims=True), atol=1e-6)
    # the in-plane turn is about the approach axis: y of angle 0 rotated by +45° about x
    R0 = dataset_frames.graspnet_view_matrix(-v[[17]], np.array([0.0]))[0]
    np.testing.assert_allclose(R[0, :, 1], np.cos(np.pi / 4) * R0[:, 1] + np.sin(np.pi / 4) * R0[:, 2], atol=1e-12)
    # graspnetAPI's horizontal y axis (−a_y, a_x, 0)
    a = R0[:, 0]
    y = np.array([-a[1], a[0], 0.0])
    np.testing.assert_allclose(R0[:, 1], y / np.linalg.norm(y), atol=1e-12)


def test_import_known_answers(tmp_path: Path) -> None:
    fx = write_graspnet_fixture(tmp_path)
    (r,) = list(graspnet.import_graspnet(tmp_path, camera="realsense"))
    assert r.index == 0 and len(r.scene.assets) == 2 and r.views.num_views == 2
    T_world_table = np.eye(4)
    T_world_table[:2, 3] = 0.5
    # cameras
    np.testing.assert_allclose(r.views.T_world_cam[1], T_world_table @ fx["cam0"] @ fx["cam_poses"][1], atol=1e-12)
    # depth in metres, masks: label id + 1 → object index, 0 → table, no return → −2
    assert r.views.depth.dtype == np.float32 and r.views.depth.max() < 0.7
    assert r.views.mask[0, 12, 12] == 0 and r.views.mask[0, 22, 32] == 1 and r.views.mask[0, 30, 5] == -1
    assert r.views.mask[0, 0, 0] == -2
    # object pose = model frame pose (from the meta) · translate(com)
    T_wm = T_world_table @ fx["T_table_model"]
    com0 = np.array([0.01, 0.0, 0.02])
    np.testing.assert_allclose(r.scene.T_world_obj[0][:3, 3], T_wm[0][:3, 3] + T_wm[0][:3, :3] @ com0, atol=1e-7)
    # positives only: 2 cells
    g = r.labels.grasps
    assert len(g) == 2
    assert sorted(g.min_mu.tolist()) == pytest.approx([0.2, 0.4])
    views = dataset_frames.graspnet_views()
    for (k, p, v, ai, di), (mu, selfc, scenec) in GN_CELLS.items():
        if selfc or scenec or mu > 0.4:
            continue
        row = int(np.flatnonzero(np.isclose(g.min_mu, mu))[0])
        a = -views[v].astype(np.float64) / np.linalg.norm(views[v])
        y0 = np.array([-a[1], a[0], 0]) / np.linalg.norm(a[:2])
        z0 = np.cross(a, y0)
        ang, depth = ai * np.pi / 12, (di + 1) * 0.01
        closing = np.cos(ang) * y0 + np.sin(ang) * z0
        pt = fx["points"][(0, 5)[k]][p]
        c_model = pt + depth * a
        T = grasp_poses(g)[row]
        np.testing.assert_allclose(T[:3, 3], T_wm[k][:3, :3] @ c_model + T_wm[k][:3, 3], atol=1e-6)
        np.testing.assert_allclose(T[:3, 2], T_wm[k][:3, :3] @ a, atol=1e-6)
        np.testing.assert_allclose(T[:3, 0], T_wm[k][:3, :3] @ closing, atol=1e-6)
        assert g.width[row] == pytest.approx(0.03 + 0.01 * k)
        assert g.object_index[row] == k and g.success[row]
    # keep="valid": every μ > 0 cell without self collision; the scene-colliding one flagged
    (rv,) = list(graspnet.import_graspnet(tmp_path, keep="valid", suction=False))
    gv = rv.labels.grasps
    assert len(gv) == 4 and int(gv.collision.sum()) == 1 and int(gv.success.sum()) == 2
    # SuctionNet labels: outward normals rotated to world, score = seal × wrench, 0 in collision
    s = r.labels.suction
    assert len(s) == 4
    np.testing.assert_allclose(s.normal[0], T_wm[0][:3, :3] @ [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(s.score, [0.45, 0.0, 0.72, 0.1], atol=1e-6)
    assert s.collision.tolist() == [False, True, False, False]


def test_subsets(tmp_path: Path) -> None:
    write_graspnet_fixture(tmp_path)
    (r,) = list(graspnet.import_graspnet(tmp_path, scenes=[0], views=[1], grasp_source="none"))
    assert r.views.num_views == 1 and len(r.labels.grasps) == 0
    (r2,) = list(graspnet.import_graspnet(tmp_path, views=[0, 1], max_grasps_per_object=0, keep="valid"))
    assert len(r2.labels.grasps) == 0
    with pytest.raises(graspnet.ConversionError, match="scene_0003"):
        list(graspnet.import_graspnet(tmp_path, scenes=[3]))
    with pytest.raises(graspnet.ConversionError, match="0007.png"):
        list(graspnet.import_graspnet(tmp_path, views=[7]))


def test_xml_poses_equal_meta(tmp_path: Path) -> None:
    write_graspnet_fixture(tmp_path)
    p = tmp_path / "scenes" / "scene_0000" / "realsense"
    a = graspnet.read_meta(p / "meta" / "0001.mat")
    b = graspnet.read_annotation_xml(p / "annotations" / "0001.xml")
    np.testing.assert_array_equal(a["ids"], b["ids"])
    np.testing.assert_allclose(a["T_cam_model"], b["T_cam_model"], atol=1e-8)
    for m in (p / "meta").glob("*.mat"):
        m.unlink()
    (r,) = list(graspnet.import_graspnet(tmp_path))  # falls back to the XML annotations
    assert len(r.labels.grasps) == 2


def test_round_trip(tmp_path: Path) -> None:
    recs = [two_box_record(0, size=1.0), two_box_record(3, size=1.0)]
    # widths and μ: identity round trip (no fit to the true surface, our own μ)
    counts = graspnet.export_graspnet(recs, tmp_path / "out", fit_width=False, graspnet_rule=False)
    assert counts["grasps"] == 6 and counts["skipped"] == 2  # only the labels that succeeded (μ 0.8 did not)
    cdir = tmp_path / "out" / "scenes" / "scene_0003" / "realsense"
    for f in ("camK.npy", "camera_poses.npy", "cam0_wrt_table.npy", "depth/0001.png", "label/0001.png",
              "meta/0001.mat", "annotations/0001.xml"):
        assert (cdir / f).is_file(), f
    arr = np.load(tmp_path / "out" / "grasps" / "scene_0003" / "realsense" / "0001.npy")
    assert arr.shape == (3, 17) and arr.dtype == np.float64
    g1 = recs[1].labels.grasps
    np.testing.assert_allclose(arr[:, 0], 1.1 - g1.min_mu[g1.success], atol=1e-6)  # score = 1.1 − μ
    info = __import__("json").loads((tmp_path / "out" / "graspfactory_export.json").read_text())
    assert info["tip_offset"] == pytest.approx(0.0088) and info["width_clearance"] == pytest.approx(0.005)
    from PIL import Image

    assert np.asarray(Image.open(cdir / "depth" / "0000.png")).dtype == np.uint16
    back = list(graspnet.import_graspnet(tmp_path / "out", fric_max=0.4))
    assert [r.index for r in back] == [0, 3]
    for r0, r1 in zip(recs, back, strict=True):
        g0, g1 = r0.labels.grasps, r1.labels.grasps
        g0 = g0.take(np.flatnonzero(g0.success))
        np.testing.assert_allclose(g1.position, g0.position, atol=1e-6)
        np.testing.assert_allclose(np.abs(np.sum(g1.quat_xyzw * g0.quat_xyzw, 1)), 1, atol=1e-6)
        np.testing.assert_allclose(g1.min_mu, g0.min_mu, atol=1e-6)
        np.testing.assert_allclose(g1.width, g0.width, atol=1e-7)
        np.testing.assert_array_equal(g1.success, g0.success)
        np.testing.assert_array_equal(g1.object_index, g0.object_index)
        np.testing.assert_allclose(r1.views.T_world_cam, r0.views.T_world_cam, atol=1e-9)
        np.testing.assert_allclose(r1.views.depth, r0.views.depth, atol=5e-4)
        np.testing.assert_array_equal(r1.views.mask, r0.views.mask)
        np.testing.assert_allclose(r1.scene.T_world_obj, r0.scene.T_world_obj, atol=1e-7)
        for a0, a1 in zip(r0.scene.assets, r1.scene.assets, strict=True):  # same surface, densely meshed
            np.testing.assert_allclose(a1.vertices.min(0), a0.vertices.min(0), atol=1e-9)
            np.testing.assert_allclose(a1.vertices.max(0), a0.vertices.max(0), atol=1e-9)
            assert len(a1.vertices) > 10 * len(a0.vertices)
        s0, s1 = r0.labels.suction, r1.labels.suction
        np.testing.assert_allclose(s1.point, s0.point, atol=1e-6)
        np.testing.assert_allclose(s1.normal, s0.normal, atol=1e-6)
        # the fixture's rows carry no seal / wrench (NaN): the SuctionNet export computes them with the labeler's
        # definitions; both rows are top-face centres of boxes: a flat face seals (1) and the centre of mass lies
        # straight below (wrench 1), so score = seal · wrench = 1
        np.testing.assert_allclose(s1.seal, 1.0, atol=1e-6)
        np.testing.assert_allclose(s1.wrench, 1.0, atol=1e-6)
        np.testing.assert_allclose(s1.score, 1.0, atol=1e-6)
        np.testing.assert_array_equal(s1.collision, s0.collision)
        np.testing.assert_array_equal(s1.object_index, s0.object_index)


def test_graspnet_jaws_coincide_with_ours() -> None:
    """graspnetAPI's jaw points (depth ahead on ±y) at their pose = our pads at ours, for any depth."""
    T = np.stack([grasp_T([0.1, 0.2, 0.05], (0, 0, -1), (1, 0, 0)), grasp_T([0, 0, 0.1], (1, 1, -1), (0, 1, 1))])
    w = np.array([0.03, 0.07])
    for depth in (0.01, 0.04):
        R, t = dataset_frames.ours_to_graspnet(T, depth)
        Tg = np.tile(np.eye(4), (2, 1, 1))
        Tg[:, :3, :3], Tg[:, :3, 3] = R, t
        np.testing.assert_allclose(dataset_frames.apply(Tg, dataset_frames.graspnet_contact_points(w, depth)),
                                   dataset_frames.apply(T, dataset_frames.ours_pad_points(w)), atol=1e-12)
        np.testing.assert_allclose(R[:, :, 0], T[:, :3, 2], atol=1e-12)  # approach
        np.testing.assert_allclose(dataset_frames.graspnet_to_ours(R, t, depth), T, atol=1e-12)
    # ACRONYM → GraspNet axes as in formats.md §0: x_gn = z_acr, y_gn = x_acr, z_gn = y_acr
    R, _ = dataset_frames.ours_to_graspnet(T)
    np.testing.assert_allclose(R[:, :, 1], T[:, :3, 0], atol=1e-12)
    np.testing.assert_allclose(R[:, :, 2], T[:, :3, 1], atol=1e-12)


def _voxel_mean(points: np.ndarray, voxel: float) -> np.ndarray:
    """Open3D-style voxel down-sampling (mean per occupied voxel), as GraspNet's evaluator samples its models."""
    key = np.floor(points / voxel).astype(np.int64)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.ravel()
    out = np.zeros((inv.max() + 1, 3))
    np.add.at(out, inv, points)
    return out / np.bincount(inv)[:, None]


@pytest.mark.sim
def test_exported_positives_hold_the_object_between_graspnets_fingers(tmp_path: Path) -> None:
    """A 4 cm box labelled by the physics trial, exported, read back as GraspNet's evaluator would (its gripper
    model, its model points from the PLY at 8 mm voxels): every exported positive has >= 10 object points
    between the fingers and none in them; the previous export (tips at our pad centre, exact width, sparse
    PLY) failed that test."""
    from graspfactory.factory.camera import look_at
    from graspfactory.factory.converters.meshes import load_mesh
    from graspfactory.factory.core.errors import Ctx
    from graspfactory.factory.core.payloads import DepthViews
    from graspfactory.factory.testing.labelers import box_asset, make_record, make_state, resting
    from graspfactory.labelers import run_labels
    from graspfactory.labelers.gripper import preset
    from graspfactory.labelers.spec import parse_labels

    box = box_asset((0.04, 0.04, 0.04), friction=1.0)
    st = make_state([(box, resting(box, 0.15, 0.15, 0.3))])
    rec = make_record(st)
    T_wc = look_at(np.array([0.15, 0.15, 0.6]), np.array([0.15, 0.15, 0.0]), up=(0, 1, 0))[None]
    views = DepthViews(K=np.array([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]]), T_world_cam=T_wc,
                       depth=np.full((1, 48, 64), 0.6, np.float32), mask=np.full((1, 48, 64), -1, np.int16))
    labels = parse_labels({"grasps": {"sampler": {"type": "surface_normal", "points": 40, "yaws": 6},
                                      "physics": True}, "suction": False}, Ctx())
    g = run_labels(labels, preset("franka"), rec, np.random.default_rng(3)).grasps
    import dataclasses

    from graspfactory.factory.core.payloads import LabelSet

    rec = dataclasses.replace(rec, views=views, labels=LabelSet(grasps=g))
    assert g.success.sum() >= 5
    counts = graspnet.export_graspnet([rec], tmp_path / "out", graspnet_rule=False)
    assert counts["grasps"] == int((g.success & ~g.collision).sum())
    arr = np.load(tmp_path / "out" / "grasps" / "scene_0000" / "realsense" / "0000.npy")
    v, _ = load_mesh(tmp_path / "out" / "models" / "000" / "nontextured.ply")
    T_cam_obj = np.linalg.inv(T_wc[0]) @ st.T_world_obj[0]
    pts = _voxel_mean(np.asarray(v, float), graspnet.GN_EVAL["MODEL_VOXEL"]) @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
    res = [graspnet.graspnet_gripper_points(pts, row) for row in arr]
    good = [n >= graspnet.GN_EVAL["EMPTY_POINTS"] and not hit for n, hit in res]
    assert len(arr) >= 5 and np.mean(good) >= 0.9, res
    # the same rows written the previous way (GraspNet tips at our pad centre, exact width) graze or miss the box
    gs = g.take(np.flatnonzero(g.success & ~g.collision))
    R, t = dataset_frames.ours_to_graspnet(np.linalg.inv(T_wc[0])[None] @ grasp_poses(gs))
    old = np.zeros((len(gs), 17))
    old[:, 1], old[:, 3], old[:, 4:13], old[:, 13:16] = gs.width, dataset_frames.GN_DEFAULT_DEPTH, R.reshape(-1, 9), t
    old_good = [n >= 10 and not hit for n, hit in (graspnet.graspnet_gripper_points(pts, r) for r in old)]
    assert np.mean(old_good) < 0.5, old_good


def test_export_dense_labels_option() -> None:
    """``export graspnet --dense-labels`` reaches the exporter; without it the exporter's defaults apply."""
    import argparse

    from graspfactory.factory.converters import cli
    from graspfactory.factory.converters.formats import FORMATS

    parser = argparse.ArgumentParser(prog="graspfactory")
    cli.register(parser.add_subparsers(dest="command", required=True))
    fmt = FORMATS.get("graspnet")
    kw = fmt.export_kwargs(parser.parse_args(["export", "graspnet", "ds", "--out", "x", "--dense-labels",
                                              "--dense-voxel", "0.01", "--quiet"]))
    assert kw["dense_labels"] is True and kw["dense_voxel"] == pytest.approx(0.01) and kw["progress"] is False
    kw = fmt.export_kwargs(parser.parse_args(["export", "graspnet", "ds", "--out", "x"]))
    assert "dense_labels" not in kw and "dense_voxel" not in kw and "progress" not in kw
