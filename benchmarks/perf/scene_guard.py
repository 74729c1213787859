# ruff: noqa: T201  (a benchmark script prints its figures)
"""Blow-up, re-draw and failure rates of scene building (issue 29): settle only — no render, no labels.

    python -m graspfactory.benchmarks.perf.scene_guard --scenes 300 --rounds 300 \\
        --set objects.sources.0.ids=0-49 --rounds-dataset ~/.cache/graspfactory/datasets/vgn-pile-….zarr

* generation: scenes 0..N-1 of each spec (default the shipped ``vgn-pile`` and ``vgn-packed``), drawn exactly as the
  pipeline draws them (``scene_rng(seed, i, "scene")``, ``stages.sample_assets``, ``factory.scene.build_scene``);
* clutter rounds: round builds 0..R-1 of ``clutter_removal`` (``build_round``, seed 0, ``--objects`` per round) on
  the library of ``--rounds-dataset`` (a bench test dataset: its stored library, completed as the evaluator does)
  or, without it, on the first spec's test split.

A *blow-up* is a body above ``--bound`` m/s (default 7: twice the free fall from 0.6 m) at any ``mj_step`` call of
a build (a probe wraps ``mujoco.mj_step`` and reads the free bodies' speeds, ignoring bodies parked far away by
the builder). With the speed guard a blown-up draw is re-drawn; the figures are per scene/round: blow-ups, scenes
with re-draws, re-draw events by stage and by object, failures (and skipped rounds). Prints JSON (``--out`` too).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import pathlib
import time
import types
from collections import Counter
from collections.abc import Iterator
from typing import Any

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]


@contextlib.contextmanager
def speed_probe() -> Iterator[list[float]]:
    """Wraps ``mujoco.mj_step``; yields ``[peak]``, the largest free-body speed (m/s) seen since the last reset
    (bodies beyond x = 50 m, where scene building parks removed objects, are ignored)."""
    import mujoco

    peak = [0.0]
    step = mujoco.mj_step

    def probed(m: Any, d: Any, nstep: int = 1) -> None:
        step(m, d, nstep=nstep)
        if m.nv and m.nv % 6 == 0 and m.nq == 7 * (m.nv // 6):
            live = np.asarray(d.qpos).reshape(-1, 7)[:, 0] < 50.0
            v = np.asarray(d.qvel).reshape(-1, 6)[live, :3]
            if len(v):
                s = float(np.linalg.norm(v, axis=1).max()) if np.all(np.isfinite(v)) else float("inf")
                peak[0] = max(peak[0], s)

    mujoco.mj_step = probed
    try:
        yield peak
    finally:
        mujoco.mj_step = step


def _tally(rows: list[dict[str, Any]], bound: float) -> dict[str, Any]:
    from graspfactory.factory.scene import count_redraws

    c = count_redraws(n for r in rows for n in r["redraws"])
    by_reason: Counter[str] = Counter(r["error"].split(":")[0] for r in rows if r["error"])
    return {"n": len(rows), "blowups": sum(r["peak"] > bound for r in rows),
            "with_redraws": sum(bool(r["redraws"]) for r in rows), "redraw_events": sum(len(r["redraws"]) for r in rows),
            "redraws_by_stage": c["by_stage"], "redraws_by_object": c["by_object"],
            "failed": sum(bool(r["error"]) for r in rows), "failed_by_error": dict(by_reason),
            "skipped": sum(bool(r.get("skipped")) for r in rows),
            "peak_speed_median": float(np.median([r["peak"] for r in rows])) if rows else 0.0,
            "peak_speed_max": float(max([r["peak"] for r in rows] or [0.0])),
            "cpu_s_per_item": float(np.mean([r["cpu"] for r in rows])) if rows else 0.0,
            "first_errors": [r["error"][:300] for r in rows if r["error"]][:5]}


def generation_rates(spec: Any, scenes: int, bound: float, peak: list[float]) -> dict[str, Any]:
    from graspfactory.factory.core.rng import scene_rng
    from graspfactory.factory.pipeline.generate import build_object_library
    from graspfactory.factory.pipeline.stages import sample_assets
    from graspfactory.factory.scene import REDRAW_PREFIX, build_scene

    lib = build_object_library(spec)
    rows = []
    for i in range(scenes):
        peak[0] = 0.0
        t = time.process_time()
        rng = scene_rng(int(spec.seed), i, "scene")
        assets = sample_assets(spec, lib, rng)
        err, notes = "", ()
        try:
            notes = build_scene(spec, assets, rng).removed
        except Exception as e:  # noqa: BLE001 - counted by kind
            err = f"{type(e).__name__}: {e}"
        rows.append({"peak": peak[0], "redraws": [n for n in notes if n.startswith(REDRAW_PREFIX)], "error": err,
                     "cpu": time.process_time() - t})
    out = _tally(rows, bound)
    out["library"] = {"assets": len(lib.assets), "rejected": len(lib.rejected), "repaired": len(lib.repaired)}
    return out


def round_rates(spec: Any, rounds: int, objects: int, bound: float, peak: list[float],
                dataset: str | None) -> dict[str, Any]:
    from graspfactory.benchmarks.evaluators import clutter_removal as cr
    from graspfactory.factory.scene import REDRAW_PREFIX

    if dataset:
        from graspfactory.factory.spec.schema import SceneSpec
        from graspfactory.factory.store import open_dataset

        ds = open_dataset(dataset)
        spec = SceneSpec.from_dict(ds.spec_dict)
        lib = cr.round_library(types.SimpleNamespace(extra={}, dataset=ds, scene_spec=spec))
    else:
        import dataclasses

        spec = dataclasses.replace(spec, objects=dataclasses.replace(spec.objects, split="test"))
        lib = cr.round_library(types.SimpleNamespace(extra={}, dataset=None, scene_spec=spec))
    setup = cr.RoundSetup(spec=spec, library=lib, model=None, gripper=None, physics=None,
                          params=cr.ClutterRemovalParams(rounds=rounds, objects=objects), seed=0)
    rows = []
    for r in range(rounds):
        peak[0] = 0.0
        t = time.process_time()
        b = cr.build_round(setup, r)
        notes = b.state.removed if b.state is not None else ()
        rows.append({"peak": peak[0], "redraws": [n for n in notes if n.startswith(REDRAW_PREFIX)],
                     "error": "", "skipped": b.skipped, "substream": b.substream, "cpu": time.process_time() - t})
    out = _tally(rows, bound)
    out["rounds_redrawn"] = sum(r["substream"] > 0 and not r["skipped"] for r in rows)
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--specs", nargs="+", default=[str(ROOT / "scene_specs" / n) for n in ("vgn-pile.yaml",
                                                                                            "vgn-packed.yaml")])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="spec override (repeatable)")
    ap.add_argument("--scenes", type=int, default=100, help="generation scenes per spec")
    ap.add_argument("--rounds", type=int, default=100, help="clutter-round builds (0: none)")
    ap.add_argument("--objects", type=int, default=5, help="objects per clutter round")
    ap.add_argument("--rounds-dataset", default=None, help="a bench test dataset whose stored library rounds use")
    ap.add_argument("--bound", type=float, default=7.0, help="m/s above which a body counts as a blow-up")
    ap.add_argument("--out", default=None, help="also write the JSON here")
    a = ap.parse_args(argv)
    from graspfactory.factory.spec import load_spec

    res: dict[str, Any] = {"bound_m_s": a.bound, "overrides": a.set, "results": {}}
    with speed_probe() as peak:
        specs = [load_spec(p, a.set) for p in a.specs]
        for path, spec in zip(a.specs, specs, strict=True):
            res["results"][pathlib.Path(path).stem] = generation_rates(spec, a.scenes, a.bound, peak)
        if a.rounds:
            res["results"]["clutter_rounds"] = round_rates(specs[0], a.rounds, a.objects, a.bound, peak,
                                                           a.rounds_dataset)
    text = json.dumps(res, indent=1)
    print(text)
    if a.out:
        pathlib.Path(a.out).write_text(text)
    return res


if __name__ == "__main__":
    main()
