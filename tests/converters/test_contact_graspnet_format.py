from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from formats_fixtures import box_mesh, grasp_T, two_box_record

from graspfactory.factory.converters import contact_graspnet as cgn
from graspfactory.factory.converters import dataset_frames
from graspfactory.factory.converters.meshes import write_obj


def write_cgn_fixture(root: Path) -> None:
    """One scene in CGN's table frame (top at z = 0.3): a box of 4 × 6 × 10 cm standing at the table centre."""
    v, f = box_mesh((40.0, 60.0, 100.0), centre=(5.0, 5.0, 5.0))  # file units mm, off-centre
    write_obj(root / "meshes" / "Box" / "abc.obj", v, f)
    obj_T = np.eye(4)
    obj_T[:3, 3] = [0.0, 0.0, 0.3 + 0.05]  # centred mesh (vertex mean) 5 cm above the table top
    G = np.stack([dataset_frames.ours_to_panda(grasp_T([0.0, 0.0, 0.35], (0, 0, -1), (1, 0, 0))),
                  dataset_frames.ours_to_panda(grasp_T([0.0, 0.0, 0.36], (1, 0, 0), (0, 1, 0)))])
    C = np.array([[[-0.02, 0, 0.35], [0.02, 0, 0.35]], [[0, -0.03, 0.36], [0, 0.03, 0.36]]])
    (root / "scene_contacts").mkdir(parents=True)
    np.savez(root / "scene_contacts" / "000000.npz", grasp_transforms=G, scene_contact_points=C,
             obj_paths=np.array(["meshes/Box/abc.obj"]), obj_scales=np.array([0.001]), obj_transforms=obj_T[None],
             obj_grasp_idcs=np.array([2]))


def test_import_known_answers(tmp_path: Path) -> None:
    write_cgn_fixture(tmp_path)
    (r,) = cgn.import_contact_graspnet(tmp_path, tmp_path)
    a = r.scene.assets[0]
    np.testing.assert_allclose(a.vertices.max(0), [0.02, 0.03, 0.05], atol=1e-9)
    # box centre: CGN (0, 0, 0.35) → world (0.3, 0.3, 0.05): standing on the table
    np.testing.assert_allclose(r.scene.T_world_obj[0][:3, 3], [0.3, 0.3, 0.05], atol=1e-9)
    g = r.labels.grasps
    np.testing.assert_allclose(g.position, [[0.3, 0.3, 0.05], [0.3, 0.3, 0.06]], atol=1e-6)
    np.testing.assert_allclose(g.width, [0.04, 0.06], atol=1e-6)
    assert g.success.all() and not g.collision.any() and (g.object_index == 0).all()


def test_round_trip(tmp_path: Path) -> None:
    recs = [two_box_record(0, with_views=False, size=0.6), two_box_record(1, with_views=False, size=0.6)]
    cgn.export_contact_graspnet(recs, tmp_path / "out")
    with np.load(tmp_path / "out" / "scene_contacts" / "000001.npz", allow_pickle=False) as z:
        assert z["grasp_transforms"].dtype == np.float64 and z["scene_contact_points"].shape[1:] == (2, 3)
        assert z["obj_paths"].dtype.kind == "U"
        assert z["obj_grasp_idcs"].tolist() == [2, 3]  # cumulative ends; μ = 0.8 grasp is not a success
    back = cgn.import_contact_graspnet(tmp_path / "out", tmp_path / "out")
    for r0, r1 in zip(recs, back, strict=True):
        g0 = r0.labels.grasps
        g0 = g0.take(g0.success & ~g0.collision)
        g1 = r1.labels.grasps
        np.testing.assert_allclose(g1.position, g0.position, atol=1e-6)
        np.testing.assert_allclose(np.abs(np.sum(g1.quat_xyzw * g0.quat_xyzw, 1)), 1, atol=1e-6)
        np.testing.assert_allclose(g1.contacts, g0.contacts, atol=1e-6)
        np.testing.assert_array_equal(g1.object_index, g0.object_index)
        np.testing.assert_allclose(r1.scene.T_world_obj, r0.scene.T_world_obj, atol=1e-9)
        for a0, a1 in zip(r0.scene.assets, r1.scene.assets, strict=True):
            np.testing.assert_allclose(a1.vertices, a0.vertices, atol=1e-9)
    # widths come back as the contact distance
    np.testing.assert_allclose(back[0].labels.grasps.width, 0.04, atol=1e-6)


def test_missing_mesh(tmp_path: Path) -> None:
    write_cgn_fixture(tmp_path)
    with pytest.raises(cgn.ConversionError, match=r"000000\.npz: obj_paths\[0\]: mesh"):
        cgn.import_contact_graspnet(tmp_path, tmp_path / "nowhere")
