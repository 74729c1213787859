"""Run inside the graspnetAPI reference environment (``tests/reference/venvs.py``): score suction dumps on an exported
root the way suctionnetAPI 1.0 does, and print JSON.

suctionnetAPI is not on PyPI, so it cannot be installed the way graspnetAPI is. This file is our own reading of its
evaluation (``SuctionNetEval.eval_scene`` and ``utils/eval_utils.py``: ``eval_suction``, ``collision_detection``,
``get_smoothness_score``, ``get_wrench_score``; GitHub graspnet/suctionnetAPI), written in its structure — per suction,
per rim bin, the way the original loops — and independent of ``labelers/suctionnet_rule.py``, the vectorised port the
product ships. What suctionnetAPI shares with graspnetAPI comes from graspnetAPI itself, installed from PyPI: the
annotation reader and pose parsing (``GraspNetEval.get_model_poses``, Euler angles through float32 as in both tools),
``create_table_points``, ``transform_points``, ``voxel_sample_points`` (Open3D) and Open3D's PLY reader. The one step
read from a package that is not public either, ``suction_nms`` (C++), is the greedy distance NMS its call implies
(``nms(0.02, 181°)``: a normal never suppresses).

Usage: python suctionnetapi_reading.py ROOT CAMERA DUMP_FOLDER:SCENE:ANN [...]
Dumps: DUMP_FOLDER/scene_XXXX/CAMERA/suction/AAAA.npz, ``arr_0`` (N, 8) [score, direction (3), point (3), object],
camera frame. Models: ROOT/models/III/nontextured.ply, dense clouds ROOT/dense_point_clouds/III.npz (``points``).
"""

import json
import sys

import numpy as np
import open3d as o3d
from graspnetAPI.graspnet_eval import GraspNetEval
from graspnetAPI.utils.eval_utils import create_table_points, get_scene_name, transform_points, voxel_sample_points

RADIUS, K_SPRING, G = 0.01, 15.6, 9.8
THRESHOLDS, TOP_K = [0.2, 0.4, 0.6, 0.8], 50


def greedy_nms(arr, dist=0.02):
    order = np.argsort(-arr[:, 0], kind="stable")
    kept = []
    for i in order:
        if all(np.linalg.norm(arr[i, 4:7] - arr[j, 4:7]) >= dist for j in kept):
            kept.append(i)
    return arr[np.array(kept, dtype=np.int64)] if kept else arr[:0]


def frame_x_along(d):
    """Columns x = d, y = (-d_y, d_x, 0), z = x × y (the wrench and collision frame)."""
    y = np.array([-d[1], d[0], 0.0])
    x = d / np.linalg.norm(d)
    if np.linalg.norm(y) == 0:
        return None
    y = y / np.linalg.norm(y)
    return np.column_stack([x, y, np.cross(x, y)])


def smoothness(point, direction, dense):
    n_bins = 72
    z = direction / np.linalg.norm(direction)
    y = np.array([z[1], -z[0], 0.0])
    if np.linalg.norm(y) == 0:
        return 0.0  # suctionnetAPI divides by zero here; every later test then fails
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    x = x / np.linalg.norm(x)
    local = np.dot(dense - point[None, :], np.column_stack([x, y, z]))
    r = np.linalg.norm(local[:, :2], axis=1)
    if np.any((local[:, 2] > 0.005) & (r < RADIUS)):
        return 0.0
    band = local[(r > RADIUS - 0.001) & (r < RADIUS + 0.001)]
    if len(band) == 0:
        return 0.0
    angle = np.arctan2(band[:, 1], band[:, 0])
    ideal, real = [], []
    for j in range(n_bins):
        lo = 2 * np.pi * j / n_bins - np.pi
        hi = 2 * np.pi * (j + 1) / n_bins - np.pi if j + 1 < n_bins else np.pi
        inside = band[(angle > lo) & (angle < hi)]
        if len(inside) == 0:
            return 0.0
        mid = lo + np.pi / n_bins
        ideal.append([RADIUS * np.cos(mid), RADIUS * np.sin(mid), 0.0])
        real.append([RADIUS * np.cos(mid), RADIUS * np.sin(mid), inside[:, 2].max()])
    ideal, real = np.array(ideal), np.array(real)
    deform = min(np.linalg.norm(ideal[(j + 1) % n_bins] - ideal[j]) / np.linalg.norm(real[(j + 1) % n_bins] - real[j])
                 for j in range(n_bins))
    h = real[:, 2]
    fit = np.exp(-1e5 * np.sum((h - h.mean()) ** 2) / n_bins)
    return float(fit * deform)


def wrench(point, direction, centre, g_dir):
    R = frame_x_along(direction)
    if R is None:
        return float("nan")
    c = (centre - point) @ R
    g = (G * g_dir) @ R
    t_y = g[0] * c[2] - g[2] * c[0]
    t_z = -g[0] * c[1] + g[1] * c[0]
    return float(1 - min(max(abs(t_z), abs(t_y)) / (K_SPRING * RADIUS * np.pi), 1))


def collides(point, direction, model, scene):
    lo, hi = model.min(axis=0) - 0.05, model.max(axis=0) + 0.05
    ws = scene[np.all((scene > lo) & (scene < hi), axis=1)]
    d = direction / np.linalg.norm(direction)
    rel = ws - point[None, :]
    along = rel @ d
    radial = np.linalg.norm(rel - along[:, None] * d[None, :], axis=1)
    return bool(np.any((radial < RADIUS) & (along > 0.01) & (along < 0.1)))


def eval_view(arr, models, dense, poses, T_cam_table):
    arr = greedy_nms(arr)
    trans = [transform_points(m, p) for m, p in zip(models, poses, strict=True)]
    dense_t = [transform_points(d, p) for d, p in zip(dense, poses, strict=True)]
    seg = np.concatenate([np.full(len(m), i) for i, m in enumerate(trans)])
    cloud = np.concatenate(trans)
    owner = seg[np.argmin(np.linalg.norm(arr[:, None, 4:7] - cloud[None], axis=-1), axis=1)] if len(arr) else []
    table = transform_points(create_table_points(1.0, 1.0, 0.05, dx=-0.5, dy=-0.5, dz=-0.05, grid_size=0.01),
                             T_cam_table)
    scene = np.concatenate([cloud, table])
    g = transform_points(np.array([[0.0, 0.0, -1.0]]), T_cam_table)[0]
    g = g / np.linalg.norm(g)
    rows = []
    for i in range(len(models)):
        mine = arr[np.asarray(owner) == i]
        mine = mine[np.argsort(-mine[:, 0], kind="stable")[:10]]
        for s in mine:
            p, d = s[4:7].astype(np.float64), s[1:4].astype(np.float64)
            if collides(p, d, trans[i], scene):
                rows.append({"score": float(s[0]), "object": i, "seal": 0.0, "wrench": 0.0, "collision": True})
                continue
            rows.append({"score": float(s[0]), "object": i, "seal": smoothness(p, d, dense_t[i]),
                         "wrench": wrench(p, d, dense_t[i].mean(axis=0), g), "collision": False})
    rows.sort(key=lambda r: -r["score"])
    q = np.array([r["seal"] * r["wrench"] for r in rows]) if rows else np.zeros(0)
    acc = np.zeros((TOP_K, len(THRESHOLDS)))
    for ti, t in enumerate(THRESHOLDS):
        for k in range(TOP_K):
            acc[k, ti] = np.sum(q[:k + 1] >= t) / (k + 1)
    return acc, rows


def main(argv):
    root, camera = argv[1], argv[2]
    ev = GraspNetEval.__new__(GraspNetEval)  # get_model_poses reads only root and camera (same code as SuctionNet's)
    ev.root, ev.camera = root, camera
    out, cache = [], {}
    for job in argv[3:]:
        dump, sid, ann = job.rsplit(":", 2)
        sid, ann = int(sid), int(ann)
        obj_list, pose_list, camera_pose, align_mat = ev.get_model_poses(sid, ann)
        if sid not in cache:
            models = [voxel_sample_points(np.asarray(o3d.io.read_point_cloud(f"{root}/models/{o:03d}/nontextured.ply")
                                                     .points), 0.005) for o in obj_list]
            dense = [np.load(f"{root}/dense_point_clouds/{o:03d}.npz")["points"] for o in obj_list]
            cache[sid] = (models, dense)
        models, dense = cache[sid]
        arr = np.load(f"{dump}/{get_scene_name(sid)}/{camera}/suction/{ann:04d}.npz")["arr_0"]
        acc, rows = eval_view(arr, models, dense, pose_list, np.linalg.inv(align_mat @ camera_pose))
        out.append({"dump": dump, "scene": sid, "ann": ann, "ap": float(acc.mean()),
                    "ap_t": acc.mean(axis=0).tolist(), "rows": rows})
    print("SUCTIONNETAPI_RESULT " + json.dumps(out))


if __name__ == "__main__":
    main(sys.argv)
