# ruff: noqa: T201  (a measurement script prints its results)
"""Agreement of our labels with ACRONYM's own FleX labels on ACRONYM's example files (issue 28, item 4).

    python -m graspfactory.benchmarks.perf.acronym_agreement DIR                 # DIR holds grasps/ and meshes/
    python -m graspfactory.benchmarks.perf.acronym_agreement DIR --grasps 300 --parts coacd --threshold 0.05
    python -m graspfactory.benchmarks.perf.acronym_agreement DIR --spec my.yaml --json out.json

DIR is NVlabs/acronym's ``data/examples`` (fetched, never committed: the meshes are ShapeNetSem's). Each object is
imported as ``convert acronym`` does (``factory.converters.acronym.import_acronym``), its convex parts for the trial
replaced (``--parts``: ``coacd`` at ``--threshold``, cached by mesh hash in the factory's hull cache; ``hull`` keeps
the imported single hull), ``--grasps`` grasps per object drawn (seeded), and those poses judged again by SPEC's
``gripper`` and ``labels.grasps`` (default ``scene_specs/single-object.yaml``: ACRONYM's protocol, the collision
check on the true mesh) through :func:`labelers.run.relabel_grasps`, the function ``graspfactory relabel`` runs.

Printed per object and overall: agreement with ACRONYM's ``object_in_gripper``, Cohen's κ, the success rates, the
share of grasps we call colliding (all of ACRONYM's are collision-free by its own check), and the disagreements by
our failure reason.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
from collections import Counter
from typing import Any

import numpy as np

from graspfactory.benchmarks.perf.crosscheck import cohen_kappa
from graspfactory.factory.core.payloads import GraspOutcome, LabelSet, SceneRecord

REPO = pathlib.Path(__file__).resolve().parents[2]


def with_parts(rec: SceneRecord, parts: str, threshold: float, max_hulls: int = -1) -> SceneRecord:
    """The record with its object's convex parts for the trial: ``hull`` as imported, ``coacd`` decomposed (cached)."""
    if parts == "hull":
        return rec
    from graspfactory.factory.assets.decompose import HullCache, default_cache_dir
    from graspfactory.factory.assets.spec import DecompositionSpec

    params = dataclasses.replace(DecompositionSpec(), threshold=threshold, max_convex_hull=max_hulls).coacd_params()
    cache = HullCache(default_cache_dir())
    assets = tuple(dataclasses.replace(a, hulls=tuple(cache.get_or_compute(a.vertices, a.faces, params)))
                   for a in rec.scene.assets)
    return dataclasses.replace(rec, scene=dataclasses.replace(rec.scene, assets=assets))


def subsample(rec: SceneRecord, n: int, seed: int) -> SceneRecord:
    g = rec.labels.grasps
    if n <= 0 or n >= len(g):
        return rec
    pick = np.sort(np.random.default_rng(seed).choice(len(g), n, replace=False))
    return dataclasses.replace(rec, labels=LabelSet(grasps=g.take(pick)))


def reason(collision: bool, physics: int) -> str:
    if collision:
        return "collision (FCL)"
    return GraspOutcome(int(physics)).name if physics else "not trialled (no closing contact)"


#: Lever-arm bins, m: the distance from the object's centre of mass to the finger (closing) axis of a grasp.
LEVER_BINS = (0.0, 0.04, 0.06, np.inf)


def lever_arm(rec: SceneRecord) -> np.ndarray:
    """(N,) m, distance from the object's centre of mass (world, the object frame's origin) to each grasp's finger
    axis, the axis ACRONYM's rotational shake turns about."""
    from graspfactory.factory.core.frames import quat_to_matrix

    g = rec.labels.grasps
    com = np.asarray(rec.scene.T_world_obj[0], float)[:3, 3]
    d = np.asarray(g.position, float) - com
    x = quat_to_matrix(np.asarray(g.quat_xyzw, float))[:, :, 0]
    return np.linalg.norm(d - np.sum(d * x, axis=1, keepdims=True) * x, axis=1)


def by_lever(theirs: np.ndarray, ours: np.ndarray, lever: np.ndarray) -> dict[str, Any]:
    out = {}
    for lo, hi in zip(LEVER_BINS[:-1], LEVER_BINS[1:], strict=True):
        m = (lever >= lo) & (lever < hi)
        key = f"{100 * lo:.0f}-{100 * hi:.0f} cm" if np.isfinite(hi) else f">= {100 * lo:.0f} cm"
        out[key] = {"grasps": int(m.sum()), "success_theirs": float(theirs[m].mean()) if m.any() else float("nan"),
                    "success_ours": float(ours[m].mean()) if m.any() else float("nan")}
    return out


def compare(name: str, theirs: np.ndarray, ours: np.ndarray, col: np.ndarray, phys: np.ndarray,
            lever: np.ndarray) -> dict[str, Any]:
    diff = theirs != ours
    by = Counter(f"{'theirs held' if t else 'theirs dropped'} / ours {reason(c, p)}"
                 for t, c, p in zip(theirs[diff], col[diff], phys[diff], strict=True))
    return {"object": name, "grasps": int(len(theirs)), "agreement": float(np.mean(~diff)),
            "kappa": cohen_kappa(theirs, ours), "success_theirs": float(theirs.mean()),
            "success_ours": float(ours.mean()), "colliding_ours": float(col.mean()),
            "disagreements": dict(by.most_common()), "by_lever_arm": by_lever(theirs, ours, lever)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir", type=pathlib.Path, help="folder with grasps/*.h5 and meshes/<Category>/<id>.obj")
    ap.add_argument("--spec", default=str(REPO / "scene_specs/single-object.yaml"))
    ap.add_argument("--grasps", type=int, default=300, help="grasps per object (0 = all)")
    ap.add_argument("--parts", choices=("coacd", "hull"), default="coacd")
    ap.add_argument("--threshold", type=float, default=0.05, help="CoACD concavity threshold (--parts coacd)")
    ap.add_argument("--max-hulls", type=int, default=-1, help="CoACD's max_convex_hull (-1: no limit)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=pathlib.Path)
    a = ap.parse_args(argv)
    from graspfactory.factory.converters.acronym import import_acronym
    from graspfactory.factory.pipeline.relabel import load_relabel_spec
    from graspfactory.labelers.run import relabel_grasps

    spec = load_relabel_spec(a.spec)
    rows, all_t, all_o, all_c, all_p, all_l = [], [], [], [], [], []
    for rec in import_acronym(a.dir / "grasps", a.dir / "meshes"):
        rec = subsample(with_parts(rec, a.parts, a.threshold, a.max_hulls), a.grasps, a.seed)
        theirs = np.asarray(rec.labels.grasps.success, bool)
        g = relabel_grasps(spec.labels, spec.gripper, rec)
        name = rec.scene.assets[0].asset_id.split("/")[-1].split("_")[0]
        lever = lever_arm(rec)
        rows.append(compare(name, theirs, g.success, g.collision, g.physics, lever))
        all_l.append(lever)
        all_t.append(theirs)
        all_o.append(g.success)
        all_c.append(g.collision)
        all_p.append(g.physics)
        print(_line(rows[-1]), flush=True)
    total = compare("all", *(np.concatenate(x) for x in (all_t, all_o, all_c, all_p, all_l)))
    print(_line(total))
    for k, v in total["by_lever_arm"].items():
        print(f"  lever arm {k:>9}: {v['grasps']:4d} grasps, success ACRONYM {100 * v['success_theirs']:.1f} % / "
              f"ours {100 * v['success_ours']:.1f} %")
    for k, v in total["disagreements"].items():
        print(f"  {v:5d}  {k}")
    if a.json:
        a.json.write_text(json.dumps({"objects": rows, "all": total, "args": {k: str(v) for k, v in vars(a).items()}},
                                     indent=1))
    return 0


def _line(r: dict[str, Any]) -> str:
    return (f"{r['object']:>8}: {r['grasps']} grasps, agreement {r['agreement']:.3f}, kappa {r['kappa']:.3f}, "
            f"success ACRONYM {100 * r['success_theirs']:.1f} % / ours {100 * r['success_ours']:.1f} %, "
            f"ours colliding {100 * r['colliding_ours']:.1f} %")


if __name__ == "__main__":
    raise SystemExit(main())
