"""The registry of public dataset formats: what each one imports, exports, and the terms of its data.

One :class:`Format` per name (``acronym``, ``graspnet``, ``vgn``, ``contact-graspnet``; registered in
:mod:`.convert`). ``graspfactory convert FORMAT`` and ``graspfactory export FORMAT`` (``converters/cli.py``) are
built from the entries, and ``convert.export_dataset`` dispatches through them, so adding a format is one
``FORMATS.add(name, Format(...))``: an importer, an exporter (either may be None), the licence text and the
command-line options of each direction.

Options are data (argparse ``flags`` and keyword arguments) so that this module stays below the CLI layer;
each option names the keyword argument of the importer / exporter it feeds.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graspfactory.factory.core.payloads import SceneRecord
from graspfactory.factory.core.registry import Registry


@dataclass(frozen=True)
class Option:
    """One command-line option of a format.

    flags : argparse flags (``("--grasps",)``) or, for a positional, its name.
    kwargs : ``ArgumentParser.add_argument`` keyword arguments (``type``, ``default``, ``help``, ...).
    param : keyword argument of the importer / exporter that receives the value (default: the option's dest).
    negate : pass ``not value`` (a ``--no-x`` flag feeding ``x=``).
    """

    flags: tuple[str, ...]
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    param: str | None = None
    negate: bool = False

    @property
    def dest(self) -> str:
        return str(self.kwargs.get("dest") or self.flags[0].lstrip("-").replace("-", "_"))

    def value(self, args: argparse.Namespace) -> tuple[str, Any]:
        """(importer / exporter keyword, value) of this option in parsed ``args``."""
        v = getattr(args, self.dest)
        return self.param or self.dest, (not v) if self.negate else v


#: ``importer(out=..., overwrite=..., **options) -> manifest`` (a dict with ``num_scenes``, ``num_shards``).
Importer = Callable[..., dict[str, Any]]
#: ``exporter(records, out_dir, *, converted_from, **options) -> info`` (a JSON-ready dict of counts);
#: ``converted_from`` is the ``converter`` section of the dataset's spec ({} for factory datasets).
Exporter = Callable[..., dict[str, Any]]


@dataclass(frozen=True)
class Format:
    """A public dataset format.

    licence : the terms of data in this format (``docs/CONVERTERS.md``); written next to exports of data
        converted from it.
    importer / exporter : see :data:`Importer` / :data:`Exporter`; None = that direction is not offered.
    import_help / export_help : one line each for ``graspfactory convert --help`` / ``export --help``.
    import_options / export_options : the format's own options (``--out`` / ``--overwrite`` and the dataset
        argument of ``export`` are common to all and added by the CLI).
    """

    licence: str
    importer: Importer | None = None
    exporter: Exporter | None = None
    import_help: str = ""
    export_help: str = ""
    import_options: tuple[Option, ...] = ()
    export_options: tuple[Option, ...] = ()

    def import_kwargs(self, args: argparse.Namespace) -> dict[str, Any]:
        return dict(o.value(args) for o in self.import_options if hasattr(args, o.dest))

    def export_kwargs(self, args: argparse.Namespace) -> dict[str, Any]:
        """Keyword arguments of the exporter; an option declared with ``default=argparse.SUPPRESS`` is passed only
        when given (the exporter's own default applies otherwise)."""
        return dict(o.value(args) for o in self.export_options if hasattr(args, o.dest))


#: Dataset formats by the name used on the command line and in ``converter.format`` of converted datasets.
FORMATS: Registry[Format] = Registry("dataset format")


def import_formats() -> list[str]:
    """Names of the formats that can be imported (sorted)."""
    return [n for n in FORMATS.names() if FORMATS.get(n).importer is not None]


def export_formats() -> list[str]:
    """Names of the formats that can be exported (sorted)."""
    return [n for n in FORMATS.names() if FORMATS.get(n).exporter is not None]


def licence_of(fmt: str | None) -> str:
    """The terms of data converted from ``fmt``; ``"made by graspfactory"`` for factory datasets."""
    return FORMATS.get(fmt).licence if fmt and fmt in FORMATS else "made by graspfactory"


def export_records(fmt: str, records: Iterable[SceneRecord], out_dir: Path, *, converted_from: Mapping[str, Any],
                   **options: Any) -> dict[str, Any]:
    """Write ``records`` into ``out_dir`` with the exporter of ``fmt``."""
    if fmt not in export_formats():
        raise ValueError(f"export format: got {fmt!r}; allowed: {', '.join(export_formats())}")
    return FORMATS.get(fmt).exporter(records, out_dir, converted_from=converted_from, **options)  # type: ignore[misc]


# ------------------------------------------------------------------------------------- option value types


def range_pair(text: str) -> tuple[int, int]:
    """argparse type ``LO-HI`` or ``N`` → (lo, hi), 1 <= lo <= hi."""
    try:
        parts = [int(x) for x in text.split("-")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO-HI or N, got {text!r}") from None
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2 or not 1 <= parts[0] <= parts[1]:
        raise argparse.ArgumentTypeError(f"expected 1 <= LO <= HI, got {text!r}")
    return parts[0], parts[1]


def id_list(text: str) -> list[int]:
    """argparse type ``3``, ``0-9``, ``0-3,7`` → sorted unique ints."""
    from graspfactory.factory.converters.checked_io import parse_range

    try:
        return parse_range(text) or []
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
