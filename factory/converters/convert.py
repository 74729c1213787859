"""Whole conversions: a public dataset folder → a graspfactory dataset, and a dataset → a public layout.

Every function here writes aside and commits at the end: a failed run leaves nothing half-written and an
existing output untouched (``overwrite`` replaces it only once the new output is complete).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from factory.converters import acronym, contact_graspnet, frames, graspnet, vgn
from factory.converters._common import atomic_dir, unique_assets
from factory.converters._store import converter_spec, write_converted

log = logging.getLogger(__name__)

EXPORT_FORMATS = ("vgn", "graspnet", "contact-graspnet", "acronym")
IMPORT_FORMATS = ("acronym", "graspnet", "vgn", "contact-graspnet")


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
                     command: Sequence[str] | None = None) -> dict[str, Any]:
    """GraspNet-1Billion (+ SuctionNet labels) → one scene per (scene, camera); streamed shard by shard."""
    root = Path(root)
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
                                       "max_grasps_per_object": max_grasps_per_object, "suction": suction},
                          len(scene_list), shard_size, seed)
    records = graspnet.import_graspnet(root, scenes=scene_list, camera=camera, views=views, fric_max=fric_max, keep=keep,
                                       grasp_source=grasp_source, max_grasps_per_object=max_grasps_per_object,
                                       suction=suction, seed=seed, models=models)
    return write_converted(out, records, library=[models[i][0] for i in ids], num_scenes=len(scene_list),
                           spec_dict=spec, overwrite=overwrite, shard_size=shard_size, command=command)


def convert_vgn(root: Path, out: str | Path, *, overwrite: bool = False, shard_size: int = 64,
                command: Sequence[str] | None = None) -> dict[str, Any]:
    """VGN / GIGA raw data → one scene per ``scenes/*.npz``."""
    records = vgn.import_vgn(Path(root))
    files = sorted(p.stem for p in (Path(root) / "scenes").glob("*.npz"))
    spec = converter_spec("vgn", {"root": Path(root).resolve(), "scene_ids": files}, len(records), shard_size)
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
    return info
