"""Frozen model configs of the point-cloud families: the shared :class:`models.registry.ModelConfig` base
(lossless ``to_dict`` / ``from_dict``, strict keys, ``--set k=v`` string coercion) and preset resolution.

``resolve_config(cls, presets, config)`` takes a preset name (``"full"`` / ``"lite"``), a config instance,
or a dict whose optional ``"preset"`` key (default ``"lite"``) names the base its other keys override.
Every config here also stores its base preset in a ``preset`` field.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeVar

from models.registry import ModelConfig
from models.registry import resolve_config as _resolve

T = TypeVar("T", bound=ModelConfig)

#: base class of the frozen config dataclasses (kept under this name for the families' imports)
ConfigMixin = ModelConfig


def resolve_config(cls: type[T], presets: Mapping[str, T], config: str | Mapping[str, Any] | T) -> T:
    return _resolve(cls, config, presets)
