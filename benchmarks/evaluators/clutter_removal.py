"""``clutter_removal``: VGN's simulated clutter-removal protocol, in MuJoCo with the factory's own parts.

A *round* (deterministic per (cell seed, round index): every draw comes from ``stream_rng(seed, "eval", round)``):

1. N objects (``objects``) drawn from the test split of the object library (the dataset's stored library, i.e.
   the assets of the split the test dataset was made from) and built into a pile or packed scene by the spec's
   layout (``factory.scene.build_scene``);
2. observe: the spec's cameras render depth (``factory.render``), fused into TSDF + cloud (``factory.fusion``);
3. the model predicts; its top-scored grasp is executed by the labelers' grasp simulator
   (``labelers.physics.GraspSimulator.trial``: the same floating hand, physics and success rule as the labels);
4. on success the held object is removed; the hand is taken away, the scene settles again (the spec's
   ``layout.settle`` tolerances) and objects that left the workspace are removed (not counted as cleared). The
   MuJoCo side of this — the round's reused render and settle models — is the world layer's
   (:mod:`factory.scene.rounds`);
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
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pandas as pd

from graspfactory.benchmarks.evaluators.base import EVALUATORS, EvalContext, EvalResult, MetricInfo, MetricValue, Output
from graspfactory.benchmarks.evaluators.views import gripper_of, predict_with_truth
from graspfactory.factory.core.frames import quat_to_matrix
from graspfactory.factory.core.payloads import GraspOutcome, ObjectAsset, SceneRecord, SceneState
from graspfactory.factory.core.rng import stream_rng
from graspfactory.factory.scene import REDRAW_PREFIX, SimulationBlowUp, body_poses, build_scene
from graspfactory.factory.scene.rounds import RoundRenderer, SettleModels, settle_after
from graspfactory.labelers.gripper import GripperSpec
from graspfactory.labelers.spec import PhysicsSpec
from graspfactory.models.base import GraspModel, Observation

if TYPE_CHECKING:
    from graspfactory.factory.assets.library import ObjectLibrary
    from graspfactory.factory.executors import Executor
    from graspfactory.factory.spec.schema import SceneSpec
    from graspfactory.factory.store.library import StoredLibrary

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

    spec: SceneSpec
    library: ObjectLibrary | StoredLibrary
    model: GraspModel | None
    gripper: GripperSpec
    physics: PhysicsSpec
    params: ClutterRemovalParams
    seed: int
    reuse: bool = True  #: reuse the round's render and settle models across attempts (same results); False: compile
    #: anew per attempt and fuse the per-view clouds too (the reference path of ``benchmarks/perf/bench_throughput.py``)
    precision: str = "auto"  #: the model's predict precision (``models.precision``), as the runner resolved it
    dataset_url: str = ""  #: the test dataset (named in the reproduce command of a failed round)


def physics_of(spec: SceneSpec | None) -> PhysicsSpec:
    """The spec's physics trial (labels.grasps.physics), else the default trial."""
    g = getattr(getattr(spec, "labels", None), "grasps", None)
    p = getattr(g, "physics", None)
    return dataclasses.replace(p, max_trials=0) if isinstance(p, PhysicsSpec) else PhysicsSpec()


def observe(spec: SceneSpec, state: SceneState, rng: np.random.Generator, index: int = 0, seed: int = 0,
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


def execute(state: SceneState, gripper: GripperSpec, physics: PhysicsSpec, position: np.ndarray, R: np.ndarray
            ) -> tuple[int, float, int, np.ndarray]:
    """One physics trial on ``state``: (GraspOutcome, width m, held object or −1, object poses (K, 4, 4) after it)."""
    from graspfactory.labelers.physics import GraspSimulator

    sim = GraspSimulator(state, gripper, physics)
    out, width, held, _ = sim.trial(position, R, -1)
    T = body_poses(sim.sm)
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
        pred = predict_with_truth(setup.model, Observation.from_record(rec, 0), rec, setup.gripper, setup.physics,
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


def describe_objects(assets: Sequence[ObjectAsset]) -> str:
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


def round_library(ctx: EvalContext) -> ObjectLibrary | StoredLibrary:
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

    def run(self, ctx: EvalContext) -> EvalResult:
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


def run_rounds(executor: Executor | None, setup: RoundSetup, rounds: int) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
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
