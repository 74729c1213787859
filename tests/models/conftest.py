"""Fixtures of the model tests: tiny scenes with analytic answers, built in code (no renderer, no physics).

All scenes come from :func:`graspfactory.factory.testing.scenes.synthetic_scene` (boxes on the table plane z = 0 in a
0.3 m workspace):

* TSDF: the exact signed distance of (boxes ∪ table slab) at voxel centres / truncation, clipped to
  [−1, 1]; weight 0 deeper than the truncation inside solids (as fusion leaves them).
* one depth view from a camera 0.55 m above the workspace centre looking straight down (OpenCV frame,
  x_cam = x_world, y_cam = −y_world), 160 × 120 px, f = 200 px, by exact ray/box/plane intersection;
  mask and RGB (box k coloured, table grey).
* the fused cloud (= view 0) with analytic outward normals; suction labels and per-point labels
  aligned with the cloud.
* grasps (``factory.testing.scenes.box_face_grasps``) in the project grasp frame built with
  ``factory.core.frames.frame_from_axes``: top-down positives 1 cm below the top face closing across the
  narrower side, a side grasp at mid height, and negatives (too wide / in free space).

Fixtures (function-scoped unless noted; records are immutable so sharing is safe):

``box_record``        one 5 × 3 × 6 cm box at the workspace centre (session).
``tilted_record``     the same box seen by a camera tilted 0.5 rad (sides and finger contacts visible) (session).
``three_box_record``  three boxes with one top-down grasp each and a fourth with a side grasp (session).
``tiny_records``      4 random scenes of 1–3 boxes, seeded (session).
``tiny_store``        ``tiny_records`` written with ``factory.store.write_records``; its URL (session).
``make_scene``        the ``synthetic_scene`` function itself, for custom scenes.
``overfit``           Adam on one fixed batch (see :func:`_overfit`).
``no_gradient``       names of the parameters one loss step leaves without a finite gradient.
``round_trip``        a model rebuilt from its saved config + state dict (``torch.save`` / ``weights_only`` load).
``unseen_hits``       train a model on synthetic scenes, score its best grasp on unseen ones (slow tests).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from graspfactory.factory.testing.scenes import (
    BoxSpec,
    synthetic_library,
    synthetic_records,
    synthetic_scene,
    three_box_scene,
)


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)
    yield


@pytest.fixture(scope="session")
def box_record():
    return synthetic_scene([BoxSpec()])


@pytest.fixture(scope="session")
def tilted_record():
    return synthetic_scene([BoxSpec()], tilt=0.5)


@pytest.fixture(scope="session")
def three_box_record():
    """See :func:`~graspfactory.factory.testing.scenes.three_box_scene`: four boxes, four well-separated known grasps."""
    return three_box_scene()


@pytest.fixture(scope="session")
def tiny_records():
    return synthetic_records(4, seed=3)


@pytest.fixture(scope="session")
def tiny_store(tiny_records, tmp_path_factory):
    store = pytest.importorskip("graspfactory.factory.store")
    url = str(tmp_path_factory.mktemp("models-store") / "tiny.zarr")
    store.write_records(url, tiny_records, spec_dict={"name": "models-tests", "version": 1},
                        library_assets=synthetic_library(tiny_records), overwrite=True)
    return url


@pytest.fixture
def make_scene():
    return synthetic_scene


def _overfit(model, batch, *, steps: int = 200, lr: float = 3e-3, target: float = 0.1) -> tuple[float, float, int]:
    """Adam on one fixed batch until loss ≤ target · initial loss or ``steps``; returns (first, last, steps)."""
    torch.manual_seed(0)
    model.train()
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=lr)
    first = last = None
    for i in range(steps):
        loss, _ = model.loss(model(batch), batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        last = float(loss.detach())
        first = last if first is None else first
        if last <= target * first:
            return first, last, i + 1
    return first, last, steps


@pytest.fixture
def overfit():
    """``overfit(model, batch, steps=200, lr=3e-3, target=0.1) -> (first_loss, last_loss, steps_used)``."""
    return _overfit


def _unseen_hits(name: str, run_dir, *, steps: int, scenes: int = 40, train_scenes: int = 32, seed: int = 11,
                 radius: float = 0.02) -> list[bool]:
    """Train ``name`` for ``steps`` on the first ``train_scenes`` of ``synthetic_records(scenes, seed)``;
    per unseen scene, whether the best prediction lies within ``radius`` of a true positive grasp."""
    from graspfactory.models.base import Observation
    from graspfactory.models.trainer import load_model, train

    recs = synthetic_records(scenes, seed=seed)
    train(name, recs[:train_scenes], run_dir, steps=steps, progress=False)
    m, _ = load_model(run_dir)
    hits = []
    for r in recs[train_scenes:]:
        p, g = m.predict(Observation.from_record(r)).grasps, r.labels.grasps
        pos = g.position[g.success]
        hits.append(len(p) > 0 and np.linalg.norm(pos - p.position[0], axis=1).min() < radius)
    return hits


@pytest.fixture
def unseen_hits():
    """``unseen_hits(name, run_dir, steps=...) -> [bool per unseen scene]`` (see :func:`_unseen_hits`)."""
    return _unseen_hits


def _no_gradient(model, record) -> list[str]:
    """Parameters without a finite gradient after one loss on ``model.make_sample(record)`` (train mode)."""
    from graspfactory.models.data import collate

    batch = collate([model.make_sample(record, np.random.default_rng(0), True)])
    loss, _ = model.loss(model(batch), batch)
    loss.backward()
    return [n for n, p in model.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]


@pytest.fixture
def no_gradient():
    """``no_gradient(model, record) -> [parameter names]`` (see :func:`_no_gradient`)."""
    return _no_gradient


@pytest.fixture
def round_trip(tmp_path):
    """``round_trip(model, build) -> build(saved config)`` with the saved state dict loaded."""
    def go(model, build):
        torch.save({"config": model.config.to_dict(), "state": model.state_dict()}, tmp_path / "m.pt")
        ck = torch.load(tmp_path / "m.pt", weights_only=True)
        m2 = build(ck["config"])
        m2.load_state_dict(ck["state"])
        return m2
    return go


def _between_fingers(pred, record, view: int = 0):
    """(observed, true) ``models.closing.ClosingStats`` of ``pred.grasps`` on ``record``: against what its observation
    saw (the stats ``models.precision.predict_with_plan(..., stats=True)`` attaches) and against the true object surfaces."""
    from graspfactory.models.base import Observation
    from graspfactory.models.closing import closing_stats, observed_points, true_points, with_closing_stats

    obs = Observation.from_record(record, view)
    seen = with_closing_stats(pred, obs).stats["between_fingers"]
    pts, src = observed_points(obs)
    observed = closing_stats(pred.grasps, pts, source=src)
    assert observed.to_dict() == seen  # one check, whichever way it is called
    return observed, closing_stats(pred.grasps, true_points(record.scene), source="true")


@pytest.fixture
def between_fingers():
    """``between_fingers(pred, record) -> (observed, true)`` ClosingStats (see :func:`_between_fingers`)."""
    return _between_fingers
