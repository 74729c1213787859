"""Evaluators of the benchmark matrix: one interface (:mod:`.base`), one registry (:data:`EVALUATORS`).

Each evaluator module registers its class with ``EVALUATORS.register(name)``; importing this package imports
all of them. View-based evaluators are fed by one view pass (:mod:`.views`); :func:`evaluate_cell` runs any kind.
"""

from graspfactory.benchmarks.evaluators import (
    clutter_removal,  # noqa: F401,E402  (registers "clutter_removal")
    contact_coverage,  # noqa: F401,E402  (registers "contact_coverage")
    graspnet_ap,  # noqa: F401,E402  (registers "graspnet_ap")
    latency,  # noqa: F401,E402  (registers "latency")
    pad_contact_ap,  # noqa: F401,E402  (registers "pad_contact_ap")
    rectangle,  # noqa: F401,E402  (registers "rectangle")
    suction_ap,  # noqa: F401,E402  (registers "suction_ap")
)
from graspfactory.benchmarks.evaluators.base import (
    EVALUATORS,
    EvalContext,
    EvalResult,
    Evaluator,
    MetricInfo,
    MetricValue,
    Output,
)
from graspfactory.benchmarks.evaluators.views import (
    View,
    ViewEvaluator,
    ViewSelection,
    evaluate_cell,
    score_views,
    shared_passes,
)

__all__ = ["EVALUATORS", "EvalContext", "EvalResult", "Evaluator", "MetricInfo", "MetricValue", "Output", "View",
           "ViewEvaluator", "ViewSelection", "evaluate_cell", "score_views", "shared_passes"]
