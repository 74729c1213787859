"""SGSIN gripper-selection policy and its quantile-transform calibration (paper §II-G, eq. 5 and 26).

``QT_g`` and ``QT_s`` map the training-set distributions of foreground grasp and suction affordances to a
standard normal (a quantile transformer, as scikit-learn's ``QuantileTransformer(output_distribution=
"normal")``); the calibration map is ``M = QT_s⁻¹ ∘ QT_g``, applied to predicted grasp affordances so that
they are comparable with suction affordances. The policy then picks the effector whose best seed has the
larger (calibrated) affordance.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr, ndtri

_EPS = 1e-7


def fit_quantiles(values: np.ndarray, n_quantiles: int = 1000) -> np.ndarray:
    """(n_quantiles,) empirical quantiles of values at evenly spaced levels in [0, 1]."""
    v = np.asarray(values, np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        raise ValueError("cannot fit a quantile transform on no values")
    return np.quantile(v, np.linspace(0.0, 1.0, n_quantiles))


def _levels(q: np.ndarray) -> np.ndarray:
    return np.linspace(0.0, 1.0, len(q))


def _cdf(x: np.ndarray, q: np.ndarray) -> np.ndarray:
    # average of the forward and backward interpolation handles repeated quantiles (flat CDF parts)
    lv = _levels(q)
    fwd = np.interp(x, q, lv)
    bwd = -np.interp(-x, -q[::-1], -lv[::-1])
    return 0.5 * (fwd + bwd)


def qt_transform(x: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Values → standard-normal scores through the quantiles q."""
    return ndtri(np.clip(_cdf(np.asarray(x, np.float64), q), _EPS, 1.0 - _EPS))


def qt_inverse(z: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Standard-normal scores → values of the distribution with quantiles q."""
    return np.interp(ndtr(np.asarray(z, np.float64)), _levels(q), q)


def calibrate_grasp_affordance(a_g: np.ndarray, q_g: np.ndarray, q_s: np.ndarray) -> np.ndarray:
    """M(a_g) = QT_s⁻¹(QT_g(a_g))."""
    return qt_inverse(qt_transform(a_g, q_g), q_s)


def select_effector(best_grasp: float | None, best_suction: float | None) -> str:
    """Eq. 5: ``"gripper"`` or ``"suction"``, whichever best (calibrated) affordance is larger;
    ``""`` when neither effector has a seed."""
    if best_grasp is None and best_suction is None:
        return ""
    if best_suction is None:
        return "gripper"
    if best_grasp is None:
        return "suction"
    return "gripper" if best_grasp >= best_suction else "suction"
