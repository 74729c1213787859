"""pad_contact_ap / suction_ap / contact_coverage / rectangle on a 4 cm box built in code, with hand-computed answers."""

import numpy as np
import pytest

from graspfactory.benchmarks.evaluators import EVALUATORS, EvalContext, evaluate_cell
from graspfactory.benchmarks.evaluators._judge import GRASPNET_MU, SceneJudge
from graspfactory.benchmarks.evaluators.pad_contact_ap import PadContactAPParams, score_view
from graspfactory.benchmarks.evaluators.rectangle import RectangleParams, project_grasps, rectangle_correct
from graspfactory.factory.core.frames import matrix_to_quat
from graspfactory.factory.testing.labelers import TOP_DOWN, box_asset, make_record, make_state, resting
from graspfactory.labelers.gripper import preset
from graspfactory.models.base import GraspPredictions
from graspfactory.models.registry import build_model

B = 0.04  # box edge, m
C = 0.15  # box centre x, y


@pytest.fixture(scope="module")
def box_state():
    a = box_asset((B, B, B), friction=1.0)
    return make_state([(a, resting(a, C, C))])


@pytest.fixture(scope="module")
def judge(box_state):
    return SceneJudge(box_state, preset("franka"))


def _rot_z(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _judge(judge, pos, R, width):
    return judge.grasps(np.atleast_2d(pos), matrix_to_quat(np.asarray(R)[None]), np.atleast_1d(width))


def test_centred_grasp_across_the_box_is_right_at_every_mu(judge):
    j = _judge(judge, [C, C, B / 2], TOP_DOWN, B)
    assert not j.collision[0] and not j.empty[0] and j.mu_star[0] == pytest.approx(0.0, abs=1e-6)
    assert all(j.correct(m)[0] for m in GRASPNET_MU)


def test_off_axis_grasp_is_right_only_at_high_mu(judge):
    # closing axis turned 40° about the vertical: the pads meet the ±x faces at ~40° to their normals
    R = _rot_z(np.deg2rad(40.0)) @ TOP_DOWN
    j = _judge(judge, [C, C, B / 2], R, 0.06)
    assert not j.collision[0] and not j.empty[0]
    ok = [bool(j.correct(m)[0]) for m in GRASPNET_MU]
    assert ok[:2] == [False, False] and ok[-1] is True, (j.mu_star, ok)
    assert ok == sorted(ok)  # once right, right at every larger μ
    assert 0.4 < j.mu_star[0] <= 1.2


def test_grasp_through_the_wall_and_into_the_table_collide(judge):
    # opening 2 cm on a 4 cm box: the fingers come down through the box walls
    assert _judge(judge, [C, C, B / 2], TOP_DOWN, 0.02).collision[0]
    # centred on the +x wall: the left finger passes through the box
    assert _judge(judge, [C + B / 2, C, B / 2], TOP_DOWN, B).collision[0]
    # too low: the fingertips go into the table
    assert _judge(judge, [C, C, 0.002], TOP_DOWN, B).collision[0]
    # a grasp in the air beside the box is not a collision but empty (wrong at every μ)
    j = _judge(judge, [C + 0.12, C, B / 2], TOP_DOWN, B)
    assert not j.collision[0] and j.empty[0] and not j.correct(1.2)[0]


def test_score_view_ranks_nms_and_ap(judge):
    good = (np.array([C, C, B / 2]), TOP_DOWN)
    bad = (np.array([C + 0.12, C, B / 2]), TOP_DOWN)  # empty
    # same centre, closing turned 90° (so NMS keeps it) and opened 2 cm only: the fingers go through the walls
    wall = (np.array([C, C, B / 2]), _rot_z(np.pi / 2) @ TOP_DOWN)
    dup = (np.array([C + 0.001, C, B / 2]), TOP_DOWN)  # suppressed by NMS (1 mm, 0° from `good`)
    items = [good, bad, wall, dup]
    g = GraspPredictions(position=np.array([p for p, _ in items], np.float32),
                         quat_xyzw=matrix_to_quat(np.stack([R for _, R in items])).astype(np.float32),
                         width=np.array([B, B, 0.02, B], np.float32), score=np.array([0.9, 0.8, 0.7, 0.6], np.float32))
    p = PadContactAPParams(top_k=5)
    vs = score_view(judge, g, p)
    assert vs.n_after_nms == 3 and len(vs.ranked) == 3
    # ranked right, wrong, wrong; precision@1..5 = 1, 1/2, 1/3, 1/4, 1/5 at every μ
    expect = np.array([1, 1 / 2, 1 / 3, 1 / 4, 1 / 5])
    assert np.allclose(vs.accuracy, expect[:, None])
    assert vs.ranked["collision"].tolist() == [False, False, True]
    assert vs.ranked["empty"].tolist() == [False, True, False]


def _ctx(name, model, records, params=None, spec=None):
    cls = EVALUATORS.get(name)
    return cls(), EvalContext(model=model, model_name=getattr(model, "name", "m"), dataset=records, scene_spec=spec,
                              params=params or cls.Params(), seed=0, rng=np.random.default_rng(0), executor=None)


def test_oracle_bounds_graspnet_ap_and_suction_ap_from_above(box_state):
    rec = make_record(box_state, cloud_points=1500)
    scores = {}
    for name in ("oracle", "antipodal", "random"):
        ev, ctx = _ctx("pad_contact_ap", build_model(name), [rec], PadContactAPParams(top_k=10))
        res = evaluate_cell(ev, ctx)
        m = {v.metric: v.value for v in res.metrics if v.split == "all"}
        scores[name] = m["ap"]
        assert {"views", "ranked", "precision_at_k"} <= set(res.raw)
    # a lone box: the oracle's top-10 labelled grasps all hold (AP 1 up to its first wrong), random ones rarely do
    assert scores["oracle"] > 0.9, scores
    assert scores["oracle"] >= scores["antipodal"] >= scores["random"], scores
    for name in ("suction_ap", "suction_cup_ap"):  # suctionnetAPI's judge, and the labelers' cup model
        ev, ctx = _ctx(name, build_model("oracle"), [rec])
        res = evaluate_cell(ev, ctx)
        m = {v.metric: v.value for v in res.metrics if v.split == "all"}
        r = res.raw["ranked"]
        # one 4 cm box: 2 cm NMS leaves n ≤ 10 points (SuctionNet also keeps ≤ 10 per object); every one the oracle
        # proposes seals with a wrench score ≥ 0.2, so AP_0.2 = mean over k of min(k, n)/k exactly
        n = len(r)
        assert 3 <= n <= 10 and (r["quality"] >= 0.2).all() and not r["collision"].any(), (name, r)
        assert m[f"{name}_0.2"] == pytest.approx((n + sum(n / k for k in range(n + 1, 51))) / 50)
        ev, ctx = _ctx(name, build_model("random"), [rec])
        assert {v.metric: v.value for v in evaluate_cell(ev, ctx).metrics}[name] <= m[name]


def test_contact_coverage_of_the_oracle(box_state):
    import dataclasses

    from graspfactory.factory.testing.labelers import make_record as mr
    from graspfactory.labelers import run_labels
    from graspfactory.models.baselines.oracle import OracleConfig, oracle_labels_spec

    rec = mr(box_state, cloud_points=1500)
    labels = run_labels(oracle_labels_spec(OracleConfig(seed=1)), None, rec, np.random.default_rng(5))
    rec = dataclasses.replace(rec, labels=labels)
    ev, ctx = _ctx("contact_coverage", build_model("oracle"), [rec])
    m = {v.metric: v.value for v in evaluate_cell(ev, ctx).metrics}
    assert m["success"] == 1.0 and m["coverage"] > 0.5 and 0.5 < m["auc"] <= 1.0
    assert "test_loss" not in m  # baselines have nothing to learn


def test_rectangle_projection_and_match():
    from graspfactory.factory.core.payloads import GraspTable

    f, z = 500.0, 0.5
    K = np.array([[f, 0, 160], [0, f, 120], [0, 0, 1.0]])
    T_world_cam = np.eye(4)
    T_world_cam[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down from z = 0.5
    T_world_cam[:3, 3] = [0, 0, z]
    t = GraspTable(position=np.zeros((1, 3), np.float32), quat_xyzw=matrix_to_quat(TOP_DOWN[None]).astype(np.float32),
                   width=np.array([0.04], np.float32), object_index=np.zeros(1, np.int16), collision=np.zeros(1, bool),
                   min_mu=np.zeros(1, np.float32), physics=np.zeros(1, np.uint8), sampler=np.zeros(1, np.uint8),
                   contacts=np.zeros((1, 2, 3), np.float32), success=np.ones(1, bool))
    gt = project_grasps(t, K, T_world_cam, (320, 240), max_approach=np.deg2rad(30), jaw_size=0.02)
    assert len(gt) == 1 and np.allclose(gt.center[0], [160, 120])
    assert gt.width[0] == pytest.approx(f * 0.04 / z) and gt.length[0] == pytest.approx(f * 0.02 / z)
    assert gt.angle[0] == pytest.approx(0.0, abs=1e-9)  # world x = image u
    ok, iou = rectangle_correct(gt.center[0], 0.0, gt.width[0], gt.length[0], gt)
    assert ok and iou == pytest.approx(1.0)
    # a half-turned rectangle is the same grasp; a 60° one is not, whatever its overlap
    assert rectangle_correct(gt.center[0], np.deg2rad(89.9), gt.width[0], gt.width[0], gt,
                             max_angle=np.deg2rad(30))[0] is False
    assert rectangle_correct(gt.center[0], np.deg2rad(60.0), gt.width[0], gt.length[0], gt)[0] is False
    assert rectangle_correct(gt.center[0], np.pi / 2 - 1e-9, gt.length[0], gt.width[0], gt)[0] is False
    sq = project_grasps(t, K, T_world_cam, (320, 240), max_approach=np.deg2rad(30), jaw_size=0.04)
    assert rectangle_correct(sq.center[0], np.deg2rad(-89.0), sq.width[0], sq.length[0], sq,
                             max_angle=np.deg2rad(30))[0] is False  # 89° off: outside 30°
    t2 = t.take(np.array([0, 0]))
    R80 = _rot_z(np.deg2rad(89.0)) @ TOP_DOWN
    t2 = GraspTable(**{**{k: getattr(t2, k) for k in ("position", "width", "object_index", "collision", "min_mu",
                                                           "physics", "sampler", "contacts", "success")},
                       "quat_xyzw": matrix_to_quat(np.stack([R80, R80])).astype(np.float32)})
    g89 = project_grasps(t2, K, T_world_cam, (320, 240), max_approach=np.deg2rad(30), jaw_size=0.04)
    # world +89° about z seen from above with v down is −89° on screen; a −89° and a +89° rectangle are 2° apart
    assert abs(abs(np.rad2deg(g89.angle[0])) - 89.0) < 1e-4
    assert rectangle_correct(g89.center[0], -g89.angle[0], g89.width[0], g89.length[0], g89)[0] is True
    assert RectangleParams().iou == 0.25


def _fixed_grasp_model(pos, R, width):
    """A model that always proposes the one given grasp (score 1)."""

    class Fixed:
        name = "fixed"
        uses_ground_truth = False
        trainable = False

        def predict(self, obs):
            from graspfactory.models.base import Predictions

            return Predictions(grasps=GraspPredictions(position=np.asarray([pos], np.float32),
                                                       quat_xyzw=matrix_to_quat(np.asarray(R)[None]).astype(np.float32),
                                                       width=np.array([width], np.float32),
                                                       score=np.ones(1, np.float32)))

    return Fixed()


def test_contact_coverage_judges_at_the_labels_friction(box_state, judge):
    """success_mu: pair (the default) = max(gripper, object friction) = 1.0 on this box; a number fixes it. A grasp
    whose closing line is 30° off the face normals needs μ* = tan 30° ≈ 0.577: held at the pair μ, not at 0.4."""
    import dataclasses
    import types

    from graspfactory.labelers.spec import ForceClosureSpec, GraspLabelsSpec, LabelsSpec

    R = _rot_z(np.deg2rad(30.0)) @ TOP_DOWN
    pos = np.array([C, C, B / 2])
    j = _judge(judge, pos, R, 0.06)
    assert j.mu_star[0] == pytest.approx(np.tan(np.deg2rad(30.0)), abs=0.02)
    pair = LabelsSpec(grasps=GraspLabelsSpec(force_closure=ForceClosureSpec(success_mu=None)))
    fixed = LabelsSpec(grasps=GraspLabelsSpec(force_closure=ForceClosureSpec(success_mu=0.4)))
    assert judge.success_mu(pair, np.array([0, -1])).tolist() == [1.0, 0.0]  # no object: the gripper's own (0)
    assert judge.success_mu(fixed, np.array([0, -1])).tolist() == [0.4, 0.4]
    assert judge.success_mu(None, np.array([0])).tolist() == [1.0]  # no labels section: the labelers' default
    rec = make_record(box_state, cloud_points=500)
    from graspfactory.factory.core.payloads import GraspTable

    gt = GraspTable(position=pos[None].astype(np.float32), quat_xyzw=matrix_to_quat(TOP_DOWN[None]).astype(np.float32),
                    width=np.array([B], np.float32), object_index=np.zeros(1, np.int16), collision=np.zeros(1, bool),
                    min_mu=np.zeros(1, np.float32), physics=np.zeros(1, np.uint8), sampler=np.zeros(1, np.uint8),
                    contacts=np.zeros((1, 2, 3), np.float32), success=np.ones(1, bool))
    rec = dataclasses.replace(rec, labels=dataclasses.replace(rec.labels, grasps=gt))
    out = {}
    for name, labels in (("pair", pair), ("fixed", fixed)):
        spec = types.SimpleNamespace(labels=labels, gripper=preset("franka"))
        ev, ctx = _ctx("contact_coverage", _fixed_grasp_model(pos, R, 0.06), [rec], spec=spec)
        res = evaluate_cell(ev, ctx)
        out[name] = {v.metric: v.value for v in res.metrics}
        assert res.raw["predictions"]["success_mu"].tolist() == [1.0 if name == "pair" else 0.4]
    # the one prediction covers the one positive (same centre) either way; it succeeds only at the pair friction
    assert out["pair"]["success"] == 1.0 and out["fixed"]["success"] == 0.0
    assert out["pair"]["coverage"] == out["fixed"]["coverage"] == 1.0
    assert out["pair"]["auc"] == pytest.approx(1.0) and out["fixed"]["auc"] == 0.0
