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
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import tempfile
import time
from typing import Any

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
VGN_SECONDS_PER_SCENE = 17.0
VGN_TRIALS_PER_SECOND = 42.0


def _clock() -> float:
    """CPU seconds of this process (per-core throughput = work / CPU time; robust to other processes
    sharing the cores). ``--wall`` switches to wall-clock time."""
    return time.perf_counter() if os.environ.get("GF_BENCH_WALL") else time.process_time()


def _timeit(fn, *a, repeat: int = 1, **kw):
    best, out = np.inf, None
    for _ in range(repeat):
        t = _clock()
        out = fn(*a, **kw)
        best = min(best, _clock() - t)
    return best, out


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
    from graspfactory.labelers.quality import min_mu_loop

    res = []
    for i in range(len(pos)):
        fc = finger_contacts(geom, gripper, pos[i:i + 1], R[i:i + 1])
        res.append(min_mu_loop(fc.points, fc.normals, mus)[0] if fc.valid[0] else np.inf)
    return np.asarray(res)


# ---------------------------------------------------------------------------------------------- main

def run(states: list, *, loop_scenes: int = 1, physics_loop_trials: int = 10) -> dict[str, Any]:
    from graspfactory.factory.core.errors import Ctx
    from graspfactory.factory.core.payloads import GraspOutcome
    from graspfactory.factory.testing.labelers import make_record
    from graspfactory.labelers import run_labels
    from graspfactory.labelers.collision import SceneCollider, check_collision, check_collision_loop, finger_contacts
    from graspfactory.labelers.gripper import preset
    from graspfactory.labelers.physics import GraspSimulator
    from graspfactory.labelers.quality import min_friction, min_mu_over_list
    from graspfactory.labelers.samplers import sample_surface_normal
    from graspfactory.labelers.scene import SceneGeometry
    from graspfactory.labelers.spec import parse_labels
    from graspfactory.labelers.suction import suction_scores, suction_scores_loop, suction_scores_reference

    g = preset("franka")
    mus = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)
    labels = parse_labels({
        "grasps": {"sampler": {"type": "surface_normal", "points": 120, "yaws": 6, "keep": "all"},
                   "collision": True, "force_closure": {"mu": list(mus), "success_mu": 0.4},
                   "physics": {"lift": 0.1, "shake": False}},
        "suction": False, "graspness": False}, Ctx())
    acc: dict[str, list] = {k: [] for k in (
        "sample_s", "sample_n", "sample_loop_s", "sample_loop_n", "coll_s", "coll_n", "coll_loop_s", "coll_loop_n",
        "fc_s", "fc_n", "fc_loop_s", "fc_loop_n", "phys_s", "phys_n", "phys_loop_s", "phys_loop_n", "suc_s", "suc_n",
        "suc_ref_s", "suc_ref_n", "suc_loop_s", "suc_loop_n", "scene_s", "scene_naive_s", "scene_naive_n", "trials_per_scene", "objects")}
    agree = {"n": 0, "tp": 0, "fp": 0, "fn": 0, "tn": 0, "at_object_friction_agree": 0}
    pos_frac: dict[str, list] = {k: [] for k in ("collision_free", "force_closure@0.4", "physics_success_of_run",
                                                 "final_success", "vgn_label_any_yaw", "suction_score>0.5",
                                                 "antipodal_final_success")}
    for si, st in enumerate(states):
        rng = np.random.default_rng(si)
        rec = make_record(st, cloud_points=2000, seed=si)
        acc["objects"].append(len(st.assets))
        # --- full scene (the headline figure): geometry + sampling + FCL + contacts + FC + physics
        t_scene, ls = _timeit(run_labels, labels, g, rec, np.random.default_rng(100 + si))
        G = ls.grasps
        acc["scene_s"].append(t_scene)
        ran = G.physics != GraspOutcome.NOT_RUN
        acc["trials_per_scene"].append(int(ran.sum()))
        an = (G.min_mu <= 0.4) & ~G.collision
        ph = G.physics == GraspOutcome.SUCCESS
        agree["n"] += int(ran.sum())
        agree["tp"] += int((an & ph)[ran].sum())
        agree["fp"] += int((an & ~ph)[ran].sum())
        agree["fn"] += int((~an & ph)[ran].sum())
        agree["tn"] += int((~an & ~ph)[ran].sum())
        fr = np.array([st.assets[k].friction if k >= 0 else 0.0 for k in G.object_index])
        an_f = (G.min_mu <= fr + 1e-6) & ~G.collision  # analytic at the object's own friction
        agree["at_object_friction_agree"] += int((an_f == ph)[ran].sum())
        pos_frac["collision_free"].append(float((~G.collision).mean()))
        pos_frac["force_closure@0.4"].append(float(an.mean()))
        if ran.any():
            pos_frac["physics_success_of_run"].append(float(ph[ran].mean()))
        pos_frac["final_success"].append(float(G.success.mean()))
        pos_frac["vgn_label_any_yaw"].append(float(G.success.reshape(-1, 6).any(axis=1).mean()))

        # --- stages separately
        geom = SceneGeometry(st)
        p, n, o = geom.sample_surface(480, rng)
        ts, c = _timeit(sample_surface_normal, p, n, rng, n_points=120, yaws=6, tip_offset=g.tip_offset,
                        object_index=o, repeat=3)
        acc["sample_s"].append(ts)
        acc["sample_n"].append(len(c))
        col = SceneCollider(geom)
        tc, hit = _timeit(check_collision, col, g, c.position, c.R, approach=0.05)
        acc["coll_s"].append(tc)
        acc["coll_n"].append(len(c))
        free = np.flatnonzero(~hit)
        # contacts + force closure on *every* candidate (as a grid labeler would), to measure its rate
        def fc_all(pos, R, geom=geom):
            fc = finger_contacts(geom, g, pos, R)
            return min_mu_over_list(np.where(fc.valid, min_friction(fc.points, fc.normals), np.inf), mus)
        tf, _ = _timeit(fc_all, c.position, c.R)
        acc["fc_s"].append(tf)
        acc["fc_n"].append(len(c))
        sim = GraspSimulator(st, g, labels.grasps.physics)
        if len(free):
            tp, _ = _timeit(sim.run, c.position[free], c.R[free], c.object_index[free])
            acc["phys_s"].append(tp)
            acc["phys_n"].append(len(free))
        sp, sn, so = geom.sample_surface(20000, rng)
        from graspfactory.labelers.gripper import SuctionCupSpec

        tsu, sc = _timeit(suction_scores, geom, sp, sn, so, SuctionCupSpec())
        acc["suc_s"].append(tsu)
        acc["suc_n"].append(len(sp))
        tsr, _ = _timeit(suction_scores_reference, geom, sp, sn, so, SuctionCupSpec())  # every ray, same points
        acc["suc_ref_s"].append(tsr)
        acc["suc_ref_n"].append(len(sp))
        pos_frac["suction_score>0.5"].append(float((sc.score > 0.5).mean()))
        anti = parse_labels({"grasps": {"sampler": {"type": "antipodal", "pairs": 120, "rolls": 6},
                                        "physics": False}}, Ctx())
        pos_frac["antipodal_final_success"].append(float(run_labels(anti, g, rec, np.random.default_rng(si))
                                                         .grasps.success.mean()))
        if si < loop_scenes:  # the straightforward per-grasp loops, same inputs
            tsl, cl = _timeit(sample_loop, p, n, np.random.default_rng(0), 120, 6, (-0.005, 0.055), g.tip_offset)
            acc["sample_loop_s"].append(tsl)
            acc["sample_loop_n"].append(len(cl))
            k = min(len(c), 240)
            tcl, hl = _timeit(check_collision_loop, col, g, c.position[:k], c.R[:k], approach=0.05)
            acc["coll_loop_s"].append(tcl)
            acc["coll_loop_n"].append(k)
            tfl, _ = _timeit(contacts_fc_loop, geom, g, c.position[:k], c.R[:k], mus)
            acc["fc_loop_s"].append(tfl)
            acc["fc_loop_n"].append(k)
            # physics loop: a fresh model per trial (as VGN re-spawns its hand), every candidate tried
            m = min(physics_loop_trials, len(c))
            t0 = _clock()
            for i in range(m):
                GraspSimulator(st, g, labels.grasps.physics).trial(c.position[i], c.R[i], int(c.object_index[i]))
            acc["phys_loop_s"].append(_clock() - t0)
            acc["phys_loop_n"].append(m)
            # a naive full scene: a physics trial for every one of the 720 candidates (no FCL short-cut), reusing
            # one model; plus the analytic per-grasp loops extrapolated from the 240-candidate subset
            t0 = _clock()
            sim.run(c.position, c.R, c.object_index)
            acc["scene_naive_s"].append(_clock() - t0 + (tcl + tfl) * len(c) / k + tsl)
            acc["scene_naive_n"].append(len(c))
            m2 = min(200, len(sp))
            tsul, _ = _timeit(suction_scores_loop, geom, sp[:m2], sn[:m2], so[:m2], SuctionCupSpec())
            acc["suc_loop_s"].append(tsul)
            acc["suc_loop_n"].append(m2)

    def rate(k):
        s, n = sum(acc[k + "_s"]), sum(acc[k + "_n"])
        return n / s if s > 0 else float("nan")

    res = {
        "scenes": len(states),
        "objects_per_scene": float(np.mean(acc["objects"])) if acc["objects"] else 0.0,
        "sampling_candidates_per_s": rate("sample"), "sampling_loop_candidates_per_s": rate("sample_loop"),
        "collision_candidates_per_s": rate("coll"), "collision_loop_candidates_per_s": rate("coll_loop"),
        "force_closure_candidates_per_s": rate("fc"), "force_closure_loop_candidates_per_s": rate("fc_loop"),
        "physics_trials_per_s": rate("phys"), "physics_loop_trials_per_s": rate("phys_loop"),
        "suction_points_per_s": rate("suc"), "suction_loop_points_per_s": rate("suc_loop"),
        "suction_reference_points_per_s": rate("suc_ref"),
        "scene_s_mean": float(np.mean(acc["scene_s"])), "scene_s_max": float(np.max(acc["scene_s"])),
        "scene_naive_s": float(np.mean(acc["scene_naive_s"])) if acc["scene_naive_s"] else float("nan"),
        "labels_per_scene": 120, "candidates_per_scene": 720,
        "trials_per_scene_mean": float(np.mean(acc["trials_per_scene"])),
        "agreement": agree,
        "positive_fraction": {k: (float(np.mean(v)) if v else float("nan")) for k, v in pos_frac.items()},
    }
    cf = sum(acc["coll_s"]) + sum(acc["fc_s"]) * (sum(acc["phys_n"]) / max(sum(acc["fc_n"]), 1))
    res["collision_plus_force_closure_candidates_per_s"] = sum(acc["coll_n"]) / cf if cf > 0 else float("nan")
    cfl = (sum(acc["coll_loop_s"]) + sum(acc["fc_loop_s"]) * 0.05) / max(sum(acc["coll_loop_n"]), 1)
    res["collision_plus_force_closure_loop_candidates_per_s"] = 1.0 / cfl if cfl > 0 else float("nan")
    a = agree
    res["agreement_fraction"] = (a["tp"] + a["tn"]) / a["n"] if a["n"] else float("nan")
    res["agreement_fraction_at_object_friction"] = a["at_object_friction_agree"] / a["n"] if a["n"] else float("nan")
    return res


# ------------------------------------------------------------------------ grasp recipe (shipped spec)

#: VGN's own generator on the same objects (``shared/reference/vgn_baseline.md``): positives per trial, per
#: labelled point, held among the grasps that pass its approach, collision-free share.
#: Grasp-centre shift (m) of the physics noise-floor check in :func:`grasp_recipe`.
SHIFT = 0.0005
#: Trial outcomes VGN's own success rule counts as held (see :func:`grasp_recipe`).
VGN_HELD = (1, 4, 6)  # GraspOutcome SUCCESS, SLIPPED, TWO_OBJECTS
VGN_FIGURES = {"per_trial": (0.024, 0.026), "per_point": (0.078, 0.10), "held_given_free": (0.49, 0.59),
               "collision_free": (0.044, 0.049)}


def shipped_records(n: int, spec_name: str = "vgn-pile", overrides: tuple[str, ...] = ()) -> tuple[Any, list]:
    """The first ``n`` scenes of a shipped spec, built as the pipeline builds them (its own decomposition: CoACD
    for vgn-pile, cached on disk after the first run), rendered and fused, without labels; returns (spec, records)."""
    from graspfactory.factory.executors import make_executor
    from graspfactory.factory.pipeline.generate import build_object_library, decompose_used
    from graspfactory.factory.pipeline.stages import run_scene
    from graspfactory.factory.spec import load_spec

    spec = load_spec(ROOT / "scene_specs" / f"{spec_name}.yaml", overrides=[f"scenes={n}", *overrides])
    lib = decompose_used(spec, build_object_library(spec, lazy=True), make_executor(1), progress=False)
    bare = dataclasses.replace(spec, labels=None)
    return spec, [run_scene(bare, lib, i, "bench") for i in range(n)]


def grasp_recipe(spec: Any, records: list) -> dict[str, Any]:
    """Grasp labels of the shipped spec on its own scenes: seconds per fully labelled scene (grasps: every
    candidate decided), trials/s of the hold-testing trial and of the previous trial on the same candidates, the
    positive rates beside VGN's, and analytic-vs-physics agreement at the simulated pair friction."""
    from graspfactory.factory.core.payloads import GraspOutcome as O
    from graspfactory.labelers import run_labels
    from graspfactory.labelers.collision import PAD_CONTACT_CLASSES, pad_contact_classes
    from graspfactory.labelers.physics import CLOSED_OUTCOMES, GraspSimulator
    from graspfactory.labelers.scene import SceneGeometry
    from graspfactory.labelers.spec import PhysicsSpec

    labels = dataclasses.replace(spec.labels, suction=None, graspness=None)
    g = spec.gripper
    yaws = labels.grasps.sampler.yaws
    acc: dict[str, float] = {k: 0.0 for k in (
        "scene_s", "rows", "pos", "points", "pos_points", "free", "passed", "held", "trials", "agree",
        "new_s", "new_n", "new_closed", "old_s", "old_n", "old_closed", "old_succ", "new_succ", "fc_free",
        "obj_pos", "objects", "held_vgn")}
    per_scene = []
    # one entry per trial: pad-contact class pair, μ*, the pair friction simulated, held, scene, held again when shifted
    per_trial: dict[str, list] = {"pair": [], "mu": [], "pair_mu": [], "held": [], "scene": [], "shift_same": []}
    for r in records:
        t, ls = _timeit(run_labels, labels, g, r, np.random.default_rng(r.index))
        G = ls.grasps
        per_scene.append(t)
        acc["scene_s"] += t
        acc["rows"] += len(G)
        acc["pos"] += int(G.success.sum())
        if len(G) % yaws == 0 and len(G):
            pts = G.success.reshape(-1, yaws).any(axis=1)
            acc["points"] += len(pts)
            acc["pos_points"] += int(pts.sum())
        free = ~G.collision
        acc["free"] += int(free.sum())
        passed = free & (G.physics != O.COLLIDES_ON_APPROACH)
        acc["passed"] += int(passed.sum())
        acc["held"] += int((G.success & passed).sum())
        # VGN's success rule (``check_success``: the hand still touches something and is open > 10 % after the
        # lift, no rise test): our SUCCESS, TWO_OBJECTS and SLIPPED (still touching, rose < hold · lift)
        acc["held_vgn"] += int((np.isin(G.physics, VGN_HELD) & passed).sum())
        ran = G.physics != O.NOT_RUN
        acc["trials"] += int(ran.sum())
        fr = np.array([r.scene.assets[k].friction if k >= 0 else 0.0 for k in G.object_index])
        pair_mu = np.maximum(fr, g.friction)
        an = G.min_mu <= pair_mu + 1e-6
        acc["fc_free"] += int((an & free).sum())
        acc["objects"] += len(r.scene.assets)
        acc["obj_pos"] += len(set(G.object_index[G.success].tolist()) - {-1})
        acc["agree"] += int((an == (G.physics == O.SUCCESS))[ran].sum())
        ph = G.physics == O.SUCCESS
        for key, m in (("tp", an & ph), ("fp", an & ~ph), ("fn", ~an & ph), ("tn", ~an & ~ph)):
            acc[key] = acc.get(key, 0) + int(m[ran].sum())
        for o in np.unique(G.physics[ran & an & ~ph]):  # why analytic positives fail in the trial
            acc[f"fp_{O(o).name}"] = acc.get(f"fp_{O(o).name}", 0) + int(np.sum(G.physics[ran & an & ~ph] == o))
        # the trialled candidates again: the trial that tests a hold vs the previous trial, same inputs
        idx = np.flatnonzero(ran)
        if len(idx):
            R = np.array([_quat_R(q) for q in G.quat_xyzw[idx]])
            cls = pad_contact_classes(SceneGeometry(r.scene), g, G.position[idx], R)
            per_trial["pair"] += ["+".join(sorted(PAD_CONTACT_CLASSES[k] for k in c)) for c in cls]
            per_trial["mu"] += G.min_mu[idx].astype(float).tolist()
            per_trial["pair_mu"] += pair_mu[idx].tolist()
            per_trial["held"] += ph[idx].tolist()
            per_trial["scene"] += [r.index] * len(idx)
            for key, ps, prev in (("new", labels.grasps.physics, False), ("old", PhysicsSpec.previous(), True)):
                sim = GraspSimulator(r.scene, g, ps)
                tt, res = _timeit(sim.run, G.position[idx], R, G.object_index[idx], prev)
                acc[key + "_s"] += tt
                acc[key + "_n"] += len(idx)
                acc[key + "_closed"] += int(np.isin(res.outcome, [int(o) for o in CLOSED_OUTCOMES]).sum())
                acc[key + "_succ"] += int((res.outcome == O.SUCCESS).sum())
                if key == "new":  # the noise floor of the physics label: the same trials, centres moved 0.5 mm
                    d = np.random.default_rng(r.index).normal(size=(len(idx), 3))
                    d *= SHIFT / np.linalg.norm(d, axis=1, keepdims=True)
                    moved = sim.run(G.position[idx] + d, R, G.object_index[idx])
                    same = (moved.outcome == O.SUCCESS) == (res.outcome == O.SUCCESS)
                    acc["self_agree"] = acc.get("self_agree", 0) + int(same.sum())
                    per_trial["shift_same"] += same.tolist()
    a = acc
    div = lambda x, y: x / y if y else float("nan")  # noqa: E731
    pair = np.asarray(per_trial["pair"], dtype=object)
    mu, pmu = np.asarray(per_trial["mu"], float), np.asarray(per_trial["pair_mu"], float)
    held, same = np.asarray(per_trial["held"], bool), np.asarray(per_trial["shift_same"], bool)
    analytic = mu <= pmu + 1e-6
    by_contact = {}  # pad-contact class pair -> trials, held, analytic, both, shift agree
    for k in set(pair.tolist()):
        m = pair == k
        by_contact[k] = {"trials": int(m.sum()), "held": int(held[m].sum()), "analytic": int(analytic[m].sum()),
                         "analytic_held": int((analytic & held)[m].sum()), "shift_agree": int(same[m].sum())}
    return {
        "spec": spec.name, "scenes": len(records), "decomposition": spec.objects.decomposition.method,
        "scene_s_mean": float(np.mean(per_scene)) if per_scene else float("nan"),
        "scene_s_max": float(np.max(per_scene)) if per_scene else float("nan"),
        "trials_per_scene": div(a["trials"], len(records)),
        "trials_per_s": div(a["new_n"], a["new_s"]), "previous_trials_per_s": div(a["old_n"], a["old_s"]),
        "closed_lifted_trials_per_s": div(a["new_closed"], a["new_s"]),
        "previous_closed_lifted_trials_per_s": div(a["old_closed"], a["old_s"]),
        "held_of_trials": div(a["new_succ"], a["new_n"]), "previous_held_of_trials": div(a["old_succ"], a["old_n"]),
        "per_trial": div(a["pos"], a["rows"]), "per_point": div(a["pos_points"], a["points"]),
        "collision_free": div(a["free"], a["rows"]), "held_given_free": div(a["held"], a["passed"]),
        "held_given_free_vgn_rule": div(a["held_vgn"], a["passed"]),
        "agreement_at_pair_mu": div(a["agree"], a["trials"]),
        "physics_self_agreement_shift_0.5mm": div(a.get("self_agree", 0), a["new_n"]),
        "confusion_at_pair_mu": {k: int(a.get(k, 0)) for k in ("tp", "fp", "fn", "tn")},
        "false_positive_outcomes": {k[3:]: int(v) for k, v in a.items() if k.startswith("fp_")},
        "force_closure_at_pair_mu_of_free": div(a["fc_free"], a["free"]),
        "objects_with_a_positive": div(a["obj_pos"], a["objects"]),
        "by_pad_contact": dict(sorted(by_contact.items(), key=lambda kv: -kv[1]["trials"])),
        "classwise_friction_rule": classwise_friction_rule(
            pair, mu, held, np.asarray(per_trial["scene"], np.int64), pair_mu=pmu),
    }


#: μ* thresholds :func:`classwise_friction_rule` chooses from (inf: every valid contact pair is positive)
RULE_THRESHOLDS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.5, 2.0, 3.0, 5.0, np.inf)


def classwise_friction_rule(pair: np.ndarray, mu: np.ndarray, held: np.ndarray, group: np.ndarray, *,
                            folds: int = 5, pair_mu: float | np.ndarray = 1.0) -> dict[str, Any]:
    """How far an analytic label that knows where the pads meet the object could get: per pad-contact class pair
    a μ* threshold (from :data:`RULE_THRESHOLDS`) chosen on ``folds − 1`` folds of the scenes and scored on the
    remaining one (folds by ``group`` mod ``folds``: whole scenes, so no scene is scored by a rule fitted on it).

    pair : (N,) class-pair keys; mu : (N,) μ* (inf: no antipodal pair); held : (N,) bool trial outcome;
    group : (N,) scene index; pair_mu : scalar or (N,) friction the trial simulated (the plain rule's threshold,
    and the threshold of a class pair no training fold has). Returns the cross-validated agreement, the agreement
    of the rule fitted on every trial (in-sample: an upper bound for any rule of this form), the thresholds fitted
    on every trial, and the agreement of the plain rule μ* <= ``pair_mu`` on the same trials."""
    pair, mu, held, group = np.asarray(pair, dtype=object), np.asarray(mu, float), np.asarray(held, bool), \
        np.asarray(group)
    base = np.broadcast_to(np.asarray(pair_mu, float), mu.shape)
    th_grid = np.asarray(RULE_THRESHOLDS, float)

    def fit(m: np.ndarray) -> dict[str, float]:
        out = {}
        for k in sorted(set(pair[m].tolist())):
            sel = m & (pair == k)
            hits = [int(((mu[sel] <= t) == held[sel]).sum()) for t in th_grid]
            out[k] = float(th_grid[int(np.argmax(hits))])  # ties: the smallest threshold
        return out

    def predict(th: dict[str, float]) -> np.ndarray:
        return mu <= np.array([th.get(k, b) for k, b in zip(pair, base, strict=True)], float) + 1e-6

    n = len(held)
    if n == 0:
        return {"trials": 0, "cv_agreement": float("nan"), "in_sample_agreement": float("nan"), "thresholds": {},
                "plain_agreement": float("nan"), "folds": folds}
    fold = np.asarray(group, np.int64) % folds
    cv = np.zeros(n, bool)
    for f in range(folds):
        test = fold == f
        if test.any():
            cv[test] = predict(fit(~test))[test]
    th = fit(np.ones(n, bool))
    return {"trials": n, "folds": folds, "cv_agreement": float((cv == held).mean()),
            "in_sample_agreement": float((predict(th) == held).mean()), "thresholds": th,
            "plain_agreement": float(((mu <= base + 1e-6) == held).mean())}


def _quat_R(q: np.ndarray) -> np.ndarray:
    from graspfactory.factory.core.frames import quat_to_matrix

    return quat_to_matrix(np.asarray(q, float)[None])[0]


def _print_recipe(res: dict[str, Any], load: tuple[float, float, float]) -> None:
    clock = "wall clock" if os.environ.get("GF_BENCH_WALL") else "process CPU time"
    print(f"grasp recipe of {res['spec']} (its own {res['decomposition']} decomposition, cloud sampling), "
          f"{res['scenes']} scenes, one core, {clock}; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"CPU {_cpu_model()}")
    print(f"fully labelled scene (grasps, every candidate decided): {res['scene_s_mean']:.2f} s mean, "
          f"{res['scene_s_max']:.2f} s max (goal <= 1.7 s; VGN's generator {VGN_SECONDS_PER_SCENE:.0f} s); "
          f"{res['trials_per_scene']:.0f} trials/scene")
    print(f"{'trial':34s} {'trials/s':>9s} {'closed+lifted/s':>16s} {'held of trials':>15s}")
    print(f"{'hold test (this labeler)':34s} {res['trials_per_s']:9.1f} {res['closed_lifted_trials_per_s']:16.1f} "
          f"{res['held_of_trials']:15.3f}")
    print(f"{'previous trial (same candidates)':34s} {res['previous_trials_per_s']:9.1f} "
          f"{res['previous_closed_lifted_trials_per_s']:16.1f} {res['previous_held_of_trials']:15.3f}")
    print(f"{'rate':22s} {'ours':>7s}   VGN")
    for k in ("per_trial", "per_point", "held_given_free", "collision_free"):
        lo, hi = VGN_FIGURES[k]
        print(f"{k:22s} {res[k]:7.3f}   {lo:.3f}-{hi:.3f}")
    print(f"held_given_free under VGN's rule (touching and open > 10 % after the lift, no rise test; SLIPPED and "
          f"TWO_OBJECTS count): {res['held_given_free_vgn_rule']:.3f}")
    print(f"analytic (mu* <= simulated pair friction) vs physics agreement: {res['agreement_at_pair_mu']:.3f}; "
          f"force closure at the pair friction among collision-free rows: {res['force_closure_at_pair_mu_of_free']:.3f}; "
          f"objects with a positive: {res['objects_with_a_positive']:.2f}")
    print(f"physics label against itself with every trialled grasp centre moved {SHIFT * 1e3:.1f} mm (random "
          f"direction): {res['physics_self_agreement_shift_0.5mm']:.3f} agree — the trial's own noise: near a flip the "
          f"outcome is a coin toss, so no analytic label can agree much beyond "
          f"{1 - (1 - res['physics_self_agreement_shift_0.5mm']) / 2:.3f}")
    c = res["confusion_at_pair_mu"]
    print(f"confusion (analytic at the pair mu vs trial held): tp {c['tp']}, fp {c['fp']}, fn {c['fn']}, tn {c['tn']}; "
          "false positives by trial outcome: " + ", ".join(f"{k.lower()} {v}" for k, v in
                                                        sorted(res["false_positive_outcomes"].items())))
    print("where the pads first meet the object (labelers.collision.pad_contact_classes; interior = under the pad "
          "face, edge = past its side or root, tip = the tip row only), trials and how the two labels read them:")
    print(f"  {'pads':20s} {'trials':>7s} {'held':>6s} {'analytic+':>10s} {'held|analytic+':>15s} {'held|analytic-':>15s}"
          f" {'agree':>6s} {'shift-agree':>12s}")
    for k, d in res["by_pad_contact"].items():
        neg = d["trials"] - d["analytic"]
        agree = d["analytic_held"] + neg - (d["held"] - d["analytic_held"])
        print(f"  {k:20s} {d['trials']:7d} {d['held'] / d['trials']:6.2f} {d['analytic']:10d} "
              f"{d['analytic_held'] / d['analytic'] if d['analytic'] else float('nan'):15.2f} "
              f"{(d['held'] - d['analytic_held']) / neg if neg else float('nan'):15.2f} "
              f"{agree / d['trials']:6.3f} {d.get('shift_agree', 0) / d['trials']:12.3f}")
    print("  (agree: the analytic label vs the trial; shift-agree: the trial vs itself with the grasp centre moved "
          f"{SHIFT * 1e3:.1f} mm — how far the outcome is decided by where the grasp is)")
    cr = res.get("classwise_friction_rule")
    if cr and cr["trials"]:
        th = ", ".join(f"{k} {v:g}" for k, v in sorted(cr["thresholds"].items()))
        print(f"a mu* threshold per pad-contact class pair (fitted on {cr['folds'] - 1}/{cr['folds']} of the scenes, "
              f"scored on the rest): {cr['cv_agreement']:.3f} agree (fitted on every trial: "
              f"{cr['in_sample_agreement']:.3f}; plain mu* <= pair mu: {cr['plain_agreement']:.3f}); thresholds: {th}")


# ------------------------------------------------------------ GraspNet export read by GraspNet's gripper

def graspnet_export_check(root: pathlib.Path, camera: str = "realsense") -> dict[str, Any]:
    """Exported positives of a GraspNet export (``graspfactory export graspnet``) read the way graspnetAPI's
    evaluator reads them (``eval_utils.collision_detection``): every model PLY's vertices voxel-sampled at 8 mm and
    posed by ``meta/0000.mat``, plus GraspNet's 1 m table plate (8 mm grid, 5 cm thick) posed by
    ``cam0_wrt_table`` · ``camera_poses``, cropped to each grasp's object box + 5 cm; per grasp row the points
    between the fingers (|y| <= w/2, x in (−0.02, depth), |z| < 0.01; "empty" below 10) and whether any point lies
    in a finger or the bottom plate. Returns counts and the share that is non-empty and collision-free; also the
    share with >= 10 points of the grasp's own object between the fingers."""
    import open3d as o3d
    import trimesh

    from graspfactory.factory.converters.graspnet import GN_EVAL, graspnet_gripper_points, read_meta

    root = pathlib.Path(root)
    out = {"grasps": 0, "empty": 0, "collision": 0, "ok": 0, "own_object_inside": 0, "scenes": 0}
    models: dict[int, np.ndarray] = {}
    for gdir in sorted((root / "grasps").glob("scene_*")):
        f = gdir / camera / "0000.npy"
        if not f.is_file():
            continue
        sid = gdir.name
        rows = np.load(f)
        cdir = root / "scenes" / sid / camera
        meta = read_meta(cdir / "meta" / "0000.mat")
        pts, seg = [], []
        for oid, T in zip(meta["ids"], meta["T_cam_model"], strict=True):
            if oid not in models:
                v = np.asarray(trimesh.load(root / "models" / f"{oid:03d}" / "nontextured.ply", process=False).vertices)
                pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(v))
                models[oid] = np.asarray(pc.voxel_down_sample(GN_EVAL["MODEL_VOXEL"]).points)
            pts.append(models[oid] @ T[:3, :3].T + T[:3, 3])
            seg.append(np.full(len(models[oid]), oid))
        g = np.arange(-0.5, 0.5, GN_EVAL["MODEL_VOXEL"])
        tz = np.arange(-0.05, 0.0, GN_EVAL["MODEL_VOXEL"])
        table = np.stack(np.meshgrid(g, g, tz, indexing="ij"), -1).reshape(-1, 3)
        T_table_cam = np.load(cdir / "cam0_wrt_table.npy") @ np.load(cdir / "camera_poses.npy")[0]
        T_cam_table = np.linalg.inv(T_table_cam)
        table = table @ T_cam_table[:3, :3].T + T_cam_table[:3, 3]
        scene = np.concatenate(pts + [table])
        seg = np.concatenate(seg + [np.full(len(table), -1)])
        out["scenes"] += 1
        for row in rows:
            own = scene[seg == int(row[16])]
            lo, hi = own.min(axis=0) - 0.05, own.max(axis=0) + 0.05
            ws = scene[np.all((scene > lo) & (scene < hi), axis=1)]  # graspnetAPI's workspace crop (outlier 0.05)
            inner, hit = graspnet_gripper_points(ws, row)
            inner_own, _ = graspnet_gripper_points(own, row)
            empty = inner < GN_EVAL["EMPTY_POINTS"]
            out["grasps"] += 1
            out["empty"] += int(empty)
            out["collision"] += int(hit)
            out["ok"] += int(not empty and not hit)
            out["own_object_inside"] += int(inner_own >= GN_EVAL["EMPTY_POINTS"])
    n = out["grasps"]
    out["ok_share"] = out["ok"] / n if n else float("nan")
    out["own_object_inside_share"] = out["own_object_inside"] / n if n else float("nan")
    return out


def _print_graspnet_check(res: dict[str, Any], root: pathlib.Path) -> None:
    print(f"GraspNet export {root}: {res['grasps']} exported positives on {res['scenes']} scenes read with "
          f"graspnetAPI's gripper model: between the fingers and clear of them {res['ok']} "
          f"({100 * res['ok_share']:.1f} %, goal >= 90 %); empty (< 10 points inside) {res['empty']}, "
          f"a point in a finger or the bottom plate {res['collision']}; >= 10 points of the grasp's own object "
          f"inside {100 * res['own_object_inside_share']:.1f} %")


# ---------------------------------------------------------------------- suction recipe (shipped spec)

def suction_recipe(spec: Any, records: list, points: int = 20000, loop_points: int = 200) -> dict[str, Any]:
    """Suction labels of the shipped spec's cup on its own scenes (its decomposition, CoACD for vgn-pile; the
    labels use the true meshes): points/s/core of :func:`suction_scores` and of the every-ray reference
    (:func:`suction_scores_reference`, the path before the staged casts) on the same ``points`` points per scene,
    drawn as the spec draws them (``on``) and on the whole mesh; the per-point loop on ``loop_points``; the
    largest difference between the two paths (0 expected); and the shipped labeler per scene (``points`` of the
    spec: drawing + scoring)."""
    from graspfactory.labelers.scene import SceneGeometry
    from graspfactory.labelers.suction import (
        suction_scores,
        suction_scores_loop,
        suction_scores_reference,
        visible_surface_points,
    )

    sspec = spec.labels.suction
    cup = sspec.cup
    acc: dict[str, float] = {}
    diff = {"seal": 0.0, "wrench": 0.0, "flatness": 0.0, "score": 0.0, "collision_rows": 0}
    label_s = []

    def draw(geom, r, k, rng, on):
        if on == "visible":
            v = r.views
            hw = tuple(int(x) for x in np.asarray(v.depth).shape[1:3])
            return visible_surface_points(geom, k, rng, np.asarray(v.T_world_cam), np.asarray(v.K), hw)
        return geom.sample_surface(k, rng, objects_only=True)

    for r in records:
        geom = SceneGeometry(r.scene)  # fresh per scene: the per-object ray scenes are built inside the timing
        rng = np.random.default_rng(r.index)
        t0 = _clock()
        pl, nl, ol = draw(geom, r, sspec.points, rng, sspec.on)
        suction_scores(geom, pl, nl, ol, cup)
        label_s.append(_clock() - t0)
        for on in dict.fromkeys((sspec.on, "mesh")):
            p, n, o = draw(geom, r, points, rng, on)
            for key, fn in (("fast", suction_scores), ("ref", suction_scores_reference)):
                t, out = _timeit(fn, geom, p, n, o, cup)
                acc[f"{on}_{key}_s"] = acc.get(f"{on}_{key}_s", 0.0) + t
                acc[f"{on}_{key}_n"] = acc.get(f"{on}_{key}_n", 0) + len(p)
                if key == "fast":
                    fast = out
            for f in ("seal", "wrench", "flatness", "score"):
                diff[f] = max(diff[f], float(np.abs(getattr(fast, f) - getattr(out, f)).max(initial=0.0)))
            diff["collision_rows"] += int((fast.collision != out.collision).sum())
            acc[f"{on}_score>0.5"] = acc.get(f"{on}_score>0.5", 0) + int((fast.score > 0.5).sum())
            acc[f"{on}_seal>0"] = acc.get(f"{on}_seal>0", 0) + int((fast.seal > 0).sum())
            acc[f"{on}_collision"] = acc.get(f"{on}_collision", 0) + int(fast.collision.sum())
        if r is records[0]:
            m = min(loop_points, len(p))
            tl, _ = _timeit(suction_scores_loop, geom, p[:m], n[:m], o[:m], cup)
            acc["loop_s"], acc["loop_n"] = tl, m
    res: dict[str, Any] = {"spec": spec.name, "scenes": len(records), "decomposition": spec.objects.decomposition.method,
                           "on": sspec.on, "points_per_scene": points, "spec_points": sspec.points,
                           "rim_points": cup.rim_points, "max_abs_difference": diff,
                           "loop_points_per_s": acc["loop_n"] / acc["loop_s"] if acc.get("loop_s") else float("nan"),
                           "labeler_s_per_scene": float(np.mean(label_s)) if label_s else float("nan")}
    for on in dict.fromkeys((sspec.on, "mesh")):
        n_ = acc[f"{on}_fast_n"]
        res[on] = {"points_per_s": n_ / acc[f"{on}_fast_s"], "reference_points_per_s": n_ / acc[f"{on}_ref_s"],
                   "score>0.5": acc[f"{on}_score>0.5"] / n_, "seal>0": acc[f"{on}_seal>0"] / n_,
                   "collision": acc[f"{on}_collision"] / n_}
    return res


def _print_suction(res: dict[str, Any], load: tuple[float, float, float]) -> None:
    clock = "wall clock" if os.environ.get("GF_BENCH_WALL") else "process CPU time"
    print(f"suction labels of {res['spec']} (its own {res['decomposition']} decomposition; SuctionNet seal "
          f"{res['rim_points']} bins, wrench, collision; flatness), {res['scenes']} scenes x {res['points_per_scene']} "
          f"points, one core, {clock}; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; CPU {_cpu_model()}")
    print(f"{'points drawn on':18s} {'points/s/core':>14s} {'every ray (reference)':>22s} {'ratio':>6s} "
          f"{'seal>0':>7s} {'collision':>10s} {'score>0.5':>10s}")
    for on in dict.fromkeys((res["on"], "mesh")):
        r = res[on]
        print(f"{on:18s} {r['points_per_s']:14.0f} {r['reference_points_per_s']:22.0f} "
              f"{r['points_per_s'] / r['reference_points_per_s']:6.2f} {r['seal>0']:7.3f} {r['collision']:10.3f} "
              f"{r['score>0.5']:10.3f}")
    print(f"per-point loop (every ray, one point at a time): {res['loop_points_per_s']:.0f} points/s")
    d = res["max_abs_difference"]
    print("largest |fast - reference|: " + ", ".join(f"{k} {v:.3g}" for k, v in d.items() if k != "collision_rows")
          + f"; collision rows differing: {d['collision_rows']}")
    print(f"shipped labeler ({res['spec_points']} points drawn '{res['on']}' + scored): "
          f"{res['labeler_s_per_scene'] * 1e3:.0f} ms per scene")


def _cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo", encoding="utf-8"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def _print(res: dict[str, Any], load: tuple[float, float, float]) -> None:
    clock = "wall clock" if os.environ.get("GF_BENCH_WALL") else "process CPU time"
    print(f"labelers throughput, one process (one core), timed by {clock}; "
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
        _print_graspnet_check(res, args.graspnet_export)
        return done(res)
    for recipe, label, show in ((args.suction_recipe, suction_recipe, _print_suction),
                                (args.grasp_recipe, grasp_recipe, _print_recipe)):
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
