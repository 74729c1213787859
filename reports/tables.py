"""The report tables as data, and how a table is built from stored results (no rendering here).

A table is a :class:`TableDef`: which rows (models, or models × devices), which column groups (scenes,
splits, or none) and which :class:`Column` templates (evaluator, metric names with aliases, split, scale,
digits, direction) make it, plus its caption template. The tables are registered by name in :data:`TABLES`,
so a metric rename is one edit here. :func:`build_table` turns one or more :class:`ResultSet` into a
:class:`BuiltTable`: per cell the mean, standard deviation and number of values over seeds (and over result
sets, when several are given), the best value per column, and for every empty cell the reason, as a footnote.

Nothing is recomputed from predictions: every number is a value of the long-form table
(``benchmarks/results.py``), averaged.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from graspfactory.benchmarks.results import ResultSet, safe_name
from graspfactory.factory.core.registry import Registry

#: What a missing cell says when nothing explains it better.
NOT_APPLICABLE = "not applicable (not in the matrix for this model)"
NOT_REPORTED = "not reported by the evaluator"
NOT_RUN = "not run (planned, no committed cell)"
DASH = "—"


@dataclass(frozen=True)
class Column:
    """One column template of a table.

    label : header text (the unit is appended when it is not empty).
    evaluators : evaluator names whose rows feed the column (the first that has a value wins, per row).
    metrics : stored metric names, the preferred first, then aliases (read defensively).
    splits : stored ``split`` values, preferred first; ignored when the table groups by split.
    percent : show a ratio in [0, 1] as a percentage (×100) unless the evaluator declares the unit "%".
    unit : unit shown in the header (e.g. "ms"); "%" is implied by ``percent``.
    higher_is_better : the default direction when the evaluator is not registered (its ``MetricInfo`` wins).
    digits : decimals shown in md/tex/html (CSV is unrounded).
    """

    label: str
    evaluators: tuple[str, ...]
    metrics: tuple[str, ...]
    splits: tuple[str, ...] = ("all",)
    percent: bool = False
    unit: str = ""
    higher_is_better: bool = True
    digits: int = 1


@dataclass(frozen=True)
class TableDef:
    """A named report table.

    rows : long-form columns that identify a row ("model", or "model" and "device").
    group_by : "scene" | "split" | None — the outer column header (e.g. pile / packed, seen / novel).
    groups : group values always shown, in order; values present in the data but not listed follow, sorted,
        when ``extra_groups``.
    anchor : evaluators whose models make the rows (a model that ran none of them has no row); empty = every
        evaluator of the columns.
    caption : template with ``{title} {protocol} {datasets} {n} {seeds} {runs} {counts}``.
    count_unit : what the ``count`` column counts for this table ("rounds", "views", ...).
    """

    name: str
    title: str
    protocol: str
    columns: tuple[Column, ...]
    rows: tuple[str, ...] = ("model",)
    group_by: str | None = None
    groups: tuple[str, ...] = ()
    extra_groups: bool = True
    anchor: tuple[str, ...] = ()
    count_unit: str = "items"
    caption: str = ("{title}. Protocol: {protocol}. Datasets (spec hash): {datasets}. Mean ± std over {n} "
                    "per cell ({seeds}{runs}); {counts}. Best per column in bold.")

    def evaluators(self) -> tuple[str, ...]:
        out: list[str] = []
        for c in self.columns:
            out += [e for e in c.evaluators if e not in out]
        return tuple(out)


#: name → table definition.
TABLES: Registry[TableDef] = Registry("report table")

TABLES.add("clutter", TableDef(
    name="clutter", title="Clutter removal", count_unit="rounds",
    protocol="VGN clutter removal (grasp until the bin is empty, 2 failures in a row or no grasp left); "
             "GSR = held / attempted grasps, DR = removed / placed objects",
    group_by="scene", groups=("pile", "packed"),
    columns=(Column("GSR", ("clutter_removal",), ("gsr", "grasp_success_rate"), percent=True),
             Column("DR", ("clutter_removal",), ("dr", "declutter_rate"), percent=True))))
TABLES.add("graspnet", TableDef(
    name="graspnet", title="GraspNet-style average precision", count_unit="views",
    protocol="graspnetAPI AP (evaluator graspnet_ap, graspnetAPI 1.2.11's judge: its point hand on 8 mm model "
             "points and the table, dex-net force closure on one fingertip line, SDFs of the true meshes): top-50 "
             "grasps per view, precision@k averaged over k = 1..50 and friction mu in {0.2, ..., 1.2}; AP0.8 / "
             "AP0.4 at one mu",
    group_by="split", groups=("seen", "novel"),
    columns=(Column("AP", ("graspnet_ap",), ("ap",), percent=True),
             Column("AP0.8", ("graspnet_ap",), ("ap_0.8", "ap0.8", "ap_mu0.8"), percent=True),
             Column("AP0.4", ("graspnet_ap",), ("ap_0.4", "ap0.4", "ap_mu0.4"), percent=True))))
TABLES.add("suction", TableDef(
    name="suction", title="Suction average precision", count_unit="views",
    protocol="SuctionNet AP (evaluator suction_ap: suctionnetAPI's protocol and judge on our scenes, seal on each "
             "model's dense cloud, its wrench and approach cylinder): top-50 suction points per view, precision@k "
             "over seal x wrench thresholds",
    group_by="split", groups=(),
    columns=(Column("Suction AP", ("suction_ap",), ("suction_ap", "ap"), percent=True),)))
TABLES.add("joint", TableDef(
    name="joint", title="Simultaneous grasp and suction (SGSIN-style)", count_unit="views",
    protocol="grasp AP (graspnet_ap: graspnetAPI's judge) and suction AP (suction_ap: suctionnetAPI's judge) "
             "of one model on the same views; effector "
             "rate = share of picks for which the selection policy chose the parallel-jaw gripper",
    anchor=("suction_ap",),
    columns=(Column("Grasp AP", ("graspnet_ap",), ("ap",), splits=("all", "seen"), percent=True),
             Column("Suction AP", ("suction_ap",), ("suction_ap", "ap"), splits=("all", "seen"), percent=True),
             Column("Gripper chosen", ("suction_ap", "joint", "effector_selection"),
                    ("gripper_rate", "chosen_gripper_rate", "effector_rate", "grasp_choice_rate"),
                    percent=True))))
TABLES.add("cgn_vs_cgt", TableDef(
    name="cgn_vs_cgt", title="Contact-GraspNet vs Contact-GraspTransformer", count_unit="scenes",
    protocol="CGN loss on the held-out test split (lower is better), batch-1 forward latency, trainable "
             "parameters",
    anchor=("contact_coverage",),
    columns=(Column("Test loss", ("contact_coverage",), ("test_loss", "loss"), higher_is_better=False, digits=3),
             Column("Success@top1", ("contact_coverage",), ("success", "success_top1", "top1_success"),
                    percent=True),
             Column("Forward", ("latency",), ("forward_ms",), splits=("median", "all"), unit="ms",
                    higher_is_better=False, digits=2),
             Column("Parameters", ("latency", "contact_coverage"), ("params_m", "parameters_m"), unit="M",
                    higher_is_better=False, digits=2))))
TABLES.add("image", TableDef(
    name="image", title="Image models: rectangle accuracy and latency", count_unit="images",
    protocol="Cornell rectangle metric (IoU > 0.25 and angle within 30 degrees of a ground-truth rectangle, "
             "top-1); batch-1 latency",
    anchor=("rectangle",),
    columns=(Column("Accuracy", ("rectangle",), ("accuracy", "acc"), percent=True),
             Column("Time", ("latency",), ("predict_ms", "forward_ms"), splits=("median", "all"), unit="ms",
                    higher_is_better=False, digits=2))))
TABLES.add("latency", TableDef(
    name="latency", title="Latency at batch 1", count_unit="repeats", rows=("model", "device"),
    protocol="batch-1 wall time after warm-up, median and 90th percentile over repeats",
    columns=(Column("Forward median", ("latency",), ("forward_ms",), splits=("median", "all"), unit="ms",
                    higher_is_better=False, digits=2),
             Column("Forward p90", ("latency",), ("forward_ms",), splits=("p90",), unit="ms",
                    higher_is_better=False, digits=2),
             Column("Predict median", ("latency",), ("predict_ms",), splits=("median", "all"), unit="ms",
                    higher_is_better=False, digits=2),
             Column("Predict p90", ("latency",), ("predict_ms",), splits=("p90",), unit="ms",
                    higher_is_better=False, digits=2))))


@dataclass(frozen=True)
class Stat:
    """The value of one table cell: mean, std (sample, ddof=1; NaN for one value), n values, the summed
    ``count`` of items the values are over; ``note`` is the reason an empty cell is empty."""

    mean: float = math.nan
    std: float = math.nan
    n: int = 0
    count: int = 0
    note: str = ""

    @property
    def empty(self) -> bool:
        return self.n == 0


@dataclass(frozen=True)
class BuiltColumn:
    key: str             #: stable id used in CSV headers: "<group>/<label>" or "<label>"
    group: str           #: "" when the table has no groups
    label: str           #: header with unit, e.g. "GSR (%)"
    higher_is_better: bool
    digits: int


@dataclass(frozen=True)
class BuiltTable:
    """A table ready to render: ``rows`` (tuples of row-key values), ``columns``, ``cells[(row, col_key)]``,
    ``best`` (set of (row, col_key)), ``notes`` (footnote letter → reason, in order) and ``marks`` (cell →
    footnote letter) and the rendered ``caption``."""

    name: str
    title: str
    caption: str
    row_names: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    columns: tuple[BuiltColumn, ...]
    cells: Mapping[tuple[tuple[str, ...], str], Stat]
    best: frozenset[tuple[tuple[str, ...], str]] = frozenset()
    notes: Mapping[str, str] = field(default_factory=dict)
    marks: Mapping[tuple[tuple[str, ...], str], str] = field(default_factory=dict)
    delta_of: str = ""   #: label of the baseline when this is a --compare delta table

    @property
    def grouped(self) -> bool:
        return any(c.group for c in self.columns)


# ------------------------------------------------------------------------------------------- helpers

def _metric_info(evaluator: str, metric: str):
    """The evaluator's ``MetricInfo`` for ``metric`` or ``None`` (evaluator not registered / not importable)."""
    try:
        from graspfactory.benchmarks.evaluators import EVALUATORS
    except Exception:  # noqa: BLE001 — an evaluator module that fails to import must not stop a report
        return None
    if evaluator not in EVALUATORS:
        return None
    for m in getattr(EVALUATORS.get(evaluator), "metrics", ()):
        if getattr(m, "name", None) == metric:
            return m
    return None


def _parse_cell_id(cid: str, rs: ResultSet | None = None) -> dict[str, str]:
    """The keys of a cell id (``results.cell_id``). Ids carry file-system-safe names (``my_model&v2`` →
    ``my_model-v2``); with ``rs`` given, a safe name is mapped back to the model / dataset name it came from."""
    parts = str(cid).split("__")
    if len(parts) != 5:
        return {}
    d = dict(zip(("dataset", "model", "config", "seed", "evaluator"), parts, strict=False))
    if rs is not None:
        for k in ("dataset", "model"):
            d[k] = _known_names(rs, k).get(d[k], d[k])
    return d


def _known_names(rs: ResultSet, key: str) -> dict[str, str]:
    names = {str(x) for x in rs.table[key].unique()} | {str(getattr(c, key)) for c in rs.cells}
    m = rs.meta.get("matrix", {}).get(key + "s", {})
    names |= {str(x) for x in (m.keys() if isinstance(m, Mapping) else
                               (x.get("name") if isinstance(x, Mapping) else x for x in m)) if x is not None}
    return {safe_name(n): n for n in sorted(names)}


def _dataset_scenes(rs: ResultSet) -> dict[str, str]:
    """dataset name → scene label, from the rows and, for datasets without rows, the matrix."""
    out = {str(d): str(s) for d, s in rs.table[["dataset", "scene"]].drop_duplicates().itertuples(index=False)}
    ds = rs.meta.get("matrix", {}).get("datasets", {})
    items = ds.items() if isinstance(ds, Mapping) else ((d.get("name"), d) for d in ds if isinstance(d, Mapping))
    for name, d in items:
        if name is not None and str(name) not in out and isinstance(d, Mapping) and d.get("scene"):
            out[str(name)] = str(d["scene"])
    return out


def natural_key(row: Sequence[str]) -> tuple[tuple[tuple[int, int | str], ...], ...]:
    """Sort key of a row (tuple of labels) that orders numbers inside labels by value (``vgn (300 …)`` before
    ``vgn (1000 …)``)."""
    return tuple(tuple((0, int(p)) if p.isdigit() else (1, p) for p in re.split(r"(\d+)", str(x)) if p) for x in row)


def _fmt_short(h: str) -> str:
    return str(h)[:12]


class _Notes:
    def __init__(self) -> None:
        self.notes: dict[str, str] = {}

    def mark(self, reason: str) -> str:
        for k, v in self.notes.items():
            if v == reason:
                return k
        k = footnote_letter(len(self.notes))
        self.notes[k] = reason
        return k


def footnote_letter(i: int) -> str:
    s = ""
    i += 1
    while i:
        i, r = divmod(i - 1, 26)
        s = chr(ord("a") + r) + s
    return s


# ------------------------------------------------------------------------------------------- building

def _select(table: pd.DataFrame, col: Column, split: str | None) -> tuple[pd.DataFrame, str, str]:
    """Rows of ``table`` for ``col``: the first (evaluator, metric, split) alias that has rows."""
    splits = (split,) if split is not None else col.splits
    for ev in col.evaluators:
        t_ev = table[table["evaluator"] == ev]
        if t_ev.empty:
            continue
        for m in col.metrics:
            t_m = t_ev[t_ev["metric"] == m]
            for s in splits:
                t = t_m[t_m["split"] == s]
                if len(t):
                    return t, ev, m
    return table.iloc[0:0], col.evaluators[0], col.metrics[0]


def _missing_reason(sets: Sequence[ResultSet], row: dict[str, str], col: Column, group_by: str | None,
                    group: str) -> str:
    """Why a cell has no value: a failed cell (its error), a planned cell not run, a dropped cell (its reason),
    an evaluator that ran but did not report the metric, or not applicable."""
    failed, not_run, dropped, ran = [], False, [], False
    for rs in sets:
        scenes = _dataset_scenes(rs)

        def match(d: Mapping[str, str], scenes: Mapping[str, str] = scenes) -> bool:
            if d.get("evaluator") not in col.evaluators:
                return False
            if any(str(d.get(k, row[k])) != row[k] for k in row if k in ("model",)):
                return False
            if group_by == "scene" and group and scenes.get(str(d.get("dataset")), str(d.get("dataset"))) != group:
                return False
            return True

        for c in rs.cells:
            d = {"dataset": c.dataset, "model": c.model, "evaluator": c.evaluator}
            if match(d):
                if c.status != "ok":
                    failed.append(c.error.strip().splitlines()[-1] if c.error.strip() else "failed (no error recorded)")
                else:
                    ran = True
        for cid in rs.not_run():
            if match(_parse_cell_id(cid, rs)):
                not_run = True
        for d in rs.meta.get("dropped", []):
            info = {**_parse_cell_id(str(d.get("cell", "")), rs), **{k: str(v) for k, v in d.items() if k != "cell"}}
            if match(info):
                dropped.append(str(d.get("reason", "dropped")))
    if failed:
        return "failed: " + sorted(set(failed))[0]
    if not_run:
        return NOT_RUN
    if dropped:
        return "not applicable: " + sorted(set(dropped))[0]
    if ran:
        return NOT_REPORTED
    return NOT_APPLICABLE


def _row_label_keys(tdef: TableDef) -> tuple[str, ...]:
    return tdef.rows


def build_table(tdef: TableDef, sets: Sequence[ResultSet]) -> BuiltTable:
    """Aggregate the result sets into ``tdef``'s table (values pooled over seeds and result sets)."""
    frames = [rs.table.assign(_run=i) for i, rs in enumerate(sets)]
    table = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    evs = tdef.evaluators()
    anchor = tdef.anchor or evs
    # rows: every row key of a model that ran an anchor evaluator (a committed or failed cell)
    keys: set[tuple[str, ...]] = set()
    if len(table):
        t = table[table["evaluator"].isin(anchor)]
        keys |= {tuple(str(v) for v in r) for r in t[list(tdef.rows)].drop_duplicates().itertuples(index=False)}
    if tdef.rows == ("model",):  # a model whose anchor cells failed, were dropped or not run still has a row
        for rs in sets:
            ids = [{"model": c.model, "evaluator": c.evaluator} for c in rs.cells if c.status != "ok"]
            ids += [_parse_cell_id(cid, rs) for cid in rs.not_run()]
            ids += [_parse_cell_id(str(d.get("cell", "")), rs) | {k: str(v) for k, v in d.items() if k != "cell"}
                    for d in rs.meta.get("dropped", []) if isinstance(d, Mapping)]
            keys |= {(d["model"],) for d in ids if d.get("evaluator") in anchor and d.get("model")}
    rows = tuple(sorted(keys, key=natural_key))
    # groups
    if tdef.group_by is None:
        groups: tuple[str, ...] = ("",)
    else:
        present: list[str] = []
        if len(table):
            t = table[table["evaluator"].isin(evs)]
            present = sorted({str(g) for g in t[tdef.group_by].unique()} - {""})
            if tdef.group_by == "split" and set(present) - {"all"}:
                present = [p for p in present if p != "all"]
        groups = tuple(tdef.groups) + (tuple(p for p in present if p not in tdef.groups) if tdef.extra_groups else ())
        groups = groups or ("all",)
    notes = _Notes()
    columns: list[BuiltColumn] = []
    cells: dict[tuple[tuple[str, ...], str], Stat] = {}
    marks: dict[tuple[tuple[str, ...], str], str] = {}
    best: set[tuple[tuple[str, ...], str]] = set()
    for g in groups:
        sub = table
        if len(table) and tdef.group_by == "scene" and g:
            sub = table[table["scene"] == g]
        for col in tdef.columns:
            sel, ev, metric = _select(sub, col, g if tdef.group_by == "split" else None) if len(sub) else (
                sub, col.evaluators[0], col.metrics[0])
            info = _metric_info(ev, metric)
            hib = bool(info.higher_is_better) if info is not None else col.higher_is_better
            unit_stored = str(info.unit) if info is not None else ""
            scale = 100.0 if col.percent and unit_stored != "%" else 1.0
            unit = "%" if col.percent else col.unit
            label = f"{col.label} ({unit})" if unit else col.label
            key = f"{g}/{label}" if g else label
            columns.append(BuiltColumn(key=key, group=g, label=label, higher_is_better=hib, digits=col.digits))
            for r in rows:
                rowd = dict(zip(tdef.rows, r, strict=False))
                v = sel
                for k, x in rowd.items():
                    v = v[v[k].astype(str) == x]
                vals = v["value"].to_numpy(dtype=np.float64) * scale
                vals = vals[np.isfinite(vals)]
                if len(vals):
                    cells[(r, key)] = Stat(mean=float(np.mean(vals)),
                                           std=float(np.std(vals, ddof=1)) if len(vals) > 1 else math.nan,
                                           n=int(len(vals)), count=int(v["count"].sum()))
                else:
                    reason = _missing_reason(sets, rowd, col, tdef.group_by, g)
                    cells[(r, key)] = Stat(note=reason)
                    marks[(r, key)] = notes.mark(reason)
            filled = [(r, cells[(r, key)].mean) for r in rows if not cells[(r, key)].empty]
            if len(filled) >= 2:
                # compare at the shown precision, so that ties as printed are all marked
                shown = [(r, round(m, col.digits)) for r, m in filled]
                target = max(m for _, m in shown) if hib else min(m for _, m in shown)
                best |= {(r, key) for r, m in shown if m == target}
    caption = _caption(tdef, table[table["evaluator"].isin(evs)] if len(table) else table, len(sets))
    return BuiltTable(name=tdef.name, title=tdef.title, caption=caption, row_names=tdef.rows, rows=rows,
                      columns=tuple(columns), cells=cells, best=frozenset(best), notes=dict(notes.notes),
                      marks=marks)


def _caption(tdef: TableDef, t: pd.DataFrame, n_runs: int) -> str:
    if len(t):
        ds = t[["dataset", "dataset_hash"]].drop_duplicates().sort_values(["dataset", "dataset_hash"])
        datasets = ", ".join(f"{d} ({_fmt_short(h)})" for d, h in ds.itertuples(index=False))
        per_cell = t.groupby(["model", "evaluator", "metric", "split", "scene"], dropna=False)["value"].size()
        n = f"{per_cell.min()}" if per_cell.min() == per_cell.max() else f"{per_cell.min()}–{per_cell.max()}"
        n += " value" if n == "1" else " values"
        seeds = _plural(int(t["seed"].nunique()), "seed")
        counts = t["count"]
        c = f"{counts.min()}" if counts.min() == counts.max() else f"{counts.min()}–{counts.max()}"
        counts_s = f"{c} {tdef.count_unit} per value"
    else:
        datasets, n, seeds, counts_s = "none", "0 values", "0 seeds", f"no {tdef.count_unit}"
    runs = f" × {n_runs} result sets" if n_runs > 1 else ""
    return tdef.caption.format(title=tdef.title, protocol=tdef.protocol, datasets=datasets, n=n, seeds=seeds,
                               runs=runs, counts=counts_s)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def delta_table(current: BuiltTable, baseline: BuiltTable, label: str) -> BuiltTable:
    """``current − baseline`` per cell (means); best = the largest improvement per column (respecting the
    direction). A cell empty on either side is empty with the reason."""
    notes = _Notes()
    cells: dict[tuple[tuple[str, ...], str], Stat] = {}
    marks: dict[tuple[tuple[str, ...], str], str] = {}
    best: set[tuple[tuple[str, ...], str]] = set()
    rows = current.rows
    for col in current.columns:
        imp = []
        for r in rows:
            a = current.cells.get((r, col.key), Stat(note=NOT_APPLICABLE))
            b = baseline.cells.get((r, col.key), Stat(note=f"not in {label}"))
            if a.empty or b.empty:
                reason = a.note if a.empty else (b.note if b.note.startswith("not in") else f"{label}: {b.note}")
                cells[(r, col.key)] = Stat(note=reason)
                marks[(r, col.key)] = notes.mark(reason)
                continue
            d = a.mean - b.mean
            cells[(r, col.key)] = Stat(mean=d, n=min(a.n, b.n), count=a.count)
            imp.append((r, round(d if col.higher_is_better else -d, col.digits)))
        if imp and max(m for _, m in imp) > 0:
            top = max(m for _, m in imp)
            best |= {(r, col.key) for r, m in imp if m == top}
    caption = (f"{current.title}: change against {label} (this run − {label}; mean of each side). "
               f"Largest improvement per column in bold.")
    return BuiltTable(name=f"{current.name}__vs_{label}", title=f"{current.title} vs {label}", caption=caption,
                      row_names=current.row_names, rows=rows, columns=current.columns, cells=cells,
                      best=frozenset(best), notes=dict(notes.notes), marks=marks, delta_of=label)


def build_all(sets: Sequence[ResultSet], names: Sequence[str] | None = None) -> tuple[list[BuiltTable], list[str]]:
    """Every table (or those ``names``) that has at least one row; returns (tables, notes on skipped ones)."""
    out, skipped = [], []
    for name in (names or TABLES.names()):
        tdef = TABLES.get(name)
        bt = build_table(tdef, sets)
        if bt.rows:
            out.append(bt)
        else:
            skipped.append(f"table {name}: no rows — no model ran {', '.join(tdef.anchor or tdef.evaluators())}")
    order = {n: i for i, n in enumerate(_ORDER)}
    out.sort(key=lambda t: (order.get(t.name, len(order)), t.name))
    return out, skipped


#: Order of the tables in a report (tables registered later follow, by name).
_ORDER = ("clutter", "graspnet", "suction", "joint", "cgn_vs_cgt", "image", "latency")
