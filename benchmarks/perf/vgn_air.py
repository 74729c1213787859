# ruff: noqa: T201  (a script prints its figures)
"""Issue 30's evidence: where a trained VGN puts its grasp centres, and whether they close on anything.

Trains VGN (or reuses the run directories) in two variants on the first scenes of a dataset — ``before``: the
decoding and training of issue 30's report (``air_negatives=0``, ``reach_out=1``, ``min_between=0``: the
``surface`` mask keeps the air up to max_width / 2 beyond the surface band, no loss term ever reads the quality
there, no check of what lies between the fingers) and ``after``: the shipped
defaults — then, on held-out scenes of the dataset, prints per variant and mask:

* the labels' centres and the decoded centres by their signed distance to the observed surface (tsdf · truncation
  at the centre's voxel, m; "unobs." for never-observed voxels), beside the mean predicted quality in each bin
  (the quality map of a scene beside its labels, reduced to one axis);
* the decoded centres' distance to the nearest true object surface (``labelers.scene.SceneGeometry``) and the
  share of proposals with any object between the fingers, on the observation (``models.closing``, what
  ``predict`` reports) and on the true meshes;

and optionally (``--rounds``; ``--threshold`` sets VGN's quality threshold there) clutter removal (``benchmarks.evaluators.clutter_removal``) of each variant beside
``random`` and ``antipodal``. Usage::

    python benchmarks/perf/vgn_air.py --spec scene_specs/vgn-pile.yaml --data pile.zarr --train 0-31 \
        --test 32-39 --steps 300 --out runs/ [--set KEY=VALUE ...] [--rounds 4 --objects 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

BINS = (-np.inf, -0.02, -0.01, 0.0, 0.01, 0.015, 0.02, 0.03, np.inf)
VARIANTS = {"before": {"air_negatives": 0, "reach_out": 1.0}, "after": {}}  #: training overrides
DECODE = {"before": {"min_between": 0}, "after": {}}  #: decoding overrides of the loaded model


def _indices(text: str) -> list[int]:
    """``"0-31"`` or ``"0,3,5"`` → scene indices."""
    out: list[int] = []
    for part in text.split(","):
        a, sep, b = part.partition("-")
        out.extend(range(int(a), int(b) + 1) if sep else [int(a)])
    return out


def signed_distance(grid: Any, p: np.ndarray) -> np.ndarray:
    """(N,) m: tsdf · truncation at the voxels of ``p`` (N, 3) world; NaN where never observed or outside."""
    ijk = np.floor((np.asarray(p, float) - grid.origin) / grid.voxel_size).astype(int)
    R = grid.resolution
    ok = np.all((ijk >= 0) & (ijk < R), axis=1)
    out = np.full(len(p), np.nan)
    i = ijk[ok]
    w = np.asarray(grid.weight)[tuple(i.T)]
    out[np.flatnonzero(ok)] = np.where(w > 0, np.asarray(grid.tsdf)[tuple(i.T)] * grid.truncation, np.nan)
    return out


def _hist(d: np.ndarray) -> list[int]:
    d = np.asarray(d, float)
    h = [int(((d >= a) & (d < b)).sum()) for a, b in zip(BINS[:-1], BINS[1:], strict=True)]
    return h + [int(np.isnan(d).sum())]


def _bin_names() -> list[str]:
    def f(v: float) -> str:
        return "-inf" if v == -np.inf else ("inf" if v == np.inf else f"{100 * v:+.1f}")
    return [f"[{f(a)},{f(b)})cm" for a, b in zip(BINS[:-1], BINS[1:], strict=True)] + ["unobs."]


def analyse(model: Any, records: list[Any], gripper: Any, top: int = 10) -> dict[str, Any]:
    import torch
    from scipy.spatial import cKDTree

    from graspfactory.models.base import Observation
    from graspfactory.models.closing import closing_stats, observed_points, true_points
    from graspfactory.models.vgn.model import decode, encode_tsdf

    out: dict[str, Any] = {}
    lab_pos, lab_neg, q_sum, q_cnt = [], [], np.zeros(len(BINS)), np.zeros(len(BINS))
    per_mask: dict[str, dict[str, list]] = {}
    # the decoding as configured, the paper's mask, and the ranking alone (no threshold: the grasp clutter removal
    # would execute first whatever the threshold, its top-scored one)
    masks = {"surface": model.config, "vgn": model.config.replace(mask="vgn"),
             "surface_ranked": model.config.replace(quality_threshold=0.0)}
    for rec in records:
        g = rec.labels.grasps
        sd_l = signed_distance(rec.tsdf, g.position)
        lab_pos.append(sd_l[g.success])
        lab_neg.append(sd_l[~g.success])
        with torch.no_grad():
            o = model({"tsdf": torch.from_numpy(encode_tsdf(rec.tsdf))[None, None]})
        q = o["quality"][0].numpy()
        # mean quality per signed-distance bin over the voxels within max_width/2 of the surface (the old mask)
        old = model.config.replace(reach_out=1.0)
        from graspfactory.models.vgn.model import grasp_centre_mask

        region = grasp_centre_mask(rec.tsdf, old)
        ijk = np.argwhere(region)
        centres = rec.tsdf.origin + (ijk + 0.5) * rec.tsdf.voxel_size
        sd_v = signed_distance(rec.tsdf, centres)
        b = np.where(np.isnan(sd_v), len(BINS) - 1, np.clip(np.digitize(sd_v, BINS[1:-1]), 0, len(BINS) - 2))
        np.add.at(q_sum, b, q[tuple(ijk.T)])
        np.add.at(q_cnt, b, 1)
        obs = Observation.from_record(rec)
        pts, src = observed_points(obs)
        tp = true_points(rec.scene)
        tree = cKDTree(tp)
        for name, cfg in masks.items():
            pred = decode(q, o["rotation"][0].numpy(), o["width"][0].numpy(), rec.tsdf, cfg)
            pm = per_mask.setdefault(name, {"sd": [], "dist": [], "obs": [], "true": [], "n": [], "z": []})
            pm["n"].append(len(pred))
            if not len(pred):
                continue
            k = pred.take(np.arange(min(top, len(pred))))
            pm["sd"].append(signed_distance(rec.tsdf, k.position))
            pm["dist"].append(tree.query(np.asarray(k.position, float))[0])
            pm["z"].append(np.asarray(k.position[:, 2], float))
            pm["obs"].append(closing_stats(k, pts, gripper, source=src).share)
            pm["true"].append(closing_stats(k, tp, gripper, source="true").share)
    out["bins"] = _bin_names()
    out["labels_pos"] = _hist(np.concatenate(lab_pos))
    out["labels_neg"] = _hist(np.concatenate(lab_neg))
    out["mean_quality"] = [round(float(s / c), 3) if c else None for s, c in zip(q_sum, q_cnt, strict=True)]
    for name, pm in per_mask.items():
        def cat(key: str, pm: dict[str, list] = pm) -> np.ndarray:
            return np.concatenate(pm[key]) if pm[key] else np.zeros(0)
        out[name] = {"predictions_per_scene": float(np.mean(pm["n"])), "top_centres_by_sd": _hist(cat("sd")),
                     "median_dist_to_true_surface_mm": float(np.median(cat("dist")) * 1000) if len(cat("dist")) else None,
                     "median_z_m": float(np.median(cat("z"))) if len(cat("z")) else None,
                     "between_fingers_observed": float(np.mean(pm["obs"])) if pm["obs"] else None,
                     "between_fingers_true": float(np.mean(pm["true"])) if pm["true"] else None}
    return out


def clutter(models: dict[str, Any], spec: Any, rounds: int, objects: int, seed: int) -> dict[str, Any]:
    from graspfactory.benchmarks.evaluators.clutter_removal import (
        ClutterRemovalParams,
        RoundSetup,
        physics_of,
        run_rounds,
        summarise,
    )
    from graspfactory.factory.pipeline.generate import build_object_library

    test_spec = dataclasses.replace(spec, objects=dataclasses.replace(spec.objects, split="test"))
    lib = build_object_library(test_spec)
    res = {}
    for name, m in models.items():
        t0 = time.perf_counter()
        setup = RoundSetup(spec=spec, library=lib, model=m, gripper=spec.gripper, physics=physics_of(spec),
                           params=ClutterRemovalParams(rounds=rounds, objects=objects), seed=seed)
        ev = summarise(run_rounds(None, setup, rounds))
        a = ev.raw["attempts"]
        outcomes = a["outcome_name"].value_counts().to_dict() if len(a) else {}
        z = a.loc[a["success"], "z"] if len(a) else []
        res[name] = {**{v.metric: round(float(v.value), 3) for v in ev.metrics if v.metric in ("gsr", "dr")},
                     "attempts": int(len(a)), "outcomes": outcomes,
                     "z_range_m": [round(float(a["z"].min()), 3), round(float(a["z"].max()), 3)] if len(a) else None,
                     "success_z_median_m": round(float(np.median(z)), 3) if len(z) else None,
                     "wall_s": round(time.perf_counter() - t0, 1)}
        print(name, json.dumps(res[name]), flush=True)
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spec", required=True, help="the dataset's scene spec (for clutter removal)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="spec overrides used to generate it")
    ap.add_argument("--data", required=True)
    ap.add_argument("--train", default="0-31", help="training scene indices")
    ap.add_argument("--test", default="32-39", help="held-out scene indices for the analysis")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--config", default="lite")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--out", required=True, help="folder of the run directories (reused when trained)")
    ap.add_argument("--rounds", type=int, default=0)
    ap.add_argument("--objects", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threshold", type=float, default=None, help="VGN quality_threshold for clutter removal")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)

    import torch

    from graspfactory.factory.spec import load_spec
    from graspfactory.models.data import open_source
    from graspfactory.models.registry import build_model
    from graspfactory.models.trainer import load_model, train

    torch.set_num_threads(1)
    spec = load_spec(a.spec, a.overrides)
    ds = open_source(a.data)
    result: dict[str, Any] = {"steps": a.steps, "batch": a.batch, "config": a.config}
    models: dict[str, Any] = {}
    for v in a.variants:
        run = Path(a.out) / f"vgn-{a.config}-{v}-{a.steps}"
        done = (run / "checkpoints" / "last.pt").exists() and load_model(run)[1]["step"] >= a.steps
        if not done:  # (a finished run is reused as it is, also when the config gained keys since)
            train("vgn", a.data, run, config=a.config, steps=a.steps, progress=False, indices=_indices(a.train),
                  overrides={**VARIANTS[v], "train.batch_size": a.batch})
        m, ck = load_model(run)
        m.config = m.config.replace(**DECODE[v])
        models[f"vgn-{v}"] = m
        result[v] = {"step": int(ck["step"])}
        recs = [ds[i] for i in _indices(a.test)]
        result[v].update(analyse(m, recs, spec.gripper))
        print(v, json.dumps(result[v]), flush=True)
    if a.rounds:
        if a.threshold is not None:  # clutter removal executes the top-scored grasp: the ranking decides
            for m in models.values():
                m.config = m.config.replace(quality_threshold=a.threshold)
        models.update(random=build_model("random"), antipodal=build_model("antipodal"))
        result["clutter_removal"] = clutter(models, spec, a.rounds, a.objects, a.seed)
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
