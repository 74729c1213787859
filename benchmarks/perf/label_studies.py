"""What the labeler perf scripts study beyond per-stage throughput: the scenes of a shipped spec as the pipeline
builds them (:func:`shipped_records`, also used by ``crosscheck`` and ``dense_labels``); the shipped grasp recipe
on its own scenes (:func:`grasp_recipe`: seconds per scene, the hold-testing trial beside the previous one,
positive rates beside VGN's, analytic-vs-physics agreement, per pad-contact class :func:`by_pad_contact` and the
best class-wise μ* threshold :func:`classwise_friction_rule`); the check of a GraspNet export with graspnetAPI's
gripper model (:func:`graspnet_export_check`); and the suction study of a shipped spec (:func:`suction_recipe`:
the staged scoring against the every-ray reference on the same points).

``python -m graspfactory.benchmarks.perf.labelers_throughput --grasp-recipe / --suction-recipe /
--graspnet-export`` runs them and prints them (``print_*``); the tests import them from here.
"""

from __future__ import annotations

import dataclasses
import pathlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from graspfactory.benchmarks.perf.clock import clock, clock_name, cpu_model, timeit

if TYPE_CHECKING:
    from graspfactory.factory.core.payloads import GraspTable, SceneRecord
    from graspfactory.factory.spec.schema import SceneSpec
    from graspfactory.labelers.gripper import GripperSpec
    from graspfactory.labelers.spec import LabelsSpec

ROOT = pathlib.Path(__file__).resolve().parents[2]


# ---------------------------------------------------------------------------------------------- scenes

def shipped_records(n: int, spec_name: str = "vgn-pile",
                    overrides: tuple[str, ...] = ()) -> tuple[SceneSpec, list[SceneRecord]]:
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


# ------------------------------------------------------------------ grasp trials by pad-contact class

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


def by_pad_contact(pair: np.ndarray, mu: np.ndarray, pair_mu: np.ndarray, held: np.ndarray,
                   shift_same: np.ndarray) -> dict[str, dict[str, int]]:
    """How the trials of each pad-contact class pair read: pair (N,) class-pair keys (object), mu (N,) μ* float,
    pair_mu (N,) the friction the trial simulated, held (N,) bool trial outcome, shift_same (N,) bool the trial
    again with the grasp centre moved gave the same outcome. Per class pair: trials, held, analytic positives
    (μ* <= pair_mu), both, shift agreement; most trials first."""
    analytic = mu <= pair_mu + 1e-6
    out = {}
    for k in set(pair.tolist()):
        m = pair == k
        out[k] = {"trials": int(m.sum()), "held": int(held[m].sum()), "analytic": int(analytic[m].sum()),
                  "analytic_held": int((analytic & held)[m].sum()), "shift_agree": int(shift_same[m].sum())}
    return dict(sorted(out.items(), key=lambda kv: -kv[1]["trials"]))


# ------------------------------------------------------------------------ grasp recipe (shipped spec)

#: VGN's generator on vgn-pile (``shared/reference/vgn_baseline.md``): seconds per labelled scene.
VGN_SECONDS_PER_SCENE = 17.0
#: Grasp-centre shift (m) of the physics noise-floor check in :func:`grasp_recipe`.
SHIFT = 0.0005
#: Trial outcomes VGN's own success rule counts as held (see :func:`grasp_recipe`).
VGN_HELD = (1, 4, 6)  # GraspOutcome SUCCESS, SLIPPED, TWO_OBJECTS
#: VGN's own generator on the same objects (``shared/reference/vgn_baseline.md``): positives per trial, per
#: labelled point, held among the grasps that pass its approach, collision-free share.
VGN_FIGURES = {"per_trial": (0.024, 0.026), "per_point": (0.078, 0.10), "held_given_free": (0.49, 0.59),
               "collision_free": (0.044, 0.049)}


@dataclass
class TrialRun:
    """One trial path over the trialled candidates, summed over scenes: seconds (:func:`clock`), trials, trials
    that closed and lifted, trials held."""

    s: float = 0.0
    n: int = 0
    closed: int = 0
    succ: int = 0


@dataclass
class TrialRows:
    """One entry per trialled candidate: pad-contact class pair, μ*, the pair friction simulated, held, scene,
    held again when its centre is moved by :data:`SHIFT`."""

    pair: list[str] = field(default_factory=list)
    mu: list[float] = field(default_factory=list)
    pair_mu: list[float] = field(default_factory=list)
    held: list[bool] = field(default_factory=list)
    scene: list[int] = field(default_factory=list)
    shift_same: list[bool] = field(default_factory=list)


@dataclass
class RecipeTally:
    """What :func:`grasp_recipe` counts over its scenes (rows, positives, trials, agreement, the two trial paths)."""

    per_scene: list[float] = field(default_factory=list)
    rows: int = 0
    pos: int = 0
    points: int = 0
    pos_points: int = 0
    free: int = 0
    passed: int = 0
    held: int = 0
    held_vgn: int = 0
    trials: int = 0
    agree: int = 0
    fc_free: int = 0
    objects: int = 0
    obj_pos: int = 0
    self_agree: int = 0
    confusion: dict[str, int] = field(default_factory=lambda: dict.fromkeys(("tp", "fp", "fn", "tn"), 0))
    fp_outcomes: dict[str, int] = field(default_factory=dict)
    new: TrialRun = field(default_factory=TrialRun)
    old: TrialRun = field(default_factory=TrialRun)
    rows_of_trials: TrialRows = field(default_factory=TrialRows)


def _tally_labels(t: RecipeTally, G: GraspTable, r: SceneRecord, g: GripperSpec,
                  yaws: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Count one scene's labelled grasps into ``t``; returns (ran, pair_mu, held): (N,) bool trialled, (N,) float
    the pair friction max(object, pad) the trial simulated, (N,) bool the trial held."""
    from graspfactory.factory.core.payloads import GraspOutcome as O

    t.rows += len(G)
    t.pos += int(G.success.sum())
    if len(G) % yaws == 0 and len(G):
        pts = G.success.reshape(-1, yaws).any(axis=1)
        t.points += len(pts)
        t.pos_points += int(pts.sum())
    free = ~G.collision
    t.free += int(free.sum())
    passed = free & (G.physics != O.COLLIDES_ON_APPROACH)
    t.passed += int(passed.sum())
    t.held += int((G.success & passed).sum())
    # VGN's success rule (``check_success``: the hand still touches something and is open > 10 % after the
    # lift, no rise test): our SUCCESS, TWO_OBJECTS and SLIPPED (still touching, rose < hold · lift)
    t.held_vgn += int((np.isin(G.physics, VGN_HELD) & passed).sum())
    ran = G.physics != O.NOT_RUN
    t.trials += int(ran.sum())
    fr = np.array([r.scene.assets[k].friction if k >= 0 else 0.0 for k in G.object_index])
    pair_mu = np.maximum(fr, g.friction)
    an = G.min_mu <= pair_mu + 1e-6
    t.fc_free += int((an & free).sum())
    t.objects += len(r.scene.assets)
    t.obj_pos += len(set(G.object_index[G.success].tolist()) - {-1})
    t.agree += int((an == (G.physics == O.SUCCESS))[ran].sum())
    ph = G.physics == O.SUCCESS
    for key, m in (("tp", an & ph), ("fp", an & ~ph), ("fn", ~an & ph), ("tn", ~an & ~ph)):
        t.confusion[key] += int(m[ran].sum())
    for o in np.unique(G.physics[ran & an & ~ph]):  # why analytic positives fail in the trial
        t.fp_outcomes[O(o).name] = t.fp_outcomes.get(O(o).name, 0) + int(np.sum(G.physics[ran & an & ~ph] == o))
    return ran, pair_mu, ph


def _trial_again(t: RecipeTally, G: GraspTable, r: SceneRecord, g: GripperSpec, labels: LabelsSpec,
                 ran: np.ndarray, pair_mu: np.ndarray, ph: np.ndarray) -> None:
    """The trialled candidates of one scene again: their pad-contact classes, the trial that tests a hold vs the
    previous trial on the same inputs (timed), and the hold test with every centre moved :data:`SHIFT`."""
    from graspfactory.factory.core.payloads import GraspOutcome as O
    from graspfactory.labelers.collision import PAD_CONTACT_CLASSES, pad_contact_classes
    from graspfactory.labelers.oracles import PreviousTrialSimulator
    from graspfactory.labelers.physics import CLOSED_OUTCOMES, GraspSimulator
    from graspfactory.labelers.scene import SceneGeometry

    idx = np.flatnonzero(ran)
    if not len(idx):
        return
    R = np.array([_quat_R(q) for q in G.quat_xyzw[idx]])
    cls = pad_contact_classes(SceneGeometry(r.scene), g, G.position[idx], R)
    rows = t.rows_of_trials
    rows.pair += ["+".join(sorted(PAD_CONTACT_CLASSES[k] for k in c)) for c in cls]
    rows.mu += G.min_mu[idx].astype(float).tolist()
    rows.pair_mu += pair_mu[idx].tolist()
    rows.held += ph[idx].tolist()
    rows.scene += [r.index] * len(idx)
    for key in ("new", "old"):
        sim = GraspSimulator(r.scene, g, labels.grasps.physics) if key == "new" else PreviousTrialSimulator(r.scene, g)
        tt, res = timeit(sim.run, G.position[idx], R, G.object_index[idx])
        path: TrialRun = getattr(t, key)
        path.s += tt
        path.n += len(idx)
        path.closed += int(np.isin(res.outcome, [int(o) for o in CLOSED_OUTCOMES]).sum())
        path.succ += int((res.outcome == O.SUCCESS).sum())
        if key == "new":  # the noise floor of the physics label: the same trials, centres moved 0.5 mm
            d = np.random.default_rng(r.index).normal(size=(len(idx), 3))
            d *= SHIFT / np.linalg.norm(d, axis=1, keepdims=True)
            moved = sim.run(G.position[idx] + d, R, G.object_index[idx])
            same = (moved.outcome == O.SUCCESS) == (res.outcome == O.SUCCESS)
            t.self_agree += int(same.sum())
            rows.shift_same += same.tolist()


def _recipe_summary(t: RecipeTally, spec: SceneSpec, scenes: int) -> dict[str, Any]:
    """The figures :func:`grasp_recipe` returns (see :func:`print_recipe`)."""
    div = lambda x, y: x / y if y else float("nan")  # noqa: E731
    rows = t.rows_of_trials
    pair = np.asarray(rows.pair, dtype=object)
    mu, pmu = np.asarray(rows.mu, float), np.asarray(rows.pair_mu, float)
    held, same = np.asarray(rows.held, bool), np.asarray(rows.shift_same, bool)
    return {
        "spec": spec.name, "scenes": scenes, "decomposition": spec.objects.decomposition.method,
        "scene_s_mean": float(np.mean(t.per_scene)) if t.per_scene else float("nan"),
        "scene_s_max": float(np.max(t.per_scene)) if t.per_scene else float("nan"),
        "trials_per_scene": div(t.trials, scenes),
        "trials_per_s": div(t.new.n, t.new.s), "previous_trials_per_s": div(t.old.n, t.old.s),
        "closed_lifted_trials_per_s": div(t.new.closed, t.new.s),
        "previous_closed_lifted_trials_per_s": div(t.old.closed, t.old.s),
        "held_of_trials": div(t.new.succ, t.new.n), "previous_held_of_trials": div(t.old.succ, t.old.n),
        "per_trial": div(t.pos, t.rows), "per_point": div(t.pos_points, t.points),
        "collision_free": div(t.free, t.rows), "held_given_free": div(t.held, t.passed),
        "held_given_free_vgn_rule": div(t.held_vgn, t.passed),
        "agreement_at_pair_mu": div(t.agree, t.trials),
        "physics_self_agreement_shift_0.5mm": div(t.self_agree, t.new.n),
        "confusion_at_pair_mu": dict(t.confusion),
        "false_positive_outcomes": dict(t.fp_outcomes),
        "force_closure_at_pair_mu_of_free": div(t.fc_free, t.free),
        "objects_with_a_positive": div(t.obj_pos, t.objects),
        "by_pad_contact": by_pad_contact(pair, mu, pmu, held, same),
        "classwise_friction_rule": classwise_friction_rule(
            pair, mu, held, np.asarray(rows.scene, np.int64), pair_mu=pmu),
    }


def grasp_recipe(spec: SceneSpec, records: list[SceneRecord]) -> dict[str, Any]:
    """Grasp labels of the shipped spec on its own scenes: seconds per fully labelled scene (grasps: every
    candidate decided), trials/s of the hold-testing trial and of the previous trial on the same candidates, the
    positive rates beside VGN's, and analytic-vs-physics agreement at the simulated pair friction."""
    from graspfactory.labelers import run_labels

    labels = dataclasses.replace(spec.labels, suction=None, graspness=None)
    g = spec.gripper
    t = RecipeTally()
    for r in records:
        dt, ls = timeit(run_labels, labels, g, r, np.random.default_rng(r.index))
        t.per_scene.append(dt)
        ran, pair_mu, ph = _tally_labels(t, ls.grasps, r, g, labels.grasps.sampler.yaws)
        _trial_again(t, ls.grasps, r, g, labels, ran, pair_mu, ph)
    return _recipe_summary(t, spec, len(records))



def _quat_R(q: np.ndarray) -> np.ndarray:
    from graspfactory.factory.core.frames import quat_to_matrix

    return quat_to_matrix(np.asarray(q, float)[None])[0]


def print_recipe(res: dict[str, Any], load: tuple[float, float, float]) -> None:
    print(f"grasp recipe of {res['spec']} (its own {res['decomposition']} decomposition, cloud sampling), "
          f"{res['scenes']} scenes, one core, {clock_name()}; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"CPU {cpu_model()}")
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


def print_graspnet_check(res: dict[str, Any], root: pathlib.Path) -> None:
    print(f"GraspNet export {root}: {res['grasps']} exported positives on {res['scenes']} scenes read with "
          f"graspnetAPI's gripper model: between the fingers and clear of them {res['ok']} "
          f"({100 * res['ok_share']:.1f} %, goal >= 90 %); empty (< 10 points inside) {res['empty']}, "
          f"a point in a finger or the bottom plate {res['collision']}; >= 10 points of the grasp's own object "
          f"inside {100 * res['own_object_inside_share']:.1f} %")


# ---------------------------------------------------------------------- suction recipe (shipped spec)

def suction_recipe(spec: SceneSpec, records: list[SceneRecord], points: int = 20000,
                   loop_points: int = 200) -> dict[str, Any]:
    """Suction labels of the shipped spec's cup on its own scenes (its decomposition, CoACD for vgn-pile; the
    labels use the true meshes): points/s/core of :func:`suction_scores` and of the every-ray reference
    (:func:`suction_scores_reference`, the path before the staged casts) on the same ``points`` points per scene,
    drawn as the spec draws them (``on``) and on the whole mesh; the per-point loop on ``loop_points``; the
    largest difference between the two paths (0 expected); and the shipped labeler per scene (``points`` of the
    spec: drawing + scoring)."""
    from graspfactory.labelers.oracles import suction_scores_loop, suction_scores_reference
    from graspfactory.labelers.scene import SceneGeometry
    from graspfactory.labelers.suction import suction_scores, visible_surface_points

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
        t0 = clock()
        pl, nl, ol = draw(geom, r, sspec.points, rng, sspec.surface)
        suction_scores(geom, pl, nl, ol, cup)
        label_s.append(clock() - t0)
        for on in dict.fromkeys((sspec.surface, "mesh")):
            p, n, o = draw(geom, r, points, rng, on)
            for key, fn in (("fast", suction_scores), ("ref", suction_scores_reference)):
                t, out = timeit(fn, geom, p, n, o, cup)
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
            tl, _ = timeit(suction_scores_loop, geom, p[:m], n[:m], o[:m], cup)
            acc["loop_s"], acc["loop_n"] = tl, m
    res: dict[str, Any] = {"spec": spec.name, "scenes": len(records), "decomposition": spec.objects.decomposition.method,
                           "on": sspec.surface, "points_per_scene": points, "spec_points": sspec.points,
                           "rim_points": cup.rim_points, "max_abs_difference": diff,
                           "loop_points_per_s": acc["loop_n"] / acc["loop_s"] if acc.get("loop_s") else float("nan"),
                           "labeler_s_per_scene": float(np.mean(label_s)) if label_s else float("nan")}
    for on in dict.fromkeys((sspec.surface, "mesh")):
        n_ = acc[f"{on}_fast_n"]
        res[on] = {"points_per_s": n_ / acc[f"{on}_fast_s"], "reference_points_per_s": n_ / acc[f"{on}_ref_s"],
                   "score>0.5": acc[f"{on}_score>0.5"] / n_, "seal>0": acc[f"{on}_seal>0"] / n_,
                   "collision": acc[f"{on}_collision"] / n_}
    return res


def print_suction(res: dict[str, Any], load: tuple[float, float, float]) -> None:
    print(f"suction labels of {res['spec']} (its own {res['decomposition']} decomposition; SuctionNet seal "
          f"{res['rim_points']} bins, wrench, collision; flatness), {res['scenes']} scenes x {res['points_per_scene']} "
          f"points, one core, {clock_name()}; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; CPU {cpu_model()}")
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
