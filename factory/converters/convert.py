"""Whole conversions: a public dataset folder → a graspfactory dataset, and a dataset → a public layout.

Every function here writes aside and commits at the end: a failed run leaves nothing half-written and an
existing output untouched (``overwrite`` replaces it only once the new output is complete). The end of the
module registers the four public formats in :data:`formats.FORMATS` (importer, exporter, licence, options).
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from graspfactory.factory.converters import acronym, contact_graspnet, graspnet, vgn
from graspfactory.factory.converters._store import converter_spec, write_converted
from graspfactory.factory.converters.checked_io import atomic_dir
from graspfactory.factory.converters.formats import (
    FORMATS,
    Format,
    Option,
    export_formats,
    export_records,
    id_list,
    licence_of,
    range_pair,
)
from graspfactory.factory.converters.meshes import unique_assets
from graspfactory.factory.core.payloads import SceneRecord

if TYPE_CHECKING:
    from graspfactory.labelers.gripper import GripperSpec

log = logging.getLogger(__name__)


def _load_spec(path: Path | None):  # noqa: ANN202
    if path is None:
        return None
    from graspfactory.factory.spec import load_spec

    return load_spec(path)


def fused(records: Iterable[SceneRecord], spec) -> Iterator[SceneRecord]:  # noqa: ANN001
    """Records with the TSDF and clouds computed by the factory's fusion stage (``factory.fusion.fuse``) from
    their depth views, using ``spec``'s ``tsdf`` / ``cloud`` settings (e.g. ``scene_specs/vgn-pile.yaml`` for
    VGN data: 40³ over the 0.3 m task cube). Records without views pass through unchanged. The ``max_points``
    subset of the fused cloud comes from the record's own stream, ``scene_rng(seed, index, "fuse")``, as in
    the factory pipeline."""
    import dataclasses

    from graspfactory.factory.core.rng import scene_rng
    from graspfactory.factory.fusion import fuse

    for r in records:
        if r.views.num_views:
            grid, cloud, per_view = fuse(spec, r.scene, r.views, scene_rng(int(r.seed), int(r.index), "fuse"))
            r = dataclasses.replace(r, tsdf=grid, cloud=cloud, view_clouds=per_view)
        yield r


def convert_acronym(grasps_dir: Path, meshes_dir: Path, out: str | Path, *, scenes: int | None = None,
                    objects_per_scene: tuple[int, int] = (5, 10), seed: int = 0, contacts: bool = True,
                    bad_mesh: str = "error", overwrite: bool = False, shard_size: int = 64,
                    layout_spec: Path | None = None, command: Sequence[str] | None = None) -> dict[str, Any]:
    """ACRONYM → an object-level dataset, or (``scenes``) that many tabletop scenes composed from the objects
    (geometric placement, or the factory's layout and settling of ``layout_spec``, a scene-spec YAML)."""
    spec_obj = None
    if layout_spec is not None:
        from graspfactory.factory.spec import load_spec

        spec_obj = load_spec(layout_spec)
    assets, tables = acronym.read_acronym(Path(grasps_dir), Path(meshes_dir), contacts=contacts, bad_mesh=bad_mesh)
    if scenes is None:
        records = acronym.object_records(assets, tables)
    else:
        records = acronym.compose_scenes(assets, tables, scenes, objects_per_scene, seed=seed, spec=spec_obj)
    spec = converter_spec("acronym", {"grasps": Path(grasps_dir).resolve(), "meshes": Path(meshes_dir).resolve(),
                                      "scenes": scenes, "objects_per_scene": list(objects_per_scene) if scenes else None,
                                      "contacts": contacts, "objects": len(assets),
                                      "layout_spec": spec_obj.to_dict() if spec_obj is not None else None},
                          len(records), shard_size, seed)
    return write_converted(out, records, library=assets, num_scenes=len(records), spec_dict=spec, overwrite=overwrite,
                           shard_size=shard_size, command=command)


def convert_graspnet(root: Path, out: str | Path, *, scenes: Sequence[int] | None = None, camera: str = "realsense",
                     views: Sequence[int] | None = None, fric_max: float = 0.4, keep: str = "positive",
                     grasp_source: str = "auto", max_grasps_per_object: int | None = None, suction: bool = True,
                     seed: int = 0, bad_mesh: str = "error", overwrite: bool = False, shard_size: int = 2,
                     fuse_spec: Path | None = None, command: Sequence[str] | None = None) -> dict[str, Any]:
    """GraspNet-1Billion (+ SuctionNet labels) → one scene per (scene, camera); streamed shard by shard.
    ``fuse_spec``: a scene-spec YAML whose tsdf / cloud settings fuse the views (default: no TSDF, no clouds)."""
    root = Path(root)
    fspec = _load_spec(fuse_spec)
    scene_list = list(graspnet.available_scenes(root) if scenes is None else scenes)
    have = set(graspnet.available_scenes(root))
    missing = [s for s in scene_list if s not in have]
    if missing:
        raise graspnet.ConversionError(root / "scenes", f"scene_{missing[0]:04d}", "scene folder not found")
    ids = sorted({int(i) for s in scene_list for i in graspnet.scene_object_ids(root, s)})
    models = graspnet.load_models(root, ids, bad_mesh=bad_mesh)
    spec = converter_spec("graspnet", {"root": root.resolve(), "camera": camera, "scene_ids": scene_list,
                                       "views": list(views) if views is not None else None, "fric_max": fric_max,
                                       "keep": keep, "grasp_source": grasp_source,
                                       "max_grasps_per_object": max_grasps_per_object, "suction": suction,
                                       "fuse_spec": str(fuse_spec) if fuse_spec else None},
                          len(scene_list), shard_size, seed)
    records = graspnet.import_graspnet(root, scenes=scene_list, camera=camera, views=views, fric_max=fric_max, keep=keep,
                                       grasp_source=grasp_source, max_grasps_per_object=max_grasps_per_object,
                                       suction=suction, seed=seed, models=models)
    if fspec is not None:
        records = fused(records, fspec)
    return write_converted(out, records, library=[models[i][0] for i in ids], num_scenes=len(scene_list),
                           spec_dict=spec, overwrite=overwrite, shard_size=shard_size, command=command)


def convert_vgn(root: Path, out: str | Path, *, overwrite: bool = False, shard_size: int = 64,
                fuse_spec: Path | None = None, command: Sequence[str] | None = None) -> dict[str, Any]:
    """VGN / GIGA raw data → one scene per ``scenes/*.npz``; ``fuse_spec`` as in :func:`convert_graspnet`
    (``scene_specs/vgn-pile.yaml`` gives VGN's 40³ TSDF of the task cube)."""
    fspec = _load_spec(fuse_spec)
    records = vgn.import_vgn(Path(root))
    files = sorted(p.stem for p in (Path(root) / "scenes").glob("*.npz"))
    spec = converter_spec("vgn", {"root": Path(root).resolve(), "scene_ids": files,
                                  "fuse_spec": str(fuse_spec) if fuse_spec else None}, len(records), shard_size)
    if fspec is not None:
        records = list(fused(records, fspec))
    return write_converted(out, records, library=[], num_scenes=len(records), spec_dict=spec, overwrite=overwrite,
                           shard_size=shard_size, command=command)


def convert_contact_graspnet(root: Path, meshes_dir: Path, out: str | Path, *, overwrite: bool = False,
                             shard_size: int = 64, command: Sequence[str] | None = None) -> dict[str, Any]:
    """Contact-GraspNet scene_contacts → one scene per file (no views: CGN renders them online)."""
    records = contact_graspnet.import_contact_graspnet(Path(root), Path(meshes_dir))
    spec = converter_spec("contact-graspnet", {"root": Path(root).resolve(), "meshes": Path(meshes_dir).resolve(),
                                               "files": [p.name for p in contact_graspnet.scene_files(Path(root))]},
                          len(records), shard_size)
    return write_converted(out, records, library=unique_assets(records), num_scenes=len(records), spec_dict=spec,
                           overwrite=overwrite, shard_size=shard_size, command=command)


def export_dataset(fmt: str, dataset: str | Path, out_dir: Path, *, overwrite: bool = False,
                   **options: Any) -> dict[str, Any]:
    """A graspfactory dataset → ``out_dir`` in format ``fmt`` (a name of :data:`formats.FORMATS` with an
    exporter), written aside as ``<out_dir>.tmp-xxxx`` and renamed when complete. ``options`` go to the
    format's exporter (GraspNet: ``camera``, ``depth``)."""
    from graspfactory.factory.store import open_dataset

    if fmt not in export_formats():
        raise ValueError(f"export format: got {fmt!r}; allowed: {', '.join(export_formats())}")
    ds = open_dataset(str(dataset))
    records = (ds[i] for i in range(len(ds)))
    conv = (ds.spec_dict or {}).get("converter") or {}
    if fmt in ("vgn", "graspnet"):  # TCP / fingertip offsets come from the gripper the labels were made with
        options.setdefault("gripper", (ds.spec_dict or {}).get("gripper"))
    info: dict[str, Any] = {"format": fmt, "scenes": len(ds)}
    with atomic_dir(Path(out_dir), overwrite=overwrite) as tmp:
        info.update(export_records(fmt, records, tmp, converted_from=conv, **options))
        # keep what the exporter wrote there (GraspNet: the row rule, fingertip offset, width clearance the
        # importer undoes) and add the provenance
        prev = tmp / "graspfactory_export.json"
        kept = json.loads(prev.read_text()) if prev.is_file() else {}
        note = {**kept, "exported_by": "graspfactory", "format": fmt, "dataset": str(dataset), "spec_hash": ds.spec_hash,
                "converted_from": conv or None, "terms": licence_of(conv.get("format")),
                **{k: v for k, v in info.items() if k != "format"}}
        (tmp / "graspfactory_export.json").write_text(json.dumps(note, indent=2, default=str))
    return info


# ------------------------------------------------------------------------------------------- exporters


def _export_vgn(records: Iterable[SceneRecord], out: Path, *, converted_from: Mapping[str, Any],
                rows: str = "point", gripper: GripperSpec | str | Mapping[str, Any] | None = None) -> dict[str, Any]:
    return vgn.export_vgn(records, out, rows=rows, gripper=gripper)  # gripper: the dataset's (export_dataset)


def _export_graspnet(records: Iterable[SceneRecord], out: Path, *, converted_from: Mapping[str, Any],
                     camera: str = "realsense", depth: float | None = None,
                     gripper: GripperSpec | str | Mapping[str, Any] | None = None, dense_labels: bool = False, dense_voxel: float = 0.005,
                     progress: bool = True, graspnet_rule: bool = True) -> dict[str, Any]:
    """Scene ids of data converted from GraspNet are kept; other datasets are numbered from 0. ``gripper``: the
    dataset's (its fingertip offset places GraspNet's fingertips; None = the Franka preset). ``dense_labels``:
    also GraspNet's dense ``grasp_label`` / ``collision_label`` files (``labelers.dense``, points every
    ``dense_voxel`` m)."""
    dense_config = None
    if dense_labels:
        from graspfactory.labelers.dense import DenseConfig

        dense_config = DenseConfig(voxel=float(dense_voxel))
    ids = converted_from.get("scene_ids") if converted_from.get("format") == "graspnet" else None
    return dict(graspnet.export_graspnet(records, out, camera=camera, depth=depth, scene_ids=ids,
                                         gripper=vgn.gripper_spec(gripper), dense_labels=dense_labels,
                                         dense_config=dense_config, progress=progress,
                                         graspnet_rule=graspnet_rule))


def _export_contact_graspnet(records: Iterable[SceneRecord], out: Path, *,
                             converted_from: Mapping[str, Any]) -> dict[str, Any]:
    return {"files": len(contact_graspnet.export_contact_graspnet(records, out))}


def _export_acronym(records: Iterable[SceneRecord], out: Path, *, converted_from: Mapping[str, Any]) -> dict[str, Any]:
    return {"files": len(acronym.export_acronym(records, out))}


# ------------------------------------------------------------------------------------------- the formats

_ROOT = Option(("--root",), {"required": True, "type": Path})
_SEED = Option(("--seed",), {"type": int, "default": 0})
_CAMERA = Option(("--camera",), {"choices": graspnet.CAMERAS, "default": "realsense"})
_BAD_MESH_CHOICES = {"choices": ("error", "hull"), "default": "error"}
_FUSE_HELP = "scene-spec YAML whose tsdf/cloud settings fuse the views into a TSDF and clouds (default: none)"

# Each format's ``licence`` is the terms of its public data (docs/CONVERTERS.md), written next to exports of
# data converted from it.
FORMATS.add("acronym", Format(
    licence="ACRONYM data: CC BY-NC 4.0 (non-commercial); meshes from ShapeNetSem under its own terms",
    importer=convert_acronym, exporter=_export_acronym,
    import_help="ACRONYM per-object grasp files (.h5) + meshes", export_help="one .h5 per object + meshes",
    import_options=(
        Option(("--grasps",), {"required": True, "type": Path, "help": "folder of <Category>_<id>_<scale>.h5 files"},
               param="grasps_dir"),
        Option(("--meshes",), {"required": True, "type": Path,
                               "help": "folder holding meshes/<Category>/<id>.obj (or the meshes themselves)"},
               param="meshes_dir"),
        Option(("--scenes",), {"type": int, "default": None,
                               "help": "compose this many tabletop scenes (default: an object-level dataset)"}),
        Option(("--objects-per-scene",), {"type": range_pair, "default": (5, 10), "metavar": "LO-HI"}),
        _SEED,
        Option(("--layout-spec",), {"type": Path, "default": None,
                                    "help": "scene-spec YAML whose layout/workspace lay out and settle the scenes "
                                            "(default: geometric placement)"}),
        Option(("--no-contacts",), {"action": "store_true",
                                    "help": "skip the pad ray casts (width = 0.08, contacts unknown)"},
               param="contacts", negate=True),
        Option(("--bad-mesh",), {**_BAD_MESH_CHOICES,
                                 "help": "a mesh that is not watertight after repair: fail, or use its convex hull"}),
    )))
FORMATS.add("graspnet", Format(
    licence="GraspNet-1Billion (and SuctionNet) data: non-commercial use only",
    importer=convert_graspnet, exporter=_export_graspnet,
    import_help="GraspNet-1Billion scenes, grasp labels and SuctionNet labels",
    export_help="scene folders and 17-float grasp arrays as graspnetAPI reads them",
    import_options=(
        _ROOT,
        Option(("--scenes",), {"type": id_list, "default": None,
                               "help": "scene ids, e.g. 100-129 or 0,3,5-9 (default: all)"}),
        _CAMERA,
        Option(("--views",), {"type": id_list, "default": None, "help": "annotation ids, e.g. 0-255 (default: all)"}),
        Option(("--fric-max",), {"type": float, "default": 0.4,
                                 "help": "μ threshold of a positive grasp (graspnetAPI default 0.4)"}),
        Option(("--keep",), {"choices": ("positive", "valid"), "default": "positive",
                             "help": "positive: 0 < μ <= fric-max and collision-free (like loadGrasp); "
                                     "valid: every μ > 0 cell"}),
        Option(("--grasp-source",), {"choices": ("auto", "labels", "arrays", "none"), "default": "auto"}),
        Option(("--max-grasps-per-object",), {"type": int, "default": None}),
        Option(("--no-suction",), {"action": "store_true"}, param="suction", negate=True),
        _SEED,
        Option(("--bad-mesh",), _BAD_MESH_CHOICES),
        Option(("--fuse-spec",), {"type": Path, "default": None, "help": _FUSE_HELP}),
    ),
    export_options=(
        _CAMERA,
        Option(("--depth",), {"type": float, "default": None,
                              "help": "graspnetAPI depth written for every grasp (m; default: the gripper's finger "
                                      "length - 0.02, so GraspNet's finger boxes span the fingers: Franka 0.03)"}),
        Option(("--dense-labels",), {"action": "store_true", "default": argparse.SUPPRESS,
                                     "help": "also write GraspNet's dense labels: grasp_label/III_labels.npz per model "
                                             "(points x 300 views x 12 angles x 4 depths: offsets, self collision, "
                                             "min mu) and collision_label/scene_XXXX/collision_labels.npz per scene "
                                             "(minutes per object)"}),
        Option(("--dense-voxel",), {"type": float, "default": argparse.SUPPRESS,
                                    "help": "grid of the dense labels' points on each model, m (default 0.005)"}),
        Option(("--quiet",), {"action": "store_true", "default": argparse.SUPPRESS,
                              "help": "no progress bar for the dense labels"}, param="progress", negate=True),
        Option(("--no-graspnet-rule",), {"action": "store_true", "default": argparse.SUPPRESS,
                                         "help": "store our labels' min mu and keep every successful row, instead "
                                                 "of GraspNet's own rule (default: each row judged as graspnetAPI "
                                                 "judges it; its mu stored, rows it calls wrong left out)"},
               param="graspnet_rule", negate=True),
    )))
FORMATS.add("vgn", Format(
    licence="VGN / GIGA data archives: no stated licence (code BSD-3-Clause / MIT)",
    importer=convert_vgn, exporter=_export_vgn,
    import_help="VGN / GIGA raw data (setup.json, grasps.csv, scenes/*.npz)",
    export_help="grasps.csv + scenes/*.npz + setup.json as VGN's vgn.io reads them",
    export_options=(
        Option(("--rows",), {"choices": list(vgn.ROW_MODES), "default": "point",
                             "help": "point: VGN's one row per sampled point (widest run of successful yaws; "
                                     "default); all: every stored row"}),
    ),
    import_options=(
        _ROOT,
        Option(("--fuse-spec",), {"type": Path, "default": None,
                                  "help": "scene-spec YAML for the TSDF and clouds, e.g. scene_specs/vgn-pile.yaml "
                                          "(default: none)"}),
    )))
FORMATS.add("contact-graspnet", Format(
    licence="Contact-GraspNet scenes: derived from ACRONYM (CC BY-NC 4.0); CGN code NVIDIA non-commercial",
    importer=convert_contact_graspnet, exporter=_export_contact_graspnet,
    import_help="Contact-GraspNet scene_contacts/*.npz + meshes", export_help="scene_contacts/*.npz + meshes",
    import_options=(_ROOT, Option(("--meshes",), {"required": True, "type": Path}, param="meshes_dir"))))
