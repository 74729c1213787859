"""Run inside the graspnetAPI reference environment (``tests/reference/venvs.py``): score a dump folder of grasps on
an exported root with graspnetAPI 1.2.11's own code, and print JSON.

Usage: python graspnetapi_driver.py ROOT DUMP_FOLDER CAMERA SCENE:ANN[,ANN...] [...]

Per (scene, view) it does what ``GraspNetEval.eval_scene`` does for one ``ann_id`` (eval_scene itself loops over
GraspNet's 256 views): models and dex-net models by ``GraspNetEval.get_scene_models``, model points by
``voxel_sample_points(·, 0.008)``, poses by ``get_model_poses``, the table by ``create_table_points`` moved into the
camera, widths clipped to [0, 0.1], ``eval_grasp`` (NMS, assignment, top-10/top-50, ``collision_detection``, dex-net
force closure, ``get_grasp_score``), then eval_scene's sort and precision@k loop.
"""

import json
import sys

import numpy as np
from graspnetAPI import GraspGroup
from graspnetAPI.graspnet_eval import GraspNetEval
from graspnetAPI.utils.config import get_config
from graspnetAPI.utils.eval_utils import (
    create_table_points,
    eval_grasp,
    get_scene_name,
    transform_points,
    voxel_sample_points,
)


def main(argv):
    root, dump, camera = argv[1], argv[2], argv[3]
    ev = GraspNetEval.__new__(GraspNetEval)  # the methods used read only root and camera
    ev.root, ev.camera = root, camera
    fric = [0.2, 0.4, 0.6, 0.8, 1.0, 1.2]
    TOP_K, max_width = 50, 0.1
    out = []
    for job in argv[4:]:
        sid, anns = job.split(":")
        sid = int(sid)
        config = get_config()
        table = create_table_points(1.0, 1.0, 0.05, dx=-0.5, dy=-0.5, dz=-0.05, grid_size=0.008)
        model_list, dexmodel_list, _ = ev.get_scene_models(sid, ann_id=0)
        model_sampled_list = [voxel_sample_points(m, 0.008) for m in model_list]
        for ann in (int(a) for a in anns.split(",")):
            gg = GraspGroup().from_npy(f"{dump}/{get_scene_name(sid)}/{camera}/{ann:04d}.npy")
            _, pose_list, camera_pose, align_mat = ev.get_model_poses(sid, ann)
            table_trans = transform_points(table, np.linalg.inv(np.matmul(align_mat, camera_pose)))
            a = gg.grasp_group_array
            a[a[:, 1] < 0, 1] = 0
            a[a[:, 1] > max_width, 1] = max_width
            gg.grasp_group_array = a
            gl, sl, cl = eval_grasp(gg, model_sampled_list, dexmodel_list, pose_list, config, table=table_trans,
                                    voxel_size=0.008, TOP_K=TOP_K)
            gl = [x for x in gl if len(x) != 0]
            sl = [x for x in sl if len(x) != 0]
            cl = [x for x in cl if len(x) != 0]
            acc = np.zeros((TOP_K, len(fric)))
            rows = []
            if gl:
                gl, sl, cl = np.concatenate(gl), np.concatenate(sl), np.concatenate(cl)
                idx = np.argsort(-gl[:, 0])
                gl, sl, cl = gl[idx], sl[idx], cl[idx]
                for fi, f in enumerate(fric):
                    for k in range(TOP_K):
                        s = sl if k + 1 > len(sl) else sl[:k + 1]
                        acc[k, fi] = np.sum(((s <= f) & (s > 0)).astype(int)) / (k + 1)
                rows = [{"score": float(g[0]), "t": g[13:16].tolist(), "width": float(g[1]), "object": int(g[16]),
                         "gn_score": float(s), "collision": bool(c)} for g, s, c in zip(gl, sl, cl, strict=True)]
            out.append({"scene": sid, "ann": ann, "ap": float(acc.mean()), "ap_mu": acc.mean(axis=0).tolist(),
                        "rows": rows})
    print("GRASPNETAPI_RESULT " + json.dumps(out))


if __name__ == "__main__":
    main(sys.argv)
