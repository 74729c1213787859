"""``suction_ap`` equals suctionnetAPI's evaluation of the same suctions on our ``export graspnet`` (issue 23).

suctionnetAPI is not on PyPI, so this test cannot install it as ``test_graspnet_reference.py`` installs graspnetAPI.
It scores against ``tests/reference/suctionnetapi_reading.py`` instead: our reading of suctionnetAPI 1.0's
``eval_scene`` / ``eval_suction`` written in its own structure (per suction, per rim bin), run inside the graspnetAPI
reference environment so that everything suctionnetAPI shares with graspnetAPI — the annotation reader and pose
parsing through float32 Euler angles, ``create_table_points``, ``transform_points``, Open3D's PLY reader and voxel
sampling — is the tools' own code, reading the exported files (model PLYs, ``dense_point_clouds``, annotations,
camera poses, suction dumps in SuctionNet's layout). Three predictors on three clutter scenes: the oracle's suctions,
the same points jittered (2 mm, normals tilted up to 20°), and every fused-cloud point (table and edges included).
Asserted: the same judged lists, seal and wrench within 1e-4 per suction, the same collision verdicts, AP per scene
and predictor within 1 AP point.

    MUJOCO_GL=egl .venv/bin/python -m pytest -q -m slow tests/reference/test_suctionnet_reference.py
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from graspfactory.benchmarks.evaluators import suction_ap as sap
from graspfactory.benchmarks.evaluators.views import observation, predict_with_truth
from graspfactory.factory.converters import graspnet as gn
from graspfactory.factory.core.frames import invert_transform
from graspfactory.labelers.gripper import preset
from graspfactory.labelers.suctionnet_rule import SuctionNetScene
from graspfactory.models.base import SuctionPredictions
from graspfactory.models.registry import build_model

from .conftest import clutter_record

pytestmark = pytest.mark.slow
pytest.importorskip("open3d")
pytest.importorskip("embreex")

HERE = Path(__file__).parent
SCENES = (21, 22, 23)
PREDICTORS = ("oracle", "jittered", "cloud")


def _record(seed: int):
    return clutter_record(seed, (0.35, -0.2, 0.5), cloud_points=1500)[1]


def _unique(score: np.ndarray) -> np.ndarray:
    """Distinct scores, so both sides rank the list the same way (neither tool's sort is stable)."""
    return (np.asarray(score, np.float64) + 1e-6 * np.linspace(1, 0, len(score))).astype(np.float32)


def _predictions(name: str, rec, rng: np.random.Generator) -> SuctionPredictions:
    if name == "cloud":
        c = rec.cloud
        return SuctionPredictions(point=c.points, normal=c.normals, score=_unique(rng.random(len(c.points))))
    s = predict_with_truth(build_model("oracle"), observation(rec, 0), rec, preset("franka")).suction
    P, N = np.asarray(s.point, np.float64), np.asarray(s.normal, np.float64)
    if name == "jittered":
        P = P + rng.normal(0, 0.002, P.shape)
        N = N + np.tan(np.radians(rng.uniform(0, 20, (len(N), 1)))) * rng.normal(0, 1, N.shape) / np.sqrt(3)
        N = N / np.linalg.norm(N, axis=1, keepdims=True)
    return SuctionPredictions(point=P.astype(np.float32), normal=N.astype(np.float32), score=_unique(s.score))


def _dump(path: Path, s: SuctionPredictions, T_world_cam: np.ndarray) -> None:
    """SuctionNet's dump layout: ``arr_0`` (N, 8) float32 [score, direction, point, object id], camera frame."""
    T = invert_transform(T_world_cam)
    arr = np.zeros((len(s), 8), np.float32)
    arr[:, 0] = s.score
    arr[:, 1:4] = np.asarray(s.normal, np.float64) @ T[:3, :3].T
    arr[:, 4:7] = np.asarray(s.point, np.float64) @ T[:3, :3].T + T[:3, 3]
    arr[:, 7] = -1
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, arr)


def _reference(py: Path, root: Path, jobs: list[tuple[Path, int]]) -> dict[tuple[str, int], dict]:
    cmd = [str(py), str(HERE / "suctionnetapi_reading.py"), str(root), "realsense", *(f"{d}:{s}:0" for d, s in jobs)]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    line = [x for x in r.stdout.splitlines() if x.startswith("SUCTIONNETAPI_RESULT ")]
    assert r.returncode == 0 and line, f"suctionnetAPI reading failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return {(d["dump"], d["scene"]): d for d in json.loads(line[0].split(" ", 1)[1])}


def test_suction_ap_equals_suctionnetapi(reference_python, tmp_path):
    recs = [_record(s) for s in SCENES]
    root = tmp_path / "root"
    gn.export_graspnet(recs, root, gripper=preset("graspnet"), progress=False)
    rng = np.random.default_rng(0)
    p = sap.SuctionAPParams()
    ours, jobs = {}, []
    for name in PREDICTORS:
        dump = tmp_path / f"dump_{name}" / "test"
        for rec in recs:
            s = _predictions(name, rec, rng)
            T = rec.views.T_world_cam[0]
            # our NMS runs in the world frame on float32 inputs; hand both sides the same float32 camera-frame rows
            _dump(dump / f"scene_{rec.index:04d}" / "realsense" / "suction" / "0000.npz", s, T)
            scene = SuctionNetScene(rec.scene, T, sap.table_frame(rec))
            ours[(name, rec.index)] = sap.score_suctionnet_view(scene, s, p)
            jobs.append((dump, rec.index))
    ref = _reference(reference_python, root, jobs)
    table, rows = [], []
    for (name, sid), (acc, ranked) in ours.items():
        r = ref[(str(tmp_path / f"dump_{name}" / "test"), sid)]
        table.append((name, sid, 100 * float(acc.mean()), 100 * r["ap"], len(ranked), len(r["rows"])))
        for (_, a), b in zip(ranked.iterrows(), r["rows"], strict=False):
            rows.append((abs(a.score - b["score"]) < 1e-6, bool(a.collision) == b["collision"],
                         abs(a.seal - b["seal"]), abs(np.nan_to_num(a.wrench) - np.nan_to_num(b["wrench"]))))
    print("\npredictor scene ours_AP suctionnetAPI_AP n_ours n_ref")
    for row in table:
        print("%-9s %3d %6.2f %6.2f %3d %3d" % row)
    v = np.array(rows, dtype=float)
    print(f"per suction: same suction {v[:, 0].mean():.3f}, same collision {v[:, 1].mean():.3f}, "
          f"max |seal diff| {v[:, 2].max():.2e}, max |wrench diff| {v[:, 3].max():.2e} of {len(v)}")
    assert all(a == b for *_, a, b in table), table
    assert v[:, 0].all() and v[:, 1].all()
    assert v[:, 2].max() < 1e-4 and v[:, 3].max() < 1e-4
    assert all(abs(a - b) <= 1.0 for _, _, a, b, _, _ in table), table
    assert max(a for n, _, a, _, _, _ in table if n == "oracle") > 0  # the comparison is not between zeros
