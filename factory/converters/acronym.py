"""ACRONYM (NVlabs/acronym) per-object grasp files, in and out.

File ``grasps/<Category>_<id>_<scale>.h5`` (see ``docs/CONVERTERS.md``)::

    grasps/transforms                         (N, 4, 4) float64  Panda hand poses in the *scaled* mesh frame
    grasps/qualities/flex/object_in_gripper   (N,) int64         1 = held after the FleX shake (the label)
    gripper/type b'panda'   gripper/configuration (1,) 0.04
    object/file  bytes, mesh path relative to the dataset root (meshes/<Category>/<id>.obj)
    object/scale, mass, density, volume, friction  () float64;  object/com (3,);  object/inertia (3, 3)

Import gives an object-level dataset (one record per object: the object at the identity pose, its grasps in
our frame, ``T_ours = T_panda @ Tz(0.1034)``) and, on request, tabletop scenes composed from those objects
with their grasps carried in and re-checked for collision (as Contact-GraspNet built its training scenes).
Export writes one ``.h5`` per object in that layout, plus the mesh it references.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from graspfactory.factory.converters import dataset_frames
from graspfactory.factory.converters.checked_io import ConversionError, check_array
from graspfactory.factory.converters.meshes import AssetNames, load_mesh, make_asset, write_obj
from graspfactory.factory.converters.records import grasp_table, make_record
from graspfactory.factory.core.frames import grasp_poses, invert_transform, translate
from graspfactory.factory.core.payloads import GraspOutcome, GraspTable, ObjectAsset, SceneRecord, SceneState
from graspfactory.factory.core.rng import scene_rng

if TYPE_CHECKING:
    from graspfactory.factory.spec.schema import SceneSpec

log = logging.getLogger(__name__)

H5_TRANSFORMS = "grasps/transforms"
H5_SUCCESS = "grasps/qualities/flex/object_in_gripper"


@dataclass(frozen=True, eq=False)
class AcronymObject:
    """The content of one ACRONYM grasp file.

    T_mesh_hand : (N, 4, 4) float64, Panda hand poses in the scaled mesh frame (m).
    success : (N,) bool, ``object_in_gripper``.  mesh_file : str, relative to the dataset root.
    scale : float (mesh file units → m).  com : (3,) m scaled mesh frame or None; inertia (3, 3) kg·m² or None.
    """

    path: Path
    T_mesh_hand: np.ndarray
    success: np.ndarray
    mesh_file: str
    scale: float
    mass: float | None = None
    density: float | None = None
    volume: float | None = None
    friction: float = 1.0
    com: np.ndarray | None = None
    inertia: np.ndarray | None = None


def read_acronym_h5(path: Path) -> AcronymObject:
    """Read and check one ACRONYM grasp file. Raises ConversionError naming the file and the HDF5 path."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise ConversionError(path, "", "file not found")
    try:
        fh = h5py.File(path, "r")
    except Exception as e:
        raise ConversionError(path, "", f"not a readable HDF5 file ({type(e).__name__}: {e})") from None

    def get(key: str, required: bool = True):  # noqa: ANN202
        if key not in fh:
            if required:
                raise ConversionError(path, key, "missing")
            return None
        try:
            return fh[key][()]
        except Exception as e:
            raise ConversionError(path, key, f"unreadable ({type(e).__name__}: {e})") from None

    with fh:
        T = check_array(path, H5_TRANSFORMS, get(H5_TRANSFORMS), shape=(None, 4, 4), kind="n", finite=True)
        ok = check_array(path, H5_SUCCESS, get(H5_SUCCESS), shape=(len(T),), kind="n")
        mesh_file = get("object/file")
        if isinstance(mesh_file, np.ndarray):
            mesh_file = mesh_file.reshape(-1)[0] if mesh_file.size else b""
        if isinstance(mesh_file, bytes):
            mesh_file = mesh_file.decode("utf-8")
        if not isinstance(mesh_file, str) or not mesh_file:
            raise ConversionError(path, "object/file", f"expected a mesh path string, got {mesh_file!r}")
        scale = float(check_array(path, "object/scale", get("object/scale"), kind="n").reshape(-1)[0])
        if not scale > 0:
            raise ConversionError(path, "object/scale", f"must be > 0, got {scale}")

        def opt_scalar(key: str) -> float | None:
            v = get(key, required=False)
            return None if v is None else float(check_array(path, key, v, kind="n").reshape(-1)[0])

        com = get("object/com", required=False)
        inertia = get("object/inertia", required=False)
        return AcronymObject(
            path=path, T_mesh_hand=np.asarray(T, np.float64), success=np.asarray(ok) != 0, mesh_file=mesh_file,
            scale=scale, mass=opt_scalar("object/mass"), density=opt_scalar("object/density"),
            volume=opt_scalar("object/volume"), friction=opt_scalar("object/friction") or 1.0,
            com=None if com is None else check_array(path, "object/com", com, shape=(3,), kind="n", finite=True),
            inertia=None if inertia is None else check_array(path, "object/inertia", inertia, shape=(3, 3), kind="n"),
        )


def read_acronym_json(path: Path) -> AcronymObject:
    """The JSON variant of a grasp file (``acronym_tools.load_grasps``): ``transforms``,
    ``quality_flex_object_in_gripper``, ``object`` (mesh path), ``object_scale``."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConversionError(path, "", "file not found") from None
    except Exception as e:
        raise ConversionError(path, "", f"not valid JSON ({e})") from None
    for key in ("transforms", "quality_flex_object_in_gripper", "object", "object_scale"):
        if key not in d:
            raise ConversionError(path, key, "missing")
    T = check_array(path, "transforms", np.asarray(d["transforms"], dtype=np.float64), shape=(None, 4, 4), finite=True)
    ok = check_array(path, "quality_flex_object_in_gripper", np.asarray(d["quality_flex_object_in_gripper"]),
                     shape=(len(T),), kind="n")
    if not isinstance(d["object"], str) or not d["object"]:
        raise ConversionError(path, "object", f"expected a mesh path string, got {d['object']!r}")
    scale = float(d["object_scale"])
    if not scale > 0:
        raise ConversionError(path, "object_scale", f"must be > 0, got {scale}")
    return AcronymObject(path=path, T_mesh_hand=T, success=ok != 0, mesh_file=d["object"], scale=scale)


def write_acronym_h5(path: Path, obj: AcronymObject) -> None:
    """Write one grasp file in ACRONYM's layout (dtypes as in the released files)."""
    import h5py

    path.parent.mkdir(parents=True, exist_ok=True)
    n = len(obj.T_mesh_hand)
    with h5py.File(path, "w") as fh:
        fh.create_dataset(H5_TRANSFORMS, data=np.asarray(obj.T_mesh_hand, np.float64).reshape(n, 4, 4))
        fh.create_dataset(H5_SUCCESS, data=np.asarray(obj.success, np.int64))
        fh["gripper/type"] = np.bytes_(b"panda")
        fh["gripper/configuration"] = np.array([dataset_frames.PANDA_MAX_WIDTH / 2])
        fh["object/file"] = np.bytes_(obj.mesh_file.encode("utf-8"))
        fh["object/scale"] = np.float64(obj.scale)
        for key in ("mass", "density", "volume", "friction"):
            v = getattr(obj, key)
            if v is not None:
                fh[f"object/{key}"] = np.float64(v)
        if obj.com is not None:
            fh["object/com"] = np.asarray(obj.com, np.float64)
        if obj.inertia is not None:
            fh["object/inertia"] = np.asarray(obj.inertia, np.float64)


# --------------------------------------------------------------------------------------------- mesh side


def resolve_mesh(mesh_file: str, meshes_dir: Path) -> Path | None:
    """Find ``object/file`` (``meshes/<Cat>/<id>.obj``) under ``meshes_dir`` (the dataset root or the meshes folder)."""
    rel = Path(mesh_file)
    cands = [meshes_dir / rel]
    if rel.parts and rel.parts[0] == "meshes":
        cands.append(meshes_dir.joinpath(*rel.parts[1:]))
    cands.append(meshes_dir / rel.name)
    return next((c for c in cands if c.is_file()), None)


def pad_contacts(asset: ObjectAsset, T_obj_grasp: np.ndarray, max_width: float = dataset_frames.PANDA_MAX_WIDTH
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Contacts by casting one ray from each open pad toward the other (Contact-GraspNet's labelling rays).

    T_obj_grasp : (N, 4, 4) our grasp frame in the object frame. Returns contacts (N, 2, 3) float32 (object
    frame, NaN where a ray misses within ``max_width``) and width (N,) float32 = contact distance, or
    ``max_width`` where a ray misses.
    """
    import trimesh

    n = len(T_obj_grasp)
    contacts = np.full((n, 2, 3), np.nan, np.float32)
    width = np.full(n, max_width, np.float32)
    if n == 0:
        return contacts, width
    mesh = trimesh.Trimesh(asset.vertices, asset.faces, process=False)
    x = T_obj_grasp[:, :3, 0]
    c = T_obj_grasp[:, :3, 3]
    hits = []
    for sign in (-1.0, 1.0):  # pad at sign * w/2 along x, ray toward the other pad
        origins = c + sign * (max_width / 2) * x
        dirs = -sign * x
        locs, idx_ray, _ = mesh.ray.intersects_location(origins, dirs, multiple_hits=False)
        h = np.full((n, 3), np.nan)
        if len(idx_ray):
            d = np.einsum("ij,ij->i", locs - origins[idx_ray], dirs[idx_ray])
            keep = (d >= 0) & (d <= max_width)
            h[idx_ray[keep]] = locs[keep]
        hits.append(h)
    both = np.all(np.isfinite(hits[0]), axis=1) & np.all(np.isfinite(hits[1]), axis=1)
    contacts[both, 0] = hits[0][both]
    contacts[both, 1] = hits[1][both]
    width[both] = np.linalg.norm(hits[0][both] - hits[1][both], axis=1)
    return contacts, width


def object_to_asset_and_grasps(obj: AcronymObject, meshes_dir: Path, *, contacts: bool = True,
                               split: str = "train", bad_mesh: str = "error") -> tuple[ObjectAsset, GraspTable]:
    """One ACRONYM object → (ObjectAsset in our object frame, GraspTable in that object frame)."""
    mesh_path = resolve_mesh(obj.mesh_file, meshes_dir)
    if mesh_path is None:
        raise ConversionError(obj.path, "object/file", f"mesh {obj.mesh_file!r} not found under {meshes_dir}")
    v, f = load_mesh(mesh_path, field="object/file")
    asset_id = "acronym/" + obj.path.stem
    asset, com = make_asset(asset_id, "acronym", v * obj.scale, f, scale=obj.scale, density=obj.density,
                            mass=obj.mass, com=obj.com, inertia=obj.inertia, friction=obj.friction, split=split,
                            file=mesh_path, field="object/file", bad_mesh=bad_mesh)
    T_obj_grasp = dataset_frames.panda_to_ours(translate(-com) @ obj.T_mesh_hand)
    if contacts:
        cts, width = pad_contacts(asset, T_obj_grasp)
    else:
        cts, width = None, np.full(len(T_obj_grasp), dataset_frames.PANDA_MAX_WIDTH, np.float32)
    physics = np.where(obj.success, int(GraspOutcome.SUCCESS), int(GraspOutcome.FAILED)).astype(np.uint8)
    g = grasp_table(T_obj_grasp, width, 0, success=obj.success, physics=physics, contacts=cts)
    return asset, g


def _splits(grasps_dir: Path) -> dict[str, str]:
    """``splits/<Category>.json`` (train / test lists of grasp-file names ending .json) → {h5 stem: split}."""
    out: dict[str, str] = {}
    for d in (grasps_dir.parent / "splits", grasps_dir / "splits"):
        for p in sorted(d.glob("*.json")) if d.is_dir() else []:
            try:
                data = json.loads(p.read_text())
            except Exception as e:
                raise ConversionError(p, "", f"not valid JSON ({e})") from None
            for split in ("train", "test"):
                for name in data.get(split, []):
                    out[Path(str(name)).stem] = split
    return out


def read_acronym(grasps_dir: Path, meshes_dir: Path, *, contacts: bool = True, bad_mesh: str = "error"
                 ) -> tuple[list[ObjectAsset], list[GraspTable]]:
    """All ``*.h5`` (and JSON-variant ``*.json``) in ``grasps_dir``, sorted by name → assets and their
    object-frame grasp tables (same order)."""
    grasps_dir, meshes_dir = Path(grasps_dir), Path(meshes_dir)
    files = sorted([*grasps_dir.glob("*.h5"), *grasps_dir.glob("*.json")], key=lambda p: p.name)
    if not files:
        raise ConversionError(grasps_dir, "", "no *.h5 (or *.json) grasp files found")
    splits = _splits(grasps_dir)
    assets, tables = [], []
    for p in files:
        obj = read_acronym_h5(p) if p.suffix == ".h5" else read_acronym_json(p)
        a, g = object_to_asset_and_grasps(obj, meshes_dir, contacts=contacts, split=splits.get(p.stem, "train"),
                                          bad_mesh=bad_mesh)
        assets.append(a)
        tables.append(g)
    return assets, tables


def object_records(assets: Sequence[ObjectAsset], tables: Sequence[GraspTable]) -> list[SceneRecord]:
    """Object-level records: one object at the identity pose (world = object frame), 0 views, no table."""
    out = []
    for i, (a, g) in enumerate(zip(assets, tables, strict=True)):
        lo, hi = a.vertices.min(0), a.vertices.max(0)
        pad = dataset_frames.PANDA_TIP_Z + 0.02
        state = SceneState(assets=(a,), T_world_obj=np.eye(4)[None], workspace_min=lo - pad, workspace_max=hi + pad,
                           table_size=np.zeros(2))
        out.append(make_record(i, state, grasps=g))
    return out


def import_acronym(grasps_dir: Path, meshes_dir: Path, *, contacts: bool = True) -> list[SceneRecord]:
    """ACRONYM folder → object-level SceneRecords (see :func:`object_records`)."""
    return object_records(*read_acronym(grasps_dir, meshes_dir, contacts=contacts))


# --------------------------------------------------------------------------------------------- export


def export_acronym(records: Iterable[SceneRecord], out_dir: Path) -> list[Path]:
    """One ``grasps/<source>_<name>_1.0.h5`` per object instance plus ``meshes/<source>/<name>.obj``.

    Grasps of all records are gathered per instance (``T_obj_grasp = T_world_obj⁻¹ · T_world_grasp``), written
    in the Panda frame; ``object_in_gripper`` = our ``success``. As in ACRONYM, whose 2,000 grasps per object are
    all free of collision with their object and each judged by a simulated grasp, only collision-free candidates
    are written: a colliding candidate (``collision``) was never tried, and writing it as a negative would make the
    stored success mostly say "collides" (logged: how many were left out). The mesh is written in our object frame
    (already in metres), so ``object/scale`` = 1 and ``object/com`` = (0, 0, 0). Grasps with object index −1
    are not written (logged). Instances of one asset at several scales get one file each (see AssetNames).
    """
    out_dir = Path(out_dir)
    names = AssetNames()
    per_asset: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
    dropped = colliding = 0
    for r in records:
        g = r.labels.grasps
        T = grasp_poses(g)
        for k, a in enumerate(r.scene.assets):
            i, _, _ = names.add(a)
            sel = (g.object_index == k) & ~np.asarray(g.collision, bool)
            colliding += int(np.sum((g.object_index == k) & np.asarray(g.collision, bool)))
            T_obj = invert_transform(r.scene.T_world_obj[k])[None] @ T[sel]
            per_asset.setdefault(i, []).append((T_obj, g.success[sel]))
        dropped += int(np.sum(g.object_index < 0))
    if dropped:
        log.warning("export acronym: %d grasps without an object (object_index -1) not written", dropped)
    if colliding:
        log.info("export acronym: %d colliding candidates not written (ACRONYM holds collision-free grasps)", colliding)
    written = []
    for i, parts in per_asset.items():
        a, name = names.assets[i], names.names[i]
        cat, nm = name.split("/", 1)
        mesh_rel = f"meshes/{cat}/{nm}.obj"
        write_obj(out_dir / mesh_rel, a.vertices, a.faces)
        T = np.concatenate([p[0] for p in parts])
        ok = np.concatenate([p[1] for p in parts])
        volume = a.mass / a.density if a.density > 0 else None
        obj = AcronymObject(path=Path(), T_mesh_hand=dataset_frames.ours_to_panda(T), success=ok, mesh_file=mesh_rel, scale=1.0,
                            mass=a.mass, density=a.density, volume=volume, friction=a.friction, com=np.zeros(3),
                            inertia=a.inertia)
        p = out_dir / "grasps" / f"{cat}_{nm}_1.0.h5"
        write_acronym_h5(p, obj)
        written.append(p)
    return written


# --------------------------------------------------------------------------------------------- clutter scenes


def _fcl_mesh(vertices: np.ndarray, faces: np.ndarray, T: np.ndarray):  # noqa: ANN202
    import fcl

    bvh = fcl.BVHModel()
    bvh.beginModel(len(vertices), len(faces))
    bvh.addSubModel(np.asarray(vertices, np.float64), np.asarray(faces, np.int32))
    bvh.endModel()
    return fcl.CollisionObject(bvh, fcl.Transform(T[:3, :3], T[:3, 3]))


def _collides(manager, obj) -> bool:  # noqa: ANN001
    import fcl

    data = fcl.CollisionData(request=fcl.CollisionRequest())
    manager.collide(obj, data, fcl.defaultCollisionCallback)
    return bool(data.result.is_collision)


def gripper_collisions(T_world_grasp: np.ndarray, width: np.ndarray, obstacles: list, gripper=None) -> np.ndarray:  # noqa: ANN001
    """(N,) bool: the open gripper's boxes (``labelers.gripper`` Franka preset, opened to ``max_opening``) at
    each grasp pose touch any of ``obstacles`` (fcl CollisionObjects). The pads open fully, as ACRONYM checks."""
    import fcl

    from graspfactory.labelers.gripper import preset

    gripper = gripper or preset("franka")
    n = len(T_world_grasp)
    out = np.zeros(n, bool)
    if n == 0 or not obstacles:
        return out
    manager = fcl.DynamicAABBTreeCollisionManager()
    manager.registerObjects(obstacles)
    manager.setup()
    boxes = gripper.boxes(gripper.max_opening)
    geoms = [(fcl.Box(*(2 * h)), c) for _, h, c in boxes]
    for i in range(n):
        R, t = T_world_grasp[i, :3, :3], T_world_grasp[i, :3, 3]
        for g, c in geoms:
            if _collides(manager, fcl.CollisionObject(g, fcl.Transform(R, t + R @ c))):
                out[i] = True
                break
    return out


def recheck_in_scene(state: SceneState, k: int, T_world_grasp: np.ndarray, *, lower_table: float = 0.02,
                     table_thickness: float = 0.05) -> np.ndarray:
    """(N,) bool: object k's grasps collide, open hand at the grasp pose, with the *other* objects of ``state``
    or with the table slab lowered by ``lower_table`` (Contact-GraspNet's filter).

    Uses the labelers' collision checker (``labelers.collision``: the Franka preset's convex parts against the
    objects' convex parts, numpy broad phase + python-fcl) when it is installed, else :func:`gripper_collisions`.
    """
    from graspfactory.labelers.gripper import preset

    n = len(T_world_grasp)
    if n == 0:
        return np.zeros(0, bool)
    gripper = preset("franka")
    keep = [j for j in range(len(state.assets)) if j != k]
    c = 0.5 * (np.asarray(state.workspace_min, float) + np.asarray(state.workspace_max, float))
    tc = np.array([c[0], c[1], -lower_table - table_thickness / 2])
    th = np.array([state.table_size[0] / 2, state.table_size[1] / 2, table_thickness / 2])
    pos, R = T_world_grasp[:, :3, 3], T_world_grasp[:, :3, :3]
    try:
        from graspfactory.labelers.collision import SceneCollider, swept_parts
        from graspfactory.labelers.scene import SceneGeometry
    except ImportError:
        import fcl

        obst = [_fcl_mesh(state.assets[j].vertices, state.assets[j].faces, state.T_world_obj[j]) for j in keep]
        obst.append(fcl.CollisionObject(fcl.Box(*(2 * th)), fcl.Transform(np.eye(3), tc)))
        return gripper_collisions(T_world_grasp, np.zeros(n), obst, gripper)
    others = dataclasses.replace(state, assets=tuple(state.assets[j] for j in keep),
                                 T_world_obj=np.asarray(state.T_world_obj)[keep].reshape(-1, 4, 4))
    parts = swept_parts(gripper, gripper.max_opening, 0.0)  # the hand's convex parts (Franka's own meshes)
    hit = SceneCollider(SceneGeometry(others)).check(pos, R, parts.half, parts.centre, table=False, parts=parts)
    # the lowered table: exact in z, AABB in x, y (as the labelers' own table test), per part from its vertices
    for v in parts.vertices:
        w = pos[:, None, :] + np.einsum("nij,vj->nvi", R, v)
        lo, hi = w.min(axis=1), w.max(axis=1)
        hit |= np.all((lo < tc + th) & (hi > tc - th), axis=-1)
    return hit


def _stable_pose(asset: ObjectAsset, rng: np.random.Generator) -> np.ndarray:
    """A resting pose on z = 0 (trimesh stable poses of the COM-centred mesh, sampled by probability), random yaw."""
    import trimesh

    mesh = trimesh.Trimesh(asset.vertices, asset.faces, process=False)
    try:
        Ts, probs = trimesh.poses.compute_stable_poses(mesh, center_mass=np.zeros(3), n_samples=1, threshold=0.0)
    except Exception:  # degenerate hulls
        Ts, probs = np.eye(4)[None], np.ones(1)
    if len(Ts) == 0:
        Ts, probs = np.eye(4)[None], np.ones(1)
    p = np.asarray(probs, np.float64)
    p = p / p.sum() if p.sum() > 0 else np.full(len(Ts), 1 / len(Ts))
    T = np.asarray(Ts[rng.choice(len(Ts), p=p)], np.float64)
    yaw = rng.uniform(0, 2 * np.pi)
    Rz = np.eye(4)
    Rz[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    T = Rz @ T
    z = (asset.vertices @ T[:3, :3].T)[:, 2].min()
    T[2, 3] = -z
    return T


def compose_scenes(assets: Sequence[ObjectAsset], tables: Sequence[GraspTable], n_scenes: int,
                   objects_per_scene: tuple[int, int] = (5, 10), *, seed: int = 0, size: float = 0.6,
                   lower_table: float = 0.02, gap: float = 0.002, max_tries: int = 100,
                   spec: SceneSpec | None = None) -> list[SceneRecord]:
    """Tabletop scenes from ACRONYM objects, with their grasps carried in and re-checked for collision.

    Per scene (rng = ``factory.core.rng.scene_rng(seed, i, "scene")``): draw ``U{lo..hi}`` objects without
    replacement, place each in a stable resting pose with a random yaw at a uniform xy in ``[0, size]²``,
    ``gap`` above the table, rejecting placements that touch placed objects (``max_tries`` per object, as
    ``acronym_tools.Scene.random_arrangement``; an object that never fits is noted in ``SceneState.removed``).
    Grasps move with their object (``T_world_obj · T_obj_grasp``) and are flagged ``collision`` where the open
    Franka hand's boxes touch another object or the table (lowered by ``lower_table``, Contact-GraspNet's
    2 cm); ``success`` becomes ``success and not collision``. Contacts move along.

    spec : optional ``factory.spec.SceneSpec``; when given, the objects are laid out and settled by the
    factory's own ``factory.scene.build_scene`` (its layout, workspace and table) instead of the geometric
    placement above, and objects the factory removes are dropped with their grasps (noted in ``removed``).
    """
    lo, hi = objects_per_scene
    if not (1 <= lo <= hi):
        raise ValueError(f"objects_per_scene: expected 1 <= lo <= hi, got {objects_per_scene}")
    if not assets:
        raise ValueError("compose_scenes: no objects")
    table_size = np.array([1.0, 1.2]) if spec is None else np.asarray(spec.workspace.table_size, float)
    records = []
    for i in range(n_scenes):
        rng = scene_rng(seed, i, "scene")
        k = int(rng.integers(lo, hi + 1))
        pick = rng.choice(len(assets), size=min(k, len(assets)), replace=False)
        if spec is not None:
            state, placed, poses = _factory_placement(spec, assets, pick, rng)
        else:
            state, placed, poses = _geometric_placement(assets, pick, rng, size=size, gap=gap, max_tries=max_tries,
                                                        table_size=table_size)
        grasps = _scene_grasps(state, placed, poses, tables, lower_table)
        records.append(make_record(i, state, grasps=grasps, seed=seed))
    return records


def _factory_placement(spec: SceneSpec, assets: Sequence[ObjectAsset], pick: np.ndarray, rng: np.random.Generator
                       ) -> tuple[SceneState, list[int], list[np.ndarray]]:
    """The picked objects laid out and settled by ``factory.scene.build_scene``: (the scene, the asset index of
    each object that stayed, its pose (4, 4) float64 m world)."""
    from graspfactory.factory.scene import build_scene

    built = build_scene(spec, [assets[a] for a in pick], rng)
    by_id = {assets[a].asset_id: int(a) for a in pick}
    placed = [by_id[a.asset_id] for a in built.assets]
    poses = [np.asarray(T, np.float64) for T in built.T_world_obj]
    return dataclasses.replace(built, removed=tuple(built.removed)), placed, poses


def _geometric_placement(assets: Sequence[ObjectAsset], pick: np.ndarray, rng: np.random.Generator, *, size: float,
                         gap: float, max_tries: int, table_size: np.ndarray
                         ) -> tuple[SceneState, list[int], list[np.ndarray]]:
    """``acronym_tools.Scene.random_arrangement``: each picked object in a stable resting pose with a random yaw
    at a uniform xy in ``[0, size]²``, ``gap`` m above the table, not touching those placed before (``max_tries``
    per object; one that never fits is noted in ``removed``). Returns (the scene, the asset index of each placed
    object, its pose (4, 4) float64 m world)."""
    import fcl

    placed: list[int] = []
    poses: list[np.ndarray] = []
    objs: list = []
    removed: list[str] = []
    for a_i in pick:
        a = assets[a_i]
        margin = float(np.max(np.linalg.norm(a.vertices[:, :2], axis=1)))
        for _ in range(max_tries):
            T = _stable_pose(a, rng)
            T[:2, 3] = rng.uniform(min(margin, size / 2), max(size - margin, size / 2), size=2)
            T[2, 3] += gap
            o = _fcl_mesh(a.vertices, a.faces, T)
            if not objs:
                break
            m = fcl.DynamicAABBTreeCollisionManager()
            m.registerObjects(objs)
            m.setup()
            if not _collides(m, o):
                break
        else:
            removed.append(f"{a.asset_id}: no collision-free placement in {max_tries} tries")
            continue
        placed.append(int(a_i))
        poses.append(T)
        objs.append(o)
    state = SceneState(
        assets=tuple(assets[a] for a in placed), T_world_obj=np.array(poses).reshape(-1, 4, 4),
        workspace_min=np.array([0.0, 0.0, -0.05]), workspace_max=np.array([size, size, size - 0.05]),
        table_size=table_size, removed=tuple(removed),
    )
    return state, placed, poses


def _scene_grasps(state: SceneState, placed: Sequence[int], poses: Sequence[np.ndarray], tables: Sequence[GraspTable],
                  lower_table: float) -> GraspTable:
    """Each placed object's grasps moved with it (``T_world_obj · T_obj_grasp``, contacts too) and re-checked in the
    scene (:func:`recheck_in_scene`): ``collision`` set, ``success`` and not ``collision``."""
    parts = []
    for j, (a_i, T) in enumerate(zip(placed, poses, strict=True)):
        g = tables[a_i]
        Tg = T[None] @ grasp_poses(g)
        col = recheck_in_scene(state, j, Tg, lower_table=lower_table)
        cts = g.contacts.astype(np.float64) @ T[:3, :3].T + T[:3, 3]
        parts.append(grasp_table(Tg, g.width, j, success=g.success & ~col, collision=col, min_mu=g.min_mu,
                                 physics=g.physics, contacts=cts.astype(np.float32)))
    return GraspTable.concat(parts) if parts else GraspTable.empty()
