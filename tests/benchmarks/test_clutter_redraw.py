"""clutter_removal survives a bad draw (issue 29): a round whose scene cannot be built is re-drawn from a
deterministic sub-stream (or skipped with its reason), the cell completes and its results count both; the same seed
re-draws the same replacement on one and two workers; a stored library's undecomposed objects are completed.

The "bad" object is a box without collision parts (a dataset's stored library holds parts only for the meshes its
scenes used): every draw holding it is refused before the drop."""

import dataclasses
import types

import numpy as np
import pytest

from graspfactory.benchmarks.evaluators.base import EVALUATORS, EvalContext
from graspfactory.benchmarks.evaluators.clutter_removal import (
    ClutterRemovalParams,
    RoundSetup,
    build_round,
    round_library,
    round_rng,
    run_rounds,
)
from graspfactory.factory.assets import ObjectLibrary
from graspfactory.factory.executors import SerialExecutor
from graspfactory.factory.testing.assets import box_asset
from graspfactory.labelers.gripper import preset
from graspfactory.models.base import GraspPredictions, Predictions

SPEC = """
version: 1
name: clutter-redraw
seed: 0
scenes: 1
workspace: {size: [0.3, 0.3, 0.3], table_size: [0.6, 0.6], below_table: 0.05}
objects:
  sources: [{type: primitives, set: blocks}]
  count: 2
  density: 500.0
  split: all
  decomposition: {method: convex_hull}
layout:
  type: pile
  drop_height: 0.1
  settle: {max_steps: 2000}
camera: {width: 64, height: 48, fx: 54.0, fy: 54.0, views: 1, placement: {type: cap, radius: 0.6}, noise: none}
tsdf: {resolution: 20, truncation_voxels: 4}
cloud: {max_points: 512}
gripper: franka
"""


class NoGrasp:
    """Proposes nothing: a round ends after its first observation (what is tested here is the build)."""

    name = "none"
    uses_ground_truth = False

    def predict(self, obs):
        z = np.zeros((0, 3), np.float32)
        return Predictions(grasps=GraspPredictions(position=z, quat_xyzw=np.zeros((0, 4), np.float32),
                                                   width=np.zeros(0, np.float32), score=np.zeros(0, np.float32)))


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    from graspfactory.factory.spec import load_spec

    p = tmp_path_factory.mktemp("spec") / "clutter-redraw.yaml"
    p.write_text(SPEC)
    return load_spec(p)


def _library():
    good = box_asset((0.04, 0.04, 0.04), name="good")
    bad = dataclasses.replace(box_asset((0.04, 0.04, 0.04), name="partless"), hulls=())
    return ObjectLibrary((good, bad))


def _setup(spec, **kw):
    p = ClutterRemovalParams(**{"rounds": 6, "objects": 2, "build_retries": 1, "max_redraws": 2, **kw})
    return RoundSetup(spec=spec, library=_library(), model=NoGrasp(), gripper=preset("franka"), physics=None,
                      params=p, seed=3, dataset_url="data/test.zarr")


def _expected_substream(setup, r):
    """Replays the draws: the first sub-stream whose first draw holds no part-less object (one draw each)."""
    o = setup.spec.objects
    for n in range(setup.params.max_redraws + 1):
        objs = setup.library.sample(round_rng(setup.seed, r, n), setup.params.objects, o.size, o.density, o.friction,
                                    scale_dist=o.scale)
        if all(a.hulls for a in objs):
            return n
    return None


def test_unbuildable_rounds_are_redrawn_or_skipped_and_the_cell_completes(spec):
    setup = _setup(spec)
    ctx = EvalContext(model=setup.model, model_name="none", dataset=None, scene_spec=spec, params=setup.params,
                      seed=setup.seed, rng=np.random.default_rng(0), executor=SerialExecutor(),
                      extra={"library": setup.library})
    res = EVALUATORS.get("clutter_removal")().run(dataclasses.replace(ctx, model=setup.model))
    rounds = res.raw["rounds"].set_index("round")
    want = {r: _expected_substream(setup, r) for r in range(6)}
    assert any(n for n in want.values())  # some rounds are re-drawn
    m = {v.metric: v.value for v in res.metrics}
    assert m["rounds_redrawn"] == sum(1 for n in want.values() if n)
    assert m["rounds_skipped"] == sum(1 for n in want.values() if n is None)
    for r, n in want.items():
        row = rounds.loc[r]
        if n is None:
            assert row["end"] == "skipped" and row["objects"] == 0
            assert "round %d (seed 3) skipped" % r in row["skipped"]
            assert (f"reproduce: graspfactory inspect TEST_DATASET --clutter-round {r} --seed 3 --objects 2 "
                    "--build-retries 1 --max-redraws 2") in row["skipped"]
        else:
            assert row["substream"] == n and row["redraws"] == n and row["end"] != "skipped"
            assert row["tried_objects"].count("test/good") == 2
        for why in row["redraw_reasons"]:  # each abandoned sub-stream names its objects and the cause
            assert "test/partless" in why and "no collision parts" in why
    placed = rounds[rounds["end"] != "skipped"]["objects"].sum()
    assert {v.metric: v.count for v in res.metrics}["dr"] == placed  # skipped rounds are left out of the metrics


def test_every_round_skipped_is_an_error_that_says_why(spec):
    setup = dataclasses.replace(_setup(spec, rounds=2, max_redraws=0),
                                library=ObjectLibrary((_library().assets[1],)))
    with pytest.raises(RuntimeError, match="every one of the 2 rounds was skipped.*no collision parts"):
        from graspfactory.benchmarks.evaluators.clutter_removal import summarise
        summarise(run_rounds(None, setup, 2))


def test_a_stored_library_without_parts_is_completed_for_the_rounds(spec, tmp_path):
    lib = _library()
    ds = types.SimpleNamespace(library=lib, url="x")
    done = round_library(types.SimpleNamespace(extra={}, dataset=ds, scene_spec=spec))
    assert all(a.hulls for a in done.assets) and done.assets[0].hulls is lib.assets[0].hulls
    b = build_round(dataclasses.replace(_setup(spec), library=done), 0)
    assert b.substream == 0 and b.state is not None and not b.redraws


@pytest.mark.ray
@pytest.mark.slow  # Ray start-up (~8 s) and two workers
def test_the_same_seed_redraws_the_same_replacement_on_one_and_two_workers(spec):
    pytest.importorskip("ray")
    import sys

    import ray.cloudpickle as cp

    from graspfactory.factory.executors.ray import RayExecutor

    setup = _setup(spec)
    serial = run_rounds(None, setup, 6)
    cp.register_pickle_by_value(sys.modules[__name__])  # NoGrasp travels to the workers by value
    ex = RayExecutor(workers=2)
    try:
        two = run_rounds(ex, setup, 6)
    finally:
        ex.close()
        cp.unregister_pickle_by_value(sys.modules[__name__])
    keys = ("round", "objects", "end", "substream", "redraws", "redraw_reasons", "skipped", "tried_objects",
            "object_ids", "T_world_obj")
    assert [{k: r.get(k) for k in keys} for r in two[1]] == [{k: r.get(k) for k in keys} for r in serial[1]]
    assert any(r["substream"] for r in serial[1])


def test_inspect_clutter_round_rebuilds_the_round_the_evaluator_builds(tmp_path, capsys):
    """`graspfactory inspect TEST_DATASET --clutter-round N --seed S --objects K` (the command every skip reason
    names) rebuilds round N from the dataset's stored spec and library: the same scene as the evaluator's."""
    import json
    import pathlib

    from graspfactory.factory.cli import main
    from graspfactory.factory.pipeline import build_object_library
    from graspfactory.factory.spec import SceneSpec, load_spec
    from graspfactory.factory.store import create_dataset, open_dataset

    quick = pathlib.Path(__file__).resolve().parents[2] / "scene_specs" / "quickstart.yaml"
    spec = load_spec(quick, [f"objects.cache_dir={tmp_path / 'cache'}", "scenes=1", "labels=null", "camera.views=1"])
    lib = build_object_library(spec)
    url = str(tmp_path / "t.zarr")
    create_dataset(url, spec=spec, provenance={}, library=lib)  # its spec and library are what a round needs
    assert main(["inspect", url, "--clutter-round", "1", "--seed", "2", "--objects", "2", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert (got["round"], got["seed"], got["substream"], got["skipped"]) == (1, 2, 0, "")
    assert got["command"] == f"graspfactory inspect {url} --clutter-round 1 --seed 2 --objects 2"
    ds = open_dataset(url)
    stored = SceneSpec.from_dict(ds.spec_dict)
    setup = RoundSetup(spec=stored, library=round_library(types.SimpleNamespace(extra={}, dataset=ds,
                                                                                 scene_spec=stored)),
                       model=None, gripper=None, physics=None, params=ClutterRemovalParams(objects=2), seed=2)
    b = build_round(setup, 1)
    assert got["placed"] == [a.asset_id for a in b.state.assets]
    np.testing.assert_allclose(got["T_world_obj"], np.round(b.state.T_world_obj, 5))
    assert main(["inspect", url, "--clutter-round", "1", "--seed", "2", "--objects", "2"]) == 0
    assert "built from sub-stream 0" in capsys.readouterr().out
