"""Gripper presets against their makers' geometry: the Franka preset is Franka's own collision meshes."""

import os

import numpy as np
import pytest

from graspfactory.labelers.gripper import PRESETS, collision_parts, preset

trimesh = pytest.importorskip("trimesh")
pybullet_data = pytest.importorskip("pybullet_data")
MESHES = os.path.join(pybullet_data.getDataPath(), "franka_panda", "meshes", "collision")
FINGER_Z = 0.0584  # panda.urdf: the finger joints' origin on the hand link


def _mesh(name):
    m = trimesh.load(os.path.join(MESHES, f"{name}.obj"), force="mesh")
    m.merge_vertices()
    return m


def _to_grasp(v, base):
    """Hand-link coordinates → grasp frame (x closing = y_h, y = −x_h, z − base)."""
    return np.column_stack([v[:, 1], -v[:, 0], v[:, 2] - base])


def test_franka_parts_are_the_meshes_within_a_millimetre():
    g = preset("franka")
    parts = dict(collision_parts(g, 0.08))
    hand, finger = _mesh("hand"), _mesh("finger")
    # palm: the same box in the grasp frame, every mesh vertex inside the part's hull, the hull no more than 1 mm out
    pv = parts["palm"]
    hv = _to_grasp(np.asarray(hand.vertices), g.base_offset)
    assert np.allclose(pv.min(0), hv.min(0), atol=1e-6) and np.allclose(pv.max(0), hv.max(0), atol=1e-6)
    hull = trimesh.convex.convex_hull(pv)
    assert np.all(hull.contains(hv) | (np.abs(trimesh.proximity.signed_distance(hull, hv)) < 1e-6))
    ref = trimesh.Trimesh(hv, np.asarray(hand.faces))
    out = trimesh.proximity.closest_point(ref, hull.sample(3000, seed=0))[1]
    assert out.max() < 1e-3
    # the x > 0 finger: Franka's left finger (+y_h) with its pad on x = +w/2, the tip 0.1122 m up the hand link
    fv = parts["finger_right"]
    f = np.asarray(finger.vertices)
    assert fv[:, 0].min() == pytest.approx(0.04, abs=1e-9)
    assert fv[:, 0].max() - fv[:, 0].min() == pytest.approx(np.ptp(f[:, 1]), abs=1e-6)  # 26.4 mm thick
    assert np.ptp(fv[:, 1]) == pytest.approx(np.ptp(f[:, 0]), abs=1e-6)  # 21 mm wide
    assert fv[:, 2].max() + g.base_offset == pytest.approx(FINGER_Z + f[:, 2].max(), abs=1e-6)
    fref = trimesh.Trimesh(np.column_stack([0.04 + f[:, 1] - f[:, 1].min(), -f[:, 0], FINGER_Z + f[:, 2] - g.base_offset]),
                           np.asarray(finger.faces))
    fh = trimesh.convex.convex_hull(fv)
    assert trimesh.proximity.closest_point(fref, fh.sample(2000, seed=0))[1].max() < 1e-3
    # the left finger mirrors it
    lv = parts["finger_left"]
    assert np.allclose(np.sort(-lv[:, 0]), np.sort(fv[:, 0])) and lv[:, 0].max() == pytest.approx(-0.04, abs=1e-9)


def test_franka_preset_numbers_are_the_mesh_extents():
    g = preset("franka")
    hand, finger = _mesh("hand"), _mesh("finger")
    ext_h, ext_f = np.ptp(hand.vertices, axis=0), np.ptp(finger.vertices, axis=0)
    assert g.palm.length == pytest.approx(ext_h[1], abs=1e-3)  # along the closing direction
    assert g.palm.width == pytest.approx(ext_h[0], abs=1e-3)
    assert g.palm.thickness == pytest.approx(ext_h[2], abs=1e-3)
    assert g.finger_thickness == pytest.approx(ext_f[1], abs=1e-3)
    assert g.finger_width == pytest.approx(ext_f[0], abs=1e-3)
    # the palm face: 0.066 m up the hand link, 3.8 mm past VGN's TCP (0.062, the palm face of finger_length)
    boxes = {n: (h, c) for n, h, c in g.boxes()}
    assert boxes["palm"][1][2] + boxes["palm"][0][2] + g.base_offset == pytest.approx(hand.vertices[:, 2].max(), abs=1e-6)
    assert g.base_offset - g.root_to_centre == pytest.approx(0.062, abs=3e-4)  # 0.1034 − 0.0412: 0.2 mm off VGN
    # the tips where Contact-GraspNet's control points put them (z_h = 0.1122)
    assert g.tip_offset + g.base_offset == pytest.approx(0.1122, abs=1e-4)


def test_box_presets_say_what_they_are_built_from():
    for g in PRESETS.values():
        parts = dict(collision_parts(g))
        assert set(parts) == {"palm", "finger_left", "finger_right"}
        if g.shape == "boxes":
            assert all(len(v) == 8 for v in parts.values())
    assert preset("franka").shape == "franka_panda"
    assert {preset("graspnet").shape, preset("robotiq_2f85").shape} == {"boxes"}
