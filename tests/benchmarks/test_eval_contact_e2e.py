"""``contact_coverage``'s test loss with a real model (Contact-GraspNet, a tiny configuration): the loss the
evaluator reports equals ``model.loss`` on the same test samples computed here directly (eval mode, batch 1, the
samples ``make_sample(record, stream_rng(seed, "eval", 1, i), train=False)``), and a model briefly overfit to the
test scene reports a lower loss than the same model fresh. The curve metrics come out too, in [0, 1]."""

import numpy as np
import pytest
import torch

from graspfactory.benchmarks.evaluators import EVALUATORS, EvalContext, evaluate_cell
from graspfactory.benchmarks.evaluators.contact_coverage import ContactCoverageParams
from graspfactory.factory.core.rng import stream_rng
from graspfactory.factory.testing.scenes import BoxSpec, synthetic_scene
from graspfactory.models.contact_graspnet import build_contact_graspnet
from graspfactory.models.data import collate

TINY = {"num_points": 512, "sa_npoints": [128, 32, 8], "topk_confidence": 64,
        "conf_dropout": 0.0, "dir_dropout": 0.0, "width_dropout": 0.0}
SEED = 3


@pytest.fixture(scope="module")
def scenes():
    return [synthetic_scene([BoxSpec((0.05, 0.03, 0.06), (0.15, 0.15), 0.0)], index=0),
            synthetic_scene([BoxSpec((0.04, 0.03, 0.05), (0.12, 0.17), 0.7)], index=1)]


def _model():
    torch.manual_seed(0)
    return build_contact_graspnet(TINY)


def _evaluate(model, scenes):
    ctx = EvalContext(model=model, model_name="contact_graspnet", dataset=scenes, scene_spec=None,
                      params=ContactCoverageParams(max_grasps=50), seed=SEED, rng=np.random.default_rng(0),
                      executor=None)
    res = evaluate_cell(EVALUATORS.get("contact_coverage")(), ctx)
    return {v.metric: v.value for v in res.metrics}


def _direct_loss(model, scenes):
    model.eval()
    with torch.no_grad():
        losses = []
        for i, rec in enumerate(scenes):
            batch = collate([model.make_sample(rec, stream_rng(SEED, "eval", 1, i), False)])
            losses.append(float(model.loss(model(batch), batch)[0]))
    return float(np.mean(losses))


def test_reported_test_loss_is_model_loss_and_drops_after_overfitting(scenes):
    torch.set_num_threads(1)
    fresh = _model()
    m0 = _evaluate(fresh, scenes)
    assert m0["test_loss"] == pytest.approx(_direct_loss(fresh, scenes), rel=1e-6)
    assert 0.0 <= m0["auc"] <= 1.0 and 0.0 <= m0["coverage"] <= 1.0 and 0.0 <= m0["success"] <= 1.0

    trained = _model()  # the same initial weights, then Adam on the test samples themselves
    batch = collate([trained.make_sample(r, stream_rng(SEED, "eval", 1, i), False) for i, r in enumerate(scenes)])
    opt = torch.optim.Adam(trained.parameters(), lr=5e-3)
    trained.train()
    for _ in range(25):
        loss, _ = trained.loss(trained(batch), batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    m1 = _evaluate(trained, scenes)
    assert m1["test_loss"] == pytest.approx(_direct_loss(trained, scenes), rel=1e-6)
    assert m1["test_loss"] < 0.7 * m0["test_loss"], (m0, m1)
