"""Labeler throughput per core, each stage against a straightforward per-grasp Python loop in the same run,
plus the agreement of analytic labels with physics outcomes and the positive fraction per labeler.

    python -m graspfactory.benchmarks.perf.labelers_throughput                     # 3 vgn-pile scenes, agreement on them
    python -m graspfactory.benchmarks.perf.labelers_throughput --scenes 50         # agreement on 50 scenes (minutes)
    python -m graspfactory.benchmarks.perf.labelers_throughput --source primitives # boxes/cylinders/spheres, no assets needed
    python -m graspfactory.benchmarks.perf.labelers_throughput --grasp-recipe vgn-pile --scenes 4
        # the shipped vgn-pile grasp recipe (CoACD, cloud sampling, hold-testing trial) on its own scenes: s/scene,
        # trials/s beside the previous trial, positive rates beside VGN's, agreement at the simulated friction,
        # per pad-contact class (with the trial's own agreement under a 0.5 mm shift), and the best per-class
        # mu* threshold scored on scenes it was not fitted on (classwise_friction_rule)
    python -m graspfactory.benchmarks.perf.labelers_throughput --graspnet-export out/pile_gn
        # a GraspNet export (graspfactory export graspnet) read with graspnetAPI's gripper model: the share of
        # exported positives with the object between the fingers (>= 10 points) and no point in a finger
    python -m graspfactory.benchmarks.perf.labelers_throughput --suction-recipe vgn-pile --scenes 2
        # the shipped vgn-pile suction labels (CoACD scenes, points drawn 'visible' and on the whole mesh):
        # points/s/core beside the every-ray reference path in the same run, and their largest difference

Scenes: ``scene_specs/vgn-pile.yaml`` built by the factory (pybullet ``random_urdfs`` 000–049, about 9 cm,
Poisson(4)+1 objects, pile layout, settled), with ``objects.decomposition.method=convex_hull`` so that no
CoACD run is needed (one convex part per object for FCL and MuJoCo). ``--source primitives`` uses
``labelers.testing.clutter_state`` instead. The labels are those of a VGN-like spec: 120 surface points × 6 yaws,
FCL on the swept hand, force closure over μ ∈ {0.2 … 1.2}, a MuJoCo trial (approach, close, lift 0.1 m) for
every collision-free candidate, VGN's widest-run rule.

Goals (issue 3, 2-core machine, per core): fully labelled vgn-pile scene <= 1.7 s (VGN's generator: 17 s);
>= 100 physics trials/s; >= 20,000 candidates/s through collision + force closure; >= 50,000 suction points/s.
Everything runs in one process on one core. Concurrent load distorts the figures (the load average is printed).

This module times the stages (:func:`run`) and holds the command line; the studies of the shipped recipes and of
a GraspNet export (``--grasp-recipe``, ``--suction-recipe``, ``--graspnet-export``) are in
:mod:`graspfactory.benchmarks.perf.label_studies`, the clock in :mod:`graspfactory.benchmarks.perf.clock`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import tempfile
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from graspfactory.benchmarks.perf.clock import clock, clock_name, timeit
from graspfactory.benchmarks.perf.label_studies import (
    VGN_SECONDS_PER_SCENE,
    grasp_recipe,
    graspnet_export_check,
    print_graspnet_check,
    print_recipe,
    print_suction,
    shipped_records,
    suction_recipe,
)

if TYPE_CHECKING:
    from graspfactory.factory.core.payloads import SceneRecord, SceneState
    from graspfactory.labelers.collision import SceneCollider
    from graspfactory.labelers.gripper import GripperSpec
    from graspfactory.labelers.physics import GraspSimulator
    from graspfactory.labelers.samplers import Candidates
    from graspfactory.labelers.scene import SceneGeometry
    from graspfactory.labelers.spec import LabelsSpec

ROOT = pathlib.Path(__file__).resolve().parents[2]
VGN_TRIALS_PER_SECOND = 42.0


# ---------------------------------------------------------------------------------------------- scenes

def vgn_pile_states(n: int, seed: int = 0) -> list:
    """``n`` settled vgn-pile scenes of random_urdfs 000–049 (see module docstring)."""
    from graspfactory.factory.assets import build_library
    from graspfactory.factory.core.rng import scene_rng
    from graspfactory.factory.scene import build_scene
    from graspfactory.factory.spec import load_spec

    spec = load_spec(ROOT / "scene_specs" / "vgn-pile.yaml", overrides=["objects.decomposition.method=convex_hull"])
    lib = build_library(spec.objects, base_dir=ROOT / "scene_specs", cache_dir=pathlib.Path(tempfile.mkdtemp()))
    keep = tuple(a for a in lib.assets if a.asset_id.rsplit("/", 1)[-1].isdigit()
                 and int(a.asset_id.rsplit("/", 1)[-1]) < 50)
    lib = dataclasses.replace(lib, assets=keep or lib.assets)
    out, i = [], 0
    while len(out) < n and i < 4 * n + 10:
        rng = scene_rng(seed, i, "scene")
        count = int(spec.objects.count.sample(rng))
        assets = lib.sample(rng, count, spec.objects.size, spec.objects.density, spec.objects.friction)
        try:
            st = build_scene(spec, assets, rng)
            if len(st.assets):
                out.append(st)
        except Exception:  # noqa: BLE001 - a scene that fails to build is skipped in a benchmark
            pass
        i += 1
    return out


def primitive_states(n: int, seed: int = 0) -> list:
    from graspfactory.factory.testing.labelers import clutter_state

    rng = np.random.default_rng(seed)
    return [clutter_state(rng, int(rng.poisson(4) + 1)) for _ in range(n)]


# ---------------------------------------------------------------------------------------------- loops

def sample_loop(points, normals, rng, n_points, yaws, depth, tip_offset):
    """Per-grasp Python loop equivalent of ``sample_surface_normal``."""
    from graspfactory.factory.core.frames import frame_from_axes

    out = []
    ok = np.flatnonzero(normals[:, 2] > -0.1)
    for _ in range(n_points):
        i = ok[int(rng.integers(len(ok)))]
        d = rng.uniform(*depth)
        z = -normals[i]
        ref = np.array([0.0, 1.0, 0.0]) if abs(z[0]) > 0.99 else np.array([1.0, 0.0, 0.0])
        R0 = frame_from_axes(z, ref)
        for a in np.linspace(0, np.pi, yaws):
            c, s = np.cos(a), np.sin(a)
            R = R0 @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
            out.append((points[i] + (d - tip_offset) * z, R))
    return out


def contacts_fc_loop(geom, gripper, pos, R, mus):
    from graspfactory.labelers.collision import finger_contacts
    from graspfactory.labelers.oracles import min_mu_loop

    res = []
    for i in range(len(pos)):
        fc = finger_contacts(geom, gripper, pos[i:i + 1], R[i:i + 1])
        res.append(min_mu_loop(fc.points, fc.normals, mus)[0] if fc.valid[0] else np.inf)
    return np.asarray(res)


# ---------------------------------------------------------------------------------------------- main

#: force-closure friction grid of the VGN-like labels :func:`run` times
MUS = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)


@dataclass
class Rate:
    """Work done (``n`` candidates, trials or points) and the seconds it took (:func:`clock`), summed over
    scenes."""

    s: float = 0.0
    n: int = 0

    def add(self, seconds: float, n: int) -> None:
        self.s += seconds
        self.n += n

    def per_s(self) -> float:
        """Work per second (NaN where nothing was timed)."""
        return self.n / self.s if self.s > 0 else float("nan")


@dataclass
class StageTally:
    """What :func:`run` measures over its scenes: per stage the batched path and its per-grasp loop (``*_loop``),
    the fully labelled scene's seconds and trials, the naive scene's seconds and the objects per scene."""

    sample: Rate = field(default_factory=Rate)
    sample_loop: Rate = field(default_factory=Rate)
    coll: Rate = field(default_factory=Rate)
    coll_loop: Rate = field(default_factory=Rate)
    fc: Rate = field(default_factory=Rate)
    fc_loop: Rate = field(default_factory=Rate)
    phys: Rate = field(default_factory=Rate)
    phys_loop: Rate = field(default_factory=Rate)
    suc: Rate = field(default_factory=Rate)
    suc_ref: Rate = field(default_factory=Rate)
    suc_loop: Rate = field(default_factory=Rate)
    scene_s: list[float] = field(default_factory=list)
    scene_naive_s: list[float] = field(default_factory=list)
    trials_per_scene: list[int] = field(default_factory=list)
    objects: list[int] = field(default_factory=list)


@dataclass
class Agreement:
    """Analytic (min_mu <= 0.4, collision-free) against physics on the trialled candidates: counts."""

    n: int = 0
    tp: int = 0
    fp: int = 0
    fn: int = 0
    tn: int = 0
    at_object_friction_agree: int = 0


@dataclass
class StageInputs:
    """One scene's inputs that the per-grasp loops reuse: geometry, collider and simulator, the 480 surface
    samples ``p``, ``n`` (m, world) the candidates ``c`` were drawn from, and the 20,000 suction points
    ``sp``, ``sn``, ``so`` (points m, normals, object index)."""

    geom: SceneGeometry
    col: SceneCollider
    sim: GraspSimulator
    p: np.ndarray
    n: np.ndarray
    c: Candidates
    sp: np.ndarray
    sn: np.ndarray
    so: np.ndarray


def vgn_like_labels() -> LabelsSpec:
    """The labels of a VGN-like spec (module docstring): 120 points × 6 yaws, FCL, force closure over
    :data:`MUS`, a physics trial for every collision-free candidate."""
    from graspfactory.factory.core.errors import Ctx
    from graspfactory.labelers.spec import parse_labels

    return parse_labels({
        "grasps": {"sampler": {"type": "surface_normal", "points": 120, "yaws": 6, "keep": "all"},
                   "collision": True, "force_closure": {"mu": list(MUS), "success_mu": 0.4},
                   "physics": {"lift": 0.1, "shake": False}},
        "suction": False, "graspness": False}, Ctx())


def _label_full_scene(tally: StageTally, agree: Agreement, pos_frac: dict[str, list[float]], labels: LabelsSpec,
                      g: GripperSpec, st: SceneState, rec: SceneRecord, si: int) -> None:
    """The headline figure, scene ``si``: geometry + sampling + FCL + contacts + FC + physics timed in one
    ``run_labels``; the analytic-vs-physics agreement and the positive fractions of its grasps."""
    from graspfactory.factory.core.payloads import GraspOutcome
    from graspfactory.labelers import run_labels

    t_scene, ls = timeit(run_labels, labels, g, rec, np.random.default_rng(100 + si))
    G = ls.grasps
    tally.scene_s.append(t_scene)
    ran = G.physics != GraspOutcome.NOT_RUN
    tally.trials_per_scene.append(int(ran.sum()))
    an = (G.min_mu <= 0.4) & ~G.collision
    ph = G.physics == GraspOutcome.SUCCESS
    agree.n += int(ran.sum())
    agree.tp += int((an & ph)[ran].sum())
    agree.fp += int((an & ~ph)[ran].sum())
    agree.fn += int((~an & ph)[ran].sum())
    agree.tn += int((~an & ~ph)[ran].sum())
    fr = np.array([st.assets[k].friction if k >= 0 else 0.0 for k in G.object_index])
    an_f = (G.min_mu <= fr + 1e-6) & ~G.collision  # analytic at the object's own friction
    agree.at_object_friction_agree += int((an_f == ph)[ran].sum())
    pos_frac["collision_free"].append(float((~G.collision).mean()))
    pos_frac["force_closure@0.4"].append(float(an.mean()))
    if ran.any():
        pos_frac["physics_success_of_run"].append(float(ph[ran].mean()))
    pos_frac["final_success"].append(float(G.success.mean()))
    pos_frac["vgn_label_any_yaw"].append(float(G.success.reshape(-1, 6).any(axis=1).mean()))


def _time_stages(tally: StageTally, pos_frac: dict[str, list[float]], labels: LabelsSpec, g: GripperSpec,
                 st: SceneState, rec: SceneRecord, si: int) -> StageInputs:
    """Each batched stage of scene ``si`` timed on its own (sampling, collision, contacts + force closure on
    every candidate, physics on the collision-free ones, suction fast and every-ray), plus the antipodal
    labeler's positive fraction; returns the inputs the per-grasp loops reuse."""
    from graspfactory.factory.core.errors import Ctx
    from graspfactory.labelers import run_labels
    from graspfactory.labelers.collision import SceneCollider, check_collision, finger_contacts
    from graspfactory.labelers.gripper import SuctionCupSpec
    from graspfactory.labelers.oracles import suction_scores_reference
    from graspfactory.labelers.physics import GraspSimulator
    from graspfactory.labelers.quality import min_friction, min_mu_over_list
    from graspfactory.labelers.samplers import sample_surface_normal
    from graspfactory.labelers.scene import SceneGeometry
    from graspfactory.labelers.spec import parse_labels
    from graspfactory.labelers.suction import suction_scores

    rng = np.random.default_rng(si)
    geom = SceneGeometry(st)
    p, n, o = geom.sample_surface(480, rng)
    ts, c = timeit(sample_surface_normal, p, n, rng, n_points=120, yaws=6, tip_offset=g.tip_offset,
                   object_index=o, repeat=3)
    tally.sample.add(ts, len(c))
    col = SceneCollider(geom)
    tc, hit = timeit(check_collision, col, g, c.position, c.R, approach=0.05)
    tally.coll.add(tc, len(c))
    free = np.flatnonzero(~hit)

    # contacts + force closure on *every* candidate (as a grid labeler would), to measure its rate
    def fc_all(pos, R, geom=geom):
        fc = finger_contacts(geom, g, pos, R)
        return min_mu_over_list(np.where(fc.valid, min_friction(fc.points, fc.normals), np.inf), MUS)

    tf, _ = timeit(fc_all, c.position, c.R)
    tally.fc.add(tf, len(c))
    sim = GraspSimulator(st, g, labels.grasps.physics)
    if len(free):
        tp, _ = timeit(sim.run, c.position[free], c.R[free], c.object_index[free])
        tally.phys.add(tp, len(free))
    sp, sn, so = geom.sample_surface(20000, rng)
    tsu, sc = timeit(suction_scores, geom, sp, sn, so, SuctionCupSpec())
    tally.suc.add(tsu, len(sp))
    tsr, _ = timeit(suction_scores_reference, geom, sp, sn, so, SuctionCupSpec())  # every ray, same points
    tally.suc_ref.add(tsr, len(sp))
    pos_frac["suction_score>0.5"].append(float((sc.score > 0.5).mean()))
    anti = parse_labels({"grasps": {"sampler": {"type": "antipodal", "pairs": 120, "rolls": 6},
                                    "physics": False}}, Ctx())
    pos_frac["antipodal_final_success"].append(float(run_labels(anti, g, rec, np.random.default_rng(si))
                                                     .grasps.success.mean()))
    return StageInputs(geom, col, sim, p, n, c, sp, sn, so)


def _time_loops(tally: StageTally, labels: LabelsSpec, g: GripperSpec, st: SceneState, x: StageInputs,
                physics_loop_trials: int) -> None:
    """The straightforward per-grasp loops on the same inputs as :func:`_time_stages`, and the naive full scene
    (a physics trial for every candidate, no FCL short-cut, plus the analytic loops extrapolated)."""
    from graspfactory.labelers.gripper import SuctionCupSpec
    from graspfactory.labelers.oracles import check_collision_loop, suction_scores_loop
    from graspfactory.labelers.physics import GraspSimulator

    c = x.c
    tsl, cl = timeit(sample_loop, x.p, x.n, np.random.default_rng(0), 120, 6, (-0.005, 0.055), g.tip_offset)
    tally.sample_loop.add(tsl, len(cl))
    k = min(len(c), 240)
    tcl, hl = timeit(check_collision_loop, x.col, g, c.position[:k], c.R[:k], approach=0.05)
    tally.coll_loop.add(tcl, k)
    tfl, _ = timeit(contacts_fc_loop, x.geom, g, c.position[:k], c.R[:k], MUS)
    tally.fc_loop.add(tfl, k)
    # physics loop: a fresh model per trial (as VGN re-spawns its hand), every candidate tried
    m = min(physics_loop_trials, len(c))
    t0 = clock()
    for i in range(m):
        GraspSimulator(st, g, labels.grasps.physics).trial(c.position[i], c.R[i], int(c.object_index[i]))
    tally.phys_loop.add(clock() - t0, m)
    # a naive full scene: a physics trial for every one of the 720 candidates (no FCL short-cut), reusing
    # one model; plus the analytic per-grasp loops extrapolated from the 240-candidate subset
    t0 = clock()
    x.sim.run(c.position, c.R, c.object_index)
    tally.scene_naive_s.append(clock() - t0 + (tcl + tfl) * len(c) / k + tsl)
    m2 = min(200, len(x.sp))
    tsul, _ = timeit(suction_scores_loop, x.geom, x.sp[:m2], x.sn[:m2], x.so[:m2], SuctionCupSpec())
    tally.suc_loop.add(tsul, m2)


def _run_summary(tally: StageTally, agree: Agreement, pos_frac: dict[str, list[float]],
                 scenes: int) -> dict[str, Any]:
    """The figures :func:`run` returns (see :func:`_print`)."""
    t = tally
    res = {
        "scenes": scenes,
        "objects_per_scene": float(np.mean(t.objects)) if t.objects else 0.0,
        "sampling_candidates_per_s": t.sample.per_s(), "sampling_loop_candidates_per_s": t.sample_loop.per_s(),
        "collision_candidates_per_s": t.coll.per_s(), "collision_loop_candidates_per_s": t.coll_loop.per_s(),
        "force_closure_candidates_per_s": t.fc.per_s(), "force_closure_loop_candidates_per_s": t.fc_loop.per_s(),
        "physics_trials_per_s": t.phys.per_s(), "physics_loop_trials_per_s": t.phys_loop.per_s(),
        "suction_points_per_s": t.suc.per_s(), "suction_loop_points_per_s": t.suc_loop.per_s(),
        "suction_reference_points_per_s": t.suc_ref.per_s(),
        "scene_s_mean": float(np.mean(t.scene_s)), "scene_s_max": float(np.max(t.scene_s)),
        "scene_naive_s": float(np.mean(t.scene_naive_s)) if t.scene_naive_s else float("nan"),
        "labels_per_scene": 120, "candidates_per_scene": 720,
        "trials_per_scene_mean": float(np.mean(t.trials_per_scene)),
        "agreement": dataclasses.asdict(agree),
        "positive_fraction": {k: (float(np.mean(v)) if v else float("nan")) for k, v in pos_frac.items()},
    }
    cf = t.coll.s + t.fc.s * (t.phys.n / max(t.fc.n, 1))
    res["collision_plus_force_closure_candidates_per_s"] = t.coll.n / cf if cf > 0 else float("nan")
    cfl = (t.coll_loop.s + t.fc_loop.s * 0.05) / max(t.coll_loop.n, 1)
    res["collision_plus_force_closure_loop_candidates_per_s"] = 1.0 / cfl if cfl > 0 else float("nan")
    a = agree
    res["agreement_fraction"] = (a.tp + a.tn) / a.n if a.n else float("nan")
    res["agreement_fraction_at_object_friction"] = a.at_object_friction_agree / a.n if a.n else float("nan")
    return res


def run(states: list[SceneState], *, loop_scenes: int = 1, physics_loop_trials: int = 10) -> dict[str, Any]:
    """Label ``states`` with the VGN-like spec (:func:`vgn_like_labels`): the fully labelled scene, each stage
    batched, and on the first ``loop_scenes`` scenes the per-grasp loops; returns the figures (:func:`_print`)."""
    from graspfactory.factory.testing.labelers import make_record
    from graspfactory.labelers.gripper import preset

    g = preset("franka")
    labels = vgn_like_labels()
    tally, agree = StageTally(), Agreement()
    pos_frac: dict[str, list[float]] = {k: [] for k in (
        "collision_free", "force_closure@0.4", "physics_success_of_run", "final_success", "vgn_label_any_yaw",
        "suction_score>0.5", "antipodal_final_success")}
    for si, st in enumerate(states):
        rec = make_record(st, cloud_points=2000, seed=si)
        tally.objects.append(len(st.assets))
        _label_full_scene(tally, agree, pos_frac, labels, g, st, rec, si)
        x = _time_stages(tally, pos_frac, labels, g, st, rec, si)
        if si < loop_scenes:  # the straightforward per-grasp loops, same inputs
            _time_loops(tally, labels, g, st, x, physics_loop_trials)
    return _run_summary(tally, agree, pos_frac, len(states))



def _print(res: dict[str, Any], load: tuple[float, float, float]) -> None:
    print(f"labelers throughput, one process (one core), timed by {clock_name()}; "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"scenes: {res['scenes']}  objects/scene: {res['objects_per_scene']:.1f}")
    rows = [
        ("sampling (surface_normal)", "candidates/s", "sampling_candidates_per_s", "sampling_loop_candidates_per_s"),
        ("collision (FCL, swept hand)", "candidates/s", "collision_candidates_per_s",
         "collision_loop_candidates_per_s"),
        ("contacts + force closure", "candidates/s", "force_closure_candidates_per_s",
         "force_closure_loop_candidates_per_s"),
        ("collision + force closure (pile mix)", "candidates/s", "collision_plus_force_closure_candidates_per_s",
         "collision_plus_force_closure_loop_candidates_per_s"),
        ("physics trials (approach, close, lift)", "trials/s", "physics_trials_per_s", "physics_loop_trials_per_s"),
        ("suction (SuctionNet seal 72 bins, wrench, collision; flatness)", "points/s", "suction_points_per_s",
         "suction_loop_points_per_s"),
        ("suction, every ray of every point (reference)", "points/s", "suction_reference_points_per_s",
         "suction_loop_points_per_s"),
    ]
    print(f"{'stage':46s} {'unit':13s} {'batched':>12s} {'per-grasp loop':>15s} {'ratio':>7s}")
    for name, unit, k, kl in rows:
        v, vl = res[k], res[kl]
        print(f"{name:46s} {unit:13s} {v:12.0f} {vl:15.0f} {v / vl if vl == vl and vl > 0 else float('nan'):7.1f}")
    print(f"fully labelled vgn-pile scene (120 points x 6 yaws, every candidate decided): "
          f"{res['scene_s_mean']:.2f} s mean, {res['scene_s_max']:.2f} s max; "
          f"{res['trials_per_scene_mean']:.0f} trials/scene; VGN generator {VGN_SECONDS_PER_SCENE:.0f} s "
          f"-> {VGN_SECONDS_PER_SCENE / res['scene_s_mean']:.1f}x; naive loop {res['scene_naive_s']:.2f} s")
    a = res["agreement"]
    print(f"analytic (min_mu <= 0.4) vs physics on {a['n']} trials: agreement {res['agreement_fraction']:.3f} "
          f"(tp {a['tp']}, fp {a['fp']}, fn {a['fn']}, tn {a['tn']}); "
          f"at each object's own friction: {res['agreement_fraction_at_object_friction']:.3f}")
    print("positive fraction per labeler: " + ", ".join(f"{k} {v:.3f}" for k, v in res["positive_fraction"].items()))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=3, help="scenes to label (50 for the agreement figure)")
    ap.add_argument("--source", choices=("vgn-pile", "primitives"), default="vgn-pile")
    ap.add_argument("--loop-scenes", type=int, default=1, help="scenes on which the per-grasp loops also run")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=pathlib.Path, default=None, help="also write the figures as JSON")
    ap.add_argument("--wall", action="store_true", help="time with the wall clock instead of process CPU time")
    ap.add_argument("--grasp-recipe", metavar="SPEC", default=None,
                    help="only the grasp recipe of a shipped spec (e.g. vgn-pile) on --scenes of its own scenes")
    ap.add_argument("--suction-recipe", metavar="SPEC", default=None,
                    help="only the suction labels of a shipped spec (e.g. vgn-pile) on --scenes of its own scenes: "
                         "points/s/core beside the every-ray reference")
    ap.add_argument("--graspnet-export", metavar="DIR", type=pathlib.Path, default=None,
                    help="only check a GraspNet export (graspfactory export graspnet) with graspnetAPI's gripper model")
    ap.add_argument("--override", action="append", default=[],
                    help="spec override for --grasp-recipe (say which and why when reporting its figures)")
    args = ap.parse_args(argv)
    if args.wall:
        os.environ["GF_BENCH_WALL"] = "1"
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    def done(res: dict) -> int:
        if args.json:
            args.json.write_text(json.dumps(res, indent=2))
        return 0

    if args.graspnet_export:
        res = graspnet_export_check(args.graspnet_export)
        print_graspnet_check(res, args.graspnet_export)
        return done(res)
    for recipe, label, show in ((args.suction_recipe, suction_recipe, print_suction),
                                (args.grasp_recipe, grasp_recipe, print_recipe)):
        if recipe:
            res = label(*shipped_records(args.scenes, recipe, tuple(args.override)))
            show(res, os.getloadavg())
            return done(res)
    states = vgn_pile_states(args.scenes, args.seed) if args.source == "vgn-pile" else \
        primitive_states(args.scenes, args.seed)
    res = run(states, loop_scenes=args.loop_scenes)
    res["source"] = args.source
    _print(res, os.getloadavg())
    return done(res)


if __name__ == "__main__":
    raise SystemExit(main())
