"""The MuJoCo side of a clutter-removal round (``benchmarks/evaluators/clutter_removal.py``): the world between two
grasp attempts.

A round observes its scene, a grasp is tried, the held object is taken away and the rest settles again; the
round repeats that up to a dozen times on the same objects. What is compiled once per round and reused:

* :class:`RoundRenderer` — the round's render model: each observation poses the objects still on the table and
  parks the removed ones (same depth and masks as a fresh compile, bit for bit);
* :class:`SettleModels` — the round's settle models by object set, moved to new poses without recompiling;
* :func:`settle_after` — the scene after an attempt: objects removed, the state reset at the new poses, settled,
  and the objects that left the workspace dropped; it reports the poses and which objects remain.

The evaluator never touches a MuJoCo model or its data itself.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from graspfactory.factory.camera import views_from_spec
from graspfactory.factory.core.frames import matrix_to_quat_wxyz
from graspfactory.factory.core.payloads import DepthViews, SceneState
from graspfactory.factory.render.mujoco_backend import get_renderer, render_model_for_state, render_on
from graspfactory.factory.render.noise import apply_noise
from graspfactory.factory.scene.mjcf import SceneModel, body_poses, scene_model_from_state
from graspfactory.factory.scene.settle import SimulationBlowUp, outside_workspace, scene_speed_bound, settle
from graspfactory.factory.scene.spec import SettleSpec
from graspfactory.factory.scene.workspace import bounding_radius


class RoundRenderer:
    """The render model of one round, compiled once for the round's first scene (MuJoCo back end).

    Each observation moves the objects still on the table to their poses (``model.body_pos`` / ``body_quat``: the
    objects of a render model are static bodies, so these are the poses the compiler would store), parks the removed
    ones far beyond the far clip plane and maps their geoms to "nothing", so the renderer keeps its GL context and
    ``MjrContext`` and nothing is recompiled. Depth and masks equal those of ``factory.render.render_views`` on a
    freshly compiled model of the same state, bit for bit (``tests/benchmarks/test_eval_clutter_removal.py``); the
    random draws (camera poses, noise) are the same, in the same order. Other back ends (``camera.renderer:
    open3d``) are not reused (``usable`` is False) and ``observe`` falls back to ``render_views``.
    """

    PARK = np.array([1000.0, 1000.0, -1000.0])  #: m, where removed objects go (beyond any zfar)

    def __init__(self, spec: Any, state: SceneState) -> None:
        cam = spec.camera
        self.spec = spec
        self.usable = getattr(cam, "renderer", "mujoco") == "mujoco" and len(state.assets) > 0
        if not self.usable:
            return
        self.K = np.asarray(cam.K, dtype=np.float64)
        self.sm = render_model_for_state(state, int(cam.width), int(cam.height), self.K, float(cam.znear),
                                         float(cam.zfar))
        self.renderer = get_renderer(int(cam.width), int(cam.height))
        self.geom_object0 = self.sm.geom_object.copy()  # round-initial object index of each geom

    def pose(self, state: SceneState, ids: np.ndarray) -> None:
        """Objects ``ids`` (round-initial indices) at ``state.T_world_obj``; every other object parked."""
        m, sm = self.sm.model, self.sm
        ids = np.asarray(ids, dtype=np.int64)
        K0 = len(sm.body_ids)
        cur = np.full(K0, -3, dtype=np.int16)  # round-initial index -> index in ``state`` (-3: removed)
        cur[ids] = np.arange(len(ids))
        T = np.asarray(state.T_world_obj, dtype=np.float64).reshape(-1, 4, 4)
        gone = np.setdiff1d(np.arange(K0), ids)
        b = sm.body_ids
        if len(ids):
            m.body_pos[b[ids]] = T[:, :3, 3]
            m.body_quat[b[ids]] = matrix_to_quat_wxyz(T[:, :3, :3])
        for j, k in enumerate(gone):
            m.body_pos[b[k]] = self.PARK + [2.0 * j, 0.0, 0.0]
            m.body_quat[b[k]] = (1.0, 0.0, 0.0, 0.0)
        g0 = self.geom_object0
        sm.geom_object[:] = np.where(g0 >= 0, cur[np.maximum(g0, 0)], g0)

    def render_views(self, state: SceneState, ids: np.ndarray, rng: np.random.Generator) -> DepthViews:
        """As ``factory.render.render_views(spec, state, rng)``, on the round's model."""
        cam = self.spec.camera
        T = np.asarray(views_from_spec(cam, rng), dtype=np.float64).reshape(-1, 4, 4)
        self.pose(state, ids)
        r = self.renderer
        r.set_model(self.sm)  # a no-op while the round's model is the renderer's current one
        depth, mask, images = render_on(r, T, rgb=bool(cam.rgb), masks=bool(cam.masks))
        depth = apply_noise(depth, cam.noise, rng)
        return DepthViews(K=self.K, T_world_cam=T, depth=depth.astype(np.float32), mask=mask.astype(np.int16),
                          rgb=images)


def settle_after(state: SceneState, T_world_obj: np.ndarray, keep: np.ndarray, settle_spec: SettleSpec | None,
                 return_index: bool = False, models: SettleModels | None = None, ids: np.ndarray | None = None
                 ) -> SceneState | tuple[SceneState, np.ndarray]:
    """The scene without the hand: objects ``keep`` at ``T_world_obj``, settled; those that leave the workspace
    (centre outside [workspace_min, workspace_max], or below the table) are dropped. With ``return_index`` also
    the indices (into ``state``) of the objects that remain, in their order. ``models`` (with ``ids``, the
    round-initial index of each object of ``state``): the round's compiled settle models, reused when the same
    objects remain (after a failed grasp) instead of compiling again (same physics, bit for bit).

    Speed guard: a body faster than ``settle_spec.max_speed`` (default: twice the free fall from the top of the
    scene to the workspace floor) raises ``SimulationBlowUp`` (stage ``clutter.settle``); the round is re-drawn."""
    idx = np.flatnonzero(keep)
    if len(idx) == 0:
        s0 = dataclasses.replace(state, assets=(), T_world_obj=np.zeros((0, 4, 4)))
        return (s0, idx) if return_index else s0
    s = dataclasses.replace(state, assets=tuple(state.assets[i] for i in idx), T_world_obj=np.asarray(T_world_obj)[idx])
    sp = settle_spec
    timestep = float(getattr(sp, "timestep", 0.002))
    if models is not None:
        sm = models.get(s, tuple(int(k) for k in (np.arange(len(state.assets)) if ids is None else ids)[idx]),
                        timestep)
    else:
        sm = scene_model_from_state(s, timestep=timestep)
    act = np.ones(len(idx), bool)
    radii = np.array([bounding_radius(a) for a in s.assets])
    bound = scene_speed_bound(sm, act, radii, float(np.asarray(state.workspace_min, float)[2]),
                              getattr(sp, "max_speed", None))
    res = settle(sm, act, lin_tol=getattr(sp, "lin_tol", 5e-3), ang_tol=getattr(sp, "ang_tol", 0.05),
                 max_steps=int(getattr(sp, "max_steps", 3000)), min_steps=int(getattr(sp, "min_steps", 50)),
                 max_speed=bound, speed_radii=radii)
    if res.blowup is not None:
        k = res.blowup.candidate
        raise SimulationBlowUp("clutter.settle", k, s.assets[k].asset_id, res.blowup)
    T = body_poses(sm)
    lo = np.asarray(state.workspace_min, float).copy()
    lo[2] = min(lo[2], -0.02)
    out = set(outside_workspace(sm, np.ones(len(idx), bool), lo, np.asarray(state.workspace_max, float)).tolist())
    stay = np.array([k not in out for k in range(len(idx))], bool)
    s1 = dataclasses.replace(s, assets=tuple(a for a, k in zip(s.assets, stay, strict=True) if k), T_world_obj=T[stay])
    return (s1, idx[stay]) if return_index else s1


class SettleModels:
    """The compiled settle models of one round, by the round-initial indices of the objects they hold.

    A model compiled for a set of objects is reused for the same set at other poses: ``body_pos`` / ``body_quat``,
    ``qpos0`` and ``qpos_spring`` of each free body are set to the new pose (the values the compiler stores), the
    pose-dependent constants recomputed by ``mj_setConst`` (as the compiler does) and the data reset; every model
    array then equals that of a fresh compile of the same state, bit for bit (tested), so settling is unchanged."""

    def __init__(self) -> None:
        self._models: dict[tuple[int, ...], SceneModel] = {}

    def get(self, state: SceneState, key: tuple[int, ...], timestep: float) -> SceneModel:
        """The settle model of ``state`` (objects ``key``, round-initial indices) at ``state.T_world_obj``."""
        import mujoco

        sm = self._models.get(key)
        if sm is None or float(sm.model.opt.timestep) != timestep:
            sm = scene_model_from_state(state, timestep=timestep)
            self._models[key] = sm
            return sm
        m, d = sm.model, sm.data
        T = np.asarray(state.T_world_obj, dtype=np.float64).reshape(-1, 4, 4)
        q = matrix_to_quat_wxyz(T[:, :3, :3])
        for k, b in enumerate(sm.body_ids):
            a = int(sm.qpos_adr[k])
            m.body_pos[b], m.body_quat[b] = T[k, :3, 3], q[k]
            m.qpos0[a:a + 3], m.qpos0[a + 3:a + 7] = T[k, :3, 3], q[k]
            m.qpos_spring[a:a + 3], m.qpos_spring[a + 3:a + 7] = T[k, :3, 3], q[k]
        mujoco.mj_setConst(m, d)
        mujoco.mj_resetData(m, d)
        mujoco.mj_forward(m, d)
        return sm
