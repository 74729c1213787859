"""Run inside the graspnetAPI reference environment (``tests/reference/venvs.py``): score a dump folder of grasps on
an exported root with graspnetAPI 1.2.11's own code, and print JSON.

Usage: python graspnetapi_driver.py ROOT CAMERA DUMP_FOLDER:SCENE:ANN[,ANN...] [...]
(models of a scene are loaded once for every dump folder that scores it). A DUMP_FOLDER written ``all=PATH`` judges
every row of the file instead (no NMS, no top-k): eval_grasp's assignment, ``collision_detection`` and
``get_grasp_score`` — graspnetAPI's test of each exported label.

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
    collision_detection,
    compute_closest_points,
    create_table_points,
    eval_grasp,
    get_grasp_score,
    get_scene_name,
    transform_points,
    voxel_sample_points,
)


def judge_all(arr, models, dexmodels, poses, config, table):
    """graspnetAPI's verdict on every row: eval_grasp's steps without NMS and top-k."""
    from graspnetAPI.utils.dexnet.grasping.grasp_quality_config import GraspQualityConfigFactory
    from graspnetAPI.utils.eval_utils import transform_points as tp

    trans = [tp(m, p) for m, p in zip(models, poses, strict=True)]
    seg = np.concatenate([np.full(len(m), i) for i, m in enumerate(trans)])
    scene = np.concatenate(trans)
    owner = seg[compute_closest_points(arr[:, 13:16], scene)] if len(arr) else np.zeros(0, int)
    lists = [arr[owner == i] for i in range(len(models))]
    col, _, dex = collision_detection(lists, trans, dexmodels, poses, np.concatenate([scene, table]), outlier=0.05,
                                      return_dexgrasps=True)
    fc = np.array([1.2, 1.0, 0.8, 0.6, 0.4, 0.2])
    cfgs = {}
    for v in fc:
        config["metrics"]["force_closure"]["friction_coef"] = round(v, 2)
        cfgs[round(v, 2)] = GraspQualityConfigFactory.create_config(config["metrics"]["force_closure"])
    scores = []
    for i in range(len(models)):
        for j in range(len(lists[i])):
            c = bool(col[i][j])
            s = -1.0 if c or dex[i][j] is None else float(get_grasp_score(dex[i][j], dexmodels[i], fc, cfgs))
            scores.append({"score": s, "collision": c, "label_mu": float(1.1 - lists[i][j][0])})
    return {"all": scores}


def main(argv):
    root, camera = argv[1], argv[2]
    ev = GraspNetEval.__new__(GraspNetEval)  # the methods used read only root and camera
    ev.root, ev.camera = root, camera
    fric = [0.2, 0.4, 0.6, 0.8, 1.0, 1.2]
    TOP_K, max_width = 50, 0.1
    out = []
    scenes = {}
    for job in argv[3:]:
        dump, sid, anns = job.rsplit(":", 2)
        sid = int(sid)
        config = get_config()
        table = create_table_points(1.0, 1.0, 0.05, dx=-0.5, dy=-0.5, dz=-0.05, grid_size=0.008)
        if sid not in scenes:
            model_list, dexmodel_list, _ = ev.get_scene_models(sid, ann_id=0)
            scenes[sid] = ([voxel_sample_points(m, 0.008) for m in model_list], dexmodel_list)
        model_sampled_list, dexmodel_list = scenes[sid]
        for ann in (int(a) for a in anns.split(",")):
            gg = GraspGroup().from_npy(f"{dump.removeprefix('all=')}/{get_scene_name(sid)}/{camera}/{ann:04d}.npy")
            _, pose_list, camera_pose, align_mat = ev.get_model_poses(sid, ann)
            table_trans = transform_points(table, np.linalg.inv(np.matmul(align_mat, camera_pose)))
            a = gg.grasp_group_array
            a[a[:, 1] < 0, 1] = 0
            a[a[:, 1] > max_width, 1] = max_width
            gg.grasp_group_array = a
            if dump.startswith("all="):
                out.append({"dump": dump, "scene": sid, "ann": ann,
                            **judge_all(gg.grasp_group_array, model_sampled_list, dexmodel_list, pose_list, config,
                                        table_trans)})
                continue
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
            out.append({"dump": dump, "scene": sid, "ann": ann, "ap": float(acc.mean()), "ap_mu": acc.mean(axis=0).tolist(),
                        "rows": rows})
    print("GRASPNETAPI_RESULT " + json.dumps(out))


if __name__ == "__main__":
    main(sys.argv)
