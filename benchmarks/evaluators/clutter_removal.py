"""``clutter_removal``: VGN's simulated clutter-removal protocol, in MuJoCo with the factory's own parts.

A *round* (deterministic per (cell seed, round index): every draw comes from ``stream_rng(seed, "eval", round)``):

1. N objects (``objects``) drawn from the test split of the object library (the dataset's stored library, i.e.
   the assets of the split the test dataset was made from) and built into a pile or packed scene by the spec's
   layout (``factory.scene.build_scene``);
2. observe: the spec's cameras render depth (``factory.render``), fused into TSDF + cloud (``factory.fusion``);
3. the model predicts; its top-scored grasp is executed by the labelers' grasp simulator
   (``labelers.physics.GraspSimulator.trial``: the same floating hand, physics and success rule as the labels);
4. on success the held object is removed; the hand is taken away, the scene settles again (the spec's
   ``layout.settle`` tolerances) and objects that left the workspace are removed (not counted as cleared);
5. repeat from 2 until the table is clear, ``max_failures`` (2) consecutive failures, the model proposes nothing,
   or ``max_attempts``.

A round survives a bad draw: its scene is built with ``build_retries`` draws of its stream; when none builds (or a
settle between attempts outruns the physical speed bound, ``factory.scene.settle.speed_bound``), the round is
re-drawn from the sub-stream ``stream_rng(seed, "eval", round, n)``, n = 1 .. ``max_redraws`` (the same
replacement on every run and any number of workers), and recorded as skipped, with its reason, when none holds.
The cell completes either way; the ``rounds`` table says per round which sub-stream was used, why earlier ones
were abandoned and why a round was skipped, and ``rounds_redrawn`` / ``rounds_skipped`` / ``drops_redrawn`` count
them. Each reason names the round's objects and seed and the command that rebuilds the round
(``graspfactory inspect DATASET --clutter-round N --seed S --objects K``).

Metrics (VGN's definitions): ``gsr`` = successful grasps / attempts over all rounds; ``dr`` (percent cleared)
= objects removed by successful grasps / objects placed, over all rounds; ``gsr_round`` / ``dr_round`` the
means over rounds (their standard deviations as ``*_round_std``). Rounds run in parallel on ``ctx.executor``.

Raw tables: ``attempts`` (every attempt: round, attempt, pose, width, score, outcome, success, object removed,
objects left) and ``rounds`` (per round: objects placed, attempts, successes, removed, end reason, sub-stream,
re-draws and their reasons, skip reason, and the first
observation a report can draw: a depth image of view 0 downsampled to ``depth_preview`` pixels wide, its
intrinsics and camera pose, and the initial object poses).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pandas as pd

from graspfactory.benchmarks.evaluators._common import gripper_of, predict
from graspfactory.benchmarks.evaluators.base import EVALUATORS, EvalContext, EvalResult, MetricInfo, MetricValue, Output
from graspfactory.factory.core.frames import quat_to_matrix
from graspfactory.factory.core.payloads import GraspOutcome, SceneRecord, SceneState
from graspfactory.factory.core.rng import stream_rng
from graspfactory.labelers.gripper import GripperSpec
from graspfactory.labelers.spec import PhysicsSpec
from graspfactory.models.base import Observation

END_REASONS = ("cleared", "failures", "no_grasp", "max_attempts", "skipped")


@dataclass(frozen=True)
class ClutterRemovalParams:
    rounds: int = 100  #: VGN: 100 rounds
    objects: int = 5  #: VGN: 5 objects per round
    max_failures: int = 2  #: consecutive failed attempts that end a round
    max_attempts: int = 0  #: 0 = 2 × objects + 2
    build_retries: int = 3  #: scene builds retried (next draws of the round's stream) when a build fails
    max_redraws: int = 3  #: sub-streams a round is re-drawn from when its own cannot be built (then: skipped)
    depth_preview: int = 80  #: px, width of the stored first-observation depth image (0 = none)


@dataclass(frozen=True)
class RoundSetup:
    """What a round needs besides its index: the root scene spec, the test-split library, the model, the hand."""

    spec: Any
    library: Any
    model: Any
    gripper: GripperSpec
    physics: PhysicsSpec
    params: ClutterRemovalParams
    seed: int
    reuse: bool = True  #: reuse the round's render and settle models across attempts (same results); False: compile
    #: anew per attempt and fuse the per-view clouds too (the reference path of ``benchmarks/perf/bench_throughput.py``)
    precision: str = "auto"  #: the model's predict precision (``models.precision``), as the runner resolved it
    dataset_url: str = ""  #: the test dataset (named in the reproduce command of a failed round)


def physics_of(spec: Any) -> PhysicsSpec:
    """The spec's physics trial (labels.grasps.physics), else the default trial."""
    g = getattr(getattr(spec, "labels", None), "grasps", None)
    p = getattr(g, "physics", None)
    return dataclasses.replace(p, max_trials=0) if isinstance(p, PhysicsSpec) else PhysicsSpec()


def observe(spec: Any, state: SceneState, rng: np.random.Generator, index: int = 0, seed: int = 0,
            renderer: RoundRenderer | None = None, ids: np.ndarray | None = None) -> SceneRecord:
    """Render the spec's views of ``state`` and fuse them: a SceneRecord without labels.

    ``renderer`` (with ``ids``, the round-initial index of each object of ``state``): the round's render model,
    reused instead of compiling one per observation (the same depth and masks, bit for bit); the per-view clouds,
    which no model's ``Observation`` carries, are then skipped (``record.view_clouds`` is empty)."""
    from graspfactory.factory.fusion import fuse
    from graspfactory.factory.render import render_views

    r_render, r_fuse = rng.spawn(2)
    if renderer is not None and renderer.usable:
        views = renderer.render_views(state, np.arange(len(state.assets)) if ids is None else ids, r_render)
    else:
        views = render_views(spec, state, r_render)
    tsdf, cloud, view_clouds = fuse(spec, state, views, r_fuse, view_clouds=renderer is None)
    return SceneRecord(index=index, seed=seed, spec_hash="clutter_removal", scene=state, views=views, tsdf=tsdf,
                       cloud=cloud, view_clouds=view_clouds)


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
        from graspfactory.factory.render.mujoco_backend import get_renderer, render_model_for_state

        self.K = np.asarray(cam.K, dtype=np.float64)
        self.sm = render_model_for_state(state, int(cam.width), int(cam.height), self.K, float(cam.znear),
                                         float(cam.zfar))
        self.renderer = get_renderer(int(cam.width), int(cam.height))
        self.geom_object0 = self.sm.geom_object.copy()  # round-initial object index of each geom

    def pose(self, state: SceneState, ids: np.ndarray) -> None:
        """Objects ``ids`` (round-initial indices) at ``state.T_world_obj``; every other object parked."""
        from graspfactory.factory.core.frames import matrix_to_quat_wxyz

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

    def render_views(self, state: SceneState, ids: np.ndarray, rng: np.random.Generator) -> Any:
        """As ``factory.render.render_views(spec, state, rng)``, on the round's model."""
        from graspfactory.factory.camera import views_from_spec
        from graspfactory.factory.core.payloads import DepthViews
        from graspfactory.factory.render.mujoco_backend import render_on
        from graspfactory.factory.render.noise import apply_noise

        cam = self.spec.camera
        T = np.asarray(views_from_spec(cam, rng), dtype=np.float64).reshape(-1, 4, 4)
        self.pose(state, ids)
        r = self.renderer
        r.set_model(self.sm)  # a no-op while the round's model is the renderer's current one
        depth, mask, images = render_on(r, T, rgb=bool(cam.rgb), masks=bool(cam.masks))
        depth = apply_noise(depth, cam.noise, rng)
        return DepthViews(K=self.K, T_world_cam=T, depth=depth.astype(np.float32), mask=mask.astype(np.int16),
                          rgb=images)


def settle_after(state: SceneState, T_world_obj: np.ndarray, keep: np.ndarray, settle_spec: Any,
                 return_index: bool = False, models: SettleModels | None = None, ids: np.ndarray | None = None
                 ) -> SceneState | tuple[SceneState, np.ndarray]:
    """The scene without the hand: objects ``keep`` at ``T_world_obj``, settled; those that leave the workspace
    (centre outside [workspace_min, workspace_max], or below the table) are dropped. With ``return_index`` also
    the indices (into ``state``) of the objects that remain, in their order. ``models`` (with ``ids``, the
    round-initial index of each object of ``state``): the round's compiled settle models, reused when the same
    objects remain (after a failed grasp) instead of compiling again (same physics, bit for bit).

    Speed guard: a body faster than ``settle_spec.max_speed`` (default: twice the free fall from the top of the
    scene to the workspace floor) raises ``SimulationBlowUp`` (stage ``clutter.settle``); the round is re-drawn."""
    from graspfactory.factory.scene import scene_model_from_state
    from graspfactory.factory.scene.workspace import bounding_radius
    from graspfactory.factory.scene.mjcf import body_poses
    from graspfactory.factory.scene.settle import SimulationBlowUp, outside_workspace, scene_speed_bound, settle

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
        self._models: dict[tuple[int, ...], Any] = {}

    def get(self, state: SceneState, key: tuple[int, ...], timestep: float) -> Any:
        """The settle model of ``state`` (objects ``key``, round-initial indices) at ``state.T_world_obj``."""
        import mujoco

        from graspfactory.factory.core.frames import matrix_to_quat_wxyz
        from graspfactory.factory.scene import scene_model_from_state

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


def execute(state: SceneState, gripper: GripperSpec, physics: PhysicsSpec, position: np.ndarray, R: np.ndarray
            ) -> tuple[int, float, int, np.ndarray]:
    """One physics trial on ``state``: (GraspOutcome, width m, held object or −1, object poses (K, 4, 4) after it)."""
    from graspfactory.labelers.physics import GraspSimulator

    sim = GraspSimulator(state, gripper, physics)
    out, width, held, _ = sim.trial(position, R, -1)
    d = sim.data
    b = sim.sm.body_ids
    K = len(b)
    T = np.tile(np.eye(4), (K, 1, 1))
    T[:, :3, :3] = d.xmat[b].reshape(K, 3, 3)
    T[:, :3, 3] = d.xpos[b]
    if not np.all(np.isfinite(T)):  # a diverged step: keep the scene as it was
        T = np.asarray(state.T_world_obj, float).copy()
        out, held = int(GraspOutcome.SIM_UNSTABLE), -1
    return int(out), float(width), int(held), T


def clutter_round(setup: RoundSetup, state: SceneState, rng: np.random.Generator, round_index: int = 0,
                  timer: dict[str, float] | None = None) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Run one round from the settled ``state``; returns (attempt rows, the round's row).

    ``timer``: when given, CPU seconds (``time.process_time``) spent per part of the attempts are added to it under
    "observe", "predict", "execute" and "settle" (``benchmarks/perf/bench_throughput.py``); results do not change."""
    clock = _Clock(timer)
    p, spec = setup.params, setup.spec
    max_attempts = p.max_attempts or 2 * max(1, len(state.assets)) + 2
    settle_spec = getattr(getattr(spec, "layout", None), "settle", None)
    n0 = len(state.assets)
    attempts: list[dict[str, Any]] = []
    fails, removed, end = 0, 0, "max_attempts"
    first: dict[str, Any] = {}
    renderer = RoundRenderer(spec, state) if setup.reuse else None
    models = SettleModels() if setup.reuse else None
    ids = np.arange(n0)  # round-initial index of each object still on the table
    for a in range(max_attempts):
        if len(state.assets) == 0:
            end = "cleared"
            break
        rec = observe(spec, state, rng, index=round_index, seed=setup.seed, renderer=renderer, ids=ids)
        if a == 0:
            first = first_observation(rec, p.depth_preview)
        clock.lap("observe")
        pred = predict(setup.model, Observation.from_record(rec, 0), rec, setup.gripper, setup.physics,
                       precision=setup.precision).grasps
        clock.lap("predict")
        if len(pred) == 0:
            end = "no_grasp"
            break
        i = int(np.argmax(np.asarray(pred.score, float)))
        pos = np.asarray(pred.position[i], float)
        q = np.asarray(pred.quat_xyzw[i], float)
        out, width, held, T = execute(state, setup.gripper, setup.physics, pos, quat_to_matrix(q))
        clock.lap("execute")
        ok = out == GraspOutcome.SUCCESS and 0 <= held < len(state.assets)
        keep = np.ones(len(state.assets), bool)
        taken = ""
        if ok:
            keep[held] = False
            taken = state.assets[held].asset_id
            removed += 1
        attempts.append({"round": round_index, "attempt": a, "x": pos[0], "y": pos[1], "z": pos[2], "qx": q[0],
                         "qy": q[1], "qz": q[2], "qw": q[3], "width": float(pred.width[i]),
                         "score": float(pred.score[i]), "n_predicted": len(pred), "outcome": int(out),
                         "outcome_name": GraspOutcome(out).name, "success": bool(ok), "object_removed": taken,
                         "measured_width": width, "objects_before": len(state.assets)})
        state, left = settle_after(state, T, keep, settle_spec, return_index=True, models=models, ids=ids)
        ids = ids[left]
        clock.lap("settle")
        attempts[-1]["objects_left"] = len(state.assets)
        fails = 0 if ok else fails + 1
        if len(state.assets) == 0:
            end = "cleared"
            break
        if fails >= p.max_failures:
            end = "failures"
            break
    succ = sum(r["success"] for r in attempts)
    row = {"round": round_index, "objects": n0, "attempts": len(attempts), "successes": int(succ), "removed": removed,
           "gsr": succ / len(attempts) if attempts else 0.0, "dr": removed / n0 if n0 else 0.0, "end": end, **first}
    return attempts, row


class _Clock:
    """Adds CPU seconds since the previous lap to ``timer[part]`` (no-op without a timer)."""

    def __init__(self, timer: dict[str, float] | None) -> None:
        self.timer = timer
        self.t = time.process_time() if timer is not None else 0.0

    def lap(self, part: str) -> None:
        if self.timer is not None:
            t = time.process_time()
            self.timer[part] = self.timer.get(part, 0.0) + t - self.t
            self.t = t


def first_observation(rec: SceneRecord, width: int) -> dict[str, Any]:
    """Small arrays of the first observation a report can draw (depth of view 0 at ``width`` px, camera, poses)."""
    out: dict[str, Any] = {"object_ids": [a.asset_id for a in rec.scene.assets],
                           "T_world_obj": np.asarray(rec.scene.T_world_obj, float).reshape(-1).tolist()}
    v = rec.views
    if width > 0 and v.num_views:
        d = np.asarray(v.depth[0], np.float32)
        step = max(1, d.shape[1] // width)
        small = d[::step, ::step]
        out.update(depth=small.reshape(-1).tolist(), depth_shape=list(small.shape), depth_step=step,
                   K=np.asarray(v.K, float).reshape(-1).tolist(),
                   T_world_cam=np.asarray(v.T_world_cam[0], float).reshape(-1).tolist())
    return out


def round_rng(seed: int, round_index: int, substream: int = 0) -> np.random.Generator:
    """The generator of a round: its own stream ``stream_rng(seed, "eval", round)`` (sub-stream 0), or its
    ``substream``-th re-draw ``stream_rng(seed, "eval", round, substream)``."""
    if substream == 0:
        return stream_rng(int(seed), "eval", int(round_index))
    return stream_rng(int(seed), "eval", int(round_index), int(substream))


def describe_objects(assets: Any) -> str:
    """``asset id (largest extent cm, mass kg)`` of each object, comma separated (what an error names)."""
    out = []
    for a in assets:
        ext = float(np.max(np.ptp(np.asarray(a.vertices), axis=0))) if len(np.asarray(a.vertices)) else 0.0
        out.append(f"{a.asset_id} ({ext * 100:.1f} cm, {float(a.mass):.3g} kg)")
    return ", ".join(out)


def reproduce_command(setup: RoundSetup, round_index: int) -> str:
    """The one command that rebuilds round ``round_index`` of this setup exactly as the evaluator does."""
    p = setup.params
    extra = "" if (p.build_retries, p.max_redraws) == (3, 3) else \
        f" --build-retries {p.build_retries} --max-redraws {p.max_redraws}"
    return (f"graspfactory inspect {setup.dataset_url or 'TEST_DATASET'} --clutter-round {int(round_index)} "
            f"--seed {int(setup.seed)} --objects {int(p.objects)}{extra}")


@dataclass(frozen=True)
class RoundBuild:
    """The scene of one round (:func:`build_round`).

    substream : 0 = the round's own stream, n >= 1 its n-th re-draw.  state : the settled scene (None: skipped).
    rng : the round's generator after the build (the attempts continue on it).  objects : ``describe_objects`` of
    the draw that was built (or the last one tried).  redraws : why each earlier sub-stream was abandoned.
    skipped : why the round has no scene ("" when it has one).
    """

    round: int
    substream: int
    state: SceneState | None
    rng: np.random.Generator | None
    objects: str
    redraws: tuple[str, ...] = ()
    skipped: str = ""


#: what a failed build may raise: scene-building bounds, MuJoCo's compile errors (ValueError), a library problem
BUILD_ERRORS: tuple[type[BaseException], ...] = (RuntimeError, ValueError, ArithmeticError, KeyError, IndexError)


def build_round(setup: RoundSetup, round_index: int, first_substream: int = 0,
                redraws: tuple[str, ...] = ()) -> RoundBuild:
    """Build round ``round_index``'s scene: ``build_retries`` draws (objects, then the layout) of each sub-stream
    from ``first_substream`` to ``max_redraws``; the first draw that builds wins. ``redraws``: reasons of
    sub-streams already abandoned (carried into the result)."""
    from graspfactory.factory.scene import build_scene

    p, o = setup.params, setup.spec.objects
    reasons = list(redraws)
    objects = ""
    for n in range(int(first_substream), max(0, int(p.max_redraws)) + 1):
        rng = round_rng(setup.seed, round_index, n)
        last = ""
        tries = max(1, int(p.build_retries))
        for _ in range(tries):
            assets = setup.library.sample(rng, int(p.objects), o.size, o.density, o.friction, scale_dist=o.scale)
            objects = describe_objects(assets)
            try:
                state = build_scene(setup.spec, assets, rng)
            except BUILD_ERRORS as e:
                last = f"{type(e).__name__}: {e}"
                continue
            return RoundBuild(int(round_index), n, state, rng, objects, tuple(reasons))
        reasons.append(f"sub-stream {n}: the scene could not be built ({tries} draws); last draw [{objects}]: {last}")
    why = (f"clutter_removal round {round_index} (seed {setup.seed}) skipped: no scene in "
           f"{max(0, int(p.max_redraws)) + 1} sub-streams x {max(1, int(p.build_retries))} draws; "
           f"{reasons[-1] if reasons else ''}; reproduce: {reproduce_command(setup, round_index)}")
    return RoundBuild(int(round_index), int(p.max_redraws), None, None, objects, tuple(reasons), skipped=why)


def _skipped_row(b: RoundBuild, objects: int = 0) -> dict[str, Any]:
    return {"round": b.round, "objects": 0, "attempts": 0, "successes": 0, "removed": 0, "gsr": 0.0, "dr": 0.0,
            "end": "skipped", "substream": b.substream, "redraws": len(b.redraws), "redraw_reasons": list(b.redraws),
            "drops_redrawn": 0, "drop_redraw_notes": [], "skipped": b.skipped, "tried_objects": b.objects}


def round_task(round_index: int, setup: RoundSetup, timer: dict[str, float] | None = None
               ) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Build round ``round_index``'s test scene and run it (module level, for the executors). ``timer``: see
    :func:`clutter_round` (the scene build is added under "build").

    Never fails on a bad draw: a round whose scene cannot be built, or whose simulation blows up between attempts
    (``SimulationBlowUp``), is re-drawn from the next sub-stream (:func:`build_round`), and skipped — a round row
    with ``end: skipped`` and the reason — when ``max_redraws`` sub-streams did not give one."""
    from graspfactory.factory.scene import REDRAW_PREFIX
    from graspfactory.factory.scene.settle import SimulationBlowUp

    first, reasons = 0, ()
    while True:
        t0 = time.process_time()
        b = build_round(setup, round_index, first, reasons)
        if timer is not None:
            timer["build"] = timer.get("build", 0.0) + time.process_time() - t0
        if b.state is None:
            return [], _skipped_row(b)
        try:
            attempts, row = clutter_round(setup, b.state, b.rng, round_index, timer)
        except SimulationBlowUp as e:
            reasons = (*b.redraws, f"sub-stream {b.substream}: {e} between attempts; objects [{b.objects}]")
            first = b.substream + 1
            if first > int(setup.params.max_redraws):
                why = (f"clutter_removal round {round_index} (seed {setup.seed}) skipped: {reasons[-1]}; reproduce: "
                       f"{reproduce_command(setup, round_index)}")
                return [], _skipped_row(RoundBuild(b.round, b.substream, None, None, b.objects, reasons, why))
            continue
        drops = [str(n) for n in b.state.removed if str(n).startswith(REDRAW_PREFIX)]
        row.update(substream=b.substream, redraws=len(b.redraws), redraw_reasons=list(b.redraws),
                   drops_redrawn=len(drops), drop_redraw_notes=drops, skipped="", tried_objects=b.objects)
        return attempts, row


def round_library(ctx: EvalContext) -> Any:
    """The object library rounds draw from: ``ctx.extra["library"]``, else the test dataset's stored library,
    else the spec's library rebuilt with ``objects.split: test``."""
    if "library" in ctx.extra:
        return ctx.extra["library"]
    if ctx.dataset is not None and hasattr(ctx.dataset, "library"):
        # a dataset stores hulls only for the meshes its scenes used: decompose the others (cached) so that no
        # round drops an object without collision parts (it fell through the table: issue 29's 147 m/s)
        from graspfactory.factory.assets import complete_hulls

        o = ctx.scene_spec.objects
        return complete_hulls(ctx.dataset.library, o.decomposition, cache_dir=o.cache_dir)
    from graspfactory.factory.pipeline.generate import build_object_library

    spec = ctx.scene_spec
    return build_object_library(dataclasses.replace(spec, objects=dataclasses.replace(spec.objects, split="test")))


@EVALUATORS.register("clutter_removal")
class ClutterRemoval:
    name: ClassVar[str] = "clutter_removal"
    needs: ClassVar[frozenset] = frozenset({Output.GRASPS})
    Params: ClassVar[type] = ClutterRemovalParams
    metrics: ClassVar[tuple[MetricInfo, ...]] = (
        MetricInfo("gsr", doc="grasp success rate: successful grasps / attempts, pooled over rounds (VGN)"),
        MetricInfo("dr", doc="percent cleared: objects removed / objects placed, pooled over rounds (VGN)"),
        MetricInfo("gsr_round", doc="mean over rounds of the round's success rate"),
        MetricInfo("dr_round", doc="mean over rounds of the round's cleared fraction"),
        MetricInfo("gsr_round_std", higher_is_better=False, doc="standard deviation over rounds"),
        MetricInfo("dr_round_std", higher_is_better=False, doc="standard deviation over rounds"),
        MetricInfo("attempts_per_round", unit="attempts", higher_is_better=False),
        MetricInfo("rounds_redrawn", unit="rounds", higher_is_better=False,
                   doc="rounds built from a re-draw sub-stream (their own could not be built or blew up)"),
        MetricInfo("rounds_skipped", unit="rounds", higher_is_better=False,
                   doc="rounds without a scene after every sub-stream (left out of every other metric)"),
        MetricInfo("drops_redrawn", unit="drops", higher_is_better=False,
                   doc="drops re-drawn by the scene builder's speed guard inside the rounds"),
    )

    def evaluate(self, ctx: EvalContext) -> EvalResult:
        p: ClutterRemovalParams = ctx.params if isinstance(ctx.params, ClutterRemovalParams) else ClutterRemovalParams()
        if ctx.scene_spec is None:
            raise ValueError("clutter_removal needs the dataset's scene spec (EvalContext.scene_spec) to build test "
                             "scenes; an imported dataset has none")
        if p.rounds < 1 or p.objects < 1:
            raise ValueError(f"clutter_removal: rounds and objects must be >= 1, got {p.rounds}, {p.objects}")
        setup = RoundSetup(spec=ctx.scene_spec, library=round_library(ctx), model=ctx.model, gripper=gripper_of(ctx),
                           physics=physics_of(ctx.scene_spec), params=p, seed=int(ctx.seed),
                           precision=ctx.precision, dataset_url=str(getattr(ctx.dataset, "url", "") or ""))
        return summarise(run_rounds(ctx.executor, setup, p.rounds))


def run_rounds(executor: Any, setup: RoundSetup, rounds: int) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Run rounds 0..rounds-1 on ``executor`` (serial when None); (attempt rows, round rows) in round order."""
    from graspfactory.factory.executors import TaskError

    items = list(range(rounds))
    results: dict[int, Any] = {}
    if executor is None:
        for r in items:
            results[r] = round_task(r, setup)
    else:
        for r, res in executor.map(round_task, items, setup, label="clutter round"):
            if isinstance(res, TaskError):
                raise RuntimeError(str(res))
            results[r] = res
    attempts = [a for r in items for a in results[r][0]]
    return attempts, [results[r][1] for r in items]


def summarise(res: tuple[list[dict[str, Any]], list[dict[str, Any]]]) -> EvalResult:
    attempts, all_rounds = res
    rounds = [r for r in all_rounds if r.get("end") != "skipped"]
    if all_rounds and not rounds:
        raise RuntimeError(f"clutter_removal: every one of the {len(all_rounds)} rounds was skipped; first: "
                           f"{all_rounds[0].get('skipped', '')}")
    n_att = len(attempts)
    succ = sum(a["success"] for a in attempts)
    placed = sum(r["objects"] for r in rounds)
    removed = sum(r["removed"] for r in rounds)
    g = np.array([r["gsr"] for r in rounds if r["attempts"]], float)
    d = np.array([r["dr"] for r in rounds], float)
    R = len(rounds)
    m = [MetricValue("gsr", succ / n_att if n_att else 0.0, "all", n_att),
         MetricValue("dr", removed / placed if placed else 0.0, "all", placed),
         MetricValue("gsr_round", float(g.mean()) if len(g) else 0.0, "all", len(g)),
         MetricValue("dr_round", float(d.mean()) if R else 0.0, "all", R),
         MetricValue("gsr_round_std", float(g.std()) if len(g) else 0.0, "all", len(g)),
         MetricValue("dr_round_std", float(d.std()) if R else 0.0, "all", R),
         MetricValue("attempts_per_round", n_att / R if R else 0.0, "all", R),
         MetricValue("rounds_redrawn", float(sum(int(r.get("substream", 0)) > 0 for r in rounds)), "all",
                     len(all_rounds)),
         MetricValue("rounds_skipped", float(len(all_rounds) - R), "all", len(all_rounds)),
         MetricValue("drops_redrawn", float(sum(int(r.get("drops_redrawn", 0)) for r in rounds)), "all", R)]
    # the first observation of each round in the layout ``reports/figures.py`` draws (``round_views``)
    views = [{"round": r["round"], "height": r["depth_shape"][0], "width": r["depth_shape"][1], "depth": r["depth"]}
             for r in rounds if r.get("depth_shape")]
    raw = {"attempts": pd.DataFrame(attempts), "rounds": pd.DataFrame(all_rounds)}
    if views:
        raw["round_views"] = pd.DataFrame(views)
    return EvalResult(tuple(m), raw)


def inspect_round(dataset_url: str, round_index: int, *, seed: int = 0, objects: int = 5, build_retries: int = 3,
                  max_redraws: int = 3) -> dict[str, Any]:
    """Rebuild round ``round_index`` of a ``clutter_removal`` cell exactly as the evaluator does — the test dataset's
    stored spec and library (hulls completed), the cell's ``seed``, ``objects`` per round — and describe it: the
    sub-stream that built, why earlier ones were abandoned, the objects and the builder's notes (removals,
    re-drawn drops). What ``graspfactory inspect DATASET --clutter-round N`` prints."""
    import types

    from graspfactory.factory.spec.schema import SceneSpec
    from graspfactory.factory.store import open_dataset

    ds = open_dataset(dataset_url)
    spec = SceneSpec.from_dict(ds.spec_dict)
    lib = round_library(types.SimpleNamespace(extra={}, dataset=ds, scene_spec=spec))
    params = ClutterRemovalParams(rounds=int(round_index) + 1, objects=int(objects), build_retries=int(build_retries),
                                  max_redraws=int(max_redraws))
    setup = RoundSetup(spec=spec, library=lib, model=None, gripper=None, physics=None, params=params, seed=int(seed),
                       dataset_url=str(dataset_url))
    t0 = time.perf_counter()
    b = build_round(setup, int(round_index))
    out: dict[str, Any] = {"round": b.round, "seed": int(seed), "substream": b.substream, "objects": b.objects,
                           "redraws": list(b.redraws), "skipped": b.skipped, "build_s": time.perf_counter() - t0,
                           "library": {"assets": len(lib.assets), "repaired": [list(r) for r in lib.repaired]},
                           "command": reproduce_command(setup, int(round_index))}
    if b.state is not None:
        out["placed"] = [a.asset_id for a in b.state.assets]
        out["notes"] = list(b.state.removed)
        out["T_world_obj"] = np.asarray(b.state.T_world_obj, float).round(5).tolist()
        out["settle_steps"] = int(b.state.settle_steps)
    return out
