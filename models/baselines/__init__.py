"""Analytic baselines ``antipodal`` (GPD-like, force closure on the observed cloud) and ``random``.

They have no learned parameters; ``trainable = False`` and their loss is a constant zero (see
:mod:`.common`). Registered in :data:`models.base.MODELS`.
"""

from models.base import MODELS

from .antipodal import ANTIPODAL_PRESETS, AntipodalBaseline, AntipodalConfig, build_antipodal
from .random_grasps import RANDOM_PRESETS, RandomBaseline, RandomConfig, build_random

for _name, _builder in (("antipodal", build_antipodal), ("random", build_random)):
    if _name not in MODELS:
        MODELS.add(_name, _builder)

__all__ = ["ANTIPODAL_PRESETS", "RANDOM_PRESETS", "AntipodalBaseline", "AntipodalConfig", "RandomBaseline",
           "RandomConfig", "build_antipodal", "build_random"]
