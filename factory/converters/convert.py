"""Whole conversions: a public dataset folder → a graspfactory dataset, and a dataset → a public layout.

Every function here writes aside and commits at the end: a failed run leaves nothing half-written and an
existing output untouched (``overwrite`` replaces it only once the new output is complete).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from factory.converters import acronym, contact_graspnet, frames, graspnet, vgn
from factory.converters._common import atomic_dir, unique_assets
from factory.converters._store import converter_spec, write_converted
from factory.payloads import SceneRecord

log = logging.getLogger(__name__)

EXPORT_FORMATS = ("vgn", "graspnet", "contact-graspnet", "acronym")

#: Terms of the public datasets (docs/CONVERTERS.md), written next to exports of data converted from them.
LICENCES = {
    "acronym": "ACRONYM data: CC BY-NC 4.0 (non-commercial); meshes from ShapeNetSem under its own terms",
    "graspnet": "GraspNet-1Billion (and SuctionNet) data: non-commercial use only",
    "vgn": "VGN / GIGA data archives: no stated licence (code BSD-3-Clause / MIT)",
    "contact-graspnet": "Contact-GraspNet scenes: derived from ACRONYM (CC BY-NC 4.0); CGN code NVIDIA non-commercial",
}
IMPORT_FORMATS = ("acronym", "graspnet", "vgn", "contact-graspnet")


def _load_spec(path: Path | None):  # noqa: ANN202
    if path is None:
        return None
    from factory.spec import load_spec

    return load_spec(path)


def fused(records: Iterable[SceneRecord], spec) -> Iterator[SceneRecord]:  # noqa: ANN001
    """Records with the TSDF and clouds computed by the factory's fusion stage (``factory.fusion.fuse``) from
    their depth views, using ``spec``'s ``tsdf`` / ``cloud`` settings (e.g. ``scene_specs/vgn-pile.yaml`` for
    VGN data: 40³ over the 0.3 m task cube). Records without views pass through unchanged."""
    import dataclasses

    from factory.fusion import fuse

    for r in records:
        if r.views.num_views:
            grid, cloud, per_view = fuse(spec, r.scene, r.views)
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
        from factory.spec import load_spec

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
                   camera: str = "realsense", depth: float = frames.GN_DEFAULT_DEPTH) -> dict[str, Any]:
    """A graspfactory dataset → ``out_dir`` in format ``fmt`` (one of :data:`EXPORT_FORMATS`), written aside
    as ``<out_dir>.tmp-xxxx`` and renamed when complete."""
    from factory.store import open_dataset

    if fmt not in EXPORT_FORMATS:
        raise ValueError(f"export format: got {fmt!r}; allowed: {', '.join(EXPORT_FORMATS)}")
    ds = open_dataset(str(dataset))
    records = (ds[i] for i in range(len(ds)))
    conv = (ds.spec_dict or {}).get("converter") or {}
    info: dict[str, Any] = {"format": fmt, "scenes": len(ds)}
    with atomic_dir(Path(out_dir), overwrite=overwrite) as tmp:
        if fmt == "vgn":
            vgn.export_vgn(records, tmp)
        elif fmt == "graspnet":
            ids = conv.get("scene_ids") if conv.get("format") == "graspnet" else None
            info.update(graspnet.export_graspnet(records, tmp, camera=camera, depth=depth, scene_ids=ids))
        elif fmt == "contact-graspnet":
            info["files"] = len(contact_graspnet.export_contact_graspnet(records, tmp))
        else:
            info["files"] = len(acronym.export_acronym(records, tmp))
        note = {"exported_by": "graspfactory", "format": fmt, "dataset": str(dataset), "spec_hash": ds.spec_hash,
                "converted_from": conv or None, "terms": LICENCES.get(conv.get("format", ""), "made by graspfactory"),
                **{k: v for k, v in info.items() if k != "format"}}
        (tmp / "graspfactory_export.json").write_text(json.dumps(note, indent=2, default=str))
    return info
