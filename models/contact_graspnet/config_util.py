"""Frozen model configs: presets by name, dict overrides, lossless ``to_dict`` / ``from_dict``.

Shared by the model families of helper F (contact_graspnet, cgt, sgsin, baselines).
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

T = TypeVar("T")


def _tuplify(v: Any) -> Any:
    if isinstance(v, list | tuple):
        return tuple(_tuplify(x) for x in v)
    return v


def _listify(v: Any) -> Any:
    if isinstance(v, tuple | list):
        return [_listify(x) for x in v]
    return v


class ConfigMixin:
    """Adds ``to_dict`` (JSON-able) and ``from_dict`` (strict: unknown keys raise) to a frozen dataclass."""

    def to_dict(self) -> dict[str, Any]:
        return {f.name: _listify(getattr(self, f.name)) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    @classmethod
    def from_dict(cls: type[T], d: dict[str, Any]) -> T:
        names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        bad = sorted(set(d) - set(names))
        if bad:
            raise ValueError(f"{cls.__name__}: unknown config keys {bad}; allowed: {', '.join(names)}")
        return cls(**{k: _tuplify(v) for k, v in d.items()})

    def replace(self: T, **kw: Any) -> T:
        return type(self).from_dict({**self.to_dict(), **kw})  # type: ignore[attr-defined]


def resolve_config(cls: type[T], presets: dict[str, T], config: str | dict[str, Any] | T) -> T:
    """A preset name (``"full"``/``"lite"``), a config instance, or a dict.

    A dict may name its base preset under ``"preset"`` (default ``"lite"``); its other keys override
    that preset's fields. ``from_dict(to_dict())`` of any config gives it back unchanged.
    """
    if isinstance(config, cls):
        return config
    if isinstance(config, str):
        if config not in presets:
            raise ValueError(f"{cls.__name__}: unknown preset {config!r}; known: {', '.join(sorted(presets))}")
        return presets[config]
    if isinstance(config, dict):
        base_name = config.get("preset", "lite")
        if base_name not in presets:
            raise ValueError(f"{cls.__name__}: unknown preset {base_name!r}; known: {', '.join(sorted(presets))}")
        base = presets[base_name].to_dict()  # type: ignore[attr-defined]
        names = set(base)
        bad = sorted(set(config) - names)
        if bad:
            raise ValueError(f"{cls.__name__}: unknown config keys {bad}; allowed: {', '.join(sorted(names))}")
        return cls.from_dict({**base, **config})  # type: ignore[attr-defined]
    raise TypeError(f"{cls.__name__}: config must be a preset name, a dict or a {cls.__name__}, got {type(config)}")
