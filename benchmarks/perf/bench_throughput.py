# ruff: noqa: T201  (a benchmark script prints its figures)
"""Benchmark-matrix throughput: clutter-removal attempts/s per core and graspnet_ap views/s per core.

Runs the shipped evaluators through the runner's own cell path (``benchmarks.cells.run_cell``: the model built
or trained as in a matrix, the evaluator called, the cell committed) in one process with one torch thread, so
the figures are per core. Each attempt is observe (render + fuse) → predict → execute (MuJoCo grasp trial) →
settle. Data: the quickstart recipe (procedural primitives; no CoACD) at ``--scenes`` test scenes; VGN is
trained for ``--vgn-steps`` steps (its quality does not change the cost of an attempt much, the number of
attempts per round does). ``graspnet_ap`` views/s is given with the model time (``predict``) measured apart and
subtracted, against the goal "≥ 20 views/s/core excluding model time".

    python benchmarks/perf/bench_throughput.py [--rounds 4] [--objects 5] [--scenes 2] [--vgn-steps 50] [--reference 6]
        [--profile 8] [--only-profile]

Prints the CPU model, the load average, and per (evaluator, model): wall s, items, items/s/core and the goal;
then (``--profile R``) CPU ms per antipodal clutter attempt by part (observe, predict, execute, settle) for the
shipped path and the reference path (render / settle models compiled per attempt) over R rounds, their ratio and
whether their attempt tables are equal (``--only-profile``: that part alone, no matrix).
Goals (reported, not asserted): ≥ 5 clutter attempts/s/core for the analytic baseline; ≥ 20 graspnet_ap
views/s/core excluding model time.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _matrix(tmp: pathlib.Path, args: argparse.Namespace) -> pathlib.Path:
    text = f"""version: 1
name: throughput
seeds: [0]
device: cpu
threads: 1
datasets:
  pile:
    spec: {ROOT / 'scene_specs' / 'quickstart.yaml'}
    scenes: {args.scenes}
    split: test
    set: ["objects.test_fraction=0.5", "labels.grasps.physics=null"]
    train: {{scenes: {max(args.scenes, 2)}, split: train}}
models:
  antipodal: {{}}
  vgn: {{config: lite, steps: {args.vgn_steps}, set: {{batch_size: 2}}}}
evaluators:
  clutter_removal: {{rounds: {args.rounds}, objects: {args.objects}}}
  graspnet_ap: {{}}
  latency: {{repeats: 5, warmup: 1}}
"""
    p = tmp / "throughput.yaml"
    p.write_text(text)
    return p


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--objects", type=int, default=5)
    ap.add_argument("--scenes", type=int, default=2)
    ap.add_argument("--vgn-steps", type=int, default=50)
    ap.add_argument("--reference", type=int, default=6, metavar="N",
                    help="also time the antipodal predict against its reference loop on N observations (0 = skip)")
    ap.add_argument("--profile", type=int, default=8, metavar="R",
                    help="also time each part of the antipodal clutter attempts over R rounds, CPU time (0 = skip)")
    ap.add_argument("--only-profile", action="store_true", help="run only the per-part profile (no matrix)")
    ap.add_argument("--cache", default=None, help="dataset / checkpoint cache (default: a temporary folder)")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    from graspfactory.benchmarks.device import cpu_info
    from graspfactory.benchmarks.matrix import load_matrix
    from graspfactory.benchmarks.results import open_results
    from graspfactory.benchmarks.runner import run_matrix

    info = cpu_info()
    print(f"cpu: {info['model']} ({','.join(info['isa'])}), {info['cores']} cores usable; "
          f"load average {os.getloadavg()[0]:.2f} (1 min)")
    if args.only_profile:
        attempt_profile(args.profile, args.objects)
        return 0
    with tempfile.TemporaryDirectory() as td:
        tmp = pathlib.Path(td)
        cache = args.cache or str(tmp / "cache")
        m = load_matrix(_matrix(tmp, args))
        t0 = time.perf_counter()
        run_matrix(m, str(tmp / "res"), cache=cache, progress=False)
        print(f"matrix (generation + training + cells): {time.perf_counter() - t0:.1f} s")
        rs = open_results(str(tmp / "res"))
        lat = {r.model: r.value for r in rs.table.itertuples() if r.evaluator == "latency" and r.metric == "predict_ms"
               and r.split == "median"}
        print(f"{'evaluator':16} {'model':10} {'wall s':>8} {'items':>6} {'per s/core':>11}  goal")
        for c in rs.cells:
            if c.status != "ok":
                print(f"{c.evaluator:16} {c.model:10} failed: {c.error.splitlines()[0]}")
                continue
            if c.evaluator == "clutter_removal":
                n = len(rs.raw(c.cell_id, "attempts"))
                print(f"{c.evaluator:16} {c.model:10} {c.wall_s:8.2f} {n:6d} {n / c.wall_s:11.2f}  "
                      f"{'>= 5 attempts/s/core' if c.model == 'antipodal' else '(VGN: reported)'}")
            elif c.evaluator == "graspnet_ap":
                views = len(rs.raw(c.cell_id, "views"))  # one row per scored view
                model_s = views * lat.get(c.model, 0.0) / 1e3
                ex = max(c.wall_s - model_s, 1e-9)
                print(f"{c.evaluator:16} {c.model:10} {c.wall_s:8.2f} {views:6d} {views / c.wall_s:11.2f}  "
                      f"excluding model time ({model_s:.2f} s): {views / ex:.2f} views/s/core (goal >= 20)")
        if args.reference:
            antipodal_vs_reference(args.reference)
    if args.profile:
        attempt_profile(args.profile, args.objects)
    return 0


def attempt_profile(rounds: int, objects: int) -> None:
    """CPU time per attempt by part (observe = render + fuse, predict, execute = grasp trial, settle) of the
    antipodal baseline on clutter rounds 1..rounds of the same recipe, for the shipped path (the round's render
    and settle models reused, ``RoundSetup.reuse=True``) and the reference path (compiled anew per attempt, the
    per-view clouds fused too), interleaved round by round so that both see the same machine load; with
    ``time.process_time`` (all threads of this process, Mesa's included) so that other processes on a shared
    machine do not count. attempts/s/core = attempts / CPU s of the four parts; the per-round scene build is
    printed apart. Round 0 runs first, untimed, to warm up the GL context and the imports. The two attempt
    tables must be equal."""
    import dataclasses

    from graspfactory.benchmarks.evaluators.clutter_removal import (
        ClutterRemovalParams,
        RoundSetup,
        physics_of,
        round_task,
    )
    from graspfactory.factory.pipeline.generate import build_object_library
    from graspfactory.factory.spec import load_spec
    from graspfactory.labelers.gripper import preset
    from graspfactory.models.registry import build_model

    spec = load_spec(ROOT / "scene_specs" / "quickstart.yaml", ["objects.test_fraction=0.5", "labels.grasps.physics=null"])
    lib = build_object_library(dataclasses.replace(spec, objects=dataclasses.replace(spec.objects, split="test")))
    setups = {reuse: RoundSetup(spec=spec, library=lib, model=build_model("antipodal"), gripper=preset("franka"),
                                physics=physics_of(spec), params=ClutterRemovalParams(objects=objects), seed=0,
                                reuse=reuse) for reuse in (False, True)}
    round_task(0, setups[True])
    timers: dict[bool, dict[str, float]] = {False: {}, True: {}}
    rows: dict[bool, list] = {False: [], True: []}
    for r in range(1, rounds + 1):
        for reuse in (False, True):
            rows[reuse] += round_task(r, setups[reuse], timers[reuse])[0]
    parts = ("observe", "predict", "execute", "settle")
    total = {}
    for reuse, label in ((False, "reference (compile per attempt)"), (True, "shipped (models reused per round)")):
        t, n = timers[reuse], len(rows[reuse])
        total[reuse] = sum(t.get(k, 0.0) for k in parts) / max(n, 1)
        print(f"clutter attempts, antipodal, {label}, rounds 1..{rounds} x {objects} objects: {n} attempts; "
              "CPU ms per attempt: " + ", ".join(f"{k} {1e3 * t.get(k, 0.0) / max(n, 1):.1f}" for k in parts)
              + f"; total {1e3 * total[reuse]:.1f} -> {1.0 / max(total[reuse], 1e-9):.2f} attempts/s/core "
              f"(goal >= 5); scene build {1e3 * t.get('build', 0.0) / rounds:.0f} ms/round")
    print(f"shipped vs reference: {total[False] / max(total[True], 1e-9):.2f}x less CPU per attempt; identical "
          f"attempt tables: {rows[False] == rows[True]}; load average {os.getloadavg()[0]:.2f}")


def antipodal_vs_reference(n: int) -> None:
    """The antipodal baseline's predict (vectorised, as shipped) against its first per-seed loop
    (``antipodal_reference.py``) on the first observations of clutter rounds 0..n-1 of the same recipe: ms each,
    ratio, and in how many the two return the same grasps bit for bit."""
    import dataclasses

    import numpy as np

    from graspfactory.benchmarks.evaluators.clutter_removal import observe
    from graspfactory.benchmarks.perf.antipodal_reference import build_reference
    from graspfactory.factory.core.rng import stream_rng
    from graspfactory.factory.pipeline.generate import build_object_library
    from graspfactory.factory.scene import build_scene
    from graspfactory.factory.spec import load_spec
    from graspfactory.models.base import Observation
    from graspfactory.models.registry import build_model

    spec = load_spec(ROOT / "scene_specs" / "quickstart.yaml", ["objects.test_fraction=0.5", "labels.grasps.physics=null"])
    lib = build_object_library(dataclasses.replace(spec, objects=dataclasses.replace(spec.objects, split="test")))
    new, ref = build_model("antipodal"), build_reference()
    t_new, t_ref, same = [], [], 0
    for r in range(n):
        rng = stream_rng(0, "eval", r)
        o = spec.objects
        state = build_scene(spec, lib.sample(rng, 5, o.size, o.density, o.friction, scale_dist=o.scale), rng)
        obs = Observation.from_record(observe(spec, state, rng), 0)
        t0 = time.perf_counter()
        a = ref.predict(obs).grasps
        t1 = time.perf_counter()
        b = new.predict(obs).grasps
        t2 = time.perf_counter()
        t_ref.append(t1 - t0)
        t_new.append(t2 - t1)
        same += int(len(a) == len(b) and all(np.array_equal(getattr(a, k), getattr(b, k))
                                             for k in ("position", "quat_xyzw", "width", "score")))
    mr, mn = 1e3 * float(np.median(t_ref)), 1e3 * float(np.median(t_new))
    print(f"antipodal predict on {n} clutter observations (5 objects): reference loop {mr:.1f} ms, vectorised "
          f"{mn:.1f} ms (median), ratio {mr / mn:.1f}x; identical grasps in {same}/{n}")


if __name__ == "__main__":
    sys.exit(main())
