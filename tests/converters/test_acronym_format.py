from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from formats_fixtures import ACR_BOX_CENTRE_MM, ACR_SCALE, acronym_grasps_mesh_frame

from graspfactory.factory.converters import acronym, dataset_frames
from graspfactory.factory.core.frames import grasp_poses
from graspfactory.factory.core.payloads import GraspOutcome


def test_import_known_answers(acronym_root: Path) -> None:
    recs = acronym.import_acronym(acronym_root / "grasps", acronym_root)
    assert len(recs) == 2
    r = recs[0]
    a = r.scene.assets[0]
    assert a.asset_id == "acronym/Box_abc123_0.001"
    # object frame is COM-centred: box vertices symmetric, extents in metres
    np.testing.assert_allclose(a.vertices.min(0), [-0.05, -0.03, -0.02], atol=1e-12)
    np.testing.assert_allclose(a.mass, 150 * 0.1 * 0.06 * 0.04)
    g = r.labels.grasps
    assert len(g) == 3
    T_expected, ok = acronym_grasps_mesh_frame()
    com = np.array(ACR_BOX_CENTRE_MM) * ACR_SCALE
    np.testing.assert_allclose(g.position, T_expected[:, :3, 3] - com, atol=1e-6)
    np.testing.assert_allclose(grasp_poses(g)[:, :3, :3], T_expected[:, :3, :3], atol=1e-6)
    np.testing.assert_array_equal(g.success, ok.astype(bool))
    assert list(g.physics) == [GraspOutcome.SUCCESS, GraspOutcome.SUCCESS, GraspOutcome.FAILED]
    # grasp 0: pad rays meet the 60 mm faces
    np.testing.assert_allclose(g.width[0], 0.06, atol=1e-6)
    np.testing.assert_allclose(np.sort(g.contacts[0, :, 1]), [-0.03, 0.03], atol=1e-6)
    # grasp 1: the pads start inside the 100 mm box: no contact pair
    assert g.width[1] == pytest.approx(0.08)
    assert np.all(np.isnan(g.contacts[1]))


def test_com_computed_when_absent(tmp_path: Path) -> None:
    from formats_fixtures import write_acronym_fixture

    write_acronym_fixture(tmp_path, with_com=False)
    (r,) = acronym.import_acronym(tmp_path / "grasps", tmp_path)
    np.testing.assert_allclose(r.scene.assets[0].vertices.mean(0), 0, atol=1e-9)
    np.testing.assert_allclose(r.labels.grasps.position[0], 0, atol=1e-6)


def test_round_trip(acronym_root: Path, tmp_path: Path) -> None:
    recs = acronym.import_acronym(acronym_root / "grasps", acronym_root)
    out = tmp_path / "out"
    paths = acronym.export_acronym(recs, out)
    assert len(paths) == 2
    with h5py.File(paths[0]) as fh:
        assert fh["grasps/transforms"].dtype == np.float64 and fh["grasps/transforms"].shape == (3, 4, 4)
        assert fh["grasps/qualities/flex/object_in_gripper"].dtype == np.int64
        assert fh["object/file"][()].decode().startswith("meshes/")
        assert fh["gripper/type"][()] == b"panda"
    back = acronym.import_acronym(out / "grasps", out)
    for r0, r1 in zip(recs, back, strict=True):
        g0, g1 = r0.labels.grasps, r1.labels.grasps
        np.testing.assert_allclose(g1.position, g0.position, atol=1e-6)
        np.testing.assert_allclose(np.abs(np.sum(g1.quat_xyzw * g0.quat_xyzw, 1)), 1, atol=1e-6)
        np.testing.assert_allclose(g1.width, g0.width, atol=1e-6)
        np.testing.assert_array_equal(g1.success, g0.success)
        np.testing.assert_allclose(r1.scene.assets[0].vertices, r0.scene.assets[0].vertices, atol=1e-9)
        assert r1.scene.assets[0].mass == pytest.approx(r0.scene.assets[0].mass)


def test_compose_scenes_carries_and_rechecks(acronym_root: Path) -> None:
    assets, tables = acronym.read_acronym(acronym_root / "grasps", acronym_root)
    recs = acronym.compose_scenes(assets, tables, 2, (2, 2), seed=3)
    assert len(recs) == 2
    for r in recs:
        st = r.scene
        assert len(st.assets) == 2
        # objects rest on the table (lowest vertex at the placement gap)
        for k, a in enumerate(st.assets):
            z = (a.vertices @ st.T_world_obj[k][:3, :3].T + st.T_world_obj[k][:3, 3])[:, 2]
            assert z.min() == pytest.approx(0.002, abs=1e-6)
        g = r.labels.grasps
        assert len(g) == 6
        # grasps moved with their object: relative pose preserved
        T = grasp_poses(g)
        for k in range(2):
            rel = np.linalg.inv(st.T_world_obj[k]) @ T[g.object_index == k]
            np.testing.assert_allclose(rel[:, :3, 3], tables[0].position.astype(float), atol=1e-5)
        assert not np.any(g.success & g.collision)
    # determinism
    again = acronym.compose_scenes(assets, tables, 2, (2, 2), seed=3)
    np.testing.assert_array_equal(again[1].scene.T_world_obj, recs[1].scene.T_world_obj)


def test_gripper_collision_with_table() -> None:
    import fcl

    table = fcl.CollisionObject(fcl.Box(1, 1, 0.6), fcl.Transform(np.eye(3), np.array([0, 0, -0.3])))
    from formats_fixtures import grasp_T

    top = grasp_T([0, 0, 0.02], (0, 0, -1), (0, 1, 0))  # tips 8.8 mm below the centre: 11 mm above the table
    low_side = grasp_T([0, 0, 0.01], (1, 0, 0), (0, 0, 1))  # closing vertically, lower finger through the table
    col = acronym.gripper_collisions(np.stack([top, low_side]), np.array([0.04, 0.04]), [table])
    assert col.tolist() == [False, True]


def test_panda_pads_coincide_with_ours(acronym_root: Path) -> None:
    """The Panda pad centres at the ACRONYM pose coincide with our pads at our pose."""
    T_ours, _ = acronym_grasps_mesh_frame()
    w = np.array([0.06, 0.08, 0.05])
    T_panda = dataset_frames.ours_to_panda(T_ours)
    np.testing.assert_allclose(dataset_frames.apply(T_panda, dataset_frames.panda_pad_points(w)),
                               dataset_frames.apply(T_ours, dataset_frames.ours_pad_points(w)), atol=1e-12)


@pytest.mark.sim
def test_compose_with_factory_layout(acronym_root: Path) -> None:
    """The factory's own layout + MuJoCo settling (scene_specs/vgn-packed.yaml) places the ACRONYM objects."""
    from graspfactory.factory.spec import load_spec

    spec = load_spec(Path(__file__).parents[2] / "scene_specs" / "vgn-packed.yaml")
    assets, tables = acronym.read_acronym(acronym_root / "grasps", acronym_root)
    (r,) = acronym.compose_scenes(assets, tables, 1, (2, 2), seed=1, spec=spec)
    st = r.scene
    assert 1 <= len(st.assets) <= 2
    g = r.labels.grasps
    assert len(g) == 3 * len(st.assets)
    T = grasp_poses(g)
    for k, a in enumerate(st.assets):
        rel = np.linalg.inv(st.T_world_obj[k]) @ T[g.object_index == k]
        np.testing.assert_allclose(rel[:, :3, 3], tables[0].position.astype(float), atol=1e-5)
        z = (a.vertices @ st.T_world_obj[k][:3, :3].T + st.T_world_obj[k][:3, 3])[:, 2]
        assert z.min() == pytest.approx(0.0, abs=5e-3)  # settled on the table


def test_recheck_in_scene_against_neighbour_and_lowered_table(acronym_root: Path) -> None:
    """Known answers: a grasp closing around box 0 collides with box 1 placed 6 cm beside it; a side grasp
    low enough to pierce the (2 cm lowered) table collides; the free top-down grasp does not."""
    from formats_fixtures import grasp_T

    from graspfactory.factory.core.payloads import SceneState

    assets, _ = acronym.read_acronym(acronym_root / "grasps", acronym_root)
    T0 = np.eye(4)
    T0[:3, 3] = [0.3, 0.3, 0.02]
    T1 = np.eye(4)
    T1[:3, 3] = [0.3, 0.3 + 0.075, 0.02]  # 1.5 cm gap along y between the boxes
    st = SceneState(assets=tuple(assets), T_world_obj=np.stack([T0, T1]), workspace_min=np.array([0, 0, -0.05]),
                    workspace_max=np.array([0.6, 0.6, 0.55]), table_size=np.array([1.0, 1.2]))
    G = np.stack([
        grasp_T([0.3, 0.3, 0.02], (0, 0, -1), (1, 0, 0)),   # closing along x: fingers clear of box 1
        grasp_T([0.3, 0.3, 0.02], (0, 0, -1), (0, 1, 0)),   # closing along y: +y finger lands in box 1
        grasp_T([0.3, 0.3 - 0.05, -0.005], (0, 1, 0), (0, 0, 1)),  # from the side, closing vertically, low
    ])
    col = acronym.recheck_in_scene(st, 0, G, lower_table=0.02)
    assert col.tolist() == [False, True, True]
    assert acronym.recheck_in_scene(st, 0, G[:1], lower_table=0.0).tolist() == [False]


def test_json_variant_equals_h5(tmp_path: Path, acronym_root: Path) -> None:
    import json

    (h5,) = [p for p in (acronym_root / "grasps").glob("*.h5") if "abc123" in p.name]
    obj = acronym.read_acronym_h5(h5)
    d = tmp_path / "grasps"
    d.mkdir()
    (d / "Box_abc123_0.001.json").write_text(json.dumps({
        "transforms": obj.T_mesh_hand.tolist(), "quality_flex_object_in_gripper": obj.success.astype(int).tolist(),
        "object": obj.mesh_file, "object_scale": obj.scale}))
    (rj,) = acronym.import_acronym(d, acronym_root)
    rh = acronym.import_acronym(acronym_root / "grasps", acronym_root)[0]
    np.testing.assert_allclose(rj.labels.grasps.position, rh.labels.grasps.position, atol=1e-6)
    np.testing.assert_array_equal(rj.labels.grasps.success, rh.labels.grasps.success)


def test_export_writes_only_collision_free_candidates(acronym_root: Path, tmp_path: Path) -> None:
    """ACRONYM's grasps are all collision-free with their object: colliding candidates are not written as negatives."""
    import dataclasses

    (r, *rest) = acronym.import_acronym(acronym_root / "grasps", acronym_root)
    g = r.labels.grasps
    col = np.zeros(len(g), bool)
    col[0] = True
    r = dataclasses.replace(r, labels=dataclasses.replace(r.labels, grasps=dataclasses.replace(g, collision=col)))
    paths = acronym.export_acronym([r], tmp_path / "out")
    with h5py.File(paths[0]) as fh:
        assert fh["grasps/transforms"].shape == (len(g) - 1, 4, 4)
        np.testing.assert_array_equal(fh["grasps/qualities/flex/object_in_gripper"][()], g.success[1:].astype(int))
