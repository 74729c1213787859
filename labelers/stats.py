"""Summary figures of labels, for ``graspfactory inspect`` and reports: counts, positive rates per labeler,
agreement of analytic with physics labels, and physics failure reasons."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from typing import Any, Protocol

import numpy as np

from graspfactory.factory.core.payloads import GraspOutcome, GraspTable, LabelSet, PointCloud, PointLabels, SuctionTable

#: μ threshold at which the analytic label counts as positive in the summary (GraspNet's loadGrasp default).
SUMMARY_MU = 0.4


class StoredLabels(Protocol):
    """What :func:`dataset_label_summary` needs of a dataset (``factory.store.Dataset`` has it)."""

    def iter_labels(self) -> Iterator[LabelSet]: ...


#: A suction point within this distance (m) of the scene's fused cloud counts as on the observed surface.
OBSERVED_RADIUS = 0.006
#: Suction score histogram edges (SuctionNet's AP thresholds 0.2 … 0.8 in between).
SCORE_EDGES = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)
#: GSNet's seed threshold on graspness.
GRASPABLE = 0.1


def dataset_label_summary(dataset: StoredLabels, mu: float = SUMMARY_MU, observed: bool = False) -> dict[str, Any]:
    """:func:`label_summary` over every stored scene of a dataset, reading only the label tables
    (``dataset.iter_labels()``); with ``observed`` (and a dataset that iterates records) it reads the fused clouds
    too, for the share of suction points on the observed surface. A dataset with a resolved spec (``spec_dict``)
    adds ``scene_type`` (:func:`scene_type`) and ``by_scene_type`` {type: :func:`key_figures`}.
    ``graspfactory inspect`` prints it."""
    spec = getattr(dataset, "spec_dict", None)
    if observed and hasattr(dataset, "__iter__"):
        recs = list(dataset)  # type: ignore[call-overload]
        g_mu = gripper_friction(spec)
        assets = [getattr(getattr(r, "scene", None), "assets", None) for r in recs]
        pm = None if any(a is None for a in assets) else [pair_friction([x.friction for x in a], g_mu) for a in assets]
        out = label_summary((r.labels for r in recs), mu, clouds=[r.cloud for r in recs], pair_mu=pm)
    else:
        out = label_summary(dataset.iter_labels(), mu)
    if isinstance(spec, Mapping):  # a stored dataset: label the figures by its scene type (one spec, one type)
        kind = scene_type(spec)
        out["scene_type"] = kind
        out["spec_name"] = str(spec.get("name", ""))
        out["by_scene_type"] = {kind: key_figures(out)}
    return out


def gripper_friction(spec: Mapping[str, Any] | None) -> float:
    """The pads' sliding friction of a resolved spec's gripper (``gripper.friction``; 0, the presets' value, when
    the spec names none)."""
    g = spec.get("gripper") if isinstance(spec, Mapping) else None
    if isinstance(g, Mapping) and g.get("friction") is not None:
        return float(g["friction"])
    return 0.0


def pair_friction(object_friction: Iterable[float], gripper_mu: float = 0.0) -> np.ndarray:
    """(K,) float64: the friction each object's grasp trials simulate, ``max(pad, object)`` (MuJoCo's pair rule
    for geoms of equal priority; see ``labelers.run.success_friction``)."""
    return np.maximum(np.asarray(list(object_friction), float), max(float(gripper_mu), 0.0))


def scene_type(spec: Mapping[str, Any]) -> str:
    """The scene type of a dataset's resolved spec: its ``layout.type`` (``pile``, ``packed``, ``tabletop``, …),
    ``converted:<format>`` for a converted dataset, else ``unknown``."""
    layout = spec.get("layout") if isinstance(spec, Mapping) else None
    if isinstance(layout, Mapping) and layout.get("type"):
        return str(layout["type"])
    conv = spec.get("converter") if isinstance(spec, Mapping) else None
    if isinstance(conv, Mapping) and conv.get("format"):
        return f"converted:{conv['format']}"
    return "unknown"


def key_figures(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The per-point label figures of a :func:`label_summary` (fractions, None when undefined): suction points on
    the observed surface, the suction score distribution over :data:`SCORE_EDGES` and its mean, the graspable
    share of object points (graspness > :data:`GRASPABLE`) and the contact-positive share of cloud points."""
    su, pt = summary["suction"], summary["points"]
    n, m = su["rows"], pt["rows"]
    return {
        "suction_observed_share": (su["observed"] / n) if (n and su.get("observed") is not None) else None,
        "suction_score_share": [c / n for c in su["score_hist"]] if n else None,
        "suction_mean_score": su["mean_score"],
        "graspable_object_share": pt.get("graspable_object_share"),
        "contact_share": (pt["contact"] / m) if m else None,
    }


def observed_share(points: np.ndarray, cloud_points: np.ndarray, radius: float = OBSERVED_RADIUS) -> np.ndarray:
    """(N,) bool: suction points within ``radius`` m of a fused-cloud point (on the observed surface)."""
    from scipy.spatial import cKDTree

    if len(points) == 0 or len(cloud_points) == 0:
        return np.zeros(len(points), bool)
    d, _ = cKDTree(np.asarray(cloud_points, float)).query(np.asarray(points, float), k=1,
                                                           distance_upper_bound=radius)
    return np.isfinite(d)


def label_summary(labelsets: Iterable[LabelSet], mu: float = SUMMARY_MU, clouds: Iterable[PointCloud] | None = None,
                  pair_mu: Iterable[np.ndarray] | None = None) -> dict[str, Any]:
    """JSON-ready summary of many scenes' labels.

    Keys: ``scenes``; ``grasps`` {rows, collision_free, force_closure (min_mu <= mu, collision-free),
    physics_run, physics_success, success} as counts and ``*_rate`` fractions of rows (physics_success_rate of
    the trials run); ``agreement`` {trials, analytic_vs_physics (fraction of trials where the two labels agree),
    tp, fp, fn, tn, mu} with the analytic label at the fixed ``mu``; ``agreement_at_pair_mu`` (None unless
    ``pair_mu``, one (K,) array per scene of the friction each object's trials simulated, see
    :func:`pair_friction`, is given) {trials, analytic_vs_physics, tp, fp, fn, tn}: the analytic label judged at the
    SIMULATED pair friction of the trialled object (min_mu <= pair μ, collision-free), the agreement the labeler's
    ``success_mu: pair`` rule stands on; ``outcomes`` {GraspOutcome name: count}; ``suction`` {rows, collision, score_gt_0.5,
    mean_score, score_hist (counts over :data:`SCORE_EDGES`), observed (rows within OBSERVED_RADIUS of the
    fused cloud, when ``clouds`` (one PointCloud per scene) are given, else None)}; ``points`` {rows, contact,
    mean_graspness, graspable (graspness > 0.1), object_rows, graspable_object_share (over object points, when
    ``clouds`` are given)}.
    """
    g = dict(rows=0, collision_free=0, force_closure=0, physics_run=0, physics_success=0, success=0)
    ag = dict(trials=0, tp=0, fp=0, fn=0, tn=0)
    agp = dict(trials=0, tp=0, fp=0, fn=0, tn=0)
    pm = list(pair_mu) if pair_mu is not None else None
    outcomes = np.zeros(len(GraspOutcome), np.int64)
    s = dict(rows=0, collision=0, score_gt_0_5=0, score_sum=0.0, observed=0)
    hist = np.zeros(len(SCORE_EDGES) - 1, np.int64)
    p = dict(rows=0, contact=0, graspness_sum=0.0, graspable=0, object_rows=0, graspable_object=0)
    n = 0
    cl = list(clouds) if clouds is not None else None
    for ls in labelsets:
        n += 1
        G = ls.grasps
        free, ran, ph = _count_grasps(g, G, mu)
        _count_agreement(ag, free & (G.min_mu <= mu + 1e-6), ph, ran)
        if pm is not None:
            _count_agreement(agp, free & _below_pair_mu(G, np.asarray(pm[n - 1], float)), ph, ran)
        outcomes += np.bincount(np.asarray(G.physics, np.int64), minlength=len(GraspOutcome))[: len(GraspOutcome)]
        hist += _count_suction(s, ls.suction, None if cl is None else cl[n - 1])
        _count_points(p, ls.point_labels, None if cl is None else cl[n - 1])
    return _summary(n, mu, g, ag, agp if pm is not None else None, outcomes, s, hist, p, observed=cl is not None)


def _count_grasps(g: dict[str, int], G: GraspTable, mu: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Add one scene's grasp rows to the counts ``g``; returns its (collision-free, trial run, trial success) (N,)
    bool masks."""
    free = ~G.collision
    ran = G.physics != GraspOutcome.NOT_RUN
    ph = G.physics == GraspOutcome.SUCCESS
    g["rows"] += len(G)
    g["collision_free"] += int(free.sum())
    g["force_closure"] += int((free & (G.min_mu <= mu + 1e-6)).sum())
    g["physics_run"] += int(ran.sum())
    g["physics_success"] += int(ph.sum())
    g["success"] += int(G.success.sum())
    return free, ran, ph


def _below_pair_mu(G: GraspTable, fr: np.ndarray) -> np.ndarray:
    """(N,) bool: the row's μ* is at or below the pair friction ``fr`` (K,) of its object (False off the objects)."""
    o = np.asarray(G.object_index, np.int64)
    ok = (o >= 0) & (o < len(fr))
    at = np.where(ok, fr[np.clip(o, 0, max(len(fr) - 1, 0))] if len(fr) else 0.0, np.nan)
    return ok & (G.min_mu <= at + 1e-6)


def _count_agreement(acc: dict[str, int], an: np.ndarray, ph: np.ndarray, ran: np.ndarray) -> None:
    """Add the confusion counts of the analytic label ``an`` against the trial's ``ph`` over the trials ``ran``."""
    acc["trials"] += int(ran.sum())
    acc["tp"] += int((an & ph & ran).sum())
    acc["fp"] += int((an & ~ph & ran).sum())
    acc["fn"] += int((~an & ph & ran).sum())
    acc["tn"] += int((~an & ~ph & ran).sum())


def _count_suction(s: dict[str, Any], S: SuctionTable, cloud: PointCloud | None) -> np.ndarray:
    """Add one scene's suction rows to ``s`` (``observed`` only with the scene's fused ``cloud``); returns the
    scene's score histogram over :data:`SCORE_EDGES`, (len − 1,) int64."""
    s["rows"] += len(S)
    s["collision"] += int(np.sum(S.collision))
    s["score_gt_0_5"] += int(np.sum(S.score > 0.5))
    s["score_sum"] += float(np.sum(S.score))
    if cloud is not None:
        s["observed"] += int(observed_share(S.point, cloud.points).sum())
    return np.histogram(np.clip(S.score, 0, 1), bins=SCORE_EDGES)[0]


def _count_points(p: dict[str, Any], P: PointLabels, cloud: PointCloud | None) -> None:
    """Add one scene's per-point labels to ``p`` (the object points' share only with the scene's fused ``cloud``
    the labels are of)."""
    p["rows"] += len(P)
    p["contact"] += int(np.sum(P.contact))
    p["graspness_sum"] += float(np.sum(P.graspness))
    p["graspable"] += int(np.sum(P.graspness > GRASPABLE))
    if cloud is not None and len(P) == len(cloud):
        on = np.asarray(cloud.object_index) >= 0
        p["object_rows"] += int(on.sum())
        p["graspable_object"] += int(np.sum(P.graspness[on] > GRASPABLE))


def _frac(a: float, b: float) -> float | None:
    return float(a) / float(b) if b else None


def _summary(n: int, mu: float, g: dict[str, int], ag: dict[str, int], agp: dict[str, int] | None,
             outcomes: np.ndarray, s: dict[str, Any], hist: np.ndarray, p: dict[str, Any], *,
             observed: bool) -> dict[str, Any]:
    """The :func:`label_summary` dict from the counts (rates and means added)."""
    grasps: dict[str, Any] = dict(g)
    for k in ("collision_free", "force_closure", "physics_run", "success"):
        grasps[f"{k}_rate"] = _frac(g[k], g["rows"])
    grasps["physics_success_rate"] = _frac(g["physics_success"], g["physics_run"])
    agreement = dict(ag, analytic_vs_physics=_frac(ag["tp"] + ag["tn"], ag["trials"]), mu=mu)
    return {
        "scenes": n,
        "grasps": grasps,
        "agreement": agreement,
        "agreement_at_pair_mu": (dict(agp, analytic_vs_physics=_frac(agp["tp"] + agp["tn"], agp["trials"]))
                                 if agp is not None else None),
        "outcomes": {o.name: int(outcomes[o.value]) for o in GraspOutcome},
        "suction": {"rows": s["rows"], "collision": s["collision"], "score_gt_0.5": s["score_gt_0_5"],
                    "mean_score": _frac(s["score_sum"], s["rows"]), "score_edges": list(SCORE_EDGES),
                    "score_hist": hist.tolist(), "observed": s["observed"] if observed else None},
        "points": {"rows": p["rows"], "contact": p["contact"], "mean_graspness": _frac(p["graspness_sum"], p["rows"]),
                   "graspable": p["graspable"], "object_rows": p["object_rows"] if observed else None,
                   "graspable_object_share": _frac(p["graspable_object"], p["object_rows"]) if observed else None},
    }
