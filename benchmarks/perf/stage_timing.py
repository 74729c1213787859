"""Per-stage timing of scene building, rendering and fusion (the stages of ``factory.scene``,
``factory.render`` and ``factory.fusion``), scene by scene, as the pipeline runs them.

    python -m graspfactory.benchmarks.perf.stage_timing scene_specs/vgn-pile.yaml --scenes 20
    python -m graspfactory.benchmarks.perf.stage_timing scene_specs/vgn-pile.yaml --scenes 20 --primitives   # no CoACD

``time_stages`` is importable (``factory_throughput`` re-fuses its stored views itself for the TSDF-only
figure). The object library is
built first (with a warm CoACD cache that is quick; ``--primitives`` swaps the spec's sources for
procedural primitives with convex-hull decomposition so a cold machine measures the same stages).
The first scene warms the renderer (GL context) and is not counted.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

PRIMITIVE_OVERRIDES = (
    "objects.sources=[{type: primitives, set: random, count: 40, seed: 0}]",
    "objects.decomposition={method: convex_hull}",
    "objects.split=all",
)


def _median(x: Sequence[float]) -> float:
    return float(np.median(x)) if len(x) else float("nan")


#: the stages :func:`time_stages` reports (seconds; the same keys with ``_cpu``: process CPU seconds)
STAGE_KEYS = ("build_settle", "render_per_view", "fuse_per_view", "tsdf_per_view", "clouds_per_view", "scene_total")


def _library(spec: Any, spec_path: str | os.PathLike[str]) -> tuple[Any, float]:
    """The spec's object library built as the pipeline builds it (relative to the spec's folder, or its
    ``asset_root``), and the seconds it took."""
    from graspfactory.factory.assets import build_library

    t0 = time.perf_counter()
    base = Path(spec_path).resolve().parent
    if getattr(spec, "asset_root", None):
        base = Path(spec.asset_root)
    library = build_library(spec.objects, base_dir=base)
    return library, time.perf_counter() - t0


def _time_scene(spec: Any, library: Any, i: int) -> dict[str, float] | None:
    """Scene ``i`` through build + settle, render, fuse and a second TSDF-only integration: per stage the wall
    and process CPU seconds (per view where the key says so), views, objects, settle steps; None when it fails."""
    from graspfactory.factory.core.rng import scene_rng
    from graspfactory.factory.fusion import fuse, tsdf_from_spec
    from graspfactory.factory.pipeline.stages import sample_assets
    from graspfactory.factory.render import render_views
    from graspfactory.factory.scene import build_scene

    clock = time.perf_counter
    cpu = time.process_time
    rng = scene_rng(int(spec.seed), i, "scene")
    assets = sample_assets(spec, library, rng)
    try:
        t0, c0 = clock(), cpu()
        state = build_scene(spec, assets, rng)
        t1, c1 = clock(), cpu()
        views = render_views(spec, state, scene_rng(int(spec.seed), i, "render"))
        t2, c2 = clock(), cpu()
        fuse(spec, state, views, scene_rng(int(spec.seed), i, "fuse"))
        t3, c3 = clock(), cpu()
        tsdf_from_spec(spec, views)
        t4, c4 = clock(), cpu()
    except Exception:  # noqa: BLE001 - a failed scene is counted, not timed
        return None
    v = max(views.num_views, 1)
    return {
        "build_settle": t1 - t0, "render_per_view": (t2 - t1) / v, "fuse_per_view": (t3 - t2) / v,
        "tsdf_per_view": (t4 - t3) / v, "clouds_per_view": max(0.0, (t3 - t2) - (t4 - t3)) / v,
        "scene_total": t3 - t0,
        "build_settle_cpu": c1 - c0, "render_per_view_cpu": (c2 - c1) / v, "fuse_per_view_cpu": (c3 - c2) / v,
        "tsdf_per_view_cpu": (c4 - c3) / v, "clouds_per_view_cpu": max(0.0, (c3 - c2) - (c4 - c3)) / v,
        "scene_total_cpu": c3 - c0,
        "views": views.num_views, "objects": len(state.assets), "steps": state.settle_steps,
    }


def _stage_summary(rec: dict[str, list[float]], failures: int, lib_s: float) -> dict[str, float]:
    """Medians per stage and the figures :func:`time_stages` returns from the per-scene lists ``rec``."""
    keys = STAGE_KEYS + tuple(k + "_cpu" for k in STAGE_KEYS)
    total = _median(rec["scene_total"])
    out = {k: _median(rec[k]) for k in keys}
    try:
        load1 = os.getloadavg()[0]
    except OSError:  # pragma: no cover
        load1 = float("nan")
    return {
        **out,
        "load_avg_1min": load1,
        "scene_total_mean": float(np.mean(rec["scene_total"])) if rec["scene_total"] else float("nan"),
        "scenes_per_s": 1.0 / total if total > 0 else float("nan"),
        "views_mean": float(np.mean(rec["views"])) if rec["views"] else float("nan"),
        "objects_mean": float(np.mean(rec["objects"])) if rec["objects"] else float("nan"),
        "settle_steps_median": _median(rec["steps"]),
        "failures": float(failures),
        "scenes": float(len(rec["scene_total"])),
        "library_build": lib_s,
    }


def time_stages(spec_path: str | os.PathLike[str], n_scenes: int = 20, *, overrides: Sequence[str] = (),
                library: Any = None, warmup: int = 1) -> dict[str, float]:
    """Run ``n_scenes`` scenes (after ``warmup`` uncounted ones) through assets → scene → render → fuse.

    Returns medians in seconds: ``build_settle`` (build_scene per scene), ``render_per_view``,
    ``fuse_per_view`` (the whole fuse stage / views), ``tsdf_per_view`` (TSDF integration only, timed
    by a second ``tsdf_from_spec`` call on the same views), ``clouds_per_view`` (fuse minus TSDF: the
    fused and per-view clouds with normals),
    ``scene_total`` (scene + render + fuse, no labels, no write); the same keys with ``_cpu`` give
    the process CPU seconds (less sensitive to other load on a shared machine); plus ``views_mean``,
    ``objects_mean``, ``settle_steps_median``, ``failures``, ``scenes``, ``library_build``
    (seconds, 0 when a library was passed), ``scenes_per_s`` (1 / median scene_total) and
    ``load_avg_1min`` (the machine's load when it finished).
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    from graspfactory.factory.spec import load_spec

    spec = load_spec(str(spec_path), list(overrides))
    lib_s = 0.0
    if library is None:
        library, lib_s = _library(spec, spec_path)
    rec: dict[str, list[float]] = {k: [] for k in STAGE_KEYS + tuple(k + "_cpu" for k in STAGE_KEYS)
                                   + ("views", "objects", "steps")}
    failures = 0
    for i in range(int(n_scenes) + int(warmup)):
        row = _time_scene(spec, library, i)
        if row is None:
            failures += int(i >= warmup)
            continue
        if i < warmup:
            continue
        for k, v in row.items():
            rec[k].append(v)
    return _stage_summary(rec, failures, lib_s)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", help="scene spec YAML")
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="spec override (repeatable)")
    ap.add_argument("--primitives", action="store_true", help="procedural primitives instead of the spec's sources")
    ap.add_argument("--json", action="store_true", help="print JSON only")
    a = ap.parse_args(argv)
    ov = list(PRIMITIVE_OVERRIDES if a.primitives else ()) + a.set
    res = time_stages(a.spec, a.scenes, overrides=ov)
    if a.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"spec {a.spec}  scenes {int(res['scenes'])}  failures {int(res['failures'])}  "
          f"views/scene {res['views_mean']:.2f}  objects/scene {res['objects_mean']:.2f}")
    for k in ("build_settle", "render_per_view", "fuse_per_view", "tsdf_per_view", "clouds_per_view", "scene_total"):
        print(f"  {k:<18} {1000 * res[k]:8.1f} ms wall  {1000 * res[k + '_cpu']:8.1f} ms cpu  (median)")
    cpu_total = res["scene_total_cpu"]
    print(f"  scenes/s (1 core, no labels, no write): {res['scenes_per_s']:.2f} wall, "
          f"{1.0 / cpu_total if cpu_total > 0 else float('nan'):.2f} by CPU time; load average {res['load_avg_1min']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
