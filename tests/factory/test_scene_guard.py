"""The scene builder's guards (issue 29): objects that cannot be simulated are refused before the drop; a body
faster than the physical speed bound is a blow-up (not slow settling), re-drawn from a deterministic sub-stream and
noted by stage and object. Scenes are boxes built in code; the expected numbers are free-fall kinematics."""

import dataclasses
import math
import types

import numpy as np
import pytest

from graspfactory.factory.core.rng import stream_rng
from graspfactory.factory.scene import (
    SceneBuildError,
    SimulationBlowUp,
    UnsimulatableObject,
    build_scene,
    compile_scene,
    count_redraws,
    redraw_rng,
    scene_mjspec,
)
from graspfactory.factory.scene.pile import pile_scene
from graspfactory.factory.scene.redraw import build_with_redraws, parse_redraw
from graspfactory.factory.scene.settle import GRAVITY, finish_scene, settle, speed_bound
from graspfactory.factory.scene.spec import PileLayout, SettleSpec, WorkspaceSpec
from graspfactory.factory.scene.workspace import Workspace
from graspfactory.factory.testing.assets import box_asset

WS = Workspace(np.array([0.0, 0.0, -0.05]), np.array([0.3, 0.3, 0.25]), np.array([0.6, 0.6]))


def _boxes(n=3):
    return [box_asset((0.04, 0.04, 0.04), name=f"b{i}") for i in range(n)]


def _spec(**settle):
    return types.SimpleNamespace(layout=PileLayout(settle=SettleSpec(**settle)), workspace=WorkspaceSpec())


def test_speed_bound_is_twice_the_free_fall_speed_with_a_floor():
    assert speed_bound(0.5) == pytest.approx(2 * math.sqrt(2 * GRAVITY * 0.5))
    assert speed_bound(0.01) == 2.0 and speed_bound(-1.0) == 2.0


def test_an_object_without_collision_parts_is_refused_before_the_drop():
    a = _boxes()
    a[1] = dataclasses.replace(a[1], hulls=())
    with pytest.raises(UnsimulatableObject, match=r"candidate 1 \(test/b1\).*no collision parts") as e:
        build_scene(_spec(), a, np.random.default_rng(0))
    assert e.value.problems[0][:2] == (1, "test/b1")
    bad = dataclasses.replace(_boxes(1)[0], inertia=np.diag([1e-5, 1e-5, 3e-5]))  # 1 + 1 < 3: no rigid body
    with pytest.raises(UnsimulatableObject, match="triangle inequality"):
        build_scene(_spec(), [bad], np.random.default_rng(0))


def test_a_body_falling_through_the_table_is_caught_at_the_free_fall_bound():
    """Without the check above, a part-less object falls through the table: before the guard, it fell for the
    whole step cap (15 s: 147 m/s) and the scene 'did not settle'; now the settle stops at the first check where
    its speed g·t passes the bound of the scene."""
    a = _boxes()
    a[2] = dataclasses.replace(a[2], hulls=())
    sp = SettleSpec()
    with pytest.raises(SimulationBlowUp) as e:
        pile_scene(a, np.random.default_rng(0), WS, max_attempts=1, settle_params=sp)
    err = e.value
    assert (err.stage, err.candidate, err.asset_id) == ("pile.drop", 2, "test/b2")
    dt = sp.timestep
    assert err.speed == pytest.approx(GRAVITY * err.step * dt, rel=1e-6)  # free fall from rest: v = g t
    assert err.speed > err.bound >= GRAVITY * (err.step - 25) * dt  # the first check (every 25 steps) above it
    assert err.step < 1000  # well before the 2500-step cap of the box phase


def test_settle_names_the_first_body_above_the_bound_and_never_changes_a_settle_below_it():
    a = _boxes(2)
    T = np.tile(np.eye(4), (2, 1, 1))
    T[:, :3, 3] = [[0.1, 0.15, 0.0205], [0.2, 0.15, 0.0205]]
    runs = []
    for max_speed in (None, 1e3):
        sm = compile_scene(scene_mjspec(a, T), 2)
        runs.append((settle(sm, np.ones(2, bool), max_speed=max_speed), sm.data.qpos.copy()))
    assert runs[0][0].blowup is None and runs[1][0].blowup is None
    assert runs[0][0].steps == runs[1][0].steps and np.array_equal(runs[0][1], runs[1][1])
    sm = compile_scene(scene_mjspec(a, T), 2)
    sm.data.qvel[sm.qvel_adr[1] + 2] = 30.0  # object 1 launched upwards at 30 m/s
    r = settle(sm, np.ones(2, bool), max_speed=10.0)
    assert r.blowup is not None and r.blowup.candidate == 1 and r.blowup.step == 25
    assert r.blowup.speed == pytest.approx(30.0 - GRAVITY * 25 * 0.002, abs=1e-6)


def _launching_build(launch_on: set[int], calls: list[np.random.Generator]):
    """A layout that launches object 1 at 40 m/s on the calls in ``launch_on`` (a real settle catches it)."""

    def build(objs, rng):
        calls.append(rng)
        if len(calls) - 1 in launch_on:
            T = np.tile(np.eye(4), (len(objs), 1, 1))
            T[:, 0, 3] = 0.08 + 0.07 * np.arange(len(objs))
            T[:, 1, 3], T[:, 2, 3] = 0.15, 0.0205
            sm = compile_scene(scene_mjspec(objs, T), len(objs))
            sm.data.qvel[sm.qvel_adr[1] + 2] = 40.0
            return finish_scene(sm, objs, np.ones(len(objs), bool), WS, SettleSpec(), [], stage="test.settle")
        return pile_scene(objs, rng, WS, settle_params=SettleSpec())

    return build


def test_a_blown_up_draw_is_redrawn_from_a_deterministic_sub_stream_and_noted():
    a = _boxes()
    states = []
    for _ in range(2):  # twice: the same notes and the same scene
        rng = stream_rng(7, "scene", 3)
        rng.random(5)  # however much of the stream the failed draw used, the sub-stream is the same
        states.append(build_with_redraws(_launching_build({0}, []), a, rng, redraws=2))
    s0, s1 = states
    # the re-draw is the layout on redraw_rng(scene stream, 1)
    ref = pile_scene(a, redraw_rng(stream_rng(7, "scene", 3), 1), WS, settle_params=SettleSpec())
    assert np.array_equal(s0.T_world_obj, ref.T_world_obj)
    note = s0.removed[0]
    assert note.startswith("re-drawn [test.settle] candidate 1 (test/b1)") and "sub-stream 1" in note
    assert parse_redraw(note) == ("test.settle", "test/b1")
    assert count_redraws(s0.removed) == {"by_stage": {"test.settle": 1}, "by_object": {"test/b1": 1}}
    assert s0.removed == s1.removed and np.array_equal(s0.T_world_obj, s1.T_world_obj)
    assert len(s0.assets) == 3


def test_an_object_that_blows_up_in_two_draws_is_removed_and_a_bounded_number_of_draws_is_tried():
    a = _boxes()
    calls: list[np.random.Generator] = []
    s = build_with_redraws(_launching_build({0, 1}, calls), a, stream_rng(0, "scene", 0), redraws=2)
    assert [parse_redraw(n) for n in s.removed[:2]] == [("test.settle", "test/b1")] * 2
    assert "removed from the scene" in s.removed[1]
    assert [x.asset_id for x in s.assets] == ["test/b0", "test/b2"]
    with pytest.raises(SceneBuildError, match=r"blew up in 2 draws.*layout\.settle\.redraws"):
        build_with_redraws(_launching_build({0, 1, 2}, []), a, stream_rng(0, "scene", 0), redraws=1)


def test_guard_keys_parse_and_leave_the_spec_hash_of_older_specs_alone():
    from graspfactory.factory.core.errors import Ctx, SpecError

    assert "max_speed" not in SettleSpec().to_dict() and "redraws" not in SettleSpec().to_dict()
    s = SettleSpec.parse({"max_speed": 3.5, "redraws": 0}, Ctx(file="x.yaml"))
    assert (s.max_speed, s.redraws) == (3.5, 0) and s.to_dict()["max_speed"] == 3.5
    with pytest.raises(SpecError, match="max_speed"):
        SettleSpec.parse({"max_speed": -1}, Ctx(file="x.yaml"))


def test_generation_reports_redrawn_drops_by_stage_and_by_object(tmp_path):
    """A shard whose scene carries a re-draw note (as build_scene writes it): the manifest entry counts it by
    stage and by object, and the note is stored with the scene."""
    import pathlib

    from graspfactory.factory.pipeline import build_object_library, run_scene, run_shard
    from graspfactory.factory.spec import load_spec
    from graspfactory.factory.store import create_dataset, open_dataset

    quick = pathlib.Path(__file__).resolve().parents[2] / "scene_specs" / "quickstart.yaml"
    spec = load_spec(quick, [f"objects.cache_dir={tmp_path / 'cache'}", "scenes=1", "labels=null", "camera.views=1"])
    lib = build_object_library(spec)
    w = create_dataset(str(tmp_path / "g.zarr"), spec=spec, provenance={}, library=lib)
    note = ("re-drawn [pile.drop] candidate 0 (primitives/x): 9 m/s > bound 6.6 m/s at step 350; "
            "drawn again from sub-stream 1")

    def redrawn(spec_, lib_, i, h, timings):
        rec = run_scene(spec_, lib_, i, h, timings)
        return dataclasses.replace(rec, scene=dataclasses.replace(rec.scene, removed=(note, *rec.scene.removed)))

    entry = run_shard(w, spec, lib, 0, scene_fn=redrawn)
    assert entry["redraws"] == {"by_stage": {"pile.drop": 1}, "by_object": {"primitives/x": 1}}
    assert open_dataset(str(tmp_path / "g.zarr")).by_scene_index(0).scene.removed[0] == note
