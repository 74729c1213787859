"""``graspnet_ap`` equals graspnetAPI 1.2.11's own evaluation (issue 23), and ``export graspnet`` positives pass it.

Slow: builds (once, cached) a separate virtual environment with graspnetAPI from PyPI (``tests/reference/venvs.py``),
exports a few clutter scenes built in code with ``export graspnet``, writes dex-net's ``textured.obj`` /
``textured.sdf`` beside each model (``tests/reference/dexnet_models.py``), dumps the same oracle, antipodal and random
predictions in GraspNet's dump layout and scores them with graspnetAPI's ``eval_grasp`` (driver:
``tests/reference/graspnetapi_driver.py``) and with ``graspnet_ap``: the same judged lists and hand verdicts grasp by
grasp, >= 97 % the same dex-net score, per model AP within 1 AP point, per scene within 1 point on all pairs but at
most one (within 3: see the assertion's comment).

    MUJOCO_GL=egl .venv/bin/python -m pytest -q -m slow tests/reference/test_graspnet_reference.py
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from graspfactory.benchmarks.evaluators import graspnet_ap as gap
from graspfactory.factory.converters import graspnet as gn
from graspfactory.factory.core.frames import invert_transform, quat_to_matrix
from graspfactory.labelers import graspnet_rule as gr
from graspfactory.labelers.gripper import preset

from .conftest import clutter_record
from .dexnet_models import exported_assets, write_dexnet_models

pytestmark = pytest.mark.slow
pytest.importorskip("open3d")
pytest.importorskip("embreex")

HERE = Path(__file__).parent
SCENES = (11, 12, 13)
MODELS = ("oracle", "antipodal", "random")


def _record(seed: int):
    return clutter_record(seed, (0.15, -0.25, 0.55), cloud_points=2000)


def _predictions(name: str, rec, gripper):
    from graspfactory.benchmarks.evaluators.views import observation, predict_with_truth
    from graspfactory.models.registry import build_model

    g = predict_with_truth(build_model(name), observation(rec, 0), rec, gripper).grasps
    # unique scores, so both sides order the list the same way (graspnetAPI's sorts are not stable)
    s = np.asarray(g.score, float) + 1e-6 * np.linspace(1, 0, len(g))
    return dataclasses.replace(g, score=s.astype(np.float64))


def _dump(path: Path, g, gripper, T_world_cam: np.ndarray, ids: np.ndarray) -> None:
    gg = gr.to_graspnet(np.asarray(g.position, float), quat_to_matrix(np.asarray(g.quat_xyzw, float)),
                        np.asarray(g.width, float), gripper)
    T_cw = invert_transform(T_world_cam)
    arr = np.zeros((len(gg), 17))
    arr[:, 0] = g.score
    arr[:, 1] = gg.width
    arr[:, 2] = 0.02
    arr[:, 3] = gg.depth
    arr[:, 4:13] = (T_cw[:3, :3][None] @ gg.R).reshape(-1, 9)
    arr[:, 13:16] = gg.t @ T_cw[:3, :3].T + T_cw[:3, 3]
    arr[:, 16] = ids[0]
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, arr)


def _run_reference(py: Path, root: Path, jobs: list[tuple[Path, int]]) -> dict[tuple[str, int, int], dict]:
    """graspnetAPI's scores of dump folders: {(dump, scene, view 0): result}."""
    cmd = [str(py), str(HERE / "graspnetapi_driver.py"), str(root), "realsense", *(f"{d}:{s}:0" for d, s in jobs)]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    line = [x for x in r.stdout.splitlines() if x.startswith("GRASPNETAPI_RESULT ")]
    assert r.returncode == 0 and line, f"graspnetAPI driver failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return {(d["dump"], d["scene"], d["ann"]): d for d in json.loads(line[0].split(" ", 1)[1])}


def test_graspnet_ap_equals_graspnetapi(reference_python, tmp_path):
    gripper = preset("graspnet")
    pairs = [_record(s) for s in SCENES]
    root = tmp_path / "root"
    gn.export_graspnet([v for _, v in pairs], root, gripper=gripper, progress=False)
    write_dexnet_models(root, exported_assets(root, [v for _, v in pairs]))
    p = gap.GraspNetAPParams()
    ours, jobs = {}, []
    for name in MODELS:
        dump = tmp_path / f"dump_{name}"
        for rec, recv in pairs:
            ids = np.loadtxt(root / "scenes" / f"scene_{rec.index:04d}" / "object_id_list.txt", dtype=np.int64, ndmin=1)
            g = _predictions(name, rec, gripper)
            _dump(dump / f"scene_{rec.index:04d}" / "realsense" / "0000.npy", g, gripper, recv.views.T_world_cam[0], ids)
            ours[(name, rec.index)] = gap.score_view(gap.GraspNetScene(rec.scene), g, p, gripper)
            jobs.append((dump, rec.index))
    ref = _run_reference(reference_python, root, jobs)
    table, verdicts = [], []
    for (name, sid), vs in ours.items():
        r = ref[(str(tmp_path / f"dump_{name}"), sid, 0)]
        table.append((name, sid, 100 * float(vs.accuracy.mean()), 100 * r["ap"], len(vs.ranked), len(r["rows"])))
        for (_, row), rr in zip(vs.ranked.iterrows(), r["rows"], strict=False):
            verdicts.append((abs(row.score - rr["score"]) < 1e-9, bool(row.collision or row.empty) == rr["collision"],
                             row.gn_score == rr["gn_score"]))
    print("\nmodel scene ours_AP graspnetAPI_AP n_ours n_ref")
    for row in table:
        print("%-9s %3d %6.2f %6.2f %3d %3d" % row)
    v = np.array(verdicts)
    print(f"per grasp: same grasp {v[:, 0].mean():.3f}, same collision/empty {v[:, 1].mean():.3f}, "
          f"same score {v[:, 2].mean():.3f} of {len(v)}")
    # the same lists (NMS, assignment, top-10, top-50) and the hand verdicts grasp by grasp (a point exactly on a box
    # face, e.g. a table lattice point, can fall either side of graspnetAPI's strict bounds through its float32 poses)
    assert all(n_ours == n_ref for _, _, _, _, n_ours, n_ref in table), table
    assert v[:, 0].all() and v[:, 1].mean() >= 0.98, v[:, 1].mean()
    # force closure: dex-net refuses a contact when its quadratic fit of the SDF along the line is nearly linear
    # (|a| < 1e-10), which on flat faces turns on float32 noise (its poses come through float32 Euler angles); a
    # refusal flipped at a top rank moves that scene's AP by a few points. Every other score agrees.
    assert v[:, 2].mean() >= 0.97, v[:, 2].mean()
    within = [abs(a - b) <= 1.0 for _, _, a, b, _, _ in table]
    assert sum(within) >= len(table) - 1, table
    assert all(abs(a - b) <= 3.0 for _, _, a, b, _, _ in table), table
    for name in MODELS:
        a = np.mean([x[2] for x in table if x[0] == name])
        b = np.mean([x[3] for x in table if x[0] == name])
        assert abs(a - b) <= 1.0, (name, a, b)
    assert max(a for n, _, a, _, _, _ in table if n == "oracle") > 0  # the comparison is not between zeros


def _labelled(rule: str):
    from graspfactory.labelers import run_labels
    from graspfactory.labelers.spec import CollisionSpec, ForceClosureSpec, GraspLabelsSpec, LabelsSpec, SamplerSpec

    spec = LabelsSpec(grasps=GraspLabelsSpec(sampler=SamplerSpec(type="antipodal", surface="mesh", points=48, pairs=150),
                                             collision=CollisionSpec(), force_closure=ForceClosureSpec(rule=rule),
                                             physics=None), suction=None, graspness=None)
    out = []
    for s in SCENES:
        _, recv = _record(s)
        labels = run_labels(spec, preset("graspnet"), recv, np.random.default_rng(s))
        out.append(dataclasses.replace(recv, labels=labels))
    return out


def test_exported_positives_pass_graspnetapi(reference_python, tmp_path):
    """GraspNet's rule in the labels and the export: >= 90 % of the exported positives pass graspnetAPI's own test
    (collision_detection + dex-net force closure), and their stored μ is graspnetAPI's. Prints the export's AP scored
    as predictions by graspnetAPI (GraspNet-1Billion's own ground truth scores 30–46 % by users' reports)."""
    gripper = preset("graspnet")
    runs = {"graspnet_rule": (_labelled("graspnet"), True), "pad_lines_no_rule": (_labelled("pad_lines"), False)}
    res = {}
    for name, (recs, rule) in runs.items():
        root = tmp_path / name
        counts = gn.export_graspnet(recs, root, gripper=gripper, progress=False, graspnet_rule=rule)
        write_dexnet_models(root, exported_assets(root, recs))
        jobs = [(f"all={root / 'grasps'}", r.index) for r in recs] + [(root / "grasps", r.index) for r in recs]
        ref = _run_reference(reference_python, root, jobs)
        rows = [x for r in recs for x in ref[(f"all={root / 'grasps'}", r.index, 0)]["all"]]
        ok = np.array([not x["collision"] and x["score"] > 0 for x in rows])
        same = np.array([np.isclose(np.clip(x["score"], 0.1, 1.0), x["label_mu"], atol=1e-6) for x in rows])
        ap = np.mean([ref[(str(root / "grasps"), r.index, 0)]["ap"] for r in recs])
        res[name] = (len(rows), float(ok.mean()) if len(rows) else 0.0, float(same[ok].mean()) if ok.any() else 0.0,
                     100 * ap, counts.get("graspnet_rule_rejected", 0))
    print("\nexport              positives  pass_graspnetAPI  same_mu  export_AP(graspnetAPI)  rejected_by_rule")
    for k, (n, p, s, ap, rej) in res.items():
        print(f"{k:20s} {n:9d} {p:17.3f} {s:8.3f} {ap:22.1f} {rej:17d}")
    n, p, s, _, _ = res["graspnet_rule"]
    assert n >= 20 and p >= 0.9 and s >= 0.9, res
