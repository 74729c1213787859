"""Figures of stored results (matplotlib, object API on the Agg canvas: no pyplot state, no display).

Each figure is a function ``(sets) -> FigureResult`` registered by name in :data:`FIGURES`. It draws only what
the results store holds — the long-form table and the raw record tables of the cells — and when what it needs
is absent it returns a note saying which raw table (and columns) it looked for, instead of a figure.

Raw tables the figures read (names and columns are tried in order; see ``docs/BENCHMARKS.md``, "Reports"):

* ``graspnet_ap`` cells: ``precision_at_k`` | ``ap_curves`` with columns ``k``, ``precision`` and optionally
  ``mu`` (one row per view × k × mu, or already averaged), or wide: ``k``, ``p_mu_0.2`` ... ``p_mu_1.2``;
* ``contact_coverage`` cells: ``success_coverage`` | ``coverage_curve`` with ``coverage``, ``success``;
* any cell: ``train_metrics`` | ``trainer_metrics`` | ``history`` with ``step`` | ``epoch`` and numeric metrics;
* ``clutter_removal`` cells of trained models, for ``data_scaling``: the long-form ``gsr`` / ``dr`` rows and the
  training-set size of each cell (:func:`graspfactory.reports.scaling.train_scenes`);
* ``clutter_removal`` cells: ``round_views`` (``round``, ``height``, ``width``, ``depth`` as a flat list of
  H×W floats, optionally ``xmin xmax ymin ymax`` in metres, world frame) and ``attempts`` (``round``,
  ``held`` | ``success``, and ``x``, ``y`` in metres or ``u``, ``v`` in pixels of that picture).
"""

from __future__ import annotations

import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import matplotlib

matplotlib.use("Agg")  # noqa: E402 — before any figure is made; no display is ever needed
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from graspfactory.benchmarks.results import ResultSet
from graspfactory.factory.core.registry import Registry
from graspfactory.reports.scaling import scaling_frame
from graspfactory.reports.tables import natural_key

#: Print-friendly defaults (applied per figure with rc_context).
RC = {"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 8, "figure.dpi": 100,
      "savefig.dpi": 150, "axes.spines.top": False, "axes.spines.right": False, "svg.hashsalt": "graspfactory",
      "svg.fonttype": "none"}
HELD, FAILED = "#1a9850", "#d73027"


@dataclass
class FigureResult:
    """Figures made (name → Figure) and notes on what could not be drawn."""

    figures: dict[str, Figure] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


FIGURES: Registry[Callable[[Sequence[ResultSet]], FigureResult]] = Registry("report figure")


def save(fig: Figure, fmt: str) -> bytes:
    """PNG or SVG bytes without a creation date (the same results give the same files)."""
    buf = io.BytesIO()
    meta = {"Date": None} if fmt == "svg" else {"Software": "graspfactory report (matplotlib)"}
    with matplotlib.rc_context(RC):
        fig.savefig(buf, format=fmt, metadata=meta, bbox_inches="tight")
    return buf.getvalue()


def _new(w: float, h: float) -> Figure:
    with matplotlib.rc_context(RC):
        return Figure(figsize=(w, h), layout="constrained")


def _rows(sets: Sequence[ResultSet], evaluator: str, metrics: Sequence[str]) -> pd.DataFrame:
    t = pd.concat([rs.table for rs in sets], ignore_index=True) if sets else pd.DataFrame()
    if t.empty:
        return t
    t = t[t["evaluator"] == evaluator]
    for m in metrics:
        if (t["metric"] == m).any():
            return t[t["metric"] == m]
    return t.iloc[0:0]


def _raw_tables(sets: Sequence[ResultSet], evaluators: Sequence[str] | None, names: Sequence[str]):
    """(cell, raw table) for every cell of ``evaluators`` (None = any) holding one of ``names``."""
    out = []
    for rs in sets:
        for c in rs.cells:
            if c.status != "ok" or (evaluators is not None and c.evaluator not in evaluators):
                continue
            for n in names:
                if n in c.raw:
                    out.append((c, rs.raw(c.cell_id, n)))
                    break
    return out


def _missing(fig: str, evaluators: str, names: Sequence[str], cols: str) -> str:
    return (f"figure {fig}: not drawn — no {evaluators} cell holds a raw table "
            f"{' | '.join(names)} (columns {cols})")


def _scene_order(s: str) -> tuple[int, str]:
    pref = ("pile", "packed")
    return (pref.index(s), s) if s in pref else (len(pref), s)


def _bars(ax, groups: Sequence[str], series: dict[str, tuple[list[float], list[float]]], ylabel: str) -> None:
    n = max(len(series), 1)
    width = 0.8 / n
    x = np.arange(len(groups))
    for i, (label, (means, stds)) in enumerate(series.items()):
        ax.bar(x + (i - (n - 1) / 2) * width, means, width, yerr=np.nan_to_num(stds), capsize=3, label=label)
    ax.set_xticks(x, groups)
    ax.set_ylabel(ylabel)


@FIGURES.register("clutter_bars")
def clutter_bars(sets: Sequence[ResultSet]) -> FigureResult:
    """GSR and DR (%) per model and scene, error bars = std over seeds (and result sets)."""
    res = FigureResult()
    panels = [("GSR (%)", ("gsr", "grasp_success_rate")), ("DR (%)", ("dr", "declutter_rate"))]
    data = [_rows(sets, "clutter_removal", m) for _, m in panels]
    if all(d.empty for d in data):
        res.notes.append("figure clutter_bars: not drawn — no clutter_removal rows (metrics gsr, dr)")
        return res
    fig = _new(7.0, 2.6)
    axes = fig.subplots(1, 2)
    for ax, (ylabel, _), d in zip(axes, panels, data, strict=False):
        scenes = sorted(d["scene"].unique(), key=_scene_order)
        series = {}
        for model in sorted(d["model"].unique(), key=lambda m: natural_key((m,))):
            g = d[d["model"] == model].groupby("scene")["value"]
            means = [100 * g.mean().get(s, np.nan) for s in scenes]
            stds = [100 * g.std(ddof=1).get(s, np.nan) for s in scenes]
            series[model] = (means, stds)
        _bars(ax, scenes, series, ylabel)
        ax.set_ylim(0, 105)
    axes[-1].legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    fig.suptitle("Clutter removal: mean ± std over seeds")
    res.figures["clutter_bars"] = fig
    return res


@FIGURES.register("latency_bars")
def latency_bars(sets: Sequence[ResultSet]) -> FigureResult:
    """Batch-1 forward / predict median latency (ms) per model, one panel per device."""
    res = FigureResult()
    parts = {}
    for metric in ("forward_ms", "predict_ms"):
        d = _rows(sets, "latency", (metric,))
        d = d[d["split"].isin(("median", "all"))] if len(d) else d
        parts[metric] = d
    if all(d.empty for d in parts.values()):
        res.notes.append("figure latency_bars: not drawn — no latency rows (forward_ms / predict_ms)")
        return res
    all_rows = pd.concat(list(parts.values()), ignore_index=True)
    devices = sorted(all_rows["device"].unique())
    fig = _new(max(3.5, 3.2 * len(devices)), 2.8)
    axes = np.atleast_1d(fig.subplots(1, len(devices), squeeze=False)[0])
    for ax, dev in zip(axes, devices, strict=False):
        models = sorted(all_rows[all_rows["device"] == dev]["model"].unique(), key=lambda m: natural_key((m,)))
        series = {}
        for metric, d in parts.items():
            g = d[d["device"] == dev].groupby("model")["value"]
            series[metric.replace("_ms", "")] = ([g.mean().get(m, np.nan) for m in models],
                                                 [g.std(ddof=1).get(m, np.nan) for m in models])
        _bars(ax, models, series, "ms (batch 1, median)")
        ax.set_title(dev or "device not recorded")
        ax.tick_params(axis="x", rotation=30)
    axes[0].legend(frameon=False)
    res.figures["latency_bars"] = fig
    return res


_PAK = ("precision_at_k", "ap_curves")


def _long_pak(t: pd.DataFrame) -> pd.DataFrame:
    """The graspnet_ap evaluator stores precision@k wide (``k``, ``p_mu_0.2`` ... ``p_mu_1.2``): melt it to
    (``k``, ``mu``, ``precision``); a long table passes through."""
    wide = [c for c in t.columns if str(c).startswith("p_mu_")]
    if "precision" in t.columns or not wide or "k" not in t.columns:
        return t
    long = t.melt(id_vars=["k"], value_vars=wide, var_name="mu", value_name="precision")
    long["mu"] = long["mu"].str.slice(len("p_mu_")).astype(float)
    return long


@FIGURES.register("precision_at_k")
def precision_at_k(sets: Sequence[ResultSet]) -> FigureResult:
    """Precision@k (k = 1..50) per model, and AP vs friction μ per model, from the graspnet_ap raw tables."""
    res = FigureResult()
    tabs = [(c, _long_pak(t)) for c, t in _raw_tables(sets, ("graspnet_ap",), _PAK)]
    tabs = [(c, t) for c, t in tabs if {"k", "precision"} <= set(t.columns)]
    if not tabs:
        res.notes.append(_missing("precision_at_k", "graspnet_ap", _PAK, "k, precision[, mu]"))
        return res
    per_model: dict[str, list[pd.DataFrame]] = {}
    for c, t in tabs:
        per_model.setdefault(c.model, []).append(t)
    has_mu = all("mu" in t.columns for _, t in tabs)
    fig = _new(7.0 if has_mu else 3.6, 2.8)
    axes = fig.subplots(1, 2 if has_mu else 1, squeeze=False)[0]
    for model, ts in sorted(per_model.items()):
        t = pd.concat(ts, ignore_index=True)
        pk = t.groupby("k")["precision"].mean()
        axes[0].plot(pk.index, 100 * pk.values, label=model)
        if has_mu:
            am = t.groupby("mu")["precision"].mean()
            axes[1].plot(am.index, 100 * am.values, marker="o", label=model)
    axes[0].set(xlabel="k (top-k grasps per view)", ylabel="precision@k (%)", ylim=(0, 100))
    axes[0].legend(frameon=False)
    if has_mu:
        axes[1].set(xlabel="friction coefficient μ", ylabel="AP at μ (%)", ylim=(0, 100))
    res.figures["precision_at_k"] = fig
    return res


_COV = ("success_coverage", "coverage_curve")


@FIGURES.register("success_coverage")
def success_coverage(sets: Sequence[ResultSet]) -> FigureResult:
    """Success rate vs coverage per model (Contact-GraspNet's curve), one line per cell."""
    res = FigureResult()
    tabs = [(c, t) for c, t in _raw_tables(sets, ("contact_coverage",), _COV) if {"success", "coverage"} <= set(t.columns)]
    if not tabs:
        res.notes.append(_missing("success_coverage", "contact_coverage", _COV, "coverage, success"))
        return res
    fig = _new(3.6, 2.8)
    ax = fig.subplots()
    for c, t in sorted(tabs, key=lambda ct: ct[0].cell_id):
        t = t.sort_values("coverage")
        ax.plot(100 * t["coverage"], 100 * t["success"], label=f"{c.model} (seed {c.seed})")
    ax.set(xlabel="coverage (%)", ylabel="success (%)", xlim=(0, 100), ylim=(0, 100))
    ax.legend(frameon=False)
    res.figures["success_coverage"] = fig
    return res


_TRAIN = ("train_metrics", "trainer_metrics", "history")


@FIGURES.register("training_curves")
def training_curves(sets: Sequence[ResultSet]) -> FigureResult:
    """Every numeric trainer metric vs step (or epoch), one line per cell, one panel per metric; the validation
    value of a metric (``val_<metric>``, when the run validated) dashed on the same panel."""
    res = FigureResult()
    tabs = [(c, t) for c, t in _raw_tables(sets, None, _TRAIN) if {"step", "epoch"} & set(t.columns)]
    if not tabs:
        res.notes.append(_missing("training_curves", "trained-model", _TRAIN, "step | epoch, numeric metrics"))
        return res
    # a validation column (the trainer's ``val_<metric>``) is drawn dashed on its training metric's panel
    metrics = sorted({m for _, t in tabs for m in t.select_dtypes("number").columns
                      if m not in ("step", "epoch") and not (m.startswith("val_") and m[4:] in t.columns)})
    if not metrics:
        res.notes.append("figure training_curves: not drawn — the trainer tables hold no numeric metric")
        return res
    fig = _new(3.2 * min(len(metrics), 3), 2.6 * ((len(metrics) + 2) // 3))
    axes = np.atleast_1d(fig.subplots((len(metrics) + 2) // 3, min(len(metrics), 3), squeeze=False).ravel())
    for ax, m in zip(axes, metrics, strict=False):
        for c, t in sorted(tabs, key=lambda ct: ct[0].cell_id):
            x = "step" if "step" in t.columns else "epoch"
            if m in t.columns:
                line, = ax.plot(t[x], t[m], label=f"{c.model} s{c.seed}")
                if f"val_{m}" in t.columns:
                    v = t[[x, f"val_{m}"]].dropna()
                    ax.plot(v[x], v[f"val_{m}"], ls="--", color=line.get_color(), label=f"{c.model} s{c.seed} val")
        ax.set(title=m, xlabel="step" if all("step" in t.columns for _, t in tabs) else "epoch")
    for ax in axes[len(metrics):]:
        ax.set_visible(False)
    axes[0].legend(frameon=False)
    res.figures["training_curves"] = fig
    return res


@FIGURES.register("clutter_rounds")
def clutter_rounds(sets: Sequence[ResultSet], max_rounds: int = 6) -> FigureResult:
    """A grid of clutter-removal rounds of one model: the first observation of each round with the grasps
    executed in it (green = held, red = failed)."""
    res = FigureResult()
    views = _raw_tables(sets, ("clutter_removal",), ("round_views",))
    att = {c.cell_id: t for c, t in _raw_tables(sets, ("clutter_removal",), ("attempts",))}
    views = [(c, t) for c, t in views if {"round", "height", "width", "depth"} <= set(t.columns)]
    if not views:
        res.notes.append(_missing("clutter_rounds", "clutter_removal", ("round_views",),
                                  "round, height, width, depth[, xmin, xmax, ymin, ymax]"))
        return res
    cell, v = sorted(views, key=lambda ct: ct[0].cell_id)[0]
    a = att.get(cell.cell_id, pd.DataFrame())
    v = v.sort_values("round").head(max_rounds)
    n = len(v)
    cols = min(n, 3)
    fig = _new(2.3 * cols, 2.4 * ((n + cols - 1) // cols))
    axes = np.atleast_1d(fig.subplots((n + cols - 1) // cols, cols, squeeze=False).ravel())
    held_col = "held" if "held" in a.columns else ("success" if "success" in a.columns else None)
    for ax, r in zip(axes, v.itertuples(index=False), strict=False):
        img = np.asarray(r.depth, dtype=np.float32).reshape(int(r.height), int(r.width))
        world = all(hasattr(r, k) for k in ("xmin", "xmax", "ymin", "ymax"))
        extent = (r.xmin, r.xmax, r.ymin, r.ymax) if world else None
        ax.imshow(img, cmap="gray", origin="lower" if world else "upper", extent=extent)
        ra = a[a["round"] == r.round] if len(a) and "round" in a.columns else a.iloc[0:0]
        xk, yk = ("x", "y") if world and {"x", "y"} <= set(ra.columns) else ("u", "v")
        if {xk, yk} <= set(ra.columns) and held_col:
            ok = ra[held_col].astype(bool).to_numpy()
            ax.scatter(ra[xk][ok], ra[yk][ok], s=40, facecolors="none", edgecolors=HELD, linewidths=1.5)
            ax.scatter(ra[xk][~ok], ra[yk][~ok], s=40, marker="x", color=FAILED, linewidths=1.5)
            ax.set_title(f"round {r.round}: {int(ok.sum())}/{len(ok)} held")
        else:
            ax.set_title(f"round {r.round}: grasps not recorded")
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle(f"{cell.model} on {cell.dataset} (seed {cell.seed}): green ○ held, red × failed")
    res.figures["clutter_rounds"] = fig
    return res


@FIGURES.register("data_scaling")
def data_scaling(sets: Sequence[ResultSet]) -> FigureResult:
    """GSR and DR (%) against training scenes (log x), mean ± std over seeds, one line per model and scene, for
    every model whose clutter-removal cells were trained on at least two dataset sizes."""
    res = FigureResult()
    d = scaling_frame(sets)
    sizes = d.groupby(["model", "scene"])["train_scenes"].nunique() if len(d) else pd.Series(dtype=int)
    lines = sorted(sizes[sizes >= 2].index, key=lambda ms: (ms[0], _scene_order(ms[1])))
    if not lines:
        res.notes.append("figure data_scaling: not drawn — no model has clutter_removal cells trained on two or "
                         "more training-set sizes (cell provenance train_scenes | train_data_hash -n<scenes>)")
        return res
    fig = _new(7.0, 2.8)
    axes = fig.subplots(1, 2)
    for ax, metric in zip(axes, ("GSR", "DR"), strict=True):
        for model, scene in lines:
            g = d[(d["model"] == model) & (d["scene"] == scene) & (d["metric"] == metric)]
            g = g.groupby("train_scenes")["value"]
            x, mean, std = g.mean().index.to_numpy(), g.mean().to_numpy(), np.nan_to_num(g.std(ddof=1).to_numpy())
            ax.errorbar(x, mean, yerr=std, marker="o", capsize=3, label=f"{model} ({scene})")
        ax.set_xscale("log")
        sizes_drawn = sorted(d["train_scenes"].unique())
        ax.set_xticks(sizes_drawn, [str(n) for n in sizes_drawn])
        ax.minorticks_off()
        ax.set(xlabel="training scenes", ylabel=f"{metric} (%)", ylim=(0, 105))
    axes[-1].legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    fig.suptitle("Clutter removal against training data: mean ± std over seeds")
    res.figures["data_scaling"] = fig
    return res


def make_all(sets: Sequence[ResultSet], names: Sequence[str] | None = None) -> FigureResult:
    """Every registered figure (or ``names``), merged; notes in registry order."""
    out = FigureResult()
    for name in names or FIGURES.names():
        r = FIGURES.get(name)(sets)
        out.figures.update(r.figures)
        out.notes += r.notes
    return out
