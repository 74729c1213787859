"""``graspfactory convert …`` and ``graspfactory export …`` (registered into factory.cli via :func:`register`).

::

    graspfactory convert acronym  --grasps DIR_OF_H5 --meshes MESH_DIR --out acronym.zarr [--scenes 500 --objects-per-scene 5-10]
    graspfactory convert graspnet --root GRASPNET_ROOT --scenes 100-129 --camera realsense --out gn.zarr [--views 0-255]
    graspfactory convert vgn      --root VGN_RAW_DIR --out vgn.zarr
    graspfactory convert contact-graspnet --root CGN_DIR --meshes MESH_DIR --out cgn.zarr
    graspfactory export  {vgn,graspnet,contact-graspnet,acronym} DATASET --out DIR

Bad input prints one line (``<file>: <field>: <problem>``) on stderr and the handler returns exit code 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


def _range_pair(text: str) -> tuple[int, int]:
    try:
        parts = [int(x) for x in text.split("-")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO-HI or N, got {text!r}") from None
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2 or not 1 <= parts[0] <= parts[1]:
        raise argparse.ArgumentTypeError(f"expected 1 <= LO <= HI, got {text!r}")
    return parts[0], parts[1]


def _id_list(text: str) -> list[int]:
    from factory.converters._common import parse_range

    try:
        return parse_range(text) or []
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def register(subparsers: Any) -> None:
    """Add the ``convert`` and ``export`` command groups to an argparse subparsers object."""
    conv = subparsers.add_parser("convert", help="import a public grasp dataset into a graspfactory dataset",
                                 description="Import a public grasp dataset (data you already have) into a graspfactory dataset.")
    cs = conv.add_subparsers(dest="format", metavar="FORMAT", required=True)

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--out", required=True, help="output dataset path or URL (written aside, committed at the end)")
        p.add_argument("--overwrite", action="store_true", help="replace an existing output once the new one is complete")
        p.set_defaults(func=run_convert)

    a = cs.add_parser("acronym", help="ACRONYM per-object grasp files (.h5) + meshes")
    a.add_argument("--grasps", required=True, type=Path, help="folder of <Category>_<id>_<scale>.h5 files")
    a.add_argument("--meshes", required=True, type=Path, help="folder holding meshes/<Category>/<id>.obj (or the meshes themselves)")
    a.add_argument("--scenes", type=int, default=None, help="compose this many tabletop scenes (default: an object-level dataset)")
    a.add_argument("--objects-per-scene", type=_range_pair, default=(5, 10), metavar="LO-HI")
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--layout-spec", type=Path, default=None,
                   help="scene-spec YAML whose layout/workspace lay out and settle the scenes (default: geometric placement)")
    a.add_argument("--no-contacts", action="store_true", help="skip the pad ray casts (width = 0.08, contacts unknown)")
    a.add_argument("--bad-mesh", choices=("error", "hull"), default="error",
                   help="a mesh that is not watertight after repair: fail, or use its convex hull")
    common(a)
    g = cs.add_parser("graspnet", help="GraspNet-1Billion scenes, grasp labels and SuctionNet labels")
    g.add_argument("--root", required=True, type=Path)
    g.add_argument("--scenes", type=_id_list, default=None, help="scene ids, e.g. 100-129 or 0,3,5-9 (default: all)")
    g.add_argument("--camera", choices=("realsense", "kinect"), default="realsense")
    g.add_argument("--views", type=_id_list, default=None, help="annotation ids, e.g. 0-255 (default: all)")
    g.add_argument("--fric-max", type=float, default=0.4, help="μ threshold of a positive grasp (graspnetAPI default 0.4)")
    g.add_argument("--keep", choices=("positive", "valid"), default="positive",
                   help="positive: 0 < μ <= fric-max and collision-free (like loadGrasp); valid: every μ > 0 cell")
    g.add_argument("--grasp-source", choices=("auto", "labels", "arrays", "none"), default="auto")
    g.add_argument("--max-grasps-per-object", type=int, default=None)
    g.add_argument("--no-suction", action="store_true")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--bad-mesh", choices=("error", "hull"), default="error")
    g.add_argument("--fuse-spec", type=Path, default=None,
                   help="scene-spec YAML whose tsdf/cloud settings fuse the views into a TSDF and clouds (default: none)")
    common(g)
    v = cs.add_parser("vgn", help="VGN / GIGA raw data (setup.json, grasps.csv, scenes/*.npz)")
    v.add_argument("--root", required=True, type=Path)
    v.add_argument("--fuse-spec", type=Path, default=None,
                   help="scene-spec YAML for the TSDF and clouds, e.g. scene_specs/vgn-pile.yaml (default: none)")
    common(v)
    c = cs.add_parser("contact-graspnet", help="Contact-GraspNet scene_contacts/*.npz + meshes")
    c.add_argument("--root", required=True, type=Path)
    c.add_argument("--meshes", required=True, type=Path)
    common(c)

    exp = subparsers.add_parser("export", help="write a graspfactory dataset in a public format",
                                description="Write a graspfactory dataset in the layout another project's code reads.")
    es = exp.add_subparsers(dest="format", metavar="FORMAT", required=True)
    for fmt, helptext in (("vgn", "grasps.csv + scenes/*.npz + setup.json as VGN's vgn.io reads them"),
                          ("graspnet", "scene folders and 17-float grasp arrays as graspnetAPI reads them"),
                          ("contact-graspnet", "scene_contacts/*.npz + meshes"),
                          ("acronym", "one .h5 per object + meshes")):
        p = es.add_parser(fmt, help=helptext)
        p.add_argument("dataset", help="graspfactory dataset path or URL")
        p.add_argument("--out", required=True, type=Path, help="output folder (written as <out>.tmp-xxxx, renamed when complete)")
        p.add_argument("--overwrite", action="store_true")
        if fmt == "graspnet":
            p.add_argument("--camera", choices=("realsense", "kinect"), default="realsense")
            p.add_argument("--depth", type=float, default=0.02, help="graspnetAPI depth written for every grasp (m)")
        p.set_defaults(func=run_export)


def _fail(e: BaseException) -> int:
    print(f"graspfactory: error: {e}".splitlines()[0], file=sys.stderr)  # noqa: T201
    return 2


def run_convert(args: argparse.Namespace) -> int:
    from factory.converters import convert
    from factory.converters._common import ConversionError

    try:
        from factory.store import StoreError
    except ImportError:  # pragma: no cover
        StoreError = ConversionError  # noqa: N806
    try:
        if args.format == "acronym":
            m = convert.convert_acronym(args.grasps, args.meshes, args.out, scenes=args.scenes,
                                        objects_per_scene=args.objects_per_scene, seed=args.seed,
                                        contacts=not args.no_contacts, bad_mesh=args.bad_mesh, overwrite=args.overwrite,
                                        layout_spec=args.layout_spec)
        elif args.format == "graspnet":
            m = convert.convert_graspnet(args.root, args.out, scenes=args.scenes, camera=args.camera, views=args.views,
                                         fric_max=args.fric_max, keep=args.keep, grasp_source=args.grasp_source,
                                         max_grasps_per_object=args.max_grasps_per_object, suction=not args.no_suction,
                                         seed=args.seed, bad_mesh=args.bad_mesh, overwrite=args.overwrite,
                                         fuse_spec=args.fuse_spec)
        elif args.format == "vgn":
            m = convert.convert_vgn(args.root, args.out, overwrite=args.overwrite, fuse_spec=args.fuse_spec)
        else:
            m = convert.convert_contact_graspnet(args.root, args.meshes, args.out, overwrite=args.overwrite)
    except (ConversionError, FileExistsError, StoreError) as e:
        return _fail(e)
    print(f"wrote {args.out}: {m['num_scenes']} scenes in {m['num_shards']} shards")  # noqa: T201
    return 0


def run_export(args: argparse.Namespace) -> int:
    from factory.converters import convert
    from factory.converters._common import ConversionError

    try:
        from factory.store import StoreError
    except ImportError:  # pragma: no cover
        StoreError = ConversionError  # noqa: N806
    kw = {"camera": args.camera, "depth": args.depth} if args.format == "graspnet" else {}
    try:
        info = convert.export_dataset(args.format, args.dataset, args.out, overwrite=args.overwrite, **kw)
    except (ConversionError, FileExistsError, StoreError) as e:
        return _fail(e)
    print(f"wrote {args.out} ({args.format}): " + ", ".join(f"{k} {v}" for k, v in info.items() if k != "format"))  # noqa: T201
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m factory.converters.cli``) with just these two groups."""
    parser = argparse.ArgumentParser(prog="graspfactory")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
