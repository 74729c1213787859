"""SceneRecords ⇄ the column arrays of one shard (pure numpy; no I/O)."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np

from graspfactory.factory.core.payloads import DepthViews, LabelSet, SceneRecord, SceneState, TSDFGrid
from graspfactory.factory.store.fields import check_fields
from graspfactory.factory.store.library import StoredLibrary, _offsets
from graspfactory.factory.store.schema import SHARD_ARRAYS, TABLES


class ShardEncodeError(ValueError):
    """Records that cannot share one shard (different image size, TSDF resolution, unknown asset)."""


def encode_shard(records: Sequence[SceneRecord], asset_index: Mapping[str, int]) -> dict[str, np.ndarray]:
    """All arrays of a shard (``schema.SHARD_ARRAYS`` paths; ``views/rgb`` only when the records have RGB).

    asset_index : asset id → row of the dataset's object library.
    """
    recs = list(records)
    out: dict[str, np.ndarray] = {}
    S = len(recs)
    out["scene/index"] = np.array([r.index for r in recs], np.int64)
    out["scene/seed"] = np.array([r.seed for r in recs], np.int64)
    out["scene/spec_hash"] = np.array([r.spec_hash for r in recs], dtype=str)
    out["scene/settle_steps"] = np.array([r.scene.settle_steps for r in recs], np.int32)
    out["scene/workspace_min"] = np.array([r.scene.workspace_min for r in recs], np.float64).reshape(S, 3)
    out["scene/workspace_max"] = np.array([r.scene.workspace_max for r in recs], np.float64).reshape(S, 3)
    out["scene/table_size"] = np.array([r.scene.table_size for r in recs], np.float64).reshape(S, 2)
    out["scene/removed"] = np.array([json.dumps(list(r.scene.removed)) for r in recs], dtype=str)

    # ---- views
    sizes = {tuple(r.views.depth.shape[1:]) for r in recs if r.views.num_views > 0} or \
        {tuple(r.views.depth.shape[1:]) for r in recs if r.views.depth.ndim == 3}
    if len(sizes) > 1:
        raise ShardEncodeError(f"scenes of one shard must share an image size; got {sorted(sizes)}")
    H, W = sizes.pop() if sizes else (0, 0)
    has_rgb = {r.views.rgb is not None for r in recs if r.views.num_views > 0}
    if len(has_rgb) > 1:
        raise ShardEncodeError("some scenes of the shard have RGB images and some do not")
    out["views/K"] = np.array([r.views.K for r in recs], np.float64).reshape(S, 3, 3)
    out["views/offsets"] = _offsets([r.views.num_views for r in recs])
    V = int(out["views/offsets"][-1])
    out["views/T_world_cam"] = _cat([np.asarray(r.views.T_world_cam, np.float64).reshape(-1, 4, 4) for r in recs if r.views.num_views], (4, 4), np.float64)
    out["views/depth"] = _cat([np.asarray(r.views.depth, np.float32).reshape(-1, H, W) for r in recs if r.views.num_views], (H, W), np.float32)
    out["views/mask"] = _cat([np.asarray(r.views.mask, np.int16).reshape(-1, H, W) for r in recs if r.views.num_views], (H, W), np.int16)
    if has_rgb == {True}:
        out["views/rgb"] = _cat([np.asarray(r.views.rgb, np.uint8).reshape(-1, H, W, 3) for r in recs if r.views.num_views], (H, W, 3), np.uint8)
    for key in ("views/T_world_cam", "views/depth", "views/mask"):
        if out[key].shape[0] != V:
            raise ShardEncodeError(f"{key}: {out[key].shape[0]} rows for {V} views")

    # ---- TSDF
    res = {r.tsdf.tsdf.shape for r in recs}
    if len(res) > 1:
        raise ShardEncodeError(f"scenes of one shard must share a TSDF resolution; got {sorted(res)}")
    rshape = res.pop() if res else (0, 0, 0)
    out["tsdf/tsdf"] = np.array([r.tsdf.tsdf for r in recs], np.float32).reshape(S, *rshape)
    out["tsdf/weight"] = np.array([r.tsdf.weight for r in recs], np.float32).reshape(S, *rshape)
    out["tsdf/origin"] = np.array([r.tsdf.origin for r in recs], np.float64).reshape(S, 3)
    out["tsdf/voxel_size"] = np.array([r.tsdf.voxel_size for r in recs], np.float64)
    out["tsdf/truncation"] = np.array([r.tsdf.truncation for r in recs], np.float64)

    # ---- objects
    assets = [a for r in recs for a in r.scene.assets]
    for r in recs:
        if len(r.scene.T_world_obj) != len(r.scene.assets):
            raise ShardEncodeError(f"scene {r.index}: {len(r.scene.T_world_obj)} poses for {len(r.scene.assets)} objects")
    try:
        out["objects/asset_index"] = np.array([asset_index[a.asset_id] for a in assets], np.int32)
    except KeyError as e:
        raise ShardEncodeError(f"asset {e.args[0]!r} is not in the dataset's object library") from None
    out["objects/offsets"] = _offsets([len(r.scene.assets) for r in recs])
    out["objects/asset_id"] = np.array([a.asset_id for a in assets], dtype=str)
    out["objects/mesh_hash"] = np.array([a.mesh_hash for a in assets], dtype=str)
    for name in ("scale", "density", "mass", "friction"):
        out[f"objects/{name}"] = np.array([getattr(a, name) for a in assets], np.float64)
    out["objects/inertia"] = np.array([a.inertia for a in assets], np.float64).reshape(-1, 3, 3)
    out["objects/T_world_obj"] = _cat([np.asarray(r.scene.T_world_obj, np.float64).reshape(-1, 4, 4) for r in recs], (4, 4), np.float64)

    # ---- ragged tables
    for name, (cls, get) in TABLES.items():
        tabs = [get(r) for r in recs]
        out[f"tables/{name}/offsets"] = _offsets([len(t) for t in tabs])
        for c in cls.columns():
            out[f"tables/{name}/{c.name}"] = _cat([getattr(t, c.name) for t in tabs], c.shape, np.dtype(c.dtype))
    return out


def _cat(parts: list[np.ndarray], trailing: tuple[int, ...], dtype: np.dtype | type) -> np.ndarray:
    if not parts:
        return np.zeros((0, *trailing), dtype=dtype)
    return np.ascontiguousarray(np.concatenate(parts, axis=0), dtype=dtype)


def row_slice(offsets: np.ndarray, s: int) -> slice:
    return slice(int(offsets[s]), int(offsets[s + 1]))


def scene_requests(small: Mapping[str, np.ndarray], s: int, has_rgb: bool,
                   fields: Iterable[str] | None = None) -> dict[str, slice | int]:
    """(array path → rows) that scene ``s`` of a shard needs from its large arrays, for the record ``fields``
    (``factory.store.fields``; ``None`` = all). The camera poses are always read (V × 128 bytes)."""
    f = check_fields(fields)
    vs = row_slice(small["views/offsets"], s)
    req: dict[str, slice | int] = {"views/T_world_cam": vs}
    if "objects" in f:
        os_ = row_slice(small["objects/offsets"], s)
        req.update({f"objects/{n}": os_ for n in
                    ("asset_index", "scale", "density", "mass", "friction", "inertia", "mesh_hash", "T_world_obj")})
    if "depth" in f:
        req["views/depth"] = vs
    if "mask" in f:
        req["views/mask"] = vs
    if "tsdf" in f:
        req.update({"tsdf/tsdf": s, "tsdf/weight": s})
    if has_rgb and "rgb" in f:
        req["views/rgb"] = vs
    for name, (cls, _) in TABLES.items():
        if name in f:
            ts = row_slice(small[f"tables/{name}/offsets"], s)
            req.update({f"tables/{name}/{c.name}": ts for c in cls.columns()})
    return req


def decode_scene(fetch: Callable[[Mapping[str, slice | int]], Mapping[str, np.ndarray]], small: Mapping[str, np.ndarray],
                 s: int, library: StoredLibrary, has_rgb: bool, fields: Iterable[str] | None = None) -> SceneRecord:
    """Scene ``s`` of a shard, reading only the arrays of the record ``fields`` (``None`` = all; the parts left
    out are the placeholders of :func:`graspfactory.factory.store.fields.project_record`).

    fetch(requests) : reads {path: rows} of the shard's large arrays (all at once, so a store can overlap them).
    small : fully loaded per-scene and offsets arrays of the shard (``SMALL_ARRAYS``).
    """
    f = check_fields(fields)
    got = fetch(scene_requests(small, s, has_rgb, f))
    V = int(got["views/T_world_cam"].shape[0])
    if "objects" in f:
        ai, scale, density, mass = got["objects/asset_index"], got["objects/scale"], got["objects/density"], got["objects/mass"]
        friction, inertia, mhash = got["objects/friction"], got["objects/inertia"], got["objects/mesh_hash"]
        assets = tuple(library.instance(int(ai[k]), float(scale[k]), float(density[k]), float(friction[k]),
                                        mass=float(mass[k]), inertia=inertia[k], mesh_hash=str(mhash[k]))
                       for k in range(len(ai)))
        T_world_obj = got["objects/T_world_obj"]
    else:
        assets, T_world_obj = (), np.zeros((0, 4, 4), np.float64)
    state = SceneState(assets=assets, T_world_obj=T_world_obj,
                       workspace_min=small["scene/workspace_min"][s].copy(),
                       workspace_max=small["scene/workspace_max"][s].copy(),
                       table_size=small["scene/table_size"][s].copy(),
                       removed=tuple(json.loads(str(small["scene/removed"][s]))),
                       settle_steps=int(small["scene/settle_steps"][s]))
    rgb = (got["views/rgb"] if "rgb" in f else np.zeros((V, 0, 0, 3), np.uint8)) if has_rgb else None
    views = DepthViews(K=small["views/K"][s].copy(), T_world_cam=got["views/T_world_cam"],
                       depth=got["views/depth"] if "depth" in f else np.zeros((V, 0, 0), np.float32),
                       mask=got["views/mask"] if "mask" in f else np.zeros((V, 0, 0), np.int16), rgb=rgb)
    empty3 = np.zeros((0, 0, 0), np.float32)
    tsdf = TSDFGrid(tsdf=got["tsdf/tsdf"] if "tsdf" in f else empty3, weight=got["tsdf/weight"] if "tsdf" in f else empty3,
                    origin=small["tsdf/origin"][s].copy(),
                    voxel_size=float(small["tsdf/voxel_size"][s]), truncation=float(small["tsdf/truncation"][s]))
    tables = {name: cls.from_columns({c.name: got[f"tables/{name}/{c.name}"] for c in cls.columns()}) if name in f
              else cls.empty() for name, (cls, _) in TABLES.items()}
    labels = LabelSet(grasps=tables["grasps"], suction=tables["suction"], point_labels=tables["point_labels"])
    return SceneRecord(index=int(small["scene/index"][s]), seed=int(small["scene/seed"][s]),
                       spec_hash=str(small["scene/spec_hash"][s]), scene=state, views=views, tsdf=tsdf,
                       cloud=tables["cloud"], view_clouds=tables["view_clouds"], labels=labels)


SMALL_ARRAYS: tuple[str, ...] = tuple(a.path for a in SHARD_ARRAYS if a.rows in ("scenes", "scenes+1")
                                      and a.path not in ("tsdf/tsdf", "tsdf/weight"))
