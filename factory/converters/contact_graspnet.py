"""Contact-GraspNet ``scene_contacts/*.npz`` (``tools/create_table_top_scenes.py`` output), in and out.

Keys (``contact_graspnet/data.py: load_scene_contacts`` reads the first five with ``allow_pickle=False``)::

    grasp_transforms      (N, 4, 4) float64  successful, collision-free Panda hand poses, scene/table frame
    scene_contact_points  (N, 2, 3) float64  the two finger contacts of each grasp, scene frame
    obj_paths             (M,) str           meshes/<Category>/<id>.obj, relative to the ACRONYM root
    obj_scales            (M,) float64       scale applied to the mesh file
    obj_transforms        (M, 4, 4) float64  pose of the *vertex-mean-centred*, scaled mesh
    obj_grasp_idcs        (M,) int64         cumulative end index of each object's grasps along N

Frames: the CGN table is a 1.0 × 1.2 × 0.6 box at the identity pose, top at z = 0.3; its support region is
0.6 × 0.6. Our world puts the table top at z = 0 and the workspace corner at the origin:
``T_world_cgn = translate(0.3, 0.3, -0.3)``. Grasps: ``T_ours = T_panda · Tz(0.1034)``; width = contact distance.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from graspfactory.factory.converters import dataset_frames
from graspfactory.factory.converters.acronym import resolve_mesh
from graspfactory.factory.converters.checked_io import ConversionError, npz_field, open_npz
from graspfactory.factory.converters.meshes import AssetNames, load_mesh, make_asset, write_obj
from graspfactory.factory.converters.records import grasp_table, make_record
from graspfactory.factory.core.frames import grasp_poses, invert_transform, translate
from graspfactory.factory.core.payloads import GraspOutcome, ObjectAsset, SceneRecord, SceneState

log = logging.getLogger(__name__)

#: CGN scene frame → our world frame.
T_WORLD_CGN = translate([0.3, 0.3, -0.3])
CGN_TABLE_SIZE = np.array([1.0, 1.2])
CGN_SUPPORT = 0.6


def scene_files(root: Path) -> list[Path]:
    """``root/scene_contacts/*.npz`` (or ``root/*.npz`` when root is that folder), sorted by name."""
    root = Path(root)
    d = root / "scene_contacts" if (root / "scene_contacts").is_dir() else root
    files = sorted(d.glob("*.npz"))
    if not files:
        raise ConversionError(root, "scene_contacts", "no *.npz scene files found")
    return files


def import_contact_graspnet(root: Path, meshes_dir: Path) -> list[SceneRecord]:
    """Scene-contact files → one record per file (sorted; the last 1000 form CGN's test split).

    Objects: the mesh ``obj_paths[k]`` (resolved under ``meshes_dir``) × ``obj_scales[k]``, centred on its vertex
    mean; ``T_world_obj = T_world_cgn · obj_transforms[k] · translate(com of the centred mesh)``. Grasps: all
    ``success`` and not ``collision`` (CGN keeps only those), physics SUCCESS (ACRONYM's flex label), contacts
    from ``scene_contact_points``, width = contact distance.
    """
    meshes_dir = Path(meshes_dir)
    cache: dict[tuple[str, float], tuple[ObjectAsset, np.ndarray]] = {}
    records = []
    for i, p in enumerate(scene_files(root)):
        with open_npz(p) as z:
            G = npz_field(p, z, "grasp_transforms", shape=(None, 4, 4), kind="n", finite=True)
            C = npz_field(p, z, "scene_contact_points", shape=(len(G), 2, 3), kind="n")
            paths = npz_field(p, z, "obj_paths", shape=(None,), kind="U")
            M = len(paths)
            scales = npz_field(p, z, "obj_scales", shape=(M,), kind="n", finite=True)
            OT = npz_field(p, z, "obj_transforms", shape=(M, 4, 4), kind="n", finite=True)
            idcs = npz_field(p, z, "obj_grasp_idcs", shape=(M,), kind="i") if "obj_grasp_idcs" in z else None
        if idcs is not None and (np.any(np.diff(idcs) < 0) or (M and idcs[-1] != len(G)) or np.any(idcs < 0)):
            raise ConversionError(p, "obj_grasp_idcs", f"expected non-decreasing cumulative ends up to {len(G)}, got {idcs.tolist()}")
        assets, T_world_obj = [], []
        for k in range(M):
            key = (str(paths[k]), float(scales[k]))
            if key not in cache:
                mp = resolve_mesh(key[0], meshes_dir)
                if mp is None:
                    raise ConversionError(p, f"obj_paths[{k}]", f"mesh {key[0]!r} not found under {meshes_dir}")
                v, f = load_mesh(mp, field=f"obj_paths[{k}]")
                v = v * key[1]
                mean = v.mean(axis=0)
                stem = Path(key[0]).with_suffix("").as_posix().removeprefix("meshes/")
                a, com = make_asset(f"cgn/{stem}_{key[1]:g}", "contact_graspnet", v - mean, f, scale=key[1], file=mp)
                cache[key] = (a, com)
            a, com = cache[key]
            assets.append(a)
            T_world_obj.append(T_WORLD_CGN @ OT[k] @ translate(com))
        obj_index = np.full(len(G), -1, np.int16)
        if idcs is not None:
            starts = np.concatenate([[0], idcs[:-1]])
            for k in range(M):
                obj_index[starts[k]:idcs[k]] = k
        T = dataset_frames.panda_to_ours(T_WORLD_CGN[None] @ G)
        cts = np.asarray(C, np.float64) + T_WORLD_CGN[:3, 3]
        width = np.linalg.norm(cts[:, 0] - cts[:, 1], axis=1) if len(G) else np.zeros(0)
        grasps = grasp_table(T, width, obj_index, success=np.ones(len(G), bool), physics=int(GraspOutcome.SUCCESS),
                             contacts=cts.astype(np.float32))
        state = SceneState(assets=tuple(assets), T_world_obj=np.array(T_world_obj).reshape(-1, 4, 4),
                           workspace_min=np.array([0.0, 0.0, -0.05]),
                           workspace_max=np.array([CGN_SUPPORT, CGN_SUPPORT, CGN_SUPPORT - 0.05]),
                           table_size=CGN_TABLE_SIZE.copy())
        records.append(make_record(i, state, grasps=grasps))
    return records


def export_contact_graspnet(records: Iterable[SceneRecord], out_dir: Path) -> list[Path]:
    """Write ``scene_contacts/<index:06d>.npz`` per record and ``meshes/<source>/<name>.obj`` per asset.

    Kept grasps: ``success and not collision`` with an object (CGN stores only positives), grouped by object.
    Frame: ``T_cgn_world = T_world_cgn⁻¹`` after moving the workspace centre to (0.3, 0.3). Contacts: ours where
    known, else the pad centres ``c ∓ (w/2)·x``. Meshes are written in our object frame, so ``obj_scales`` = 1
    and ``obj_transforms = T_cgn_world · T_world_obj · translate(vertex mean)``.
    """
    out_dir = Path(out_dir)
    names = AssetNames()
    written = []
    (out_dir / "scene_contacts").mkdir(parents=True, exist_ok=True)
    for r in records:
        st = r.scene
        rel = []
        for a in st.assets:
            _, name, new = names.add(a)
            rel.append(f"meshes/{name}.obj")
            if new:
                write_obj(out_dir / rel[-1], a.vertices, a.faces)
        centre = (st.workspace_min[:2] + st.workspace_max[:2]) / 2
        T_cgn_world = invert_transform(translate([centre[0], centre[1], -0.3]))
        g = r.labels.grasps
        keep = g.success & ~g.collision & (g.object_index >= 0)
        if np.any(g.success & ~g.collision & (g.object_index < 0)):
            log.warning("export contact-graspnet: record %d: grasps without an object are not written", r.index)
        idx = np.nonzero(keep)[0]
        idx = idx[np.argsort(g.object_index[idx], kind="stable")]
        T = grasp_poses(g.take(idx))
        cts = g.contacts[idx].astype(np.float64)
        fallback = T[:, None, :3, 3] + np.array([-0.5, 0.5])[None, :, None] * (g.width[idx, None, None] * T[:, None, :3, 0])
        bad = ~np.all(np.isfinite(cts), axis=(1, 2))
        cts[bad] = fallback[bad]
        ends = np.searchsorted(g.object_index[idx], np.arange(len(st.assets)), side="right")
        obj_T = [T_cgn_world @ st.T_world_obj[k] @ translate(a.vertices.mean(axis=0)) for k, a in enumerate(st.assets)]
        p = out_dir / "scene_contacts" / f"{r.index:06d}.npz"
        np.savez(
            p,
            grasp_transforms=dataset_frames.ours_to_panda(T_cgn_world[None] @ T).astype(np.float64),
            scene_contact_points=(cts + T_cgn_world[:3, 3]).astype(np.float64),
            obj_paths=np.array(rel, dtype=str).reshape(-1),
            obj_scales=np.ones(len(st.assets), np.float64),
            obj_transforms=np.array(obj_T, np.float64).reshape(-1, 4, 4),
            obj_grasp_idcs=np.asarray(ends, np.int64),
        )
        written.append(p)
    return written
