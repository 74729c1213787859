"""GraspNet-style dense labels (``labelers.dense``) of the shipped graspnet-tabletop objects: time and statistics.

::

    python -m graspfactory.benchmarks.perf.dense_labels [--scenes 1] [--max-points 40] [--objects 0] [--asset ID,...]
        [--scene-masks] [--no-reference]

Builds the first ``--scenes`` scenes of ``scene_specs/graspnet-tabletop.yaml`` as the pipeline builds them (its own
sources, scaling and CoACD decomposition, cached on disk; ``benchmarks.perf.label_studies.shipped_records``)
and labels each distinct object they hold with GraspNet's grid (300 views × 12 angles × 4 depths, points on a 5 mm
grid of the true surface, the ``graspnet`` gripper, production :class:`labelers.dense.DenseConfig`). Per object it
prints: points, seconds (measured per point, × points), the share of cells in self collision, the share with a
valid μ, the histogram of μ over the 10 levels, and the share of points with at least one collision-free grasp at
μ <= 0.4 — and beside them GraspNet-1Billion's own figures where they are known (:data:`GRASPNET_KNOWN`, with their
sources), "unknown" where no source gives them.

``--max-points P`` labels an evenly strided subset of P points per object (0 = all): the shares are then estimated
on that subset and the seconds extrapolated from the per-point time; say so when reporting. ``--scene-masks`` also
builds the first scene's ``collision_labels`` from those points (``labelers.dense.scene_collision_masks``) and prints
its time per point, the share of cells in scene collision and the positives alone vs in the scene. Times are wall-clock,
one process; the load average is printed.

Unless ``--no-reference``, every object's points (and the scene masks) are labelled a second time in the same process
by the reference path (the oracles' ``labelers.oracles.hand_hits_reference``, the first batched collision test),
interleaved with the fast path (the order alternates between objects), and the labels are checked to be identical;
it prints both times per point (wall and process CPU), their ratio, the median ratio over objects, the load average
before and after, and the CPU. Seconds per point are the labelling's per-point work, measured on the labelled
points, plus the object's one-off setup (its geometry and obstacles, timed alone) spread over *all* its points, as
in a production run; the scene masks' one-off setup (the other objects' obstacles) is printed apart.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

#: GraspNet-1Billion's own label figures that a source states (nothing else is known: the label generator and the
#: label files are not in this workspace, and the paper gives no per-object statistics).
GRASPNET_KNOWN: dict[str, tuple[Any, str]] = {
    "points_obj000": (3459, "graspnetAPI docs/source/grasp_format.rst: 000_labels.npz points (3459, 3)"),
    "points_scene0_arr0": (487, "graspnetAPI docs/source/grasp_format.rst: scene_0000 collision_labels arr_0 (487, ...)"),
    "self_collision_obj000": (1.0 - 4_332_493 / 49_809_600,
                              "graspnetAPI issue #42 (a user's count: 4,332,493 of object 0's 49,809,600 cells are "
                              "not in self collision)"),
    "mu_levels": ("0.1 ... 1.0", "graspnet-baseline issue #23 (mu in [0.1, 1.0])"),
    "valid_mu_share": (None, "unknown: no published figure"),
    "mu_histogram": (None, "unknown: no published figure"),
    "points_with_mu_le_0.4": (None, "unknown: no published figure"),
}


def object_stats(lab: Any, mu_levels: tuple[float, ...]) -> dict[str, Any]:
    """Shares of a :class:`labelers.dense.DenseObjectLabels`: cells in self collision, cells with a valid μ,
    histogram of μ over ``mu_levels`` (fractions of the valid cells), points with a collision-free cell at μ <= 0.4."""
    s, c = lab.scores, lab.collision
    valid = s > 0
    lv = np.asarray(mu_levels, np.float32)
    hist = np.array([np.sum(np.isclose(s[valid], m)) for m in lv], float)
    good = valid & (s <= 0.4 + 1e-6) & ~c
    return {"cells": int(s.size), "self_collision": float(c.mean()), "valid_mu": float(valid.mean()),
            "valid_free": float((valid & ~c).mean()),
            "hist": hist / max(hist.sum(), 1.0), "points_mu_le_0.4": float(good.reshape(len(s), -1).any(axis=1).mean())}


def scene_masks(rec: Any, labels: dict[str, Any], gripper: Any, reference: bool = False) -> dict[str, Any]:
    """Scene collision masks (``labelers.dense.scene_collision_masks``) of one record from the objects' labels
    (by mesh hash): seconds per point, the share of cells in scene collision, and of the cells free of their own
    object, the share the scene (other objects, table) blocks; and the positives (0 < μ <= 0.4, free in the scene)."""
    import dataclasses

    from graspfactory.labelers.dense import scene_collision_masks
    from graspfactory.labelers.oracles import scene_collision_masks_reference

    labs = [labels[a.mesh_hash] for a in rec.scene.assets]
    empty = [dataclasses.replace(lab, points=lab.points[:0], width=lab.width[:0], collision=lab.collision[:0],
                                 scores=lab.scores[:0]) for lab in labs]
    t0, c0 = time.perf_counter(), time.process_time()
    scene_collision_masks(empty, rec.scene, gripper)  # the per-scene setup alone (the other objects' obstacles)
    setup, setup_cpu = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    masks = (scene_collision_masks_reference if reference else scene_collision_masks)(labs, rec.scene, gripper)
    dt, cpu = time.perf_counter() - t0 - setup, time.process_time() - c0 - setup_cpu
    cells = sum(m.size for m in masks)
    own = sum(int(lab.collision.sum()) for lab in labs)
    hit = sum(int(m.sum()) for m in masks)
    pos_obj = sum(int(((lab.scores > 0) & (lab.scores <= 0.4) & ~lab.collision).sum()) for lab in labs)
    pos_scene = sum(int(((lab.scores > 0) & (lab.scores <= 0.4) & ~m).sum()) for lab, m in zip(labs, masks, strict=True))
    npts = max(sum(len(lab.points) for lab in labs), 1)
    return {"objects": len(labs), "points": sum(len(lab.points) for lab in labs), "seconds": dt, "masks": masks,
            "setup": setup,
            "s_per_point": dt / npts, "cpu_per_point": cpu / npts, "scene_collision": hit / cells,
            "blocked_of_free": (hit - own) / max(cells - own, 1), "positives_object": pos_obj / cells,
            "positives_scene": pos_scene / cells}


def run(scenes: int, max_points: int, objects: int, only: str = "", masks: bool = False,
        reference: bool = True) -> list[dict[str, Any]]:
    from graspfactory.benchmarks.perf.label_studies import shipped_records
    from graspfactory.labelers.dense import DenseConfig, dense_object_labels, object_points
    from graspfactory.labelers.gripper import preset
    from graspfactory.labelers.oracles import dense_object_labels_reference

    spec, recs = shipped_records(scenes, "graspnet-tabletop")
    gripper = preset("graspnet")
    cfg = DenseConfig()
    seen: dict[str, Any] = {}
    for r in recs:
        for a in r.scene.assets:
            seen.setdefault(a.mesh_hash, a)
    assets = [a for a in seen.values() if not only or any(o in a.asset_id for o in only.split(","))]
    assets = assets[: objects or None]
    out = []
    labels: dict[str, Any] = {}
    for a in assets:
        pts = object_points(a.vertices, a.faces, cfg.voxel)
        sub = pts if not max_points or len(pts) <= max_points else pts[np.linspace(0, len(pts) - 1, max_points).astype(int)]
        t0 = time.perf_counter()
        dense_object_labels(a, gripper, cfg, points=sub[:0])  # the per-object setup alone (geometry, obstacles)
        setup = time.perf_counter() - t0
        runs = [False, True] if reference else [False]
        if reference and len(out) % 2:
            runs = runs[::-1]  # alternate which path runs first
        timed: dict[bool, tuple[float, float, Any]] = {}
        for ref in runs:
            t0, c0 = time.perf_counter(), time.process_time()
            lab_r = (dense_object_labels_reference if ref else dense_object_labels)(a, gripper, cfg, points=sub)
            timed[ref] = (time.perf_counter() - t0, time.process_time() - c0, lab_r)
        def per_point(total: float, setup: float = setup, n: int = len(sub), n_all: int = len(pts)) -> float:
            return max(total - setup, 0.0) / n + setup / n_all  # the setup spread over all points, as in production

        dt, cpu, lab = timed[False]
        labels[a.mesh_hash] = lab
        st = object_stats(lab, cfg.mu_levels)
        ext = np.ptp(a.vertices, axis=0)
        row = {"asset": a.asset_id, "size_cm": 100 * float(ext.max()), "hulls": len(a.hulls), "points": len(pts),
               "labelled": len(sub), "setup": setup, "s_per_point": per_point(dt), "cpu_per_point": per_point(cpu),
               "seconds": per_point(dt) * len(pts), **st}
        if reference:
            rdt, rcpu, rlab = timed[True]
            row.update(ref_s_per_point=per_point(rdt), ref_cpu_per_point=per_point(rcpu),
                       identical=bool(np.array_equal(rlab.scores, lab.scores) and np.array_equal(rlab.width, lab.width)
                                      and np.array_equal(rlab.collision, lab.collision)))
        out.append(row)
        print_row(out[-1])
    if masks and all(a.mesh_hash in labels for a in recs[0].scene.assets):
        m = scene_masks(recs[0], labels, gripper)
        if reference:
            r = scene_masks(recs[0], labels, gripper, reference=True)
            same = all(np.array_equal(x, y) for x, y in zip(m["masks"], r["masks"], strict=True))
            print(f"scene 0 collision_labels: fast {m['s_per_point']:.4f} s/point (cpu {m['cpu_per_point']:.4f}), "  # noqa: T201
                  f"reference {r['s_per_point']:.4f} s/point (cpu {r['cpu_per_point']:.4f}), ratio "
                  f"{r['s_per_point'] / m['s_per_point']:.1f} (cpu {r['cpu_per_point'] / m['cpu_per_point']:.1f}), "
                  f"identical masks: {same}; per-scene setup (obstacles) {m['setup']:.1f} s, not in the s/point")
        print(f"scene 0 collision_labels ({m['objects']} objects, {m['points']} labelled points): "  # noqa: T201
              f"{m['s_per_point']:.3f} s/point ({m['seconds']:.0f} s + {m['setup']:.1f} s setup), cells in scene collision "
              f"{100 * m['scene_collision']:.1f} %, of the cells free of their own object blocked by the scene "
              f"{100 * m['blocked_of_free']:.1f} %; positives (0 < mu <= 0.4, collision-free) "
              f"{100 * m['positives_object']:.2f} % of cells alone, {100 * m['positives_scene']:.2f} % in the scene")
    return out


def print_header() -> None:
    print(f"{'object':34s} {'cm':>5s} {'hulls':>5s} {'points':>6s} {'lab.':>5s} {'s/pt':>6s} {'s/obj':>7s} "  # noqa: T201
          f"{'self-coll':>9s} {'valid mu':>8s} {'pts mu<=.4':>10s}  mu histogram 0.1 ... 1.0 (share of valid cells)"
          f"  [reference s/pt, ratio wall (cpu), identical]")


def print_row(r: dict[str, Any]) -> None:
    h = " ".join(f"{100 * x:4.1f}" for x in r["hist"])
    print(f"{r['asset'][:34]:34s} {r['size_cm']:5.1f} {r['hulls']:5d} {r['points']:6d} {r['labelled']:5d} "  # noqa: T201
          f"{r['s_per_point']:6.3f} {r['seconds']:7.0f} {100 * r['self_collision']:8.1f}% {100 * r['valid_mu']:7.1f}% "
          f"{100 * r['points_mu_le_0.4']:9.1f}%  {h}" + (
              f"  [ref {r['ref_s_per_point']:.3f}, x{r['ref_s_per_point'] / r['s_per_point']:.1f} "
              f"(cpu x{r['ref_cpu_per_point'] / r['cpu_per_point']:.1f}), {'identical' if r['identical'] else 'DIFFER'}]"
              if "ref_s_per_point" in r else ""), flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=1, help="scenes of graspnet-tabletop whose objects are labelled")
    ap.add_argument("--max-points", type=int, default=40,
                    help="label an evenly strided subset of this many points per object (0 = all points)")
    ap.add_argument("--objects", type=int, default=0, help="at most this many objects (0 = all)")
    ap.add_argument("--scene-masks", action="store_true",
                    help="also the first scene's collision_labels from the labelled points (needs every object)")
    ap.add_argument("--asset", default="", help="only objects whose asset id contains one of these (comma-separated)")
    ap.add_argument("--no-reference", action="store_true",
                    help="skip the reference path (hand_hits_reference) timed beside the fast one")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    print(f"GraspNet-style dense labels of the graspnet-tabletop objects ({args.scenes} scene(s); "  # noqa: T201
          f"{'all points' if not args.max_points else f'<= {args.max_points} strided points per object'}; "
          f"300 views x 12 angles x 4 depths; graspnet gripper)")
    print_header()
    rows = run(args.scenes, args.max_points, args.objects, args.asset, args.scene_masks, not args.no_reference)
    if rows:
        w = np.array([r["labelled"] for r in rows], float)
        mean = {k: float(np.average([r[k] for r in rows], weights=w)) for k in
                ("self_collision", "valid_mu", "valid_free", "points_mu_le_0.4", "s_per_point")}
        hist = np.average(np.stack([r["hist"] for r in rows]), axis=0, weights=w)
        print(f"all {len(rows)} objects (weighted by labelled points): self collision {100 * mean['self_collision']:.1f} %, "  # noqa: T201
              f"valid mu {100 * mean['valid_mu']:.1f} % (collision-free and valid {100 * mean['valid_free']:.1f} %), "
              f"points with a grasp at mu <= 0.4 {100 * mean['points_mu_le_0.4']:.1f} %, {mean['s_per_point']:.3f} s/point, "
              f"histogram " + " ".join(f"{100 * x:.1f}" for x in hist))
        if all("ref_s_per_point" in r for r in rows):
            ref = float(np.average([r["ref_s_per_point"] for r in rows], weights=w))
            cpu = float(np.average([r["cpu_per_point"] for r in rows], weights=w))
            rcpu = float(np.average([r["ref_cpu_per_point"] for r in rows], weights=w))
            ratios = [r["ref_s_per_point"] / r["s_per_point"] for r in rows]
            print(f"object labels per point: fast {mean['s_per_point']:.4f} s (cpu {cpu:.4f}), reference {ref:.4f} s "  # noqa: T201
                  f"(cpu {rcpu:.4f}): x{ref / mean['s_per_point']:.1f} (cpu x{rcpu / cpu:.1f}); per object median "
                  f"x{np.median(ratios):.1f}, min x{min(ratios):.1f}, max x{max(ratios):.1f}; median s/point fast "
                  f"{np.median([r['s_per_point'] for r in rows]):.4f}, reference "
                  f"{np.median([r['ref_s_per_point'] for r in rows]):.4f}; labels identical on "
                  f"{sum(r['identical'] for r in rows)} of {len(rows)} objects")
    print("GraspNet-1Billion's own labels, where a source states them:")  # noqa: T201
    for k, (v, src) in GRASPNET_KNOWN.items():
        val = "unknown" if v is None else (f"{100 * v:.1f} %" if isinstance(v, float) else str(v))
        print(f"  {k:24s} {val:>12s}   {src}")  # noqa: T201
    cpu_name = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")), "?") \
        if os.path.exists("/proc/cpuinfo") else "?"
    print(f"load average at start {load0}, at end {os.getloadavg()}; {os.cpu_count()} cores, {cpu_name}")  # noqa: T201
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
