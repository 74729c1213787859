"""VGN: architecture facts, targets and augmentation, symmetric loss, perfect-target decoding, overfitting."""

import numpy as np
import pytest
import torch

from graspfactory.factory.core.frames import FLIP_Z, quat_to_matrix, rotation_distance
from graspfactory.models.base import Observation
from graspfactory.models.data import collate, sample_rng
from graspfactory.models.registry import count_parameters
from graspfactory.models.vgn import VGNConfig, build_vgn, decode, encode_tsdf, symmetric_quat_torch


def test_presets_and_parameter_counts():
    assert build_vgn("full").config == VGNConfig()
    # the public code's layout (k5 heads, last decoder conv k5) has the reference count 313,238
    assert count_parameters(build_vgn("repo")) == 313_238
    assert count_parameters(build_vgn("lite")) < count_parameters(build_vgn("full"))
    cfg = build_vgn({"preset": "lite", "quality_threshold": 0.7}).config
    assert cfg.quality_threshold == 0.7 and cfg.encoder_channels == (8, 16, 32)
    assert VGNConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown config key"):
        build_vgn({"encoder_chanels": [1, 2, 3]})


def test_forward_shapes_any_resolution():
    m = build_vgn("lite")
    for R in (40, 30):
        out = m({"tsdf": torch.rand(2, 1, R, R, R)})
        assert out["quality"].shape == (2, R, R, R) and out["rotation"].shape == (2, 4, R, R, R)
        assert out["width"].shape == (2, R, R, R) and out["quality"].dtype == torch.float32
        assert torch.allclose(out["rotation"].norm(dim=1), torch.ones(2, R, R, R), atol=1e-5)
        assert ((out["quality"] >= 0) & (out["quality"] <= 1)).all()


def test_onednn_conv3d_matches_torch_conv3d():
    from graspfactory.models.vgn.model import Conv3d

    torch.manual_seed(0)
    ref = torch.nn.Conv3d(3, 5, 3, stride=2, padding=1)
    fast = Conv3d(3, 5, 3, stride=2, padding=1)
    fast.load_state_dict(ref.state_dict())
    x = torch.randn(1, 3, 9, 9, 9, requires_grad=True)
    a, b = ref(x), fast(x)
    assert torch.allclose(a, b, atol=1e-5)
    ga = torch.autograd.grad(a.square().sum(), [x, ref.weight])
    gb = torch.autograd.grad(b.square().sum(), [x, fast.weight])
    assert all(torch.allclose(u, v, atol=1e-4) for u, v in zip(ga, gb, strict=True))


def test_symmetric_quaternion_is_180_about_approach():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q2 = symmetric_quat_torch(torch.from_numpy(q)).numpy()
    assert np.allclose(quat_to_matrix(q2), quat_to_matrix(q) @ FLIP_Z, atol=1e-9)


def test_sample_targets_and_augmentation_line_up(box_record):
    m = build_vgn({"preset": "lite", "air_negatives": 0})
    g = box_record.labels.grasps
    plain = m.make_sample(box_record, sample_rng(0, 0, 0), train=False)
    assert plain["tsdf"].shape == (1, 32, 32, 32) and plain["tsdf"].dtype == np.float32
    assert plain["index"].dtype == np.int64 and plain["quat"].shape == (48, 4)
    n = int(plain["valid"].sum())
    assert 0 < n <= len(g) and plain["label"][:n].sum() >= 1
    enc = encode_tsdf(box_record.tsdf)
    for seed in range(6):  # rotations k·90° and vertical shifts move grid and grasps together
        s = m.make_sample(box_record, sample_rng(seed, 1, 0), train=True)
        k = int(s["valid"].sum())
        assert k >= 1
        # each augmented target voxel reads the same TSDF value as some original grasp voxel,
        # and its orientation is the original turned about +z by a multiple of 90°
        vals = s["tsdf"][0][tuple(s["index"][:k].T)]
        orig = enc[tuple(plain["index"][:n].T)]
        assert all(np.isclose(orig, v).any() for v in vals)
        Rs, Ro = quat_to_matrix(s["quat"][:k]), quat_to_matrix(plain["quat"][:n])
        for Ra in Rs:
            turns = [np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
                     for a in np.arange(4) * np.pi / 2]
            assert min(rotation_distance(T @ Rb, Ra) for T in turns for Rb in Ro) < 1e-5
        assert np.all((s["index"][:k] >= 0) & (s["index"][:k] < 32))


def test_loss_uses_the_symmetric_twin():
    m = build_vgn("lite")
    R = 16
    q = torch.tensor([0.3, -0.2, 0.5, 0.7886])
    q = q / q.norm()
    rot = torch.zeros(1, 4, R, R, R)
    rot[:] = symmetric_quat_torch(q)[None, :, None, None, None]  # prediction = the twin
    outputs = {"quality_logit": torch.full((1, R, R, R), 20.0), "rotation": rot, "width": torch.full((1, R, R, R), 4.0)}
    batch = {"index": torch.tensor([[[3, 4, 5]]]), "quat": q[None, None], "width": torch.tensor([[4.0]]),
             "label": torch.tensor([[1.0]]), "valid": torch.tensor([[1.0]])}
    loss, metrics = m.loss(outputs, batch)
    assert metrics["rot"] < 1e-6 and loss.item() < 1e-6


def test_decoding_perfect_targets_returns_ground_truth(three_box_record):
    m = build_vgn("full")
    rec = three_box_record
    s = m.make_sample(rec, sample_rng(0, 0, 0), train=False)
    maps = m.target_maps(s)
    pred = decode(maps["quality"], maps["rotation"], maps["width"], rec.tsdf, m.config)
    g = rec.labels.grasps
    assert len(pred) == len(g) == 4
    vs = rec.tsdf.voxel_size
    Rp, Rg = quat_to_matrix(pred.quat_xyzw), quat_to_matrix(g.quat_xyzw)
    for i in range(len(g)):
        d = np.linalg.norm(pred.position - g.position[i], axis=1)
        j = int(d.argmin())
        assert d[j] <= 0.5 * np.sqrt(3) * vs + 1e-6  # voxel centre of the grasp's voxel
        assert rotation_distance(Rp[j], Rg[i]) < 1e-3
        assert abs(pred.width[j] - g.width[i]) < 1e-5
    assert np.all(np.diff(pred.score) <= 0)


def test_decode_respects_threshold_mask_and_width(three_box_record):
    m = build_vgn("full")
    rec = three_box_record
    s = m.make_sample(rec, sample_rng(0, 0, 0), train=False)
    maps = m.target_maps(s)
    assert len(decode(maps["quality"] * 0.5, maps["rotation"], maps["width"], rec.tsdf, m.config)) == 0
    assert len(decode(maps["quality"], maps["rotation"], maps["width"] * 20, rec.tsdf, m.config)) == 0
    far = np.zeros_like(maps["quality"])
    far[2:7, 2:7, 25:30] = 1.0  # free space far above the table: masked out
    assert len(decode(far, maps["rotation"], np.full_like(far, 4.0), rec.tsdf, m.config)) == 0
    vgn_mask = m.config.replace(mask="vgn")
    decode(maps["quality"], maps["rotation"], maps["width"], rec.tsdf, vgn_mask)  # runs


def test_overfits_one_batch_and_predicts(box_record, overfit, between_fingers):
    torch.manual_seed(0)
    m = build_vgn("lite")
    batch = collate([m.make_sample(box_record, sample_rng(0, 0, 0), train=False)])
    first, last, _ = overfit(m, batch, steps=250, lr=3e-3)
    assert last <= 0.1 * first, (first, last)
    full = m.predict(Observation.from_record(box_record))
    pred = full.grasps
    assert len(pred) >= 1
    seen, true = between_fingers(full, box_record)  # issue 30: its grasps close on the box, not on air
    assert seen.top and true.top and seen.share >= 0.7 and true.share >= 0.7, (seen, true)  # measured 3 of 4
    lo, hi = box_record.scene.workspace_min, box_record.scene.workspace_max
    assert np.all((pred.position >= lo) & (pred.position <= hi))
    assert np.allclose(np.linalg.norm(pred.quat_xyzw, axis=1), 1, atol=1e-5) and np.all(pred.quat_xyzw[:, 3] >= 0)


def test_our_symmetry_is_vgns_symmetry_in_its_frame():
    frames = pytest.importorskip("graspfactory.factory.converters.dataset_frames")
    rng = np.random.default_rng(1)
    q = rng.normal(size=(10, 4))
    T = np.tile(np.eye(4), (10, 1, 1))
    T[:, :3, :3] = quat_to_matrix(q / np.linalg.norm(q, axis=1, keepdims=True))
    T_twin = T.copy()
    T_twin[:, :3, :3] = T[:, :3, :3] @ FLIP_Z
    a, b = frames.ours_to_vgn(T), frames.ours_to_vgn(T_twin)
    Rz_pi = np.diag([-1.0, -1.0, 1.0])  # VGN's second target: the TCP turned by π about its z
    assert np.allclose(a[:, :3, :3] @ Rz_pi, b[:, :3, :3], atol=1e-9)
    assert np.allclose(a[:, :3, 3], b[:, :3, 3])


@pytest.mark.slow
def test_learns_to_find_grasps_on_unseen_scenes(tmp_path, unseen_hits):
    """VGN lite trained for 600 steps on 32 synthetic scenes: on 8 unseen scenes, the best prediction lies
    within 2 cm of a true positive grasp in at least half of them (measured 6/8). A few minutes on 1 core."""
    hits = unseen_hits("vgn", tmp_path / "run", steps=600)
    assert np.mean(hits) >= 0.5, hits


def test_centre_mask_keeps_the_box_and_drops_the_air_above_it(box_record):
    """The 5 × 3 × 6 cm box: centres inside it and just above its top stay; the air more than ``reach_out`` above
    it goes (the old mask, ``reach_out`` beyond the truncation, kept it up to max_width / 2 past the surface band)."""
    from graspfactory.models.vgn.model import grasp_centre_mask

    g = box_record.tsdf
    c = build_vgn("full").config
    vs = g.voxel_size

    def at(mask, p):
        return bool(mask[tuple(np.floor((np.asarray(p) - g.origin) / vs).astype(int))])

    new, old = grasp_centre_mask(g, c), grasp_centre_mask(g, c.replace(reach_out=1.0))
    for p in ([0.15, 0.15, 0.05], [0.15, 0.15, 0.03], [0.15, 0.15, 0.065]):  # 1 and 3 cm inside, 5 mm above the top
        assert at(new, p) and at(old, p), p
    for p in ([0.15, 0.15, 0.085], [0.15, 0.15, 0.095]):  # 2.5 and 3.5 cm above the top: air
        assert not at(new, p) and at(old, p), p
    assert not at(new, [0.15 + 0.025 + 0.025, 0.15, 0.03])  # 2.5 cm beside its side face
    vgn = grasp_centre_mask(g, c.replace(mask="vgn"))  # the paper's mask, for VGN's TCP: the air in front
    assert at(vgn, [0.15, 0.15, 0.075]) and not at(vgn, [0.15, 0.15, 0.03])


def test_air_negatives_are_clear_air_near_the_scene(box_record):
    m = build_vgn("lite")
    s = m.make_sample(box_record, sample_rng(0, 0, 0), train=False)  # no turn or shift: the box stays where it is
    n_air = m.config.air_negatives
    v = s["valid"] > 0
    k = int(v.sum())
    air = s["index"][k - n_air:k]
    from graspfactory.factory.testing.scenes import BoxSpec, box_signed_distance
    from graspfactory.models.vgn.model import reach

    assert np.all(s["label"][k - n_air:k] == 0)
    assert len({tuple(a) for a in air}) == n_air  # distinct voxels, none of them a labelled one
    assert not {tuple(a) for a in air} & {tuple(a) for a in s["index"][:k - n_air]}
    # clear air (3 cm+ in front of every surface) or out of the hand's reach of the box: nothing between the fingers
    vs = box_record.tsdf.voxel_size
    centres = box_record.tsdf.origin + (air + 0.5) * vs
    enc = s["tsdf"][0][tuple(air.T)]
    far = box_signed_distance(centres, BoxSpec()) > reach("franka") - vs
    assert np.all(enc > 0.5) and np.all((enc >= 0.99) | far)
    assert np.all(centres[:, 2] < 0.06 + 0.015 + 0.04 + 0.01)  # near the scene: within the mask's reach
    with pytest.raises(ValueError, match="air_negatives"):
        build_vgn({"preset": "lite", "air_negatives": 48})


def test_decoding_drops_grasps_with_nothing_between_the_fingers(three_box_record):
    """The labelled grasps hold box voxels between the fingers; the same grasps 5 cm higher none. A quality peak 4 cm
    above a box, which the old mask (``reach_out`` beyond the truncation) lets through, is dropped by the check."""
    from graspfactory.models.vgn.model import between_fingers_counts

    rec = three_box_record
    g = rec.labels.grasps
    assert np.all(between_fingers_counts(rec.tsdf, g.position, g.quat_xyzw, "franka") > 0)
    assert np.all(between_fingers_counts(rec.tsdf, g.position + [0, 0, 0.05], g.quat_xyzw, "franka") == 0)
    m = build_vgn("full")
    vs, R = rec.tsdf.voxel_size, rec.tsdf.resolution
    q = np.zeros((R, R, R), np.float32)
    i, j, k = np.floor((g.position[0] + [0, 0, 0.04] - rec.tsdf.origin) / vs).astype(int)
    q[i - 2:i + 3, j - 2:j + 3, k - 2:k + 3] = 1.0
    rot = np.broadcast_to(np.asarray(g.quat_xyzw[0], np.float32)[:, None, None, None], (4, R, R, R))  # top-down
    old = m.config.replace(reach_out=1.0)
    assert len(decode(q, rot, np.full_like(q, 4.0), rec.tsdf, old.replace(min_between=0))) == 1  # in the air
    assert len(decode(q, rot, np.full_like(q, 4.0), rec.tsdf, old)) == 0


def test_the_table_is_no_object_to_the_check(box_record):
    """Grasps on the bare table, 10 cm from the box, approach tilted 0.2 rad: the table's own surface band (the voxel
    centred 1.6 mm above z = 0 reaches 6.3 mm up) holds nothing between the fingers; the box's labels still do."""
    from graspfactory.factory.core.frames import frame_from_axes, matrix_to_quat
    from graspfactory.models.vgn.model import between_fingers_counts

    a = np.array([0.02, -0.21, -0.98]) / np.linalg.norm([0.02, -0.21, -0.98])
    x = np.array([-0.99, -0.15, 0.01])
    R = frame_from_axes(a, x - a * (x @ a))
    pos = np.array([[0.05, 0.05, 0.002], [0.25, 0.05, 0.002], [0.05, 0.25, 0.004]])
    q = np.repeat(matrix_to_quat(R[None]), len(pos), 0)
    assert between_fingers_counts(box_record.tsdf, pos, q, "franka").tolist() == [0, 0, 0]
    g = box_record.labels.grasps
    assert np.all(between_fingers_counts(box_record.tsdf, g.position[g.success], g.quat_xyzw[g.success], "franka") > 0)
