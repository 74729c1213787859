"""Labelers: gripper and suction-cup models, the grasp frame, candidate samplers, FCL collision,
force closure, MuJoCo grasp trials, suction scores and per-point labels.

Public entry point: ``labelers.run_labels(labels, gripper, record, rng) -> LabelSet``. Imports are
lazy so that ``import labelers.spec`` (done by the scene-spec parser) stays light and cycle-free.
"""

from __future__ import annotations

from typing import Any

__all__ = ["run_labels", "LABELERS", "SAMPLERS"]


def __getattr__(name: str) -> Any:
    if name in ("run_labels", "LABELERS"):
        from labelers import run

        return getattr(run, name)
    if name == "SAMPLERS":
        from labelers.samplers import SAMPLERS

        return SAMPLERS
    raise AttributeError(f"module 'labelers' has no attribute {name!r}")
