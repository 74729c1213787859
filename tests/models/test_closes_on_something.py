"""Issue 30, for every grasp model: trained above chance, its best-ranked proposals must close on something.

Each family trains with the one trainer on synthetic box scenes (``factory.testing.scenes.synthetic_records``), then
on unseen ones its best-scored grasp (and most of its ten best) must hold an object between the fingers — on what
the observation saw (``models.closing``, what ``predict`` reports in ``Predictions.stats``) and on the true boxes.
The fast default suite checks this after the one-batch overfits (VGN: ``test_vgn.py``; SGSIN: ``test_sgsin.py``);
these train on many scenes and take minutes each (slow). VGN's own test on rendered boxes and clutter removal is
``test_vgn_clutter.py``.

The thresholds are off, so the decoders also emit what the model itself scores as no grasp (the table around the
boxes: image peaks at scores 0.004–0.08, VGN voxels at the grid's edge at ≤ 0.002, contact models' table points);
every family's ``predict`` drops those whose pads hold nothing observed (``closing_points``, ``models.closing``),
which is what this asserts, and the true boxes must agree (docs/MODELS.md, "VGN closed on air (issue 30)").
"""

from __future__ import annotations

import numpy as np
import pytest

from graspfactory.factory.testing.scenes import synthetic_records
from graspfactory.models.base import Observation, Predictions

CGN_TINY = {"num_points": 1024, "sa_npoints": [256, 64, 16], "topk_confidence": 128}
FAMILIES = [  # (model, config, steps, the threshold key set to 0 so that every family ranks ten proposals)
    ("vgn", "lite", 600, "quality_threshold"),
    ("grconvnet", "lite", 300, "peak_threshold"),
    ("transcnn", "lite", 300, "peak_threshold"),
    ("contact_graspnet", {"preset": "lite", **CGN_TINY}, 300, "score_threshold"),
    ("cgt", {"preset": "lite", "num_points": 1024}, 300, "score_threshold"),
    ("sgsin", {"preset": "lite", "num_points": 1024}, 300, ""),
]


@pytest.mark.slow
@pytest.mark.parametrize("name,config,steps,threshold", FAMILIES, ids=[f[0] for f in FAMILIES])
def test_trained_model_does_not_close_on_air(name, config, steps, threshold, tmp_path, between_fingers):
    from graspfactory.models.trainer import load_model, train

    cloud = name in ("contact_graspnet", "cgt", "sgsin")  # a tilted camera shows them the boxes' sides
    recs = synthetic_records(40, seed=11, tilt=0.4 if cloud else 0.0)
    res = train(name, recs[:32], tmp_path / "run", config=config, steps=steps, progress=False)
    assert np.isfinite(res.last_metrics["loss"])
    m, _ = load_model(tmp_path / "run")
    if threshold:
        m.config = m.config.replace(**{threshold: -1e9 if threshold == "peak_threshold" else 0.0})
    tops, shares = [], []
    for r in recs[32:]:
        g = m.predict(Observation.from_record(r)).grasps
        seen, true = between_fingers(Predictions(grasps=g.take(np.arange(min(10, len(g))))), r)
        # predict's own check (``closing_points``): no proposal without observed object points between the pads
        assert seen.closing == seen.proposals, seen
        tops.append(bool(seen.top) and bool(true.top))
        shares.append(true.share)
    assert np.mean(tops) >= 0.75 and np.mean(shares) >= 0.6, (tops, shares)
