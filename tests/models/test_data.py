"""Datasets, seeding, collation, augmentation helpers and the analytic synthetic scenes."""

import numpy as np
import pytest
import torch

from graspfactory.factory.core.frames import quat_to_matrix
from graspfactory.factory.testing.scenes import BoxSpec, box_signed_distance
from graspfactory.models.augment import (
    rot90_grid,
    rot90_points,
    sample_point_indices,
    shift_grid_z,
    similarity_affine,
    warp_image,
)
from graspfactory.models.data import ConcatRecords, SceneDataset, collate, sample_rng
from graspfactory.models.vgn import build_vgn


def test_synthetic_scene_is_analytically_right(box_record):
    r = box_record
    box = BoxSpec()
    d = r.views.depth[0]
    H, W = d.shape
    # the centre pixel sees the box top: depth = camera height − box height
    assert d[H // 2, W // 2] == pytest.approx(0.55 - box.size[2], abs=1e-6)
    assert r.views.mask[0][H // 2, W // 2] == 0 and r.views.mask[0][2, 2] == -1
    assert d[2, 2] == pytest.approx(0.55, rel=1e-6) and r.views.rgb.shape == (1, H, W, 3)
    # TSDF: negative inside the box and under the table, positive above, observed outside
    t, vs = r.tsdf, r.tsdf.voxel_size
    ijk = lambda p: tuple(np.floor((np.asarray(p) - t.origin) / vs).astype(int))  # noqa: E731
    assert t.tsdf[ijk([0.15, 0.15, 0.03])] < 0 and t.tsdf[ijk([0.02, 0.02, -0.04])] < 0
    assert t.tsdf[ijk([0.05, 0.05, 0.2])] == 1.0 and t.weight[ijk([0.05, 0.05, 0.2])] == 1.0
    # cloud points lie on the surfaces with unit outward normals
    p = r.cloud.points.astype(np.float64)
    on_box = r.cloud.object_index == 0
    assert np.allclose(np.abs(box_signed_distance(p[on_box], box)), 0, atol=1e-5)
    assert np.allclose(p[~on_box][:, 2], 0, atol=1e-6)
    assert np.allclose(np.linalg.norm(r.cloud.normals, axis=1), 1, atol=1e-5)
    # grasps: right-handed frames, positives have their contacts on the box
    g = r.labels.grasps
    R = quat_to_matrix(g.quat_xyzw)
    assert np.allclose(np.linalg.det(R), 1)
    c = g.contacts[g.success].reshape(-1, 3).astype(np.float64)
    assert np.allclose(box_signed_distance(c, box), 0, atol=1e-5)
    assert len(r.labels.point_labels) == len(r.cloud) and len(r.labels.suction) > 0


def test_rot90_grid_matches_rot90_points():
    R = 8
    grid = np.zeros((R, R, R))
    grid[1, 2, 3] = 1.0
    centre = np.full(3, R / 2.0)
    for k in range(4):
        g = rot90_grid(grid, k)
        p = rot90_points(np.array([1.5, 2.5, 3.5]), k, centre)  # voxel centre in voxel units
        assert g[tuple(np.floor(p).astype(int))] == 1.0
    s = shift_grid_z(grid, 2, -1.0)
    assert s[1, 2, 5] == 1.0 and np.all(s[:, :, :2] == -1.0)


def test_warp_image_follows_the_affine():
    img = np.zeros((40, 50))
    img[10, 30] = 1.0
    A = similarity_affine(np.array([25.0, 20.0]), 0.7, 1.5, 64)
    out = warp_image(img, A, 64, order=0)
    u, v = A @ np.array([30.0, 10.0, 1.0])
    assert out[int(round(v)), int(round(u))] == 1.0
    assert out.shape == (64, 64) and warp_image(np.zeros((40, 50, 3)), A, 64).shape == (64, 64, 3)


def test_samples_are_seeded_per_epoch_and_index(tiny_records):
    m = build_vgn("lite")
    ds = SceneDataset(tiny_records, m, seed=1)
    a, b = ds.sample(2, epoch=0), ds.sample(2, epoch=0)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    other = [ds.sample(2, epoch=e) for e in range(1, 6)]
    assert any(not np.array_equal(a["tsdf"], o["tsdf"]) for o in other)
    assert sample_rng(1, 0, 2).random() == sample_rng(1, 0, 2).random() != sample_rng(1, 1, 2).random()
    sub = SceneDataset(tiny_records, m, indices=[3, 1])
    # the subset's first scene is record 3, projected onto what VGN reads (its TSDF and grasp table)
    r0 = sub.record(0)
    assert len(sub) == 2 and r0.index == tiny_records[3].index
    assert np.array_equal(r0.tsdf.tsdf, tiny_records[3].tsdf.tsdf)
    assert np.array_equal(r0.labels.grasps.position, tiny_records[3].labels.grasps.position)
    with pytest.raises(ValueError, match="no scenes"):
        SceneDataset(tiny_records, m, indices=[])


def test_collate_stacks_and_names_bad_keys():
    b = collate([{"x": np.zeros((2, 3), np.float32), "i": np.int64(4)}, {"x": np.ones((2, 3), np.float32), "i": np.int64(5)}])
    assert b["x"].shape == (2, 2, 3) and b["x"].dtype == torch.float32 and b["i"].tolist() == [4, 5]
    with pytest.raises(ValueError, match="'x' has different shapes"):
        collate([{"x": np.zeros(2)}, {"x": np.zeros(3)}])


def test_dataset_over_a_store_equals_the_records(tiny_store, tiny_records):
    m = build_vgn("lite")
    a, b = SceneDataset(tiny_store, m, seed=0), SceneDataset(tiny_records, m, seed=0)
    assert len(a) == len(b) == 4 and a.spec_hash
    sa, sb = a.sample(1, 0), b.sample(1, 0)
    assert all(np.allclose(sa[k], sb[k]) for k in sa)
    both = SceneDataset([tiny_store, tiny_store], m)
    assert len(both) == 8 and isinstance(both.records, ConcatRecords)


def test_point_sampling():
    rng = np.random.default_rng(0)
    i = sample_point_indices(100, 10, rng)
    assert len(np.unique(i)) == 10
    j = sample_point_indices(5, 12, rng)
    assert len(j) == 12 and set(j) == set(range(5))
    with pytest.raises(ValueError, match="empty"):
        sample_point_indices(0, 3, rng)
