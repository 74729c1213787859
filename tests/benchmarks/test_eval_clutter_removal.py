"""clutter_removal in MuJoCo on scenes built in code: the oracle clears one box in one attempt; two consecutive
failures end a round; rounds are deterministic per (seed, round)."""

import pathlib

import numpy as np
import pytest

from graspfactory.benchmarks.evaluators.clutter_removal import (
    ClutterRemovalParams,
    RoundSetup,
    clutter_round,
    physics_of,
    round_task,
)
from graspfactory.factory.core.frames import matrix_to_quat
from graspfactory.factory.testing.labelers import TOP_DOWN, box_asset, make_state, resting
from graspfactory.labelers.gripper import preset
from graspfactory.models.base import GraspPredictions, Predictions
from graspfactory.models.registry import build_model

ROOT = pathlib.Path(__file__).resolve().parents[2]


SPEC = """
version: 1
name: clutter-test
seed: 0
scenes: 1
workspace: {size: [0.3, 0.3, 0.3], table_size: [0.6, 0.6], below_table: 0.05}
objects:
  sources:
    - {type: primitives, set: random, shapes: [box, cylinder, sphere], count: 8, seed: 0}
  count: 3
  size: {uniform: [0.04, 0.07]}
  density: 500.0
  friction: 1.0
  split: all
  decomposition: {method: convex_hull}
layout:
  type: pile
  drop_area: [0.1, 0.1]
  drop_height: 0.15
  settle: {lin_tol: 0.005, ang_tol: 0.05, max_steps: 2000, timestep: 0.002}
camera:
  width: 160
  height: 120
  fx: 135.0
  fy: 135.0
  views: 2
  placement: {type: cap, radius: 0.6, theta: {uniform: [0.0, 0.7854]}, phi: {uniform: [0.0, 6.2832]}}
  noise: none
  renderer: mujoco
tsdf: {resolution: 40, truncation_voxels: 4}
cloud: {view_voxel: 0.005, fused_voxel: 0.003, normal_radius: 0.01, max_points: 4096}
gripper: franka
labels:
  grasps:
    sampler: {type: surface_normal, points: 20, yaws: 6}
    collision: true
    force_closure: {mu: [0.2, 0.4, 0.6, 0.8, 1.0, 1.2]}
    physics: {lift: 0.1, shake: false}
"""


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    from graspfactory.factory.spec import load_spec

    p = tmp_path_factory.mktemp("spec") / "clutter-test.yaml"
    p.write_text(SPEC)
    return load_spec(p)


class AirGrasps:
    """A model that always proposes one top-down grasp 12 cm beside the scene (closes on nothing)."""

    name = "air"
    uses_ground_truth = False

    def predict(self, obs):
        p = np.array([[0.15 + 0.12, 0.15, 0.02]], np.float32)
        return Predictions(grasps=GraspPredictions(position=p, quat_xyzw=matrix_to_quat(TOP_DOWN[None]).astype(np.float32),
                                                   width=np.array([0.04], np.float32), score=np.ones(1, np.float32)))


def _setup(spec, model, **kw):
    return RoundSetup(spec=spec, library=None, model=model, gripper=preset("franka"), physics=physics_of(spec),
                      params=ClutterRemovalParams(**kw), seed=0)


def _one_box():
    a = box_asset((0.04, 0.04, 0.04), friction=1.0)
    return make_state([(a, resting(a, 0.15, 0.15))])


def test_oracle_clears_one_box_in_one_attempt(spec):
    attempts, row = clutter_round(_setup(spec, build_model("oracle")), _one_box(), np.random.default_rng(0))
    assert row["end"] == "cleared" and row["attempts"] == 1 and row["removed"] == 1
    assert row["gsr"] == 1.0 and row["dr"] == 1.0
    a = attempts[0]
    assert a["success"] and a["outcome_name"] == "SUCCESS" and a["objects_left"] == 0
    assert a["object_removed"] == "test/box"
    assert len(row["depth"]) == row["depth_shape"][0] * row["depth_shape"][1] > 0  # the first observation


def test_two_consecutive_failures_end_a_round(spec):
    attempts, row = clutter_round(_setup(spec, AirGrasps()), _one_box(), np.random.default_rng(0))
    assert row["end"] == "failures" and row["attempts"] == 2 and row["removed"] == 0 and row["gsr"] == 0.0
    assert [a["outcome_name"] for a in attempts] == ["NO_CONTACT", "NO_CONTACT"]
    assert attempts[-1]["objects_left"] == 1  # the box is still there


def test_a_model_that_proposes_nothing_ends_the_round(spec):
    class Nothing:
        name = "nothing"

        def predict(self, obs):
            return Predictions()

    attempts, row = clutter_round(_setup(spec, Nothing()), _one_box(), np.random.default_rng(0))
    assert row["end"] == "no_grasp" and row["attempts"] == 0 and attempts == []


def test_rounds_are_deterministic_per_seed_and_round(spec):
    from graspfactory.factory.pipeline.generate import build_object_library

    lib = build_object_library(spec)
    s = RoundSetup(spec=spec, library=lib, model=build_model("antipodal"), gripper=preset("franka"),
                   physics=physics_of(spec), params=ClutterRemovalParams(objects=3), seed=3)
    a1, r1 = round_task(1, s)
    a2, r2 = round_task(1, s)
    assert a1 == a2 and r1["attempts"] == r2["attempts"] >= 1 and r1["objects"] >= 1


def test_evaluate_runs_rounds_on_the_executor_and_the_oracle_beats_random(spec):
    from graspfactory.benchmarks.evaluators import EVALUATORS, EvalContext
    from graspfactory.factory.executors import SerialExecutor
    from graspfactory.factory.pipeline.generate import build_object_library

    lib = build_object_library(spec)
    ev = EVALUATORS.get("clutter_removal")()
    out = {}
    for name in ("oracle", "random"):
        ctx = EvalContext(model=build_model(name), model_name=name, dataset=None, scene_spec=spec,
                          params=ClutterRemovalParams(rounds=2, objects=3), seed=0, rng=np.random.default_rng(0),
                          executor=SerialExecutor(), extra={"library": lib})
        res = ev.run(ctx)
        m = {v.metric: v.value for v in res.metrics}
        assert {"attempts", "rounds", "round_views"} <= set(res.raw)
        r = res.raw["rounds"]
        assert len(r) == 2 and m["dr"] == pytest.approx(r["removed"].sum() / r["objects"].sum())
        assert m["gsr"] == pytest.approx(res.raw["attempts"]["success"].mean() if len(res.raw["attempts"]) else 0.0)
        out[name] = m
    assert out["oracle"]["gsr"] >= out["random"]["gsr"] and out["oracle"]["dr"] >= out["random"]["dr"]
    assert out["oracle"]["dr"] > 0.5, out


# ------------------------------------------------------------------ the reused render / settle models change nothing

def _golden_path() -> pathlib.Path:
    """The attempts recorded under this MuJoCo release (physics differs between releases, so each has its own)."""
    import mujoco

    mm = ".".join(mujoco.__version__.split(".")[:2])
    return ROOT / "tests" / "benchmarks" / "golden" / f"clutter_removal_antipodal_2rounds.mujoco-{mm}.json"


def test_reused_models_give_the_attempts_table_recorded_before_and_of_the_reference_path(spec):
    """Rounds 0 and 1 (3 objects, seed 0) of the antipodal baseline: the shipped path (render and settle models
    reused per round) gives exactly the attempts of the per-attempt compile path (``reuse=False``) run now, and
    exactly those recorded under this MuJoCo release (``golden/…mujoco-X.Y.json``; ``GF_RECORD_GOLDEN=1`` records
    the file of a new release)."""
    import json
    import os

    from graspfactory.factory.pipeline.generate import build_object_library

    lib = build_object_library(spec)
    rows = {}
    for reuse in (True, False):
        s = RoundSetup(spec=spec, library=lib, model=build_model("antipodal"), gripper=preset("franka"),
                       physics=physics_of(spec), params=ClutterRemovalParams(objects=3), seed=0, reuse=reuse)
        rows[reuse] = [a for r in (0, 1) for a in round_task(r, s)[0]]
    assert rows[True] == rows[False]
    got = json.loads(json.dumps(rows[True], default=lambda o: o.item()))  # numpy scalars -> Python, as recorded
    path = _golden_path()
    if os.environ.get("GF_RECORD_GOLDEN") == "1":
        note = ("clutter_removal attempts of the antipodal baseline on tests/benchmarks/test_eval_clutter_removal.py's "
                f"SPEC, rounds 0 and 1, 3 objects, seed 0, recorded with GF_RECORD_GOLDEN=1 ({path.name})")
        path.write_text(json.dumps({"note": note, "attempts": got}, indent=1) + "\n")
    if not path.exists():
        pytest.skip(f"no attempts recorded under this MuJoCo release ({path.name}); the reused and per-attempt paths "
                    "agree (asserted above); record with GF_RECORD_GOLDEN=1")
    golden = json.loads(path.read_text())["attempts"]
    assert got == golden
    # a held grasp that removes an object is among them (under 4.2 the file also holds collisions on approach)
    assert "SUCCESS" in {a["outcome_name"] for a in golden} and len(golden) >= 5


def _three_objects(spec):
    from graspfactory.factory.core.rng import stream_rng
    from graspfactory.factory.pipeline.generate import build_object_library
    from graspfactory.factory.scene import build_scene

    rng = stream_rng(0, "eval", 0)
    o = spec.objects
    return build_scene(spec, build_object_library(spec).sample(rng, 3, o.size, o.density, o.friction,
                                                               scale_dist=o.scale), rng)


def test_round_renderer_equals_a_freshly_compiled_render_after_a_removal(spec):
    import dataclasses

    from graspfactory.factory.render import render_views
    from graspfactory.factory.scene.rounds import RoundRenderer

    state = _three_objects(spec)
    rr = RoundRenderer(spec, state)
    assert rr.usable
    full = rr.render_views(state, np.arange(3), np.random.default_rng(5))
    ref = render_views(spec, state, np.random.default_rng(5))
    assert np.array_equal(full.depth, ref.depth) and np.array_equal(full.mask, ref.mask)
    assert np.array_equal(full.T_world_cam, ref.T_world_cam)
    # object 1 taken away, object 2 moved 3 cm: now index 1 of the state
    T = state.T_world_obj[[0, 2]].copy()
    T[1, 0, 3] += 0.03
    sub = dataclasses.replace(state, assets=(state.assets[0], state.assets[2]), T_world_obj=T)
    got = rr.render_views(sub, np.array([0, 2]), np.random.default_rng(6))
    ref = render_views(spec, sub, np.random.default_rng(6))
    assert np.array_equal(got.depth, ref.depth) and np.array_equal(got.mask, ref.mask)
    assert set(np.unique(got.mask).tolist()) <= {-2, -1, 0, 1} and (got.mask == 1).any()


def test_settle_models_reused_at_new_poses_equal_a_fresh_compile(spec):
    import dataclasses

    from graspfactory.factory.scene import scene_model_from_state
    from graspfactory.factory.scene.rounds import SettleModels

    state = _three_objects(spec)
    models = SettleModels()
    first = models.get(state, (0, 1, 2), 0.002)
    T = state.T_world_obj.copy()
    c, s = np.cos(0.7), np.sin(0.7)
    T[0, :3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ T[0, :3, :3]
    T[2, :3, 3] += [0.02, -0.01, 0.005]
    moved = dataclasses.replace(state, T_world_obj=T)
    again = models.get(moved, (0, 1, 2), 0.002)
    assert again is first  # nothing recompiled
    fresh = scene_model_from_state(moved, timestep=0.002)
    names = [n for n in dir(fresh.model) if not n.startswith("_") and isinstance(getattr(fresh.model, n), np.ndarray)]
    assert len(names) > 100
    diff = [n for n in names if not np.array_equal(getattr(again.model, n), getattr(fresh.model, n), equal_nan=True)]
    assert diff == []
    for f in ("qpos", "qvel", "xpos", "xquat"):
        assert np.array_equal(getattr(again.data, f), getattr(fresh.data, f)), f
