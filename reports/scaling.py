"""The training-set size of each stored cell, read from the results alone, and what the report does with it
(issue 25, item 5): the GSR / DR-against-training-scenes data of the ``data_scaling`` figure, and the split of a
model trained on several sizes into one table row per size (``<model> (<N> train scenes)``), so that no table
pools values over training sets of different sizes.

Where the size comes from, first found wins: the cell's provenance ``train_scenes``; the ``-n<scenes>`` suffix of
its ``train_data_hash`` (the key of a generated training part, ``benchmarks/matrix.py`` ``DataPart.key``); the
matrix's ``datasets[<dataset>].train.scenes``. A cell with no training provenance (a baseline, a given
checkpoint) has no size.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence

import pandas as pd

from graspfactory.benchmarks.results import Cell, ResultSet

_TRAIN_N = re.compile(r"-n(\d+)$")


def _matrix_train_scenes(rs: ResultSet, dataset: str) -> int | None:
    ds = rs.meta.get("matrix", {}).get("datasets", {})
    items = ds.items() if isinstance(ds, Mapping) else ((d.get("name"), d) for d in ds if isinstance(d, Mapping))
    for name, d in items:
        train = d.get("train") if isinstance(d, Mapping) and str(name) == dataset else None
        if isinstance(train, Mapping) and train.get("scenes"):
            return int(train["scenes"])
    return None


def train_scenes(cell: Cell, rs: ResultSet) -> int | None:
    """How many scenes the cell's model was trained on, from stored results only: the cell's provenance
    ``train_scenes`` when recorded, else the scene count in its ``train_data_hash`` (``<spec hash>-n<scenes>``, the
    key of a generated training part), else the matrix's ``datasets[<dataset>].train.scenes``. ``None`` for a cell
    whose model was not trained by the run (a baseline, a given checkpoint)."""
    p = cell.provenance
    if p.get("train_scenes"):
        return int(p["train_scenes"])
    if not (p.get("train_data_hash") or p.get("train_key") or p.get("train_run_dir")):
        return None
    m = _TRAIN_N.search(str(p.get("train_data_hash", "")))
    return int(m.group(1)) if m else _matrix_train_scenes(rs, cell.dataset)


def scaling_frame(sets: Sequence[ResultSet]) -> pd.DataFrame:
    """Clutter-removal GSR and DR (%) of trained models per cell: columns model (a :func:`size_label` read back
    to its model, so split and unsplit sets give the same frame), scene, train_scenes, seed, metric (``GSR`` |
    ``DR``), value."""
    out = []
    names = {"gsr": "GSR", "grasp_success_rate": "GSR", "dr": "DR", "declutter_rate": "DR"}
    for rs in sets:
        t = rs.table
        t = t[(t["evaluator"] == "clutter_removal") & t["metric"].isin(names) & (t["split"] == "all")]
        for c in rs.cells:
            n = train_scenes(c, rs) if c.status == "ok" and c.evaluator == "clutter_removal" else None
            if n is None:
                continue
            for r in t[t["cell"] == c.cell_id].itertuples(index=False):
                out.append({"model": base_model(r.model), "scene": str(r.scene), "train_scenes": n, "seed": int(r.seed),
                            "metric": names[r.metric], "value": 100.0 * float(r.value)})
    cols = ["model", "scene", "train_scenes", "seed", "metric", "value"]
    return pd.DataFrame(out, columns=cols).drop_duplicates()


def size_label(model: str, scenes: int) -> str:
    """The row label of ``model`` trained on ``scenes`` scenes."""
    return f"{model} ({scenes} train scenes)"


_SIZE_LABEL = re.compile(r" \(\d+ train scenes\)$")


def base_model(label: str) -> str:
    """The model a :func:`size_label` names (any other label unchanged)."""
    return _SIZE_LABEL.sub("", str(label))


def by_training_size(rs: ResultSet) -> ResultSet:
    """``rs`` with a model's cells renamed to :func:`size_label` where that model was trained on two or more
    training-set sizes for the same test data (the ``dataset_hash`` column: a data-scaling run, pile-100 / pile-300 /
    pile-1000, scores every size on one test set); a model trained on one size per test set (the reference matrix:
    300 pile, 300 packed, 100 tabletop scenes) keeps its name. ``rs`` itself when nothing is renamed."""
    test = dict(zip(rs.table["cell"], rs.table["dataset_hash"], strict=False)) if len(rs.table) else {}
    sizes: dict[tuple[str, str], dict[str, int]] = {}
    for c in rs.cells:
        n = train_scenes(c, rs)
        if n is not None:
            sizes.setdefault((str(c.model), str(test.get(c.cell_id, c.dataset))), {})[c.cell_id] = n
    label = {cid: size_label(m, n) for (m, _), per in sizes.items() if len(set(per.values())) >= 2
             for cid, n in per.items()}
    if not label:
        return rs
    table = rs.table.copy()
    table["model"] = table["cell"].map(label).fillna(table["model"])
    cells = tuple(dataclasses.replace(c, model=label[c.cell_id]) if c.cell_id in label else c for c in rs.cells)
    return dataclasses.replace(rs, table=table, cells=cells)
