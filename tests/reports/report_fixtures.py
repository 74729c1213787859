"""Tiny result sets built in code with the real results store (ResultsWriter → open_results)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from graspfactory.benchmarks.results import Cell, ResultsWriter, cell_id

MATRIX = {"name": "tiny", "datasets": {"pile": {"scene": "pile"}, "packed": {"scene": "packed"}}}
HASHES = {"pile": "aaaaaaaaaaaa1111", "packed": "bbbbbbbbbbbb2222", "gn": "cccccccccccc3333"}


def _row(cid, dataset, model, seed, evaluator, metric, value, split="all", count=10, device="cpu: Test CPU",
         scene=None):
    return {"matrix": "tiny", "matrix_hash": "m1", "cell": cid, "dataset": dataset, "scene": scene or dataset,
            "dataset_hash": HASHES[dataset], "model": model, "config": "lite", "seed": seed, "evaluator": evaluator,
            "metric": metric, "split": split, "value": value, "count": count, "device": device, "precision": "fp32"}


def write_cell(w, dataset, model, seed, evaluator, metrics, raw=None, **kw):
    cid = cell_id(dataset, model, "lite", seed, evaluator)
    rows = [_row(cid, dataset, model, seed, evaluator, m, v, split=s, **kw) for (m, s), v in metrics.items()]
    w.write_cell(Cell(cid, dataset, model, "lite", seed, evaluator, "ok", wall_s=1.5,
                      provenance={"git": "abc123", "device": "cpu: Test CPU", "versions": {"torch": "2.13.0"}}),
                 rows, raw=raw)
    return cid


def clutter_raw(rounds: int = 2) -> dict[str, pd.DataFrame]:
    """Raw records of a clutter cell: a top-down depth picture per round and the executed grasps."""
    views, attempts = [], []
    for r in range(rounds):
        img = np.zeros((8, 8), np.float32)
        img[2:5, 3:6] = 0.05 * (r + 1)
        views.append({"round": r, "height": 8, "width": 8, "depth": img.ravel().tolist(),
                      "xmin": 0.0, "xmax": 0.3, "ymin": 0.0, "ymax": 0.3})
        attempts += [{"round": r, "attempt": 0, "x": 0.12, "y": 0.12, "held": True},
                     {"round": r, "attempt": 1, "x": 0.2, "y": 0.05, "held": False}]
    return {"round_views": pd.DataFrame(views), "attempts": pd.DataFrame(attempts)}


def make_results(url: str) -> str:
    """Two models on pile/packed clutter (two seeds), one failed cell, one dropped, one not run; GraspNet AP with
    seen/novel; latency on a CPU; a model name with LaTeX specials."""
    planned = []
    w = ResultsWriter.create(url, matrix=MATRIX, matrix_hash="m1",
                             planned=[cell_id("pile", "sgsin", "lite", 0, "clutter_removal"),
                                      cell_id("gn", "vgn", "lite", 0, "graspnet_ap")],
                             dropped=[{"cell": cell_id("gn", "my_model&v2", "lite", 0, "graspnet_ap"),
                                       "reason": "model does not produce grasps"}],
                             provenance={"git": "abc123", "versions": {"graspfactory": "0.1"}})
    del planned
    vals = {("vgn", "pile"): [(0.80, 0.70), (0.90, 0.74)], ("vgn", "packed"): [(0.70, 0.60), (0.74, 0.66)],
            ("my_model&v2", "pile"): [(0.60, 0.50), (0.64, 0.54)], ("my_model&v2", "packed"): [(0.80, 0.90), (0.80, 0.92)]}
    for (model, scene), per_seed in vals.items():
        for seed, (gsr, dr) in enumerate(per_seed):
            write_cell(w, scene, model, seed, "clutter_removal", {("gsr", "all"): gsr, ("dr", "all"): dr},
                       raw=clutter_raw() if model == "vgn" and seed == 0 else None)
    write_cell(w, "gn", "vgn", 1, "graspnet_ap", {("ap", "seen"): 0.5, ("ap_0.8", "seen"): 0.6,
                                                  ("ap_0.4", "seen"): 0.3, ("ap", "novel"): 0.2,
                                                  ("ap_0.8", "novel"): 0.25, ("ap_0.4", "novel"): 0.1})
    cid = cell_id("gn", "cgn", "lite", 0, "graspnet_ap")
    w.write_failed(Cell(cid, "gn", "cgn", "lite", 0, "graspnet_ap", "failed",
                        error="RuntimeError: CUDA out of memory", traceback="Traceback ..."))
    for model, fwd in (("vgn", 2.0), ("my_model&v2", 3.0)):
        write_cell(w, "pile", model, 0, "latency", {("forward_ms", "median"): fwd, ("forward_ms", "p90"): fwd * 1.5,
                                                    ("predict_ms", "median"): fwd + 1, ("predict_ms", "p90"): fwd + 2},
                   count=50)
    w.consolidate()
    return url


#: data-scaling fixture: training scenes → per-seed (GSR, DR) of vgn on pile; means 50/60/80 % GSR, 30/50/70 % DR
SCALING = {100: [(0.4, 0.2), (0.6, 0.4)], 300: [(0.6, 0.5), (0.6, 0.5)], 1000: [(0.7, 0.6), (0.9, 0.8)]}


def make_scaling_results(url: str) -> str:
    """vgn trained on 100 / 300 / 1000 scenes (datasets ``pile-n<N>``, the size in each cell's ``train_data_hash``
    as the runner records it), scored on pile clutter removal with two seeds; an untrained ``random`` baseline."""
    datasets = {f"pile-n{n}": {"scene": "pile", "train": {"scenes": n}} for n in SCALING}
    w = ResultsWriter.create(url, matrix={"name": "scaling", "datasets": datasets}, matrix_hash="m2")
    for n, per_seed in SCALING.items():
        ds = f"pile-n{n}"
        for seed, (gsr, dr) in enumerate(per_seed):
            cid = cell_id(ds, "vgn", "lite", seed, "clutter_removal")
            rows = [{**_row(cid, "pile", "vgn", seed, "clutter_removal", m, v), "dataset": ds, "cell": cid}
                    for m, v in (("gsr", gsr), ("dr", dr))]
            prov = {"git": "abc123", "train_key": f"k{n}{seed}", "train_data_hash": f"aaaaaaaaaaaa1111-n{n}"}
            w.write_cell(Cell(cid, ds, "vgn", "lite", seed, "clutter_removal", "ok", wall_s=1.0, provenance=prov), rows)
        cid = cell_id(ds, "random", "lite", 0, "clutter_removal")
        rows = [{**_row(cid, "pile", "random", 0, "clutter_removal", m, 0.1), "dataset": ds, "cell": cid}
                for m in ("gsr", "dr")]
        w.write_cell(Cell(cid, ds, "random", "lite", 0, "clutter_removal", "ok", wall_s=1.0,
                          provenance={"git": "abc123"}), rows)
    w.consolidate()
    return url
