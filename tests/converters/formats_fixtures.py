"""Helpers that write fixtures in each dataset's exact on-disk format, from small scenes with known answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from graspfactory.factory.converters import dataset_frames
from graspfactory.factory.converters.meshes import make_asset, write_obj
from graspfactory.factory.converters.records import make_record
from graspfactory.factory.core.frames import frame_from_axes, matrix_to_quat, translate
from graspfactory.factory.core.payloads import DepthViews, GraspTable, SceneState, SuctionTable


def box_mesh(extents, centre=(0.0, 0.0, 0.0)):
    import trimesh

    m = trimesh.creation.box(extents=extents)
    return np.asarray(m.vertices) + np.asarray(centre), np.asarray(m.faces, np.int32)


def grasp_T(centre, approach, closing):
    T = np.eye(4)
    T[:3, :3] = frame_from_axes(np.asarray(approach, float), np.asarray(closing, float))
    T[:3, 3] = centre
    return T


# --------------------------------------------------------------------------------------------- ACRONYM


#: raw box in millimetres (ACRONYM meshes are in file units, scaled by object/scale), centre offset from the origin
ACR_BOX_MM = (100.0, 60.0, 40.0)
ACR_BOX_CENTRE_MM = (10.0, 20.0, 5.0)
ACR_SCALE = 0.001


def acronym_grasps_mesh_frame():
    """Three grasps in the scaled mesh frame (our frame) on the box, with known answers.

    0: top-down, closing across the 60 mm side → contacts at y = ±30 mm, width 0.06, success.
    1: top-down, closing along the 100 mm side → pads start inside the box, no contact pair: width 0.08.
    2: from the side (approach +x), closing along y, labelled failure.
    """
    c = np.array(ACR_BOX_CENTRE_MM) * ACR_SCALE
    return np.stack([
        grasp_T(c, (0, 0, -1), (0, 1, 0)),
        grasp_T(c, (0, 0, -1), (1, 0, 0)),
        grasp_T(c + [-0.03, 0, 0], (1, 0, 0), (0, 1, 0)),
    ]), np.array([1, 1, 0])


def write_acronym_fixture(root: Path, name: str = "Box_abc123_0.001", mesh_rel: str = "meshes/Box/abc123.obj",
                          with_com: bool = True) -> Path:
    import h5py

    v, f = box_mesh(ACR_BOX_MM, ACR_BOX_CENTRE_MM)
    write_obj(root / mesh_rel, v, f)
    T_ours, ok = acronym_grasps_mesh_frame()
    T_hand = dataset_frames.ours_to_panda(T_ours)
    p = root / "grasps" / f"{name}.h5"
    p.parent.mkdir(parents=True, exist_ok=True)
    vol = np.prod(ACR_BOX_MM) * ACR_SCALE**3
    with h5py.File(p, "w") as fh:
        fh["grasps/transforms"] = T_hand
        fh["grasps/qualities/flex/object_in_gripper"] = ok.astype(np.int64)
        for k in ("linear", "angular"):
            fh[f"grasps/qualities/flex/object_motion_during_closing_{k}"] = np.zeros(len(ok))
            fh[f"grasps/qualities/flex/object_motion_during_shaking_{k}"] = np.zeros(len(ok))
        fh["gripper/type"] = np.bytes_(b"panda")
        fh["gripper/configuration"] = np.array([0.04])
        fh["object/file"] = np.bytes_(mesh_rel.encode())
        fh["object/scale"] = np.float64(ACR_SCALE)
        fh["object/density"] = np.float64(150.0)
        fh["object/volume"] = np.float64(vol)
        fh["object/mass"] = np.float64(150.0 * vol)
        fh["object/friction"] = np.float64(1.0)
        if with_com:
            fh["object/com"] = np.array(ACR_BOX_CENTRE_MM) * ACR_SCALE
        a, b, cc = (np.array(ACR_BOX_MM) * ACR_SCALE)
        m = 150.0 * vol
        fh["object/inertia"] = np.diag([m * (b * b + cc * cc) / 12, m * (a * a + cc * cc) / 12, m * (a * a + b * b) / 12])
    return p




# --------------------------------------------------------------------------------------------- our scenes


K_SMALL = np.array([[60.0, 0, 32.0], [0, 60.0, 24.0], [0, 0, 1.0]])


def two_box_record(index: int = 0, with_views: bool = True, size: float = 0.3):
    """Two boxes on the table of a ``size`` workspace, 2 top-down views, 4 grasps with finite μ, 2 suctions."""
    a1, _ = make_asset("primitives/box-0001", "primitives", *box_mesh((0.06, 0.04, 0.05)), density=500.0, friction=0.7)
    a2, _ = make_asset("primitives/box-0002", "primitives", *box_mesh((0.05, 0.05, 0.03)), density=500.0, friction=0.7)
    yaw = 0.3
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    T1 = translate([size * 0.4, size * 0.5, 0.025])
    T2 = translate([size * 0.65, size * 0.45, 0.015])
    T2[:3, :3] = R
    poses = np.stack([T1, T2])
    G = np.stack([
        grasp_T(T1[:3, 3], (0, 0, -1), (0, 1, 0)),
        grasp_T(T1[:3, 3], (0, 0, -1), (1, 0.2, 0)),
        grasp_T(T2[:3, 3], (0, 0, -1), R[:, 0]),
        grasp_T(T2[:3, 3] + [0, 0, 0.005], (0.3, 0.1, -1), R[:, 1]),
    ])
    n = len(G)
    mu = np.array([0.2, 0.4, 0.3, 0.8], np.float32)
    g = GraspTable(position=G[:, :3, 3], quat_xyzw=matrix_to_quat(G[:, :3, :3]), width=[0.04, 0.05, 0.05, 0.045],
                   object_index=[0, 0, 1, 1], collision=np.zeros(n, bool), min_mu=mu, physics=np.zeros(n, np.uint8),
                   sampler=np.full(n, 2, np.uint8),
                   contacts=np.stack([G[:, :3, 3] - 0.02 * G[:, :3, 0], G[:, :3, 3] + 0.02 * G[:, :3, 0]], axis=1),
                   success=mu <= 0.4)
    s = SuctionTable(point=[T1[:3, 3] + [0, 0, 0.025], T2[:3, 3] + [0, 0, 0.015]], normal=[[0, 0, 1], [0, 0, 1]],
                     object_index=[0, 1], seal=[np.nan, np.nan], wrench=[np.nan, np.nan], flatness=[np.nan, np.nan],
                     collision=[False, False], score=[0.9, 0.6])
    views = None
    if with_views:
        from graspfactory.factory.camera import look_at

        H, W = 48, 64
        Tc = np.stack([look_at(np.array([size / 2, size / 2, 0.6]), np.array([size / 2, size / 2, 0.0]), up=(0, 1, 0)),
                       look_at(np.array([size / 2 + 0.2, size / 2, 0.5]), np.array([size / 2, size / 2, 0.0]))])
        depth = np.full((2, H, W), 0.6, np.float32)
        depth[0, 10:20, 20:30] = 0.55
        depth[1, :5] = 0.0
        mask = np.full((2, H, W), -1, np.int16)
        mask[0, 10:20, 20:30] = 0
        mask[0, 30:35, 40:50] = 1
        mask[1, :5] = -2
        views = DepthViews(K=K_SMALL.copy(), T_world_cam=Tc, depth=depth, mask=mask)
    state = SceneState(assets=(a1, a2), T_world_obj=poses, workspace_min=np.array([0, 0, -0.05]),
                       workspace_max=np.array([size, size, size - 0.05]), table_size=np.array([size, size]))
    return make_record(index, state, views=views, grasps=g, suction=s)


# --------------------------------------------------------------------------------------------- GraspNet


GN_IDS = (0, 5)
GN_CELLS = {  # (object k, point, view, angle idx, depth idx): (μ, self collision, scene collision)
    (0, 0, 17, 3, 1): (0.2, False, False),  # positive
    (0, 1, 250, 0, 3): (0.6, False, False),  # μ above 0.4: not positive
    (0, 1, 100, 5, 0): (0.3, True, False),  # self collision
    (1, 0, 40, 11, 2): (0.1, False, True),  # scene collision
    (1, 1, 299, 6, 0): (0.4, False, False),  # positive at the threshold
}


def write_graspnet_fixture(root: Path, H: int = 36, W: int = 48, suction: bool = True) -> dict:
    """A one-scene, two-view GraspNet root (realsense) with two box models (ids 0 and 5), dense labels."""
    import scipy.io
    from PIL import Image

    from graspfactory.factory.converters.graspnet import write_annotation_xml
    from graspfactory.factory.converters.meshes import write_ply

    rng = np.random.default_rng(0)
    models = {0: box_mesh((0.06, 0.04, 0.05), (0.01, 0.0, 0.02)), 5: box_mesh((0.05, 0.05, 0.03), (0.0, 0.0, 0.0))}
    for oid, (v, f) in models.items():
        write_ply(root / "models" / f"{oid:03d}" / "nontextured.ply", v, f)
    sdir = root / "scenes" / "scene_0000"
    cdir = sdir / "realsense"
    cdir.mkdir(parents=True)
    (sdir / "object_id_list.txt").write_text("0\n5\n")
    K = np.array([[50.0, 0, 24.0], [0, 50.0, 18.0], [0, 0, 1]])
    np.save(cdir / "camK.npy", K)
    cam0 = np.eye(4)
    cam0[:3, :3] = np.diag([1.0, -1.0, -1.0])
    cam0[:3, 3] = [0.0, 0.0, 0.6]
    rot = np.eye(4)
    rot[:3, :3] = [[0.8, 0, 0.6], [0, 1, 0], [-0.6, 0, 0.8]]
    rot[:3, 3] = [-0.3, 0, 0.1]
    cam_poses = np.stack([np.eye(4), rot])
    np.save(cdir / "camera_poses.npy", cam_poses)
    np.save(cdir / "cam0_wrt_table.npy", cam0)
    # object poses in the table frame
    Tt = [np.eye(4), np.eye(4)]
    Tt[0][:3, 3] = [-0.05, 0.02, 0.005]
    c, s = np.cos(0.5), np.sin(0.5)
    Tt[1][:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    Tt[1][:3, 3] = [0.07, -0.03, 0.015]
    Tt = np.stack(Tt)
    for a in range(2):
        T_cam_table = np.linalg.inv(cam0 @ cam_poses[a])
        Tc = T_cam_table[None] @ Tt
        depth = rng.integers(400, 700, size=(H, W)).astype(np.uint16)
        depth[:2] = 0
        label = np.zeros((H, W), np.uint8)
        label[10:15, 10:20] = 1
        label[20:25, 30:40] = 6
        for d in ("depth", "label", "meta", "annotations", "rgb"):
            (cdir / d).mkdir(exist_ok=True)
        Image.fromarray(depth).save(cdir / "depth" / f"{a:04d}.png")
        Image.fromarray(label).save(cdir / "label" / f"{a:04d}.png")
        Image.fromarray(np.zeros((H, W, 3), np.uint8)).save(cdir / "rgb" / f"{a:04d}.png")
        scipy.io.savemat(cdir / "meta" / f"{a:04d}.mat", {
            "poses": np.moveaxis(Tc[:, :3, :], 0, 2), "cls_indexes": np.array([[1], [6]], np.uint8),
            "intrinsic_matrix": K, "factor_depth": np.array([[1000]])})
        write_annotation_xml(cdir / "annotations" / f"{a:04d}.xml", GN_IDS, Tc)
    # dense grasp labels: 2 points per object
    cells = (2, 300, 12, 4)
    scene_col = []
    points = {0: np.array([[0.04, 0.0, 0.02], [0.01, 0.02, 0.045]]), 5: np.array([[0.025, 0.0, 0.0], [0.0, 0.0, 0.015]])}
    for k, oid in enumerate(GN_IDS):
        scores = np.full(cells, -1.0, np.float32)
        col = np.zeros(cells, bool)
        sc = np.zeros(cells, bool)
        off = np.zeros((*cells, 3), np.float32)
        off[..., 0] = (np.arange(12) * np.pi / 12)[None, None, :, None]
        off[..., 1] = ((np.arange(4) + 1) * 0.01)[None, None, None, :]
        off[..., 2] = 0.05
        for (kk, p, v, ai, di), (mu, selfc, scenec) in GN_CELLS.items():
            if kk == k:
                scores[p, v, ai, di] = mu
                col[p, v, ai, di] = selfc
                sc[p, v, ai, di] = scenec
                off[p, v, ai, di, 2] = 0.03 + 0.01 * k
        gl = root / "grasp_label"
        gl.mkdir(exist_ok=True)
        np.savez_compressed(gl / f"{oid:03d}_labels.npz", points=points[oid].astype(np.float32), offsets=off,
                            collision=col, scores=scores)
        scene_col.append(sc)
    (root / "collision_label" / "scene_0000").mkdir(parents=True)
    np.savez_compressed(root / "collision_label" / "scene_0000" / "collision_labels.npz", *scene_col)
    if suction:
        for d in ("seal_label", "wrench_label", "suction_collision_label"):
            (root / d).mkdir()
        for oid in GN_IDS:
            np.savez(root / "seal_label" / f"{oid:03d}_seal.npz", points=points[oid], normals=np.array([[1.0, 0, 0], [0, 0, 1.0]]),
                     scores=np.array([0.9, 0.5]), collision=np.array([False, False]))
        np.savez(root / "wrench_label" / "0000_wrench.npz", np.array([0.5, 1.0]), np.array([0.8, 0.2]))
        np.savez(root / "suction_collision_label" / "0000_collision.npz", np.array([False, True]), np.array([False, False]))
    return {"K": K, "cam0": cam0, "cam_poses": cam_poses, "T_table_model": Tt, "points": points}
