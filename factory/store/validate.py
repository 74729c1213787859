"""Schema and value checks of a dataset. ``validate(url)`` returns a list of problems (empty = valid).

Checked: root attributes and schema version; the library (every asset a stored scene uses has hulls, base
group plus committed hull batches); every commit marker against its shard
(spec hash, scene counts, planned scenes, failures accounted for); every schema array of every shard
(present, dtype, trailing shape, rows consistent with offsets); offsets start at 0, are monotone and
end at the row count; values finite where they must be (TSDF in [-1, 1], depth >= 0, rigid transforms,
unit quaternions with w >= 0, indices in range); shard folders without a commit marker; completeness.
A shard whose chunks cannot be read or decoded is reported with the array and the error.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from graspfactory.factory.store import schema as S
from graspfactory.factory.store.library import HULLS_DIR, StoredLibrary, committed_hull_batches

if TYPE_CHECKING:
    import zarr

    from graspfactory.factory.store.reader import Dataset, ShardReader


def validate(url: str, *, values: bool = True) -> list[str]:
    """All problems found in the dataset at ``url`` (each one line, prefixed by the shard or part)."""
    from graspfactory.factory.store.reader import Dataset
    from graspfactory.factory.store.writer import StoreError

    try:
        ds = Dataset(url)
    except StoreError as e:
        return [str(e)]
    except Exception as e:  # noqa: BLE001 - any failure to open is a problem to report
        return [f"{url}: cannot open: {type(e).__name__}: {e}"]
    problems: list[str] = []
    if int(ds.attrs.get("schema_version", -1)) != S.SCHEMA_VERSION:
        problems.append(f"root: schema version {ds.attrs.get('schema_version')} != {S.SCHEMA_VERSION}")
    for key in ("spec", "spec_hash", "num_scenes", "shard_size", "provenance"):
        if key not in ds.attrs:
            problems.append(f"root: missing attribute {key!r}")
    try:
        n_assets = len(ds.library)
        problems += _check_library(ds.library)
    except Exception as e:  # noqa: BLE001
        problems.append(f"library: cannot read: {type(e).__name__}: {e}")
        n_assets = None

    seen: dict[int, str] = {}
    names = set()
    for k, e in enumerate(ds.entries):
        name = e.get("name", f"#{k}")
        names.add(name)
        p = _check_entry(ds, e)
        if not p:
            try:
                p = _check_shard(ds, k, n_assets, values)
            except Exception as ex:  # noqa: BLE001 - corrupted chunks, missing files
                p = [f"cannot read: {type(ex).__name__}: {ex}"]
        problems += [f"{name}: {x}" for x in p]
        for i in e.get("scenes", []):
            if i in seen:
                problems.append(f"{name}: scene {i} is also stored in {seen[i]}")
            seen[i] = name
    for d in ds.loc.ls_names(S.SHARDS_DIR):
        if d not in names:
            problems.append(f"{d}: shard folder without a commit marker (left by an interrupted run; rerun generate to resume)")
    for d in ds.failed_shards:
        problems.append(f"{d.get('name')}: could not be written ({(d.get('failures') or [{}])[0].get('reason', '?')}); "
                        "rerun generate to resume")
    for d in ds.loc.ls_names(HULLS_DIR):
        if not d.endswith(".json") and d not in set(committed_hull_batches(ds.loc)):
            problems.append(f"{HULLS_DIR}/{d}: hull batch without a commit marker (left by an interrupted run; "
                            "rerun generate to resume)")
    if len(ds.entries) != ds.num_shards_planned:
        problems.append(f"root: incomplete: {len(ds.entries)} of {ds.num_shards_planned} shards committed")
    return problems


def _check_entry(ds: Dataset, e: dict[str, Any]) -> list[str]:
    out = []
    if e.get("spec_hash") != ds.spec_hash:
        out.append(f"spec hash {str(e.get('spec_hash'))[:12]} differs from the dataset's {ds.spec_hash[:12]}")
    planned = set(e.get("planned", []))
    stored = set(e.get("scenes", []))
    failed = {f["scene_index"] for f in e.get("failures", [])}
    if not stored <= planned:
        out.append(f"stores scenes {sorted(stored - planned)} it was not planned to hold")
    if stored | failed != planned:
        out.append(f"scenes {sorted(planned - stored - failed)} are neither stored nor in the failure log")
    if not ds.loc.exists(S.SHARDS_DIR, e.get("name", "?")):
        out.append("committed in the manifest but the shard folder is missing")
    return out


def _check_library(lib: StoredLibrary) -> list[str]:
    out = []
    ids = [a.asset_id for a in lib.assets]
    if len(set(ids)) != len(ids):
        out.append("library: duplicate asset ids")
    for a in lib.assets:
        if not (np.isfinite(a.vertices).all() and a.mass > 0 and np.isfinite(a.inertia).all()):
            out.append(f"library: {a.asset_id}: non-finite vertices/inertia or mass <= 0")
        if len(a.faces) and (a.faces.min() < 0 or a.faces.max() >= len(a.vertices)):
            out.append(f"library: {a.asset_id}: face index out of range")
    return out


def _check_offsets(path: str, off: np.ndarray, n_scenes: int, n_rows: int) -> list[str]:
    if off.shape != (n_scenes + 1,):
        return [f"{path}: shape {off.shape}, expected ({n_scenes + 1},)"]
    out = []
    if off[0] != 0:
        out.append(f"{path}: starts at {off[0]}, expected 0")
    if np.any(np.diff(off) < 0):
        out.append(f"{path}: not monotone")
    if off[-1] != n_rows:
        out.append(f"{path}: ends at {off[-1]} but the arrays hold {n_rows} rows")
    return out


def _check_shard(ds: Dataset, k: int, n_assets: int | None, values: bool) -> list[str]:
    sh = ds.shard(k)
    g = sh.group
    present = set(_all_array_paths(g))
    out: list[str] = []
    n = len(sh)
    if n != len(sh.entry["scenes"]):
        out.append(f"holds {n} scenes, its commit marker lists {len(sh.entry['scenes'])}")
    if list(sh.small["scene/index"]) != list(sh.entry["scenes"]):
        out.append("scene/index differs from the commit marker's scene list")
    rows: dict[str, int] = {"scenes": n, "scenes+1": n + 1}
    arrays = {}
    for spec in S.SHARD_ARRAYS:
        if spec.path not in present:
            if not spec.optional:
                out.append(f"{spec.path}: missing")
            continue
        a = g[spec.path]
        arrays[spec.path] = a
        dt = "str" if a.dtype.kind in "OTU" or str(a.dtype).startswith("<U") or "String" in type(a.dtype).__name__ else str(a.dtype)
        if dt != spec.dtype and not (spec.dtype == "str" and dt == "str"):
            out.append(f"{spec.path}: dtype {a.dtype}, expected {spec.dtype}")
        rows.setdefault(spec.rows, a.shape[0])
        if a.shape[0] != rows[spec.rows]:
            out.append(f"{spec.path}: {a.shape[0]} rows, other {spec.rows} arrays have {rows[spec.rows]}")
        trail = [a.shape[1 + i] if isinstance(d, str) else d for i, d in enumerate(spec.shape)] if len(a.shape) == 1 + len(spec.shape) else None
        if trail is None or tuple(trail) != tuple(a.shape[1:]):
            out.append(f"{spec.path}: shape {a.shape}, expected (rows, {', '.join(map(str, spec.shape))})")
    if out:
        return out
    for axis, off_path in S.RAGGED_OFFSETS.items():
        out += _check_offsets(off_path, sh.small[off_path], n, rows.get(axis, 0))
    if out or not values:
        return out
    return _check_values(g, arrays, sh, n_assets)


def _all_array_paths(g: zarr.Group) -> list[str]:
    out = []
    for name, member in g.members(max_depth=None):
        if hasattr(member, "dtype"):
            out.append(name)
    return out


def _rigid(T: np.ndarray) -> bool:
    if T.size == 0:
        return True
    if not np.isfinite(T).all():
        return False
    R = T[..., :3, :3]
    ok_rot = np.allclose(np.einsum("...ji,...jk->...ik", R, R), np.eye(3), atol=1e-4)
    ok_last = np.allclose(T[..., 3, :], [0, 0, 0, 1])
    return bool(ok_rot and ok_last and np.all(np.linalg.det(R) > 0))


def _check_values(g: zarr.Group, arrays: dict[str, Any], sh: ShardReader, n_assets: int | None) -> list[str]:
    out: list[str] = []

    def load(p: str) -> np.ndarray:
        return np.asarray(arrays[p][...])

    tsdf = load("tsdf/tsdf")
    if not np.isfinite(tsdf).all() or (tsdf.size and (tsdf.min() < -1.0001 or tsdf.max() > 1.0001)):
        out.append("tsdf/tsdf: values not finite or outside [-1, 1]")
    w = load("tsdf/weight")
    if not np.isfinite(w).all() or (w.size and w.min() < 0):
        out.append("tsdf/weight: negative or non-finite")
    depth = load("views/depth")
    if not np.isfinite(depth).all() or (depth.size and depth.min() < 0):
        out.append("views/depth: negative or non-finite values")
    mask = load("views/mask")
    if mask.size and mask.min() < -2:
        out.append("views/mask: values below -2")
    if mask.size:
        voff, ooff = sh.small["views/offsets"], sh.small["objects/offsets"]
        for s in range(len(sh)):
            m = mask[voff[s]:voff[s + 1]]
            if m.size and m.max() >= ooff[s + 1] - ooff[s]:
                out.append(f"views/mask: scene {s} refers to object {m.max()} of {ooff[s + 1] - ooff[s]}")
                break
    for p in ("views/T_world_cam", "objects/T_world_obj"):
        if not _rigid(load(p)):
            out.append(f"{p}: not rigid transforms (non-finite, non-orthonormal or bad last row)")
    K = sh.small["views/K"]
    if not np.isfinite(K).all():
        out.append("views/K: non-finite")
    ai = load("objects/asset_index")
    if ai.size and n_assets is not None and (ai.min() < 0 or ai.max() >= n_assets):
        out.append(f"objects/asset_index: out of range of the {n_assets}-asset library")
    elif ai.size:  # every object a scene stores must be rebuildable: its library asset carries hulls
        bare = sorted({sh.library.assets[int(i)].asset_id for i in np.unique(ai) if not sh.library.assets[int(i)].hulls})
        if bare:
            out.append(f"objects/asset_index: assets without hulls in the library: {', '.join(bare[:5])}"
                       + (" …" if len(bare) > 5 else "") + " (a grown dataset whose library did not grow)")
    for p in ("objects/scale", "objects/mass", "objects/density"):
        v = load(p)
        if v.size and (not np.isfinite(v).all() or v.min() <= 0):
            out.append(f"{p}: non-positive or non-finite")
    q = load("tables/grasps/quat_xyzw")
    if q.size:
        nrm = np.linalg.norm(q, axis=-1)
        if not np.allclose(nrm, 1.0, atol=1e-3):
            out.append(f"tables/grasps/quat_xyzw: norms in [{nrm.min():.4f}, {nrm.max():.4f}], expected 1")
        if np.any(q[:, 3] < -1e-6):
            out.append("tables/grasps/quat_xyzw: w < 0 (canonical quaternions have w >= 0)")
    for p, lo, hi in (("tables/grasps/width", 0.0, None), ("tables/suction/score", 0.0, 1.0),
                      ("tables/suction/seal", 0.0, 1.0), ("tables/point_labels/graspness", 0.0, 1.0)):
        v = load(p)
        if v.size and (not np.isfinite(v).all() or v.min() < lo - 1e-6 or (hi is not None and v.max() > hi + 1e-6)):
            out.append(f"{p}: values outside [{lo}, {hi if hi is not None else 'inf'}] or non-finite")
    for t in ("cloud", "view_clouds"):
        pts, nrm = load(f"tables/{t}/points"), load(f"tables/{t}/normals")
        if not (np.isfinite(pts).all() and np.isfinite(nrm).all()):
            out.append(f"tables/{t}: non-finite points or normals")
    return out
