"""Analytic grasp quality: force closure of two finger contacts under Coulomb friction cones.

Two point contacts c1, c2 with outward surface normals n1, n2 are in force closure for friction μ
(soft-finger contacts, which also resist torsion about the contact line — the model GraspNet's
dex-net evaluator uses) exactly when the line between the contacts lies inside both friction cones
of half-angle atan μ (Nguyen 1988):

    θ1 = ∠(c2 − c1, −n1),  θ2 = ∠(c1 − c2, −n2),  in force closure  ⇔  max(tan θ1, tan θ2) <= μ.

So the *minimal* friction coefficient of a grasp is ``μ* = max(tan θ1, tan θ2)`` (0 for a perfectly
antipodal pair, ∞ when a normal points away from the other contact). Over a list of μ values (GraspNet:
0.2, 0.4, …, 1.2) the stored label is the smallest listed μ ≥ μ*.

Stored semantics (``GraspTable.min_mu``): lower is better; past the list's last value μ* itself is stored
(the list extends to every finite μ*); ``NEVER_MU = inf`` when no friction closes the grasp (a normal faces
away, or no valid two-finger contact). GraspNet-1Billion stores −1 for that case and
its scores lie in (0, 1.2]; a converter maps −1 ↔ inf. Both agree that a grasp is positive at threshold
μ_t when ``min_mu <= μ_t``.
"""

from __future__ import annotations

import numpy as np

from graspfactory.factory.core.payloads import NEVER_MU

#: Slack when comparing μ* against a listed μ (μ* = 0.4000001 still passes at 0.4).
MU_TOL = 1e-6


def min_friction(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Minimal friction coefficient μ* for force closure of two contacts, batched.

    points : (N, 2, 3) contact points; normals : (N, 2, 3) outward unit normals. Returns (N,) float64,
    inf where a contact is missing (NaN), coincident, or a normal faces away from the other contact.
    """
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    line = p[:, 1] - p[:, 0]
    L = np.linalg.norm(line, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = line / L[:, None]
        c1 = np.sum(u * -n[:, 0], axis=1)
        c2 = np.sum(-u * -n[:, 1], axis=1)
        c = np.minimum(c1, c2)
        c = np.clip(c, -1.0, 1.0)
        mu = np.sqrt(np.maximum(1.0 - c * c, 0.0)) / c
    bad = ~np.isfinite(mu) | (c <= 1e-12) | ~(L > 1e-9)
    return np.where(bad, np.inf, np.maximum(mu, 0.0))


def min_mu_over_list(mu_star: np.ndarray, mu_list: tuple[float, ...] | np.ndarray,
                     beyond: bool = True) -> np.ndarray:
    """(N,) float32: the smallest μ in ``mu_list`` with μ >= μ*. Past the list's last value the list is extended
    by μ* itself (``beyond``, default), so a grasp with μ* = 1.7 stores 1.7, not "never"; NEVER_MU = inf only
    where μ* is infinite (no force closure at any friction). ``beyond=False``: inf past the list (GraspNet's −1)."""
    ml = np.sort(np.asarray(mu_list, float))
    ms = np.asarray(mu_star, float)
    i = np.searchsorted(ml, ms - MU_TOL, side="left")
    out = np.full(len(ms), NEVER_MU)
    ok = i < len(ml)
    out[ok] = ml[i[ok]]
    if beyond:
        past = ~ok & np.isfinite(ms)
        out[past] = ms[past]
    return out.astype(np.float32)


def force_closure(points: np.ndarray, normals: np.ndarray, mu: float) -> np.ndarray:
    """(N,) bool: in force closure at friction ``mu``."""
    return min_friction(points, normals) <= mu + MU_TOL
