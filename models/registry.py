"""Building registered models by name and listing them.

Every model family registers a builder in :data:`graspfactory.models.base.MODELS` once, when its
package is imported::

    MODELS.add("vgn", build_vgn)          # build_vgn(config: str | dict = "lite") -> nn.Module

:mod:`graspfactory.models.families` imports every family; this module imports it, so
:func:`build_model` and :func:`list_models` see all of them. No family imports this module (the
config base they share is :mod:`graspfactory.models.config`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import graspfactory.models.families  # noqa: F401  (registers every family)
from graspfactory.models.base import MODELS, InputKind

__all__ = ["ModelInfo", "build_model", "count_parameters", "list_models"]


def build_model(name: str, config: str | Mapping[str, Any] = "lite") -> Any:
    """The registered model ``name`` built with ``config`` (preset name or dict); an ``nn.Module``."""
    return MODELS.get(name)(config)


def count_parameters(model: Any) -> int:
    """Number of parameters (0 for analytic models without ``parameters()``)."""
    params = getattr(model, "parameters", None)
    if params is None:
        return 0
    return int(sum(p.numel() for p in params()))


@dataclass(frozen=True)
class ModelInfo:
    """One row of :func:`list_models`."""

    name: str
    input_kind: str  #: InputKind value; "full/lite" kinds joined by "/" when the presets differ
    params_full: int
    params_lite: int
    error: str = ""  #: non-empty when a preset failed to build (the message)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def list_models(names: list[str] | None = None) -> list[ModelInfo]:
    """Rows (name, input kind, parameters of the full and lite presets) of every registered model.

    A model whose preset fails to build is listed with ``error`` set, not dropped.
    """
    rows = []
    for name in names or MODELS.names():
        counts: dict[str, int] = {}
        kinds: list[str] = []
        errors = []
        for preset in ("full", "lite"):
            try:
                m = build_model(name, preset)
            except Exception as e:  # reported in the row, never silently dropped
                counts[preset] = -1
                errors.append(f"{preset}: {type(e).__name__}: {e}")
                continue
            k = getattr(m, "input_kind", "")
            kind = k.value if isinstance(k, InputKind) else str(k)
            if kind not in kinds:
                kinds.append(kind)
            counts[preset] = count_parameters(m)
        rows.append(ModelInfo(name, "/".join(kinds), counts["full"], counts["lite"], "; ".join(errors)))
    return rows
