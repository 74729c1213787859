"""Scene building in MuJoCo: pile, packed, single; settling, removal, bounded loops, determinism."""

import mujoco
import numpy as np
import pytest
from _b_assets import box, cylinder, mixed_set, sphere

from graspfactory.factory.scene import SceneBuildError, build_scene, compile_scene, scene_mjspec, scene_model_from_state
from graspfactory.factory.scene.mjcf import body_poses
from graspfactory.factory.scene.packed import packed_scene
from graspfactory.factory.scene.pile import pile_scene
from graspfactory.factory.scene.settle import finish_scene
from graspfactory.factory.scene.single import single_scene
from graspfactory.factory.scene.spec import SettleSpec
from graspfactory.factory.scene.workspace import Workspace
from graspfactory.factory.spec import SceneSpec

pytestmark = pytest.mark.sim

WS = Workspace(np.array([0.0, 0.0, -0.05]), np.array([0.3, 0.3, 0.25]), np.array([0.6, 0.6]))
PEN_TOL = 0.005


def _max_penetration(state):
    """Deepest contact (m) between objects or object/table of the settled scene, rebuilt from its poses."""
    sm = scene_model_from_state(state)
    mujoco.mj_forward(sm.model, sm.data)
    depths = [-sm.data.contact[i].dist for i in range(sm.data.ncon)]
    return max(depths, default=0.0), sm


def _inside(state):
    p = state.T_world_obj[:, :3, 3]
    return np.all((p >= state.workspace_min) & (p <= state.workspace_max))


def test_scene_model_maps_geoms_and_poses():
    a, b = box(), sphere()
    T = np.tile(np.eye(4), (2, 1, 1))
    T[0, :3, 3] = (0.1, 0.1, 0.025)
    T[1, :3, 3] = (0.2, 0.2, 0.025)
    sm = compile_scene(scene_mjspec([a, b], T), 2)
    assert sm.num_objects == 2 and np.allclose(body_poses(sm), T)
    assert set(sm.geom_object.tolist()) == {-1, 0, 1}
    assert np.isclose(sm.model.body_mass[sm.body_ids[0]], a.mass)
    # extra bodies (e.g. a gripper for the labelers' trials) can be added before compiling
    def extra(spec):
        spec.worldbody.add_body(name="probe").add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01, 0, 0])
    sm2 = compile_scene(scene_mjspec([a], T[:1], extra=extra), 1)
    assert mujoco.mj_name2id(sm2.model, mujoco.mjtObj.mjOBJ_BODY, "probe") >= 0 and -3 in sm2.geom_object


def test_pile_settles_inside_the_workspace_without_interpenetration():
    rng = np.random.default_rng(0)
    assets = mixed_set(rng, 6)
    state = pile_scene(assets, rng, WS, settle_params=SettleSpec(penetration_tol=PEN_TOL))
    assert 1 <= len(state.assets) <= 6
    assert _inside(state)
    depth, sm = _max_penetration(state)
    assert depth < PEN_TOL
    # it is at rest: a further second of simulation barely moves anything
    sm = compile_scene(scene_mjspec(state.assets, state.T_world_obj), len(state.assets))
    mujoco.mj_step(sm.model, sm.data, nstep=500)
    moved = np.linalg.norm(body_poses(sm)[:, :3, 3] - state.T_world_obj[:, :3, 3], axis=1)
    assert moved.max() < 0.01
    # the objects are on the table, not hovering
    lowest = [min((np.asarray(h[0]) @ T[:3, :3].T + T[:3, 3])[:, 2].min() for h in a.hulls)
              for a, T in zip(state.assets, state.T_world_obj, strict=True)]
    assert min(lowest) < 0.003


def test_pile_is_deterministic():
    def run():
        rng = np.random.default_rng(42)
        return pile_scene(mixed_set(rng, 4), rng, WS)

    a, b = run(), run()
    assert np.array_equal(a.T_world_obj, b.T_world_obj) and a.settle_steps == b.settle_steps
    assert [x.asset_id for x in a.assets] == [x.asset_id for x in b.assets]


def test_packed_objects_stand_upright():
    rng = np.random.default_rng(1)
    assets = [box((0.04, 0.04, 0.07), name=f"b{i}") if i % 2 else cylinder(0.02, 0.07, name=f"c{i}") for i in range(5)]
    state = packed_scene(assets, rng, WS)
    assert len(state.assets) >= 3
    tilt = np.degrees(np.arccos(np.clip(state.T_world_obj[:, 2, 2], -1, 1)))
    assert np.all(tilt < 5.0), tilt
    assert _max_penetration(state)[0] < PEN_TOL
    xy = state.T_world_obj[:, :2, 3]
    assert np.all((xy >= 0.08 - 0.01) & (xy <= 0.22 + 0.01))  # VGN margin 0.08 (small settling drift)
    # every object rests on the table: its centre at half its height
    assert np.allclose(state.T_world_obj[:, 2, 3], 0.035, atol=0.003)


def test_packed_rejects_overlaps_and_notes_them():
    rng = np.random.default_rng(0)
    big = [box((0.1, 0.1, 0.05), name=f"big{i}") for i in range(6)]
    state = packed_scene(big, rng, WS, margin=0.1, max_attempts=3)
    assert len(state.assets) < 6
    assert any("no overlap-free upright placement" in r and "layout.max_attempts" in r for r in state.removed)
    assert len(state.assets) + len(state.removed) == 6
    assert _max_penetration(state)[0] < PEN_TOL


def test_single_object_rests_in_a_stable_pose():
    rng = np.random.default_rng(2)
    a = box((0.08, 0.05, 0.02), name="slab")
    state = single_scene([a], rng, WS)
    T = state.T_world_obj[0]
    assert np.allclose(T[:2, 3], [0.15, 0.15], atol=0.01)
    # a slab's stable poses are its faces; resting, its centre is at half of one extent
    assert min(abs(T[2, 3] - h / 2) for h in (0.08, 0.05, 0.02)) < 0.002
    with pytest.raises(SceneBuildError, match="objects.count: 1"):
        single_scene([a, a], rng, WS)


def test_objects_leaving_the_workspace_are_removed_and_noted():
    a, b = box(name="in"), sphere(name="out")
    T = np.tile(np.eye(4), (2, 1, 1))
    T[0, :3, 3] = (0.15, 0.15, 0.025)
    T[1, :3, 3] = (0.5, 0.5, 0.03)  # on the table but outside the 0.3 m workspace
    sm = compile_scene(scene_mjspec([a, b], T), 2)
    state = finish_scene(sm, [a, b], np.ones(2, dtype=bool), WS, SettleSpec(), [])
    assert [x.asset_id for x in state.assets] == ["test/in"]
    assert len(state.removed) == 1 and "left the workspace" in state.removed[0]


def test_interpenetrating_objects_are_removed():
    a, b = box(name="a"), box(name="b")
    T = np.tile(np.eye(4), (2, 1, 1))
    T[0, :3, 3] = (0.15, 0.15, 0.025)
    T[1, :3, 3] = (0.16, 0.15, 0.025)  # 4 cm overlap
    # two 25-step windows of 10 µs "settling" (huge tolerances): the overlap is still there at the check
    sm = compile_scene(scene_mjspec([a, b], T, timestep=1e-5), 2)
    state = finish_scene(sm, [a, b], np.ones(2, dtype=bool), WS,
                         SettleSpec(max_steps=50, min_steps=0, lin_tol=1e9, ang_tol=1e9), [])
    assert len(state.assets) == 1 and "interpenetrates" in state.removed[0]


def test_bounded_settle_names_the_spec_parameter():
    rng = np.random.default_rng(0)
    with pytest.raises(SceneBuildError, match=r"layout\.settle\.max_steps"):
        pile_scene(mixed_set(rng, 3), rng, WS, max_attempts=1, settle_params=SettleSpec(max_steps=20, min_steps=0))


def _spec(layout, count=3):
    return SceneSpec.from_dict({"version": 1, "name": "t", "objects": {"sources": [{"type": "primitives"}], "count": count},
                                "layout": layout}, check_paths=False)


@pytest.mark.parametrize("layout", [{"type": "pile"}, {"type": "packed"}, {"type": "single"}])
def test_build_scene_from_a_spec(layout):
    rng = np.random.default_rng(5)
    n = 1 if layout["type"] == "single" else 3
    spec = _spec(layout, count=n)
    assets = mixed_set(np.random.default_rng(0), n)
    state = build_scene(spec, assets, rng)
    assert 1 <= len(state.assets) <= n and _inside(state)
    assert np.allclose(state.workspace_min, [0, 0, -0.05]) and np.allclose(state.workspace_max, [0.3, 0.3, 0.25])
    assert state.T_world_obj.shape == (len(state.assets), 4, 4) and state.settle_steps > 0


@pytest.mark.slow
def test_large_piles_settle_cleanly_over_many_seeds():
    """20 piles of 4-9 irregular objects: all kept objects inside, no deep contacts, reproducible."""
    for seed in range(20):
        rng = np.random.default_rng(seed)
        assets = mixed_set(rng, 4 + seed % 6)
        state = pile_scene(assets, rng, WS)
        assert _inside(state)
        assert _max_penetration(state)[0] < PEN_TOL
        assert len(state.assets) + sum("left the workspace" in r or "interpenetrates" in r for r in state.removed) == len(assets)


def test_scene_mjspec_accepts_a_scene_state():
    rng = np.random.default_rng(3)
    state = single_scene([box(name="s")], rng, WS)
    sm = compile_scene(scene_mjspec(state), 1)
    assert np.allclose(body_poses(sm), state.T_world_obj)
    tid = mujoco.mj_name2id(sm.model, mujoco.mjtObj.mjOBJ_GEOM, "table")
    assert np.allclose(sm.model.geom_size[tid][:2], 0.5 * state.table_size)
