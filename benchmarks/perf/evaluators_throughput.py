"""Throughput of the evaluators: clutter-removal attempts/s and graspnet_ap views/s, per core.

    OMP_NUM_THREADS=1 MUJOCO_GL=egl python -m graspfactory.benchmarks.perf.evaluators_throughput \
        [--spec scene_specs/quickstart.yaml] [--rounds 4] [--objects 5] [--scenes 6]

* clutter removal: rounds of ``clutter_removal`` with the ``antipodal`` baseline, serial (one core); an attempt =
  observe (render + fuse) + predict + execute (MuJoCo trial) + settle. Printed: attempts/s including and
  excluding the model's predict, and the share of each step (goal >= 5 attempts/s/core);
* graspnet_ap: views judged per second excluding model time (NMS, object assignment, FCL collision, ray-cast
  contacts, force closure of the top 50), on scenes built from the spec with ``antipodal`` predictions (goal >= 20
  views/s/core); the reference path is the straightforward per-grasp FCL loop
  (``labelers.oracles.check_collision_loop``) for the collision step, timed on the same grasps.

Prints the CPU model and the load average so figures from different runs can be compared.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import platform
import time

import numpy as np


def cpu_model() -> str:
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


class Timed:
    """Wraps a model: adds up the time spent in predict."""

    def __init__(self, model) -> None:
        self.model, self.seconds, self.calls = model, 0.0, 0
        self.name = model.name
        self.uses_ground_truth = getattr(model, "uses_ground_truth", False)

    def predict(self, obs):
        t0 = time.perf_counter()
        try:
            return self.model.predict(obs)
        finally:
            self.seconds += time.perf_counter() - t0
            self.calls += 1


def clutter(spec, library, rounds: int, objects: int) -> None:
    from graspfactory.benchmarks.evaluators import clutter_removal as cr
    from graspfactory.labelers.gripper import preset
    from graspfactory.models.registry import build_model

    model = Timed(build_model("antipodal"))
    steps = {"observe": 0.0, "execute": 0.0, "settle": 0.0}
    orig = {k: getattr(cr, k) for k in ("observe", "execute", "settle_after")}

    def wrap(name, key):
        f = orig[name]

        def g(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                steps[key] += time.perf_counter() - t0
        return g

    cr.observe, cr.execute, cr.settle_after = wrap("observe", "observe"), wrap("execute", "execute"), \
        wrap("settle_after", "settle")
    try:
        setup = cr.RoundSetup(spec=spec, library=library, model=model, gripper=spec.gripper or preset("franka"),
                              physics=cr.physics_of(spec), params=cr.ClutterRemovalParams(objects=objects), seed=0)
        t0 = time.perf_counter()
        att, rows = cr.run_rounds(None, setup, rounds)
        wall = time.perf_counter() - t0
    finally:
        for k, f in orig.items():
            setattr(cr, k, f)
    n = len(att)
    build = wall - sum(steps.values()) - model.seconds
    print(f"clutter_removal (antipodal, {rounds} rounds x {objects} objects, serial = 1 core): {n} attempts, "
          f"{sum(a['success'] for a in att)} successes, wall {wall:.1f} s")
    if n:
        print(f"  attempts/s/core incl. model: {n / wall:.2f}   excl. model: {n / (wall - model.seconds):.2f}   "
              f"excl. model and scene building: {n / (wall - model.seconds - build):.2f}   (goal >= 5)")
        print("  per attempt (ms): " + ", ".join(f"{k} {1000 * v / n:.0f}" for k, v in steps.items())
              + f", predict {1000 * model.seconds / n:.0f}, scene build per round {1000 * build / rounds:.0f}")


def graspnet(spec, library, scenes: int) -> None:
    from graspfactory.benchmarks.evaluators._judge import SceneJudge
    from graspfactory.benchmarks.evaluators.pad_contact_ap import PadContactAPParams as GraspNetAPParams
    from graspfactory.benchmarks.evaluators.pad_contact_ap import score_view
    from graspfactory.factory.core.frames import quat_to_matrix
    from graspfactory.factory.pipeline.stages import run_scene
    from graspfactory.labelers.gripper import preset
    from graspfactory.labelers.oracles import check_collision_loop
    from graspfactory.models.base import Observation
    from graspfactory.models.registry import build_model

    s = dataclasses.replace(spec, labels=None)
    recs = [run_scene(s, library, i, "perf") for i in range(scenes)]
    model = build_model("antipodal")
    gripper = spec.gripper or preset("franka")
    p = GraspNetAPParams()
    views = [(r, v, model.predict(Observation.from_record(r, v))) for r in recs for v in range(r.views.num_views)]
    judges = {r.index: SceneJudge(r.scene, gripper) for r in recs}
    for j in judges.values():  # geometry built once per scene (amortised over its views): timed separately
        _ = j.collider, j.geom.dense_tree
    t0 = time.perf_counter()
    judged = 0
    for r, _v, pred in views:
        judged += len(score_view(judges[r.index], pred.grasps, p).ranked)
    dt = time.perf_counter() - t0
    t1 = time.perf_counter()
    for r in recs:
        j = SceneJudge(r.scene, gripper)
        _ = j.collider, j.geom.dense_tree
    setup = time.perf_counter() - t1
    print(f"pad_contact_ap (antipodal predictions, {len(recs)} scenes, {len(views)} views, {judged} grasps judged): "
          f"{len(views) / dt:.1f} views/s/core excluding model time (goal >= 20); "
          f"{len(views) / (dt + setup):.1f} incl. per-scene geometry ({1000 * setup / len(recs):.0f} ms/scene)")
    # reference: the per-grasp FCL loop on the collision step of the same top-50 lists
    t2 = time.perf_counter()
    tb = 0.0
    for r, _v, pred in views:
        g = pred.grasps.take(np.arange(min(50, len(pred.grasps))))
        if len(g):
            R = quat_to_matrix(np.asarray(g.quat_xyzw, float))
            ta = time.perf_counter()
            judges[r.index].grasps(g.position, g.quat_xyzw, g.width)
            tb += time.perf_counter() - ta
            check_collision_loop(judges[r.index].collider, gripper, np.asarray(g.position, float), R)
    loop = time.perf_counter() - t2 - tb
    print(f"  judging 50 grasps/view: batched {1000 * tb / len(views):.1f} ms/view; reference per-grasp FCL loop "
          f"(collision only) {1000 * loop / len(views):.1f} ms/view; ratio {loop / max(tb, 1e-9):.1f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default="scene_specs/quickstart.yaml")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--objects", type=int, default=5)
    ap.add_argument("--scenes", type=int, default=6)
    a = ap.parse_args()
    from graspfactory.factory.pipeline.generate import build_object_library
    from graspfactory.factory.spec import load_spec

    spec = load_spec(a.spec)
    t0 = time.perf_counter()
    lib = build_object_library(spec)
    print(f"spec {a.spec} (hash {spec.content_hash()[:12]}); library {len(lib)} objects in "
          f"{time.perf_counter() - t0:.1f} s")
    print(f"cpu: {cpu_model()}; {os.cpu_count()} cores; load average {os.getloadavg()}; "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', '')}")
    clutter(spec, lib, a.rounds, a.objects)
    graspnet(spec, lib, a.scenes)


if __name__ == "__main__":
    main()
