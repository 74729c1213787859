"""SuctionNet-1Billion label files written by ``export graspnet``, read back the way suctionnetAPI reads them
(``SuctionNet.loadSealLabels`` / ``loadWrenchLabels``, ``utils.get_model_suctions``: plain ``np.load`` with their
field names), on a box whose answers are known:

* scene 0: a 6 × 5 × 4 cm box upright, a tall box 3 cm beside its +y face; scene 1: the same box on its side
  (object +y up). Suction points are drawn on the observed (top) surface of each scene.
* The seal file merges the box's points of both scenes in the object frame: its top face (+z, scene 0) and its
  +y face (scene 1). Away from the face edges a flat face seals: 1.
* Wrench per scene, for every seal point at that scene's pose: on a horizontal face 1 − g·max(|dx|, |dy|)/(k r π)
  (lever = horizontal offset to the centre); on a vertical face 1 − g·d/(k r π) with d the half-extent along the
  normal (0.02 m for the z face, 0.025 m for the y face), whatever the point.
* Collision per scene: in scene 0 the +y face points of scene 1 look into the neighbour (all collide); in scene 1
  the z face points of scene 0 are horizontal and collide with the table exactly where they are < r above it.
* Scores round-trip: the rows sampled in a scene give back their stored seal, wrench, collision and
  score = seal · wrench (0 in collision).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from graspfactory.factory.converters import graspnet
from graspfactory.factory.core.errors import Ctx
from graspfactory.factory.core.payloads import LabelSet
from graspfactory.factory.testing.labelers import box_asset, make_record, make_state, pose, resting
from graspfactory.labelers import run_labels
from graspfactory.labelers.gripper import SuctionCupSpec
from graspfactory.labelers.spec import parse_labels

A, B, C = 0.06, 0.05, 0.04  # box extents, m
CUP = SuctionCupSpec()
G = 9.8


def _records():
    box = box_asset((A, B, C), friction=0.8)
    wall = box_asset((0.10, 0.04, 0.08), friction=0.8)
    s0 = make_state([(box, resting(box, 0.15, 0.15)), (wall, resting(wall, 0.15, 0.15 + B / 2 + 0.03 + 0.02))])
    Rx = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # +90° about x: object +y → world +z
    s1 = make_state([(box, pose([0.15, 0.15, B / 2], Rx))])
    labels = parse_labels({"grasps": False, "suction": {"points": 300}}, Ctx())
    out = []
    for i, st in enumerate((s0, s1)):
        rec = make_record(st, index=i)
        lab = run_labels(labels, None, rec, np.random.default_rng(10 + i))
        out.append(dataclasses.replace(rec, labels=LabelSet(suction=lab.suction)))
    return out


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    recs = _records()
    root = tmp_path_factory.mktemp("sn")
    counts = graspnet.export_graspnet(recs, root, graspnet_rule=False)
    return recs, root, counts


def _load_seal(root: Path, i: int):
    """suctionnetAPI ``loadSealLabels`` + ``get_model_suctions``."""
    f = np.load(root / "seal_label" / f"{str(i).zfill(3)}_seal.npz")
    return (f["points"].astype(np.float32), f["normals"].astype(np.float32), f["scores"].astype(np.float32),
            f["collision"], f)


def _load_scene(root: Path, sub: str, name: str, sid: int) -> list[np.ndarray]:
    """suctionnetAPI ``loadWrenchLabels`` / ``loadCollisionLabels``: ``arr_j`` for j in range(len(npz))."""
    z = np.load(root / sub / f"{sid:04d}_{name}.npz")
    return [z[f"arr_{j}"] for j in range(len(z))]


def test_layout_and_field_dtypes(exported):
    recs, root, counts = exported
    for f in ("seal_label/000_seal.npz", "seal_label/001_seal.npz", "wrench_label/0000_wrench.npz",
              "wrench_label/0001_wrench.npz", "suction_collision_label/0000_collision.npz",
              "suction_collision_label/0001_collision.npz"):
        assert (root / f).is_file(), f
    pts, nrm, sc, col, f = _load_seal(root, 0)
    n_box = sum(int(np.sum(r.labels.suction.object_index == 0)) for r in recs)
    assert n_box >= 200 and pts.shape == (n_box, 3) and nrm.shape == (n_box, 3) and sc.shape == (n_box,)
    assert f["points"].dtype == np.float64 and f["scores"].dtype == np.float32 and col.dtype == bool
    assert f["indices"].dtype == np.int32 and np.all(f["indices"] == -1)
    assert counts["seal_points"] == sum(len(r.labels.suction) for r in recs) and counts["suction_skipped"] == 0
    # one array per object of the scene, in object_id_list order, as long as that object's seal file
    for sid, rec in enumerate(recs):
        ids = [int(x) for x in (root / "scenes" / f"scene_{sid:04d}" / "object_id_list.txt").read_text().split()]
        w = _load_scene(root, "wrench_label", "wrench", sid)
        c = _load_scene(root, "suction_collision_label", "collision", sid)
        assert len(w) == len(c) == len(rec.scene.assets) == len(ids)
        for k, oid in enumerate(ids):
            n = len(_load_seal(root, oid)[2])
            assert w[k].shape == (n,) and w[k].dtype == np.float32 and c[k].shape == (n,) and c[k].dtype == bool


def test_merged_box_points_in_object_frame_and_flat_faces_seal(exported):
    recs, root, _ = exported
    pts, nrm, sc, col, f = _load_seal(root, 0)
    src = f["graspfactory_scene"]
    # scene 0 saw the top face (+z), scene 1 the +y face; all on the box surface, in the object frame
    np.testing.assert_allclose(nrm[src == 0], np.tile([0, 0, 1.0], (np.sum(src == 0), 1)), atol=1e-5)
    np.testing.assert_allclose(pts[src == 0, 2], C / 2, atol=1e-5)
    np.testing.assert_allclose(nrm[src == 1], np.tile([0, 1.0, 0], (np.sum(src == 1), 1)), atol=1e-5)
    np.testing.assert_allclose(pts[src == 1, 1], B / 2, atol=1e-5)
    # a flat face seals wherever the 1 cm cup lies wholly on it
    m = 0.0105
    inner_z = (src == 0) & (np.abs(pts[:, 0]) < A / 2 - m) & (np.abs(pts[:, 1]) < B / 2 - m)
    inner_y = (src == 1) & (np.abs(pts[:, 0]) < A / 2 - m) & (np.abs(pts[:, 2]) < C / 2 - m)
    assert inner_z.sum() >= 10 and inner_y.sum() >= 10
    np.testing.assert_allclose(sc[inner_z | inner_y], 1.0, atol=1e-5)
    assert not col[inner_z | inner_y].any()
    # and not where the rim runs off the face (over an edge): a point within 3 mm of the edge
    near = (src == 0) & ((A / 2 - np.abs(pts[:, 0]) < 0.003) | (B / 2 - np.abs(pts[:, 1]) < 0.003))
    if near.any():
        assert np.all(sc[near] < 0.5)


def test_wrench_and_collision_of_every_point_in_every_scene(exported):
    recs, root, _ = exported
    pts, nrm, sc, col, f = _load_seal(root, 0)
    src = f["graspfactory_scene"]
    wmax = CUP.max_torque
    w0 = _load_scene(root, "wrench_label", "wrench", 0)[0]
    w1 = _load_scene(root, "wrench_label", "wrench", 1)[0]
    c0 = _load_scene(root, "suction_collision_label", "collision", 0)[0]
    c1 = _load_scene(root, "suction_collision_label", "collision", 1)[0]
    # scene 0 (upright): the top face's lever is its horizontal offset from the centre
    top = src == 0
    exp = 1 - np.minimum(G * np.maximum(np.abs(pts[top, 0]), np.abs(pts[top, 1])) / wmax, 1)
    np.testing.assert_allclose(w0[top], exp, atol=2e-5)
    # scene 0: the +y face is vertical (lever 2.5 cm along the normal) and looks into the neighbour 3 cm away
    np.testing.assert_allclose(w0[~top], 1 - G * (B / 2) / wmax, atol=2e-5)
    assert c0[~top].all()
    # scene 1 (on its side): the +y face is up, lever its offset in x and (object) z
    exp1 = 1 - np.minimum(G * np.maximum(np.abs(pts[~top, 0]), np.abs(pts[~top, 2])) / wmax, 1)
    np.testing.assert_allclose(w1[~top], exp1, atol=2e-5)
    # scene 1: the z face now faces world −y (lever 2 cm); its cylinder dips into the table where the point is
    # less than the cup radius above it (world z = B/2 + object y)
    np.testing.assert_allclose(w1[top], 1 - G * (C / 2) / wmax, atol=2e-5)
    zw = B / 2 + pts[top, 1]
    clear = np.abs(zw - CUP.radius) > 2e-4
    np.testing.assert_array_equal(c1[top][clear], (zw < CUP.radius)[clear])
    assert (zw < CUP.radius - 2e-4).sum() >= 5 and (zw > CUP.radius + 2e-4).sum() >= 5


def test_scores_round_trip(exported):
    recs, root, _ = exported
    for sid, rec in enumerate(recs):
        s = rec.labels.suction
        ids = [int(x) for x in (root / "scenes" / f"scene_{sid:04d}" / "object_id_list.txt").read_text().split()]
        w = _load_scene(root, "wrench_label", "wrench", sid)
        c = _load_scene(root, "suction_collision_label", "collision", sid)
        seen = 0
        for k, oid in enumerate(ids):
            pts, nrm, sc, _, f = _load_seal(root, oid)
            own = np.flatnonzero((f["graspfactory_scene"] == sid) & (f["graspfactory_object"] == k))
            rows = f["graspfactory_row"][own]
            assert np.all(s.object_index[rows] == k)
            T = rec.scene.T_world_obj[k]
            np.testing.assert_allclose(pts[own] @ T[:3, :3].T + T[:3, 3], s.point[rows], atol=1e-6)
            np.testing.assert_allclose(nrm[own] @ T[:3, :3].T, s.normal[rows], atol=1e-6)
            np.testing.assert_allclose(sc[own], s.seal[rows], atol=1e-6)
            np.testing.assert_allclose(w[k][own], s.wrench[rows], atol=1e-6)
            np.testing.assert_array_equal(c[k][own], s.collision[rows])
            # SuctionNet's score: seal · wrench, 0 in collision
            np.testing.assert_allclose(np.where(c[k][own], 0.0, sc[own] * w[k][own]), s.score[rows], atol=1e-6)
            seen += len(own)
        assert seen == len(s)
    # the neighbour's top face: stored scores, and the tall box top seals in its middle
    assert np.max(_load_seal(root, 1)[2]) == pytest.approx(1.0, abs=1e-5)
