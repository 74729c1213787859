"""``graspfactory convert …`` and ``graspfactory export …`` (registered into factory.cli via :func:`register`).

::

    graspfactory convert acronym  --grasps DIR_OF_H5 --meshes MESH_DIR --out acronym.zarr [--scenes 500 --objects-per-scene 5-10]
    graspfactory convert graspnet --root GRASPNET_ROOT --scenes 100-129 --camera realsense --out gn.zarr [--views 0-255]
    graspfactory convert vgn      --root VGN_RAW_DIR --out vgn.zarr
    graspfactory convert contact-graspnet --root CGN_DIR --meshes MESH_DIR --out cgn.zarr
    graspfactory export  {vgn,graspnet,contact-graspnet,acronym} DATASET --out DIR
    graspfactory export  graspnet DATASET --out DIR --dense-labels      # + GraspNet's grasp_label / collision_label

The sub-commands are built from the format registry (``factory/converters/formats.py``): each registered
format with an importer gets ``convert FORMAT``, each with an exporter ``export FORMAT``, with the options the
format declares. Bad input prints one line (``<file>: <field>: <problem>``) on stderr and the handler returns
exit code 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from graspfactory.factory.converters.formats import Format, Option
    from graspfactory.factory.core.registry import Registry

log = logging.getLogger(__name__)


def _formats() -> Registry[Format]:
    """The format registry, filled: ``convert`` registers the public formats when it is imported."""
    from graspfactory.factory.converters import convert  # noqa: F401 - registers the formats
    from graspfactory.factory.converters.formats import FORMATS

    return FORMATS


def _add_options(p: argparse.ArgumentParser, options: Iterable[Option]) -> None:
    for o in options:
        p.add_argument(*o.flags, **o.kwargs)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``convert`` and ``export`` command groups to an argparse subparsers object, one sub-command
    per registered format (``formats.FORMATS``) that has an importer / an exporter."""
    formats = _formats()
    conv = subparsers.add_parser("convert", help="import a public grasp dataset into a graspfactory dataset",
                                 description="Import a public grasp dataset (data you already have) into a graspfactory dataset.")
    cs = conv.add_subparsers(dest="format", metavar="FORMAT", required=True)
    exp = subparsers.add_parser("export", help="write a graspfactory dataset in a public format",
                                description="Write a graspfactory dataset in the layout another project's code reads.")
    es = exp.add_subparsers(dest="format", metavar="FORMAT", required=True)
    for name in formats:
        fmt = formats.get(name)
        if fmt.importer is not None:
            p = cs.add_parser(name, help=fmt.import_help)
            _add_options(p, fmt.import_options)
            p.add_argument("--out", required=True, help="output dataset path or URL (written aside, committed at the end)")
            p.add_argument("--overwrite", action="store_true",
                           help="replace an existing output once the new one is complete")
            p.set_defaults(func=run_convert)
        if fmt.exporter is not None:
            p = es.add_parser(name, help=fmt.export_help)
            p.add_argument("dataset", help="graspfactory dataset path or URL")
            p.add_argument("--out", required=True, type=Path,
                           help="output folder (written as <out>.tmp-xxxx, renamed when complete)")
            p.add_argument("--overwrite", action="store_true")
            _add_options(p, fmt.export_options)
            p.set_defaults(func=run_export)


def _fail(e: BaseException) -> int:
    print(f"graspfactory: error: {e}".splitlines()[0], file=sys.stderr)  # noqa: T201
    return 2


def run_convert(args: argparse.Namespace) -> int:
    from graspfactory.factory.converters.checked_io import ConversionError
    from graspfactory.factory.store import StoreError

    fmt = _formats().get(args.format)
    try:
        m = fmt.importer(out=args.out, overwrite=args.overwrite, **fmt.import_kwargs(args))
    except (ConversionError, FileExistsError, StoreError) as e:
        return _fail(e)
    print(f"wrote {args.out}: {m['num_scenes']} scenes in {m['num_shards']} shards")  # noqa: T201
    return 0


def run_export(args: argparse.Namespace) -> int:
    from graspfactory.factory.converters import convert
    from graspfactory.factory.converters.checked_io import ConversionError
    from graspfactory.factory.store import StoreError

    kw = _formats().get(args.format).export_kwargs(args)
    try:
        info = convert.export_dataset(args.format, args.dataset, args.out, overwrite=args.overwrite, **kw)
    except (ConversionError, FileExistsError, StoreError) as e:
        return _fail(e)
    print(f"wrote {args.out} ({args.format}): " + ", ".join(f"{k} {v}" for k, v in info.items() if k != "format"))  # noqa: T201
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m graspfactory.factory.converters.cli``) with just these two groups."""
    parser = argparse.ArgumentParser(prog="graspfactory")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
