"""graspnet_ap (graspnetAPI's protocol and judge, labelers.graspnet_rule) on a 4 cm box built in code, hand-computed.

The comparison with graspnetAPI itself is the slow ``tests/reference/test_graspnet_reference.py``."""

import numpy as np
import pytest

from graspfactory.benchmarks.evaluators import EVALUATORS, EvalContext, evaluate_cell
from graspfactory.benchmarks.evaluators import graspnet_ap as gap
from graspfactory.factory.core.frames import matrix_to_quat
from graspfactory.factory.testing.labelers import TOP_DOWN, box_asset, make_record, make_state, resting
from graspfactory.labelers import graspnet_rule as gr
from graspfactory.labelers.gripper import preset
from graspfactory.models.base import GraspPredictions
from graspfactory.models.registry import build_model

pytest.importorskip("open3d")
pytest.importorskip("embreex")

B, C = 0.04, 0.15


@pytest.fixture(scope="module")
def box_state():
    a = box_asset((B, B, B), friction=1.0)
    return make_state([(a, resting(a, C, C))])


def _rot_z(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _preds(items, widths, scores):
    return GraspPredictions(position=np.array([p for p, _ in items], np.float32),
                            quat_xyzw=matrix_to_quat(np.stack([R for _, R in items])).astype(np.float32),
                            width=np.asarray(widths, np.float32), score=np.asarray(scores, np.float32))


def test_judge_on_the_box(box_state):
    g = preset("graspnet")
    scene = gr.GraspNetScene(box_state, contacts="mesh")
    items = [((C, C, 0.03), TOP_DOWN),                      # across the box: right at every μ (score 0.2)
             ((C, C, 0.03), _rot_z(np.deg2rad(40)) @ TOP_DOWN),  # 40° off the faces: tan 40° = 0.84 → 1.0
             ((C, C, 0.03), _rot_z(np.pi / 2) @ TOP_DOWN),  # 2 cm open across 4 cm: the fingers cut the box
             ((C + 0.12, C, 0.03), TOP_DOWN),               # beside the box: empty
             ((C, C, 0.004), TOP_DOWN)]                     # tips 6 mm under the table top: table points in a finger
    p = np.array([x for x, _ in items], float)
    R = np.stack([r for _, r in items])
    gg = gr.to_graspnet(p, R, np.array([B, 0.07, 0.02, B, B]), g)
    v = gr.judge_grasps(scene, gg, scene.assign(gg.t))
    assert v.collision.tolist() == [False, False, True, False, True]
    assert not v.empty[:2].any() and v.empty[3]  # (graspnetAPI also counts points between colliding fingers)
    assert v.score.tolist() == [0.2, 1.0, -1.0, -1.0, -1.0]
    sdf = gr.judge_grasps(gr.GraspNetScene(box_state), gg, scene.assign(gg.t))  # dex-net's SDF search: the same
    assert sdf.score.tolist() == v.score.tolist()


def test_list_handling_nms_top10_top50(box_state):
    scene = gr.GraspNetScene(box_state, contacts="mesh")
    g = preset("graspnet")
    # 22 grasps on the box: 11 closing directions 31° apart (NMS keeps them), each twice 1 mm apart (NMS drops the
    # lower-scored twin), then 10 per object survive
    p = np.array([[C + d, C, 0.03] for i in range(11) for d in (0.0, 0.001)])
    R = np.stack([_rot_z(np.deg2rad(31 * i)) @ TOP_DOWN for i in range(11) for _ in range(2)])
    s = np.linspace(1.0, 0.5, len(p))
    gg = gr.to_graspnet(p, R, np.full(len(p), B), g)
    sel, obj, n_nms = gap.select_grasps(scene, gg, s)
    assert n_nms == 11 and len(sel) == 10 and set(obj.tolist()) == {0}
    assert np.all(np.diff(s[sel]) < 0) and sel[0] == 0
    sel, _, _ = gap.select_grasps(scene, gg, s, top_k=4)
    assert len(sel) == 4  # the scene's 4th best score is the cut


def test_score_view_precision(box_state):
    scene = gr.GraspNetScene(box_state, contacts="mesh")
    good = ((C, C, 0.03), TOP_DOWN)
    bad = ((C + 0.12, C, 0.03), TOP_DOWN)
    turned = ((C, C, 0.03), _rot_z(np.deg2rad(40)) @ TOP_DOWN)
    vs = gap.score_view(scene, _preds([good, bad, turned], [B, B, 0.07], [0.9, 0.8, 0.7]),
                        gap.GraspNetAPParams(top_k=5, contacts="mesh"), preset("graspnet"))
    assert vs.ranked["gn_score"].tolist() == [0.2, -1.0, 1.0]
    # μ = 0.2 … 0.8: right, wrong, wrong → 1, 1/2, 1/3, 1/4, 1/5; μ >= 1.0: the third is right too
    lo = np.array([1, 1 / 2, 1 / 3, 1 / 4, 1 / 5])
    hi = np.array([1, 1 / 2, 2 / 3, 2 / 4, 2 / 5])
    np.testing.assert_allclose(vs.accuracy[:, :4], np.repeat(lo[:, None], 4, 1))
    np.testing.assert_allclose(vs.accuracy[:, 4:], np.repeat(hi[:, None], 2, 1))


def test_oracle_beats_random(box_state):
    rec = make_record(box_state, cloud_points=1500)
    out = {}
    for name in ("oracle", "random"):
        cls = EVALUATORS.get("graspnet_ap")
        ctx = EvalContext(model=build_model(name), model_name=name, dataset=[rec], scene_spec=None,
                          params=gap.GraspNetAPParams(top_k=10, contacts="mesh"), seed=0,
                          rng=np.random.default_rng(0), executor=None)
        res = evaluate_cell(cls(), ctx)
        out[name] = {v.metric: v.value for v in res.metrics if v.split == "all"}
        assert {"views", "ranked", "precision_at_k"} <= set(res.raw)
    assert out["oracle"]["ap"] > 0.5 and out["oracle"]["ap"] > out["random"]["ap"], out
    with pytest.raises(ValueError, match="contacts"):
        gr.GraspNetScene(box_state, contacts="rays")
