from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from formats_fixtures import grasp_T, two_box_record

from graspfactory.factory.converters import dataset_frames, vgn
from graspfactory.factory.core.frames import grasp_poses


def write_vgn_fixture(root: Path) -> None:
    """A VGN raw root written like vgn.io: one scene, one top-down view, two grasps (one per label)."""
    (root / "scenes").mkdir(parents=True)
    K = [54.0, 0.0, 32.0, 0.0, 54.0, 24.0, 0.0, 0.0, 1.0]  # 64 x 48 image, VGN focal length scaled
    (root / "setup.json").write_text(json.dumps({"size": 0.3, "intrinsic": {"width": 64, "height": 48, "K": K},
                                                 "max_opening_width": 0.08, "finger_depth": 0.05}))
    # camera 0.5 m above the task-frame table centre looking down: T_cam_task
    T_task_cam = np.eye(4)
    T_task_cam[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T_task_cam[:3, 3] = [0.15, 0.15, 0.55]
    T_cam_task = np.linalg.inv(T_task_cam)
    from graspfactory.factory.core.frames import matrix_to_quat

    ext = np.concatenate([matrix_to_quat(T_cam_task[:3, :3]), T_cam_task[:3, 3]])[None].astype(np.float32)
    depth = np.full((1, 48, 64), 0.5, np.float32)
    np.savez_compressed(root / "scenes" / "a1b2c3.npz", depth_imgs=depth, extrinsics=ext)
    with open(root / "grasps.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(vgn.CSV_HEADER)
        # top-down TCP 0.08 above the task table (z = 0.05): tcp z = 0.13; VGN y = closing along world x
        w.writerow(["a1b2c3", 1.0, 0.0, 0.0, 0.0, 0.15, 0.15, 0.13, 0.04, 1])  # qx=1: 180° about x → z down
        w.writerow(["a1b2c3", 0.0, 0.0, 0.0, 1.0, 0.10, 0.12, 0.07, 0.08, 0])


def test_import_known_answers(tmp_path: Path) -> None:
    write_vgn_fixture(tmp_path)
    (r,) = vgn.import_vgn(tmp_path)
    g = r.labels.grasps
    assert len(g) == 2
    # centre = TCP (VGN's finger root) + (finger_length − tip_offset) = 0.05 − 0.0088 = 0.0412 along the approach
    # (down), in world (task z − 0.05)
    np.testing.assert_allclose(g.position[0], [0.15, 0.15, 0.13 - 0.05 - 0.0412], atol=1e-6)
    T = grasp_poses(g)
    np.testing.assert_allclose(T[0, :3, 2], [0, 0, -1], atol=1e-6)  # approach down
    np.testing.assert_allclose(T[0, :3, 0], [0, -1, 0], atol=1e-6)  # x_ours = y_vgn = Rx(180°)·e_y
    assert g.success.tolist() == [True, False]
    np.testing.assert_allclose(g.width, [0.04, 0.08])
    # camera 0.5 above the table (world z = 0.5)
    np.testing.assert_allclose(r.views.T_world_cam[0, :3, 3], [0.15, 0.15, 0.5], atol=1e-6)
    assert r.views.depth.shape == (1, 48, 64) and r.views.depth.dtype == np.float32


def test_round_trip(tmp_path: Path) -> None:
    recs = [two_box_record(0), two_box_record(1)]
    info = vgn.export_vgn(recs, tmp_path / "out", rows="all")
    assert info["rows"] == 8 and info["tcp_to_grasp_centre_m"] == pytest.approx(0.0412)
    setup = json.loads((tmp_path / "out" / "setup.json").read_text())
    assert setup["size"] == pytest.approx(0.3) and len(setup["intrinsic"]["K"]) == 9
    with open(tmp_path / "out" / "grasps.csv") as fh:
        assert fh.readline().strip() == "scene_id,qx,qy,qz,qw,x,y,z,width,label"
    with np.load(tmp_path / "out" / "scenes" / f"{vgn.scene_id(0, recs[0].spec_hash)}.npz") as z:
        assert z["depth_imgs"].dtype == np.float32 and z["extrinsics"].shape == (2, 7)
        assert z["extrinsics"].dtype == np.float32
    back = vgn.import_vgn(tmp_path / "out")
    for r0, r1 in zip(recs, back, strict=True):
        g0, g1 = r0.labels.grasps, r1.labels.grasps
        np.testing.assert_allclose(g1.position, g0.position, atol=1e-6)
        np.testing.assert_allclose(np.abs(np.sum(g1.quat_xyzw * g0.quat_xyzw, 1)), 1, atol=1e-6)
        ok = g0.success & ~g0.collision
        # positives keep their width; negatives are written with VGN's max_opening_width, 0.08
        np.testing.assert_allclose(g1.width, np.where(ok, g0.width, 0.08), atol=1e-7)
        np.testing.assert_array_equal(g1.success, ok)
        np.testing.assert_allclose(r1.views.T_world_cam, r0.views.T_world_cam, atol=1e-6)
        np.testing.assert_array_equal(r1.views.depth, r0.views.depth)


def _our_finger_points(g, w, z):
    """Points on our pad surfaces (x = ∓w/2) at height z of the grasp frame: (N, 2, 3)."""
    p = np.zeros((len(w), 2, 3))
    p[:, :, 2] = z
    p[:, 0, 0], p[:, 1, 0] = -w / 2, w / 2
    return p


def test_vgn_fingers_coincide_with_ours() -> None:
    """VGN's hand (TCP at the finger root, fingers 0..finger_depth along +z, at y = ±w/2) and our Franka spec
    (finger root at palm_face_z, tips at tip_offset, pads at x = ±w/2): roots, finger centres and tips coincide."""
    from graspfactory.labelers.gripper import PRESETS

    g = PRESETS["franka"]
    T = np.stack([grasp_T([0.1, 0.2, 0.05], (0, 0, -1), (1, 0, 0)), grasp_T([0, 0, 0.1], (1, 1, -1), (0, 1, 1))])
    w = np.array([0.03, 0.07])
    Tv = dataset_frames.ours_to_vgn(T)
    assert dataset_frames.vgn_centre_z(g) == pytest.approx(0.0412) == pytest.approx(-g.palm_face_z)
    for z_vgn, z_ours in ((0.0, g.palm_face_z), (0.025, g.tip_offset - g.finger_length / 2),
                          (dataset_frames.VGN_FINGER_DEPTH, g.tip_offset)):
        np.testing.assert_allclose(dataset_frames.apply(Tv, dataset_frames.vgn_finger_points(w, z_vgn)),
                                   dataset_frames.apply(T, _our_finger_points(g, w, z_ours)), atol=1e-12)
    # the TCP sits at our finger root: 41.2 mm behind our grasp centre, along the approach
    np.testing.assert_allclose(Tv[:, :3, 3], T[:, :3, 3] - 0.0412 * T[:, :3, 2], atol=1e-12)
    # approach axes agree and the VGN fingers are along its y
    np.testing.assert_allclose(Tv[:, :3, 2], T[:, :3, 2], atol=1e-12)
    np.testing.assert_allclose(Tv[:, :3, 1], T[:, :3, 0], atol=1e-12)
    np.testing.assert_allclose(dataset_frames.vgn_to_ours(Tv), T, atol=1e-12)


def test_fast_quaternion_matches_scipy() -> None:
    from scipy.spatial.transform import Rotation

    from graspfactory.factory.core.frames import matrix_to_quat

    R = Rotation.random(2000, random_state=1).as_matrix()
    R[:4] = [np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]
    np.testing.assert_allclose(matrix_to_quat(R, orthonormal=True), matrix_to_quat(R), atol=1e-12)
    assert matrix_to_quat(np.zeros((0, 3, 3)), orthonormal=True).shape == (0, 4)


def test_all_frame_maps_invert_on_random_poses() -> None:
    """ours → theirs → ours is the identity (1e-12) for random poses, widths and depths, every format."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(7)
    n = 500
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=3).as_matrix()
    T[:, :3, 3] = rng.uniform(-1, 1, (n, 3))
    w = rng.uniform(0, 0.1, n)
    d = rng.uniform(0.01, 0.04, n)
    np.testing.assert_allclose(dataset_frames.panda_to_ours(dataset_frames.ours_to_panda(T)), T, atol=1e-12)
    np.testing.assert_allclose(dataset_frames.vgn_to_ours(dataset_frames.ours_to_vgn(T)), T, atol=1e-12)
    R, t = dataset_frames.ours_to_graspnet(T, d)
    np.testing.assert_allclose(dataset_frames.graspnet_to_ours(R, t, d), T, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1, atol=1e-12)
    Tg = np.tile(np.eye(4), (n, 1, 1))
    Tg[:, :3, :3], Tg[:, :3, 3] = R, t
    ours = dataset_frames.apply(T, dataset_frames.ours_pad_points(w))
    np.testing.assert_allclose(dataset_frames.apply(Tg, dataset_frames.graspnet_contact_points(w, d)), ours, atol=1e-12)
    tips = dataset_frames.apply(T, _our_finger_points(None, w, 0.0088))  # VGN's fingertips = our fingertips (Franka)
    np.testing.assert_allclose(dataset_frames.apply(dataset_frames.ours_to_vgn(T), dataset_frames.vgn_finger_points(w, dataset_frames.VGN_FINGER_DEPTH)),
                               tips, atol=1e-12)
    np.testing.assert_allclose(dataset_frames.apply(dataset_frames.ours_to_panda(T), dataset_frames.panda_pad_points(w)), ours, atol=1e-12)


def _box_scene_record(successes, index=0):
    """One 4 cm box (top face at z = 0.04) in a 0.3 m workspace, one top-down view, and per sampled point six
    yaws (VGN's linspace(0, π, 6)) with the given success pattern; point k sits on the top face."""
    from formats_fixtures import K_SMALL

    from graspfactory.factory.camera import look_at
    from graspfactory.factory.core.frames import matrix_to_quat
    from graspfactory.factory.core.payloads import DepthViews, GraspTable, SceneState

    rows_T, ok = [], []
    for k, pattern in enumerate(successes):
        centre = np.array([0.15 + 0.01 * k, 0.15, 0.04 - 0.01])  # grasp centre 1 cm below the top face
        for j, yaw in enumerate(np.linspace(0.0, np.pi, 6)):
            rows_T.append(grasp_T(centre, (0, 0, -1), (np.cos(yaw), np.sin(yaw), 0)))
            ok.append(bool(pattern[j]))
    G = np.stack(rows_T)
    n = len(G)
    ok = np.asarray(ok)
    g = GraspTable(position=G[:, :3, 3], quat_xyzw=matrix_to_quat(G[:, :3, :3]),
                   width=np.where(ok, 0.04, 0.001), object_index=np.zeros(n), collision=np.zeros(n, bool),
                   min_mu=np.full(n, np.inf), physics=np.zeros(n, np.uint8), sampler=np.full(n, 1, np.uint8),
                   contacts=np.full((n, 2, 3), np.nan), success=ok)
    Tc = look_at(np.array([0.15, 0.15, 0.6]), np.array([0.15, 0.15, 0.0]), up=(0, 1, 0))[None]
    views = DepthViews(K=K_SMALL.copy(), T_world_cam=Tc, depth=np.full((1, 48, 64), 0.6, np.float32),
                       mask=np.full((1, 48, 64), -1, np.int16))
    state = SceneState(assets=(), T_world_obj=np.zeros((0, 4, 4)), workspace_min=np.array([0.0, 0.0, -0.05]),
                       workspace_max=np.array([0.3, 0.3, 0.25]), table_size=np.array([0.6, 0.6]))
    import dataclasses

    from graspfactory.factory.converters.records import make_record
    return dataclasses.replace(make_record(index, state, views=views, grasps=g), spec_hash="f" * 64)


def pd_is_string(col) -> bool:
    """pandas kept the column as strings (object dtype before pandas 3, ``str`` after) — not int or float."""
    import pandas as pd
    return (pd.api.types.is_string_dtype(col) or col.dtype == object) and all(isinstance(x, str) for x in col)


def _read_like_vgn(root: Path):
    """VGN's loader: ``vgn.io.read_df`` is ``pd.read_csv(root / "grasps.csv")`` (default dtypes), then
    ``read_sensor_data`` opens ``root / "scenes" / (scene_id + ".npz")`` for each row's scene_id."""
    pd = pytest.importorskip("pandas")
    df = pd.read_csv(root / "grasps.csv")
    for sid in df["scene_id"]:
        with np.load(root / "scenes" / (sid + ".npz")) as z:  # str + str: fails if pandas made ids numbers
            assert z["depth_imgs"].ndim == 3
    return df


def test_vgn_loader_reads_the_export_per_point(tmp_path: Path) -> None:
    """One row per sampled point (VGN's shape): the middle of the widest run of successful yaws, label = any
    yaw succeeded; a point with no success keeps its last yaw and VGN's 0.08 width. Read back with pandas."""
    from scipy.spatial.transform import Rotation

    pats = [[0, 1, 1, 1, 0, 1],   # widest run yaws 1..3 → middle yaw 2 (72°)
            [1, 1, 0, 0, 1, 1],   # two runs of 2 → the first, middle = yaw 0 (find_peaks/argmax: first widest)
            [0, 0, 0, 0, 0, 0]]   # no success → last yaw (π), label 0, width 0.08
    recs = [_box_scene_record(pats, index=0), _box_scene_record(pats[:1], index=1)]
    vgn.export_vgn(recs, tmp_path / "v")
    df = _read_like_vgn(tmp_path / "v")
    assert len(df) == 4 and pd_is_string(df["scene_id"]) and df["label"].tolist() == [1, 1, 0, 1]
    assert all(len(s) == 32 and any(c in "abcdf" for c in s) for s in df["scene_id"])
    assert df["scene_id"].tolist() == sorted(df["scene_id"].tolist())  # ids sort in record order
    np.testing.assert_allclose(df["width"], [0.04, 0.04, 0.08, 0.04])
    # the exported yaw: VGN's y (closing) is our x = (cos yaw, sin yaw, 0)
    R = Rotation.from_quat(df[["qx", "qy", "qz", "qw"]].to_numpy()).as_matrix()
    yaws = np.linspace(0.0, np.pi, 6)
    for row, yi in zip(R, [2, 0, 5, 2], strict=True):
        np.testing.assert_allclose(abs(row[:, 1] @ [np.cos(yaws[yi]), np.sin(yaws[yi]), 0]), 1, atol=1e-9)
    # geometry in VGN's task frame (table at z = finger_depth): the TCP (finger root) sits 0.0412 above our grasp
    # centre (world z 0.03 → task 0.08 → TCP 0.1212); VGN's fingertips, 0.05 down the approach, at task z 0.0712 =
    # our fingertips (grasp centre − 0.0088), 1.88 cm into the 4 cm box below its top face at task z 0.09
    np.testing.assert_allclose(df["z"], 0.03 + 0.05 + 0.0412, atol=1e-9)
    tips = df["z"] - dataset_frames.VGN_FINGER_DEPTH
    np.testing.assert_allclose(tips, 0.03 + 0.05 - 0.0088, atol=1e-9)
    # all rows, on request
    vgn.export_vgn(recs, tmp_path / "a", rows="all")
    dfa = _read_like_vgn(tmp_path / "a")
    assert len(dfa) == 24 and dfa["label"].sum() == 4 + 4 + 0 + 4
    with pytest.raises(ValueError, match="allowed: point, all"):
        vgn.export_vgn(recs, tmp_path / "b", rows="yaws")


def test_scene_ids_are_strings_to_pandas_even_for_one_scene(tmp_path: Path) -> None:
    pd = pytest.importorskip("pandas")
    for i in (0, 1, 9, 10**6):
        sid = vgn.scene_id(i, "0" * 64)
        assert len(sid) == 32 and sid[12] == "4" and sid[16] in "ab" and int(sid[:8], 16) == i
        p = tmp_path / f"{i}.csv"
        p.write_text(f"scene_id,x\n{sid},1\n")
        assert pd_is_string(pd.read_csv(p)["scene_id"])


def test_export_offset_follows_the_gripper_spec(tmp_path: Path) -> None:
    """The TCP offset is the gripper spec's finger_length − tip_offset: another hand gives another offset."""
    from graspfactory.labelers.gripper import PRESETS

    rec = _box_scene_record([[1, 1, 1, 1, 1, 1]])
    for name in PRESETS:
        g = PRESETS[name]
        info = vgn.export_vgn([rec], tmp_path / name, gripper=name)
        assert info["tcp_to_grasp_centre_m"] == pytest.approx(g.finger_length - g.tip_offset)
        df = _read_like_vgn(tmp_path / name)
        np.testing.assert_allclose(df["z"], 0.03 + 0.05 + g.finger_length - g.tip_offset, atol=1e-9)
