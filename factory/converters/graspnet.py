"""GraspNet-1Billion (graspnetAPI layout) and SuctionNet-1Billion labels, in and out.

Read (``docs/CONVERTERS.md`` has the full table)::

    scenes/scene_XXXX/object_id_list.txt                 0-based model ids, annotation order (= our object index k)
    scenes/scene_XXXX/<camera>/depth/AAAA.png            uint16, mm
    scenes/scene_XXXX/<camera>/label/AAAA.png            uint8, 0 = background, id + 1 = object
    scenes/scene_XXXX/<camera>/meta/AAAA.mat             poses (3, 4, N), cls_indexes (N,) 1-based, intrinsic_matrix, factor_depth
    scenes/scene_XXXX/<camera>/annotations/AAAA.xml      the same poses: obj_id, obj_name, obj_path, pos_in_world, ori_in_world (w x y z)
    scenes/scene_XXXX/<camera>/{camK.npy, camera_poses.npy, cam0_wrt_table.npy}
    models/III/nontextured.ply (or textured.obj)         model frame = the frame of poses and labels
    grasp_label/III_labels.npz                           points (P, 3), offsets (P, 300, 12, 4, 3) [angle, depth, width],
                                                         collision (P, 300, 12, 4), scores (P, 300, 12, 4) = min μ (−1 invalid)
    collision_label/scene_XXXX/collision_labels.npz      arr_k (P_k, 300, 12, 4) scene collision, annotation order
    seal_label/III_seal.npz, wrench_label/XXXX_wrench.npz, suction_collision_label/XXXX_collision.npz   (SuctionNet)
    grasps/scene_XXXX/<camera>/AAAA.npy                  (N, 17) graspnetAPI arrays (our export, or predictions)
    suction/scene_XXXX/<camera>/suction/AAAA.npz         arr_0 (N, 8) [score, direction(3), point(3), object_id]

World frame: the GraspNet table frame (table top z = 0, centred) shifted by half the table size so the
workspace corner is the origin: ``T_world_table = translate(s/2, s/2, 0)``. Camera a:
``T_world_cam = T_world_table · cam0_wrt_table · camera_poses[a]``. Grasps: approach = −view, in-plane turn
about it, ``T_ours = [R_gn · M_GN | t + depth · x_gn]`` (``dataset_frames.graspnet_to_ours``). Scores: our ``min_mu`` = μ;
graspnetAPI arrays carry ``1.1 − μ``.
"""

from __future__ import annotations

import json
import logging
import xml.etree.ElementTree as ET
from collections import OrderedDict
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np

from graspfactory.factory.converters import dataset_frames
from graspfactory.factory.converters.checked_io import ConversionError, check_array, load_npy, npz_field, open_npz
from graspfactory.factory.converters.meshes import AssetNames, load_mesh, make_asset, write_ply
from graspfactory.factory.converters.records import grasp_table, make_record
from graspfactory.factory.core.frames import grasp_poses, invert_transform, matrix_to_quat, quat_to_matrix, translate
from graspfactory.factory.core.payloads import DepthViews, ObjectAsset, SceneRecord, SceneState, SuctionTable

log = logging.getLogger(__name__)

CAMERAS = ("realsense", "kinect")
NUM_VIEWS, NUM_ANGLES, NUM_DEPTHS = 300, 12, 4
GRASP_HEIGHT = 0.02


# --------------------------------------------------------------------------------------------- images / meta


def read_png(path: Path, dtype: str) -> np.ndarray:
    from PIL import Image

    if not path.is_file():
        raise ConversionError(path, "", "file not found")
    try:
        with Image.open(path) as im:
            arr = np.asarray(im)
    except Exception as e:
        raise ConversionError(path, "", f"not a readable PNG ({type(e).__name__}: {e})") from None
    if arr.ndim != 2:
        raise ConversionError(path, "<image>", f"expected a single-channel image, got shape {arr.shape}")
    if dtype == "uint16" and arr.dtype not in (np.uint16, np.int32, np.uint8):
        raise ConversionError(path, "<image>", f"expected 16-bit depth, got {arr.dtype}")
    return arr.astype(dtype)


def write_png(path: Path, arr: np.ndarray) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(arr).save(path)


def read_meta(path: Path) -> dict[str, np.ndarray]:
    """meta/AAAA.mat → {ids (N,) 0-based, T_cam_model (N, 4, 4), K (3, 3), factor_depth float}."""
    import scipy.io

    if not path.is_file():
        raise ConversionError(path, "", "file not found")
    try:
        m = scipy.io.loadmat(str(path))
    except Exception as e:
        raise ConversionError(path, "", f"not a readable .mat ({type(e).__name__}: {e})") from None
    for key in ("poses", "cls_indexes", "intrinsic_matrix", "factor_depth"):
        if key not in m:
            raise ConversionError(path, key, "missing")
    cls = check_array(path, "cls_indexes", m["cls_indexes"], kind="n").reshape(-1).astype(np.int64)
    P = check_array(path, "poses", m["poses"], kind="n")
    if P.ndim == 2:
        P = P[:, :, None]
    check_array(path, "poses", P, shape=(3, 4, len(cls)))
    T = np.tile(np.eye(4), (len(cls), 1, 1))
    T[:, :3, :] = np.moveaxis(P, 2, 0)
    K = check_array(path, "intrinsic_matrix", m["intrinsic_matrix"], shape=(3, 3), kind="n")
    fd = float(check_array(path, "factor_depth", m["factor_depth"], kind="n").reshape(-1)[0])
    return {"ids": cls - 1, "T_cam_model": T, "K": K.astype(np.float64), "factor_depth": fd}


def write_meta(path: Path, ids: np.ndarray, T_cam_model: np.ndarray, K: np.ndarray, factor_depth: float = 1000.0) -> None:
    import scipy.io

    path.parent.mkdir(parents=True, exist_ok=True)
    scipy.io.savemat(str(path), {
        "poses": np.moveaxis(np.asarray(T_cam_model, np.float64)[:, :3, :], 0, 2).reshape(3, 4, len(ids)),
        "cls_indexes": (np.asarray(ids, np.int64) + 1).reshape(-1, 1).astype(np.float64),
        "intrinsic_matrix": np.asarray(K, np.float64),
        "factor_depth": np.array([[factor_depth]]),
    })


def read_annotation_xml(path: Path) -> dict[str, np.ndarray]:
    """annotations/AAAA.xml (graspnetAPI xmlhandler) → {ids (N,), T_cam_model (N, 4, 4)}; quaternions w-first."""
    if not path.is_file():
        raise ConversionError(path, "", "file not found")
    try:
        top = ET.parse(path).getroot()
    except Exception as e:
        raise ConversionError(path, "", f"not valid XML ({e})") from None
    ids, T = [], []
    for i, obj in enumerate(top):
        kids = list(obj)
        if len(kids) < 5:
            raise ConversionError(path, f"obj[{i}]", "expected obj_id, obj_name, obj_path, pos_in_world, ori_in_world")
        try:
            oid = int(kids[0].text)
            t = np.array([float(x) for x in kids[3].text.split()])
            q = np.array([float(x) for x in kids[4].text.split()])
        except Exception:
            raise ConversionError(path, f"obj[{i}]", "unparsable id / pos_in_world / ori_in_world") from None
        if t.shape != (3,) or q.shape != (4,):
            raise ConversionError(path, f"obj[{i}].pos_in_world", "expected 3 translation and 4 quaternion values")
        M = np.eye(4)
        M[:3, :3] = quat_to_matrix(np.array([q[1], q[2], q[3], q[0]]))
        M[:3, 3] = t
        ids.append(oid)
        T.append(M)
    return {"ids": np.array(ids, np.int64), "T_cam_model": np.array(T).reshape(-1, 4, 4)}


def write_annotation_xml(path: Path, ids: Sequence[int], T_cam_model: np.ndarray, models_dir: str = "models") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    top = ET.Element("scene")
    q = matrix_to_quat(np.asarray(T_cam_model)[:, :3, :3]) if len(ids) else np.zeros((0, 4))
    for i, oid in enumerate(ids):
        o = ET.SubElement(top, "obj")
        ET.SubElement(o, "obj_id").text = str(int(oid))
        ET.SubElement(o, "obj_name").text = f"{int(oid):03d}.ply"
        ET.SubElement(o, "obj_path").text = f"{models_dir}/{int(oid):03d}.ply"
        t = T_cam_model[i, :3, 3]
        ET.SubElement(o, "pos_in_world").text = " ".join(f"{x:.10f}" for x in t)
        w = q[i]
        ET.SubElement(o, "ori_in_world").text = " ".join(f"{x:.10f}" for x in (w[3], w[0], w[1], w[2]))
    ET.indent(top, space="    ")
    ET.ElementTree(top).write(path)


# --------------------------------------------------------------------------------------------- labels


def decode_grasp_grid(points: np.ndarray, offsets: np.ndarray, flat: np.ndarray) -> dict[str, np.ndarray]:
    """Dense label cells ``flat`` (indices into (P, 300, 12, 4)) → model-frame graspnetAPI grasps.

    Returns R (n, 3, 3) (columns approach x, closing y, z), t (n, 3) = the label point, depth (n,), width (n,).
    """
    p_i, v_i, a_i, d_i = np.unravel_index(flat, (len(points), NUM_VIEWS, NUM_ANGLES, NUM_DEPTHS))
    off = offsets[p_i, v_i, a_i, d_i]
    views = dataset_frames.graspnet_views(NUM_VIEWS)
    R = dataset_frames.graspnet_view_matrix(-views[v_i], off[:, 0])
    return {"R": R, "t": np.asarray(points, np.float64)[p_i], "depth": off[:, 1].astype(np.float64),
            "width": off[:, 2].astype(np.float64), "flat": flat}


class _LabelCache:
    """Per-object label files, filtered to the cells that can be kept, shared between scenes (LRU)."""

    def __init__(self, root: Path, fric_max: float, keep: str, size: int = 8) -> None:
        self.root, self.fric_max, self.keep, self.size = root, fric_max, keep, size
        self.items: OrderedDict[int, dict[str, np.ndarray] | None] = OrderedDict()
        self.bytes_read = 0

    def get(self, oid: int) -> dict[str, np.ndarray] | None:
        if oid in self.items:
            self.items.move_to_end(oid)
            return self.items[oid]
        p = self.root / "grasp_label" / f"{oid:03d}_labels.npz"
        val = None
        if p.is_file():
            self.bytes_read += p.stat().st_size
            with open_npz(p) as z:
                pts = npz_field(p, z, "points", shape=(None, 3), kind="n", finite=True)
                cells = (len(pts), NUM_VIEWS, NUM_ANGLES, NUM_DEPTHS)
                scores = npz_field(p, z, "scores", shape=cells, kind="n")
                col = npz_field(p, z, "collision", shape=cells)
                ok = (scores > 0) & ~col.astype(bool)
                if self.keep == "positive":
                    ok &= scores <= self.fric_max
                flat = np.flatnonzero(ok)
                offsets = npz_field(p, z, "offsets", shape=(*cells, 3), kind="n")
                val = decode_grasp_grid(pts, offsets, flat)
                val["mu"] = scores.reshape(-1)[flat].astype(np.float32)
        self.items[oid] = val
        if len(self.items) > self.size:
            self.items.popitem(last=False)
        return val


def _scene_collision(root: Path, scene: int) -> list[np.ndarray] | None:
    p = root / "collision_label" / f"scene_{scene:04d}" / "collision_labels.npz"
    if not p.is_file():
        return None
    with open_npz(p) as z:
        return [npz_field(p, z, f"arr_{k}") for k in range(len(z.files))]


def _suction_dense(root: Path, scene: int, ids: np.ndarray, T_world_model: np.ndarray) -> SuctionTable | None:
    parts = []
    wrench_p = root / "wrench_label" / f"{scene:04d}_wrench.npz"
    coll_p = root / "suction_collision_label" / f"{scene:04d}_collision.npz"
    if not coll_p.is_file():
        coll_p = root / "collision_label" / f"{scene:04d}_collision.npz"  # suctionnetAPI loadCollisionLabels path
    wrench = open_npz(wrench_p) if wrench_p.is_file() else None
    coll = open_npz(coll_p) if coll_p.is_file() else None
    any_seal = False
    rows: list[np.ndarray] = []
    try:
        for k, oid in enumerate(ids):
            p = root / "seal_label" / f"{int(oid):03d}_seal.npz"
            if not p.is_file():
                continue
            any_seal = True
            with open_npz(p) as z:
                pts = npz_field(p, z, "points", shape=(None, 3), kind="n")
                nrm = npz_field(p, z, "normals", shape=(len(pts), 3), kind="n")
                seal = npz_field(p, z, "scores", shape=(len(pts),), kind="n")
                own = npz_field(p, z, "collision", shape=(len(pts),)) if "collision" in z else np.zeros(len(pts), bool)
                src = ({f: npz_field(p, z, f, shape=(len(pts),), kind="n") for f in SUCTION_SOURCE_FIELDS}
                       if all(f in z for f in SUCTION_SOURCE_FIELDS) else None)
            w = (npz_field(wrench_p, wrench, f"arr_{k}", shape=(len(pts),), kind="n") if wrench is not None
                 else np.full(len(pts), np.nan))
            c = npz_field(coll_p, coll, f"arr_{k}", shape=(len(pts),)) if coll is not None else np.zeros(len(pts), bool)
            collision = own.astype(bool) | c.astype(bool)
            if src is not None:  # our export: this scene's own rows, in their order; the seal already holds the
                sel = np.flatnonzero((src["graspfactory_scene"] == scene) & (src["graspfactory_object"] == k))
                sel = sel[np.argsort(src["graspfactory_row"][sel], kind="stable")]  # protrusion (seal 0)
                pts, nrm, seal, w, collision = pts[sel], nrm[sel], seal[sel], w[sel], c[sel].astype(bool)
                rows.append(src["graspfactory_row"][sel])
            T = T_world_model[k]
            pw, nw = dataset_frames.suctionnet_to_ours(pts @ T[:3, :3].T + T[:3, 3], nrm @ T[:3, :3].T)
            wv = np.where(np.isfinite(w), w, 1.0)
            parts.append(SuctionTable(point=pw, normal=nw, object_index=np.full(len(pts), k), seal=seal, wrench=w,
                                      flatness=np.full(len(pts), np.nan), collision=collision,
                                      score=np.where(collision, 0.0, seal * wv)))
    finally:
        for z in (wrench, coll):
            if z is not None:
                z.close()
    if not any_seal:
        return None
    out = SuctionTable.concat(parts)
    if rows and len(rows) == len(parts):  # our export: the scene's table in its original row order
        out = out.take(np.argsort(np.concatenate(rows), kind="stable"))
    return out


def read_grasp_array(path: Path) -> np.ndarray:
    """(N, 17) graspnetAPI array (``GraspGroup.save_npy``)."""
    return load_npy(path, shape=(None, 17), kind="n")


def read_suction_array(path: Path) -> np.ndarray:
    """(N, 8) or (N, 7) SuctionNet array [score, direction(3), point(3)(, object_id)] from ``arr_0`` of an npz."""
    with open_npz(path) as z:
        arr = npz_field(path, z, "arr_0", kind="n")
    if arr.ndim != 2 or arr.shape[1] not in (7, 8):
        raise ConversionError(path, "arr_0", f"expected shape (N, 8) or (N, 7), got {arr.shape}")
    return arr


# --------------------------------------------------------------------------------------------- import


def available_scenes(root: Path) -> list[int]:
    d = Path(root) / "scenes"
    if not d.is_dir():
        raise ConversionError(root, "scenes", "folder not found (expected <root>/scenes/scene_XXXX)")
    out = []
    for p in sorted(d.glob("scene_*")):
        try:
            out.append(int(p.name.split("_")[1]))
        except ValueError:
            continue
    return out


def _model_path(root: Path, oid: int) -> Path | None:
    for name in ("nontextured.ply", "textured.obj", "textured.ply"):
        p = root / "models" / f"{oid:03d}" / name
        if p.is_file():
            return p
    return None


def scene_object_ids(root: Path, scene: int) -> np.ndarray:
    """``object_id_list.txt`` of a scene → (M,) int64 model ids."""
    idl = Path(root) / "scenes" / f"scene_{scene:04d}" / "object_id_list.txt"
    if not idl.is_file():
        raise ConversionError(idl, "", "file not found")
    try:
        return np.array([int(x) for x in idl.read_text().split()], np.int64)
    except ValueError:
        raise ConversionError(idl, "", "expected one integer object id per line") from None


def load_models(root: Path, ids: Iterable[int], *, bad_mesh: str = "error",
                cache: dict[int, tuple[ObjectAsset, np.ndarray]] | None = None) -> dict[int, tuple[ObjectAsset, np.ndarray]]:
    """Model meshes ``models/III/nontextured.ply`` → {id: (ObjectAsset, com in the model frame)}."""
    cache = {} if cache is None else cache
    for oid in ids:
        oid = int(oid)
        if oid in cache:
            continue
        mp = _model_path(Path(root), oid)
        if mp is None:
            raise ConversionError(Path(root) / "models" / f"{oid:03d}" / "nontextured.ply", "", "model mesh not found")
        v, f = load_mesh(mp, field="vertices")
        cache[oid] = make_asset(f"graspnet/{oid:03d}", "graspnet", v, f, file=mp, field="vertices", bad_mesh=bad_mesh)
    return cache


def import_graspnet(root: Path, *, scenes: Sequence[int] | None = None, camera: str = "realsense",
                    views: Sequence[int] | None = None, fric_max: float = 0.4, keep: str = "positive",
                    grasp_source: str = "auto", max_grasps_per_object: int | None = None,
                    suction: bool = True, table_size: float = 1.0, seed: int = 0,
                    stats: dict | None = None, models: dict[int, tuple[ObjectAsset, np.ndarray]] | None = None,
                    bad_mesh: str = "error", workers: int = 2) -> Iterator[SceneRecord]:
    """GraspNet-1Billion root → one SceneRecord per (scene, camera), with the selected views (a generator).

    scenes : scene ids (default: all under ``scenes/``).  views : annotation ids (default: all depth frames).
    fric_max : μ threshold of ``success`` (graspnetAPI's ``fric_coef_thresh``, 0.4).  keep : ``"positive"``
    (0 < μ ≤ fric_max, no self / scene collision, like ``loadGrasp``) or ``"valid"`` (every μ > 0 cell; cells
    in collision kept with ``collision`` set).  grasp_source : ``"labels"`` (dense grasp_label files),
    ``"arrays"`` (``grasps/`` 17-float arrays of the first selected view), ``"auto"`` (labels when present) or
    ``"none"``.  max_grasps_per_object : random subset per object (rng ``scene_rng(seed, scene, "label")``).
    Object poses are those of the first selected view (the scenes are static). ``stats`` (optional dict)
    receives ``bytes_read``. ``workers`` threads decode the PNG frames (the decoder releases the GIL).
    """
    from graspfactory.factory.core.rng import scene_rng

    root = Path(root)
    if camera not in CAMERAS:
        raise ValueError(f"camera: got {camera!r}; allowed: {', '.join(CAMERAS)}")
    if keep not in ("positive", "valid"):
        raise ValueError(f"keep: got {keep!r}; allowed: positive, valid")
    if grasp_source not in ("auto", "labels", "arrays", "none"):
        raise ValueError(f"grasp_source: got {grasp_source!r}; allowed: auto, labels, arrays, none")
    have = available_scenes(root)
    scenes = list(have if scenes is None else scenes)
    missing = sorted(set(scenes) - set(have))
    if missing:
        raise ConversionError(root / "scenes", f"scene_{missing[0]:04d}", "scene folder not found")
    labels = _LabelCache(root, fric_max, keep if grasp_source != "none" else "positive")
    assets: dict[int, tuple[ObjectAsset, np.ndarray]] = {} if models is None else models
    stats = stats if stats is not None else {}
    stats.setdefault("bytes_read", 0)
    T_world_table = translate([table_size / 2, table_size / 2, 0.0])
    for s in scenes:
        sdir = root / "scenes" / f"scene_{s:04d}"
        cdir = sdir / camera
        ids = scene_object_ids(root, s)
        K = load_npy(cdir / "camK.npy", shape=(3, 3), kind="n").astype(np.float64)
        cam_poses = load_npy(cdir / "camera_poses.npy", shape=(None, 4, 4), kind="n", finite=True)
        cam0 = load_npy(cdir / "cam0_wrt_table.npy", shape=(4, 4), kind="n", finite=True)
        frames_here = sorted(int(p.stem) for p in (cdir / "depth").glob("*.png"))
        sel = list(frames_here if views is None else views)
        absent = sorted(set(sel) - set(frames_here))
        if absent:
            raise ConversionError(cdir / "depth" / f"{absent[0]:04d}.png", "", "file not found (view not in this scene)")
        if any(a >= len(cam_poses) for a in sel):
            raise ConversionError(cdir / "camera_poses.npy", "<array>", f"has {len(cam_poses)} poses; view {max(sel)} requested")
        lut = np.full(256, -1, np.int16)
        for k, oid in enumerate(ids):
            if 0 <= oid + 1 < 256:
                lut[oid + 1] = k
        if not sel:
            raise ConversionError(cdir / "depth", "", "no views selected")
        # object poses (and the depth factor) from the first selected view: the scenes are static
        a0 = sel[0]
        meta_p, xml_p = cdir / "meta" / f"{a0:04d}.mat", cdir / "annotations" / f"{a0:04d}.xml"
        factor = 1000.0
        if meta_p.is_file():
            meta = read_meta(meta_p)
            factor = meta["factor_depth"]
            if not np.allclose(meta["K"], K, rtol=1e-6, atol=1e-6):
                log.warning("%s: intrinsic_matrix differs from camK.npy; using camK.npy", meta_p)
            src_p, src_field = meta_p, "cls_indexes"
        elif xml_p.is_file():
            meta = read_annotation_xml(xml_p)
            src_p, src_field = xml_p, "obj_id"
        else:
            raise ConversionError(meta_p, "", f"file not found (nor annotations/{a0:04d}.xml)")
        stats["bytes_read"] += src_p.stat().st_size
        Tc_l = [T_world_table @ cam0 @ cam_poses[a] for a in sel]
        pos = {int(i): j for j, i in enumerate(meta["ids"])}
        miss = [int(o) for o in ids if int(o) not in pos]
        if miss:
            raise ConversionError(src_p, src_field, f"object {miss[0]} of object_id_list.txt has no pose")
        T_world_model = np.array([Tc_l[0] @ meta["T_cam_model"][pos[int(o)]] for o in ids]).reshape(-1, 4, 4)

        def load_frame(a: int, cdir: Path = cdir, factor: float = factor, lut: np.ndarray = lut
                       ) -> tuple[np.ndarray, np.ndarray, int]:
            dp, lp = cdir / "depth" / f"{a:04d}.png", cdir / "label" / f"{a:04d}.png"
            depth_raw = read_png(dp, "uint16")
            label = read_png(lp, "uint8") if lp.is_file() else None
            nbytes = dp.stat().st_size + (lp.stat().st_size if label is not None else 0)
            if label is not None and label.shape != depth_raw.shape:
                raise ConversionError(lp, "<image>", f"shape {label.shape} differs from the depth image {depth_raw.shape}")
            d = depth_raw.astype(np.float32) / np.float32(factor)
            m = lut[label] if label is not None else np.full(d.shape, -1, np.int16)
            m[depth_raw == 0] = -2
            return d, m, nbytes

        # the per-object label files (zlib inflate, which releases the GIL) load on one thread of their own while
        # the frames decode: the scene's later labels.get() calls then hit the cache. Errors are not lost: a
        # failed get caches nothing, so the main thread's own get raises it again.
        label_bytes_before = labels.bytes_read
        prefetch = None
        if workers > 1 and grasp_source in ("auto", "labels"):
            import threading

            todo = [int(o) for o in ids][: labels.size]

            def _prefetch(todo: list[int] = todo) -> None:
                for o in todo:
                    try:
                        labels.get(o)
                    except Exception:  # noqa: BLE001 - re-raised by the main thread's get
                        return

            prefetch = threading.Thread(target=_prefetch, daemon=True)
            prefetch.start()
        # PNG decoding releases the GIL: decode the frames on a few threads, in order
        if workers > 1 and len(sel) > 1:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(max_workers=workers) as ex:
                loaded = list(ex.map(load_frame, sel))
        else:
            loaded = [load_frame(a) for a in sel]
        depth_l = [x[0] for x in loaded]
        mask_l = [x[1] for x in loaded]
        stats["bytes_read"] += sum(x[2] for x in loaded)
        del loaded
        # objects
        objs, T_world_obj = [], []
        for k, oid in enumerate(ids):
            oid = int(oid)
            if oid not in assets:
                load_models(root, [oid], bad_mesh=bad_mesh, cache=assets)
                stats["bytes_read"] += _model_path(root, oid).stat().st_size
            a, com = assets[oid]
            objs.append(a)
            T_world_obj.append(T_world_model[k] @ translate(com))
        views_p = DepthViews(K=K, T_world_cam=np.array(Tc_l), depth=np.stack(depth_l), mask=np.stack(mask_l))
        # grasps
        src = grasp_source
        if src == "auto":
            src = "labels" if any((root / "grasp_label" / f"{int(o):03d}_labels.npz").is_file() for o in ids) else "arrays"
        rng = scene_rng(seed, s, "label")
        parts = []
        if prefetch is not None:
            prefetch.join()
        if src == "labels":
            dense_tip = float((_export_info(root).get("dense_labels") or {}).get("tip_offset", 0.0))
            scoll = _scene_collision(root, s)
            before = label_bytes_before
            for k, oid in enumerate(ids):
                lab = labels.get(int(oid))
                if lab is None:
                    continue
                sc = np.zeros(len(lab["flat"]), bool)
                if scoll is not None:
                    if k >= len(scoll):
                        raise ConversionError(root / "collision_label" / f"scene_{s:04d}" / "collision_labels.npz",
                                              f"arr_{k}", "missing")
                    sc = scoll[k].reshape(-1)[lab["flat"]].astype(bool)
                collision = sc.copy()
                keep_rows = ~sc if keep == "positive" else np.ones(len(sc), bool)
                rows = np.flatnonzero(keep_rows)
                if max_grasps_per_object is not None and len(rows) > max_grasps_per_object:
                    rows = np.sort(rng.choice(rows, size=max_grasps_per_object, replace=False))
                Tm = dataset_frames.graspnet_to_ours(lab["R"][rows], lab["t"][rows], lab["depth"][rows])
                Tm[:, :3, 3] -= dense_tip * Tm[:, :3, 2]  # our export: centre = point + (depth − tip_offset)·approach
                mu = lab["mu"][rows]
                parts.append(grasp_table(T_world_model[k][None] @ Tm, lab["width"][rows], k,
                                         success=(mu <= fric_max) & ~collision[rows], collision=collision[rows], min_mu=mu))
            stats["bytes_read"] += labels.bytes_read - before
        elif src == "arrays":
            p = root / "grasps" / f"scene_{s:04d}" / camera / f"{sel[0]:04d}.npy"
            if p.is_file():
                arr = read_grasp_array(p)
                stats["bytes_read"] += p.stat().st_size
                parts.append(_grasps_from_array(arr, Tc_l[0], ids, fric_max, _export_info(root)))
        from graspfactory.factory.core.payloads import GraspTable

        grasps = GraspTable.concat(parts) if parts else GraspTable.empty()
        suc = None
        if suction:
            suc = _suction_dense(root, s, ids, T_world_model)
            p = root / "suction" / f"scene_{s:04d}" / camera / "suction" / f"{sel[0]:04d}.npz"
            if suc is None and p.is_file():
                suc = _suction_from_array(read_suction_array(p), Tc_l[0], ids)
        state = SceneState(assets=tuple(objs), T_world_obj=np.array(T_world_obj).reshape(-1, 4, 4),
                           workspace_min=np.array([0.0, 0.0, -0.05]),
                           workspace_max=np.array([table_size, table_size, 0.5]),
                           table_size=np.array([table_size, table_size]))
        yield make_record(s, state, views=views_p, grasps=grasps, suction=suc, seed=seed)


def _export_info(root: Path) -> dict:
    """``graspfactory_export.json`` of a root written by :func:`export_graspnet` ({} for GraspNet's own data)."""
    p = Path(root) / "graspfactory_export.json"
    return json.loads(p.read_text()) if p.is_file() else {}


def _grasps_from_array(arr: np.ndarray, T_world_cam: np.ndarray, ids: np.ndarray, fric_max: float,  # noqa: ANN202
                       info: dict | None = None):
    """(N, 17) arrays → GraspTable. With ``info`` from our own export, its fingertip shift (``tip_offset``) and
    width clearance (``width_clearance``) are undone, so export → import is the identity on centred grasps."""
    info = info or {}
    R = arr[:, 4:13].reshape(-1, 3, 3)
    T = T_world_cam[None] @ dataset_frames.graspnet_to_ours(R, arr[:, 13:16], arr[:, 3])
    tip = float(info.get("tip_offset", 0.0))
    T[:, :3, 3] -= tip * T[:, :3, 2]
    width = np.maximum(arr[:, 1] - 2.0 * float(info.get("width_clearance", 0.0)), 0.0)
    pos = {int(o): k for k, o in enumerate(ids)}
    obj_index = np.array([pos.get(int(o), -1) for o in arr[:, 16]], np.int16)
    mu = (1.1 - arr[:, 0]).astype(np.float32)
    return grasp_table(T, width, obj_index, success=mu <= np.float32(fric_max), min_mu=mu)


def _suction_from_array(arr: np.ndarray, T_world_cam: np.ndarray, ids: np.ndarray) -> SuctionTable:
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    p, n = dataset_frames.suctionnet_to_ours(arr[:, 4:7] @ R.T + t, arr[:, 1:4] @ R.T)
    pos = {int(o): k for k, o in enumerate(ids)}
    oi = np.array([pos.get(int(o), -1) for o in arr[:, 7]], np.int16) if arr.shape[1] == 8 else np.full(len(arr), -1)
    nan = np.full(len(arr), np.nan)
    return SuctionTable(point=p, normal=n, object_index=oi, seal=nan, wrench=nan, flatness=nan,
                        collision=np.zeros(len(arr), bool), score=arr[:, 0])


# --------------------------------------------------------------------------------------------- export


def grasps_to_array(T_cam_grasp: np.ndarray, width: np.ndarray, mu: np.ndarray, object_id: np.ndarray,
                    depth: float = dataset_frames.GN_DEFAULT_DEPTH) -> np.ndarray:
    """Grasps (camera frame, poses whose origin is where GraspNet's fingertips go minus ``depth`` along the
    approach: :func:`dataset_frames.ours_to_graspnet`) → (N, 17) float64 graspnetAPI array: score = 1.1 − μ, height 0.02,
    R row-major."""
    n = len(T_cam_grasp)
    R, t = dataset_frames.ours_to_graspnet(T_cam_grasp, depth)
    out = np.zeros((n, 17))
    out[:, 0] = 1.1 - np.asarray(mu, np.float64)
    out[:, 1] = width
    out[:, 2] = GRASP_HEIGHT
    out[:, 3] = depth
    out[:, 4:13] = R.reshape(n, 9)
    out[:, 13:16] = t
    out[:, 16] = object_id
    return out


#: GraspNet's gripper model as its evaluator builds it (graspnetAPI ``eval_utils.collision_detection``), grasp
#: frame of graspnetAPI (x approach, y closing, z height), m: fingers x ∈ (−DEPTH_BASE, depth), |y| ∈ (w/2, w/2 +
#: FINGER_WIDTH), |z| < HEIGHT/2; palm x ∈ (−DEPTH_BASE − FINGER_WIDTH, −DEPTH_BASE]; "empty" below EMPTY_POINTS
#: object points between the fingers; its evaluator's model points are the PLY sampled at MODEL_VOXEL.
GN_EVAL = {"HEIGHT": 0.02, "DEPTH_BASE": 0.02, "FINGER_WIDTH": 0.01, "EMPTY_POINTS": 10, "MODEL_VOXEL": 0.008}
#: Opening added on each side of the contact width in exported grasps, m (GraspNet's fingers then clear the faces).
WIDTH_CLEARANCE = 0.005
#: Largest exported surface edge of a model PLY, m (dense surfaces: GraspNet's evaluator uses the vertices).
MODEL_EDGE = 0.003


def graspnet_gripper_points(points: np.ndarray, row: np.ndarray) -> tuple[int, bool]:
    """GraspNet's evaluator gripper against points: (points between the fingers, any point in a finger or the palm).

    points : (P, 3) m in the array's frame (camera); row : one (17,) graspnetAPI grasp. A grasp is "empty" when
    the first value is below ``GN_EVAL["EMPTY_POINTS"]`` and "in collision" when the second is True."""
    g = GN_EVAL
    R = row[4:13].reshape(3, 3)
    q = (np.asarray(points, float) - row[13:16]) @ R  # graspnetAPI grasp frame
    w, depth = float(row[1]), float(row[3])
    m1 = np.abs(q[:, 2]) < g["HEIGHT"] / 2
    m2 = (q[:, 0] > -g["DEPTH_BASE"]) & (q[:, 0] < depth)
    left = m1 & m2 & (q[:, 1] > -(w / 2 + g["FINGER_WIDTH"])) & (q[:, 1] < -w / 2)
    right = m1 & m2 & (q[:, 1] < w / 2 + g["FINGER_WIDTH"]) & (q[:, 1] > w / 2)
    bottom = m1 & (np.abs(q[:, 1]) < w / 2 + g["FINGER_WIDTH"]) & (q[:, 0] <= -g["DEPTH_BASE"]) & \
        (q[:, 0] > -(g["DEPTH_BASE"] + g["FINGER_WIDTH"]))
    inner = m1 & m2 & (np.abs(q[:, 1]) <= w / 2)
    return int(inner.sum()), bool((left | right | bottom).any())


def graspnet_depth(gripper) -> float:  # noqa: ANN001
    """graspnetAPI ``depth`` (m) whose finger boxes span our fingers: GraspNet's fingers reach ``DEPTH_BASE`` behind
    the grasp point to ``depth`` past it, so ``depth = finger_length − DEPTH_BASE`` puts its bottom plate at our palm
    face (Franka: 0.03), clipped to GraspNet's label depths [0.01, 0.04]."""
    return float(np.clip(float(gripper.finger_length) - GN_EVAL["DEPTH_BASE"], 0.01, 0.04))


def export_grasp_frames(g, tip_offset: float, clearance: float = WIDTH_CLEARANCE, *,
                        surfaces: Sequence[np.ndarray] | None = None,
                        depth: float = dataset_frames.GN_DEFAULT_DEPTH, reach: float = 0.04) -> tuple[np.ndarray, np.ndarray]:
    """Our grasps → (poses whose origin is our *fingertip* centre (N, 4, 4), GraspNet widths (N,) m).

    Each grasp is first centred on its contacts (the centre moved along the closing axis to the contacts'
    midpoint, where both are known), then moved ``tip_offset`` along the approach, so GraspNet's fingertips
    (``t + depth · approach``) sit at ours. Width: the contact width plus ``clearance`` on each side; with
    ``surfaces`` (one (P, 3) m world array per object index: the object's dense true surface, the points GraspNet's
    evaluator sees), at least the object's own extent across GraspNet's finger volume (|y| < HEIGHT/2, from the
    tips back ``depth + DEPTH_BASE``, within ``reach`` = half our max opening of the centre: what lies between our
    open pads), measured both ways from the centre, plus the clearance — so GraspNet's
    fingers clear the true mesh where our contacts were found on its convex parts. Capped at 0.1 m (GraspNet's
    largest width)."""
    T = grasp_poses(g)
    c = np.asarray(g.contacts, float)
    ok = np.all(np.isfinite(c), axis=(1, 2))
    x = T[:, :3, 0]
    mid = c.mean(axis=1)
    shift = np.where(ok, np.sum((np.where(ok[:, None], mid, 0.0) - T[:, :3, 3]) * x, axis=1), 0.0)
    T[:, :3, 3] += shift[:, None] * x + tip_offset * T[:, :3, 2]
    half = 0.5 * np.asarray(g.width, float)
    if surfaces is not None:
        span = depth + GN_EVAL["DEPTH_BASE"]
        for i, k in enumerate(np.asarray(g.object_index, np.int64)):
            if not (0 <= k < len(surfaces)) or len(surfaces[k]) == 0:
                continue
            q = (np.asarray(surfaces[k], float) - T[i, :3, 3]) @ T[i, :3, :3]  # grasp frame, origin at the tips
            inside = (np.abs(q[:, 1]) < GN_EVAL["HEIGHT"] / 2) & (q[:, 2] <= 0.0) & (q[:, 2] > -span)
            inside &= np.abs(q[:, 0]) < reach  # between our open pads; beyond them the hand was checked clear
            if inside.any():
                half[i] = max(half[i], float(np.abs(q[inside, 0]).max()))
    return T, np.minimum(2.0 * half + 2.0 * clearance, 0.1)


def model_surface(vertices: np.ndarray, faces: np.ndarray, edge: float = MODEL_EDGE) -> tuple[np.ndarray, np.ndarray]:
    """The dense model surface written as a model PLY (:func:`labelers.graspnet_rule.model_surface`)."""
    from graspfactory.labelers.graspnet_rule import model_surface as surface

    return surface(vertices, faces, edge)


def _graspnet_rule_rows(state, Tg: np.ndarray, gw: np.ndarray, gk, depth: float):  # noqa: ANN001, ANN202
    """The exported rows that GraspNet's rule calls right, with its μ: (Tg, gw, grasps, μ (M,), rejected count)."""
    from graspfactory.labelers import graspnet_rule as gr

    scene = gr.GraspNetScene(state)
    z = Tg[:, :3, 2]
    gg = gr.GNGrasps(Tg[:, :3, 3] - depth * z, Tg[:, :3, :3] @ gr.M_GN.T, np.minimum(gw, gr.GN_HAND["MAX_WIDTH"]),
                     np.full(len(Tg), float(depth)))
    v = gr.judge_grasps(scene, gg, scene.assign(gg.t))
    good = np.flatnonzero(v.good)
    return Tg[good], gw[good], gk.take(good), np.clip(v.score[good], 0.1, 1.0), int(len(Tg) - len(good))


def export_graspnet(records: Iterable[SceneRecord], out_dir: Path, *, camera: str = "realsense",
                    depth: float | None = None, fric_max: float = float("inf"),
                    scene_ids: Sequence[int] | None = None, gripper=None,
                    width_clearance: float = WIDTH_CLEARANCE, cup=None,  # noqa: ANN001
                    fit_width: bool = True, dense_labels: bool = False, dense_config=None,  # noqa: ANN001
                    progress: bool = True, graspnet_rule: bool = True) -> dict[str, int]:
    """Write a graspnetAPI-shaped root: models, scene folders per record (scene id = record index), and per view
    ``grasps/scene_XXXX/<camera>/AAAA.npy`` (N, 17) and ``suction/scene_XXXX/<camera>/suction/AAAA.npz``.

    Object ids: the dataset's unique assets in order of first appearance (``models/graspfactory_ids.json``
    maps id → asset_id); models are written in our object frame as dense surfaces (edges <= ``MODEL_EDGE``:
    GraspNet's evaluator takes the PLY's vertices as the object's points). Exported grasps: the labels that
    *succeeded* (``success``: the physics trial where one ran, else force closure at the simulated friction),
    not in collision, with a finite ``min_mu`` ≤ ``fric_max``; score = 1.1 − clip(μ, 0.1, 1.0); the others are
    counted in ``{"grasps": n, "skipped": m}``. Poses (:func:`export_grasp_frames`): centred on the contacts,
    GraspNet's fingertips at ours (``gripper.tip_offset``, default the Franka preset), width + 2 ×
    ``width_clearance`` (widened where the true surface reaches wider, see :func:`export_grasp_frames`); ``depth``
    default :func:`graspnet_depth` (GraspNet's finger boxes span ours). ``fit_width=False`` writes the contact width
    + clearance only (export → import is then the identity on widths). ``graspfactory_export.json`` at the root says so (and lets the importer undo it). Depth is
    written as uint16 mm (0.5 mm rounding). Records without views get only ``object_id_list.txt``.
    scene_ids : GraspNet scene id per record position (a dataset converted from GraspNet keeps them in its
    spec); default the record index.
    Suction tables also go out in SuctionNet-1Billion's own layout (:func:`export_suctionnet_labels`: per-object
    ``seal_label``, per-scene ``wrench_label`` and ``suction_collision_label``; ``cup`` = the dataset's
    ``SuctionCupSpec``, default SuctionNet's 1 cm cup), counted in ``seal_points`` / ``suction_skipped``.
    dense_labels : also write GraspNet's dense labels (:func:`export_dense_labels`): ``grasp_label/III_labels.npz``
    per model and ``collision_label/scene_XXXX/collision_labels.npz`` per scene, by :mod:`labelers.dense` with
    GraspNet's gripper (the ``graspnet`` preset) and ``dense_config`` (a ``labelers.dense.DenseConfig``, default
    GraspNet's grid); counted in ``dense_objects`` / ``dense_points`` / ``dense_seconds``; ``progress`` shows a bar.
    graspnet_rule : (default) each exported row is judged by GraspNet's own rule on its exported frame and width
    (:mod:`labelers.graspnet_rule`: graspnetAPI's point hand against the voxel-sampled model points and the table
    lattice, dex-net's fingertip force closure on a GraspNet-like SDF of the true mesh): the stored μ (score =
    1.1 − μ) is the least μ of GraspNet's list in closure, and rows GraspNet's evaluator would call wrong (collision,
    empty, no closure up to μ = 1.2) are left out, counted in ``graspnet_rule_rejected``. ``False``: our labels'
    ``min_mu`` clipped to [0.1, 1.0], every row kept.
    """
    if camera not in CAMERAS:
        raise ValueError(f"camera: got {camera!r}; allowed: {', '.join(CAMERAS)}")
    out_dir = Path(out_dir)
    names = AssetNames()
    (out_dir / "models").mkdir(parents=True, exist_ok=True)
    counts = {"grasps": 0, "skipped": 0, "suction": 0}
    suction_scenes: list[tuple[int, SceneState, np.ndarray, SuctionTable]] = []
    if gripper is None:
        from graspfactory.labelers.gripper import preset

        gripper = preset("franka")
    tip_offset = float(gripper.tip_offset)
    depth = graspnet_depth(gripper) if depth is None else float(depth)
    dense: dict[int, np.ndarray] = {}  # model id → dense surface vertices (the exported PLY's), object frame
    dense_writer = _DenseLabelWriter(out_dir, dense_config, progress) if dense_labels else None
    (out_dir / "graspfactory_export.json").write_text(json.dumps({
        "rows": "rows with success (physics SUCCESS where a trial ran, else force closure at the simulated "
                "friction), not in collision, min_mu <= fric_max",
        "score": ("1.1 - clip(mu, 0.1, 1.0), mu = the least mu of (0.2, ..., 1.2) closing the exported grasp by "
                  "GraspNet's rule (graspnetAPI eval_grasp: fingertip line, dex-net SDF); rows it calls wrong left out")
        if graspnet_rule else "1.1 - clip(min_mu, 0.1, 1.0)", "graspnet_rule": bool(graspnet_rule), "fric_max": fric_max if np.isfinite(fric_max) else None,
        "tip_offset": tip_offset, "width_clearance": float(width_clearance), "depth": float(depth),
        "gripper": gripper.name, "centred_on_contacts": True, "model_edge": MODEL_EDGE,
        "width": ("contact width, widened to the object's true surface across GraspNet's finger volume, "
                  "+ 2 x width_clearance") if fit_width else "contact width + 2 x width_clearance",
        **({"dense_labels": dense_writer.manifest()} if dense_writer is not None else {})}, indent=1))
    for pos, r in enumerate(records):
        sid = int(scene_ids[pos]) if scene_ids is not None else r.index
        st, v = r.scene, r.views
        sdir = out_dir / "scenes" / f"scene_{sid:04d}"
        sdir.mkdir(parents=True, exist_ok=True)
        ids = []
        for a in st.assets:
            i, _, new = names.add(a)
            ids.append(i)
            if i not in dense:
                dv, df = model_surface(a.vertices, a.faces)
                dense[i] = dv
                if new:
                    write_ply(out_dir / "models" / f"{i:03d}" / "nontextured.ply", dv, df)
        ids = np.array(ids, np.int64)
        (sdir / "object_id_list.txt").write_text("".join(f"{i}\n" for i in ids))
        if dense_writer is not None:
            dense_writer.scene(sid, st, ids)
        np.save(sdir / "rs_wrt_kn.npy", np.eye(4))
        if len(r.labels.suction):  # SuctionNet's per-object / per-scene label files, written after the loop
            suction_scenes.append((sid, st, ids, r.labels.suction))
        g = r.labels.grasps
        keep = g.success & ~g.collision & np.isfinite(g.min_mu) & (g.min_mu <= fric_max)
        counts["skipped"] += int(np.sum(~keep))
        if not v.num_views:
            if len(g):
                log.warning("export graspnet: record %d has no views; its grasps need a camera frame, skipped", r.index)
            continue
        cdir = sdir / camera
        cdir.mkdir(parents=True, exist_ok=True)
        centre = (st.workspace_min[:2] + st.workspace_max[:2]) / 2
        T_table_world = translate([-centre[0], -centre[1], 0.0])
        np.save(cdir / "camK.npy", np.asarray(v.K, np.float64))
        np.save(cdir / "camera_poses.npy", invert_transform(v.T_world_cam[0])[None] @ v.T_world_cam)
        np.save(cdir / "cam0_wrt_table.npy", T_table_world @ v.T_world_cam[0])
        gk = g.take(np.flatnonzero(keep))
        surf = [dense[int(i)] @ np.asarray(T, float)[:3, :3].T + np.asarray(T, float)[:3, 3]
                for i, T in zip(ids, st.T_world_obj, strict=True)] if fit_width else None
        Tg, gw = export_grasp_frames(gk, tip_offset, width_clearance, surfaces=surf, depth=depth,
                                     reach=0.5 * float(gripper.max_opening))
        mu_out = np.clip(gk.min_mu, 0.1, 1.0)
        if graspnet_rule and len(gk):
            Tg, gw, gk, mu_out, rejected = _graspnet_rule_rows(st, Tg, gw, gk, depth)
            counts["graspnet_rule_rejected"] = counts.get("graspnet_rule_rejected", 0) + rejected
        oid_g = np.where(gk.object_index >= 0, ids[np.clip(gk.object_index, 0, max(len(ids) - 1, 0))] if len(ids) else -1, -1)
        su = r.labels.suction
        oid_s = np.where(su.object_index >= 0, ids[np.clip(su.object_index, 0, max(len(ids) - 1, 0))] if len(ids) else -1, -1)
        lut = np.zeros(len(st.assets) + 3, np.uint8)
        lut[:len(ids)] = (ids + 1).astype(np.uint8)
        for a in range(v.num_views):
            T_cw = invert_transform(v.T_world_cam[a])
            T_cam_model = T_cw[None] @ st.T_world_obj
            mm = np.clip(np.rint(v.depth[a].astype(np.float64) * 1000.0), 0, 65535).astype(np.uint16)
            write_png(cdir / "depth" / f"{a:04d}.png", mm)
            mask = v.mask[a].astype(np.int64)
            write_png(cdir / "label" / f"{a:04d}.png", np.where(mask >= 0, lut[np.clip(mask, 0, None)], 0).astype(np.uint8))
            if v.rgb is not None:
                write_png(cdir / "rgb" / f"{a:04d}.png", np.asarray(v.rgb[a], np.uint8))
            write_meta(cdir / "meta" / f"{a:04d}.mat", ids, T_cam_model, v.K)
            write_annotation_xml(cdir / "annotations" / f"{a:04d}.xml", ids, T_cam_model)
            gp = out_dir / "grasps" / f"scene_{sid:04d}" / camera / f"{a:04d}.npy"
            gp.parent.mkdir(parents=True, exist_ok=True)
            np.save(gp, grasps_to_array(T_cw[None] @ Tg, gw, mu_out, oid_g, depth))
            if len(su):
                sp = out_dir / "suction" / f"scene_{sid:04d}" / camera / "suction" / f"{a:04d}.npz"
                sp.parent.mkdir(parents=True, exist_ok=True)
                pt = su.point.astype(np.float64) @ T_cw[:3, :3].T + T_cw[:3, 3]
                dr = su.normal.astype(np.float64) @ T_cw[:3, :3].T
                np.savez(sp, arr_0=np.concatenate([su.score[:, None], dr, pt, oid_s[:, None]], axis=1).astype(np.float64))
        counts["grasps"] += len(gk)
        counts["suction"] += len(su)
    if suction_scenes:
        sn = export_suctionnet_labels(suction_scenes, out_dir, len(names.assets), cup)
        counts["seal_points"], counts["suction_skipped"] = sn["seal_points"], sn["skipped"]
    (out_dir / "models" / "graspfactory_ids.json").write_text(
        json.dumps({f"{i:03d}": {"asset_id": a.asset_id, "mesh_hash": a.mesh_hash} for i, a in enumerate(names.assets)}, indent=1))
    if dense_writer is not None:
        counts.update(dense_writer.counts())
    return counts


# --------------------------------------------------------------------------------------------- dense labels


class _DenseLabelWriter:
    """Writes GraspNet's dense label files while :func:`export_graspnet` walks the records (see
    :func:`export_dense_labels`): each model's ``grasp_label`` on its first appearance, each scene's
    ``collision_label`` right away. Keeps per model only the points and the self-collision mask."""

    def __init__(self, out_dir: Path, config=None, progress: bool = True) -> None:  # noqa: ANN001
        from graspfactory.labelers.dense import DenseConfig
        from graspfactory.labelers.gripper import preset

        self.out_dir = Path(out_dir)
        self.config = DenseConfig() if config is None else config
        self.gripper = preset("graspnet")
        self.progress = progress
        self.labels: dict[int, object] = {}
        self.points = 0
        self.seconds = 0.0
        self.scenes = 0

    def manifest(self) -> dict:
        """What the dense files hold (written into ``graspfactory_export.json`` under ``dense_labels``)."""
        c = self.config
        return {
            "files": ["grasp_label/III_labels.npz", "collision_label/scene_XXXX/collision_labels.npz"],
            "labeler": "graspfactory.labelers.dense", "gripper": self.gripper.name,
            "tip_offset": float(self.gripper.tip_offset), "config": c.to_dict(),
            "points": f"true surface (the model PLY's mesh) subdivided, one vertex per {c.voxel} m voxel, model frame",
            "grid": "views = Fibonacci lattice (generate_views), approach = -view, angle k*pi/12 about the approach "
                    "(batch_viewpoint_params_to_matrix), depth = fingertips past the point",
            "pose": "our grasp centre = point + (depth - tip_offset) * approach, so the importer shifts GraspNet's "
                    "t + depth * x back by tip_offset",
            "collision": "the open hand (max opening, boxes of the graspnet gripper) meets the object's own convex "
                         "parts (hulls)",
            "scores": "smallest mu level >= mu* (force closure of the pad contacts on the convex parts), "
                      "-1: no two-finger contact, mu* > 1.0, or (score_colliding false) in self collision",
            "width": "opening at which the symmetric pads first touch the object + 2 x width_clearance "
                     "(0 where score is -1)",
            "scene_collision": "own collision OR the hand meets another object's convex parts at its pose OR the "
                               "table (the half-space below its top): what loadGrasp filters on",
        }

    def _model(self, i: int, asset: ObjectAsset):  # noqa: ANN202
        import dataclasses

        from graspfactory.labelers.dense import dense_object_labels, object_points

        if i in self.labels:
            return self.labels[i]
        from tqdm.auto import tqdm

        pts = object_points(asset.vertices, asset.faces, self.config.voxel)
        with tqdm(total=len(pts), desc=f"grasp_label {i:03d}", unit="pt", disable=not self.progress,
                  dynamic_ncols=True, leave=False) as bar:
            lab = dense_object_labels(asset, self.gripper, self.config, points=pts, progress=bar.update)
        p = self.out_dir / "grasp_label" / f"{i:03d}_labels.npz"
        p.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(p, **lab.npz_arrays())
        self.points += len(lab.points)
        self.seconds += lab.seconds
        zero = np.broadcast_to(np.float32(0), lab.scores.shape)  # the scene masks need points + self collision
        self.labels[i] = dataclasses.replace(lab, width=zero, scores=zero)
        return self.labels[i]

    def scene(self, sid: int, state: SceneState, ids: np.ndarray) -> None:
        from tqdm.auto import tqdm

        from graspfactory.labelers.dense import scene_collision_masks

        labs = [self._model(int(i), a) for i, a in zip(ids, state.assets, strict=True)]
        total = sum(len(lab.points) for lab in labs)
        with tqdm(total=total, desc=f"collision_label scene_{sid:04d}", unit="pt", disable=not self.progress,
                  dynamic_ncols=True, leave=False) as bar:
            masks = scene_collision_masks(labs, state, self.gripper, progress=bar.update)
        p = self.out_dir / "collision_label" / f"scene_{sid:04d}" / "collision_labels.npz"
        p.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(p, *[m.astype(bool) for m in masks])
        self.scenes += 1

    def counts(self) -> dict[str, int | float]:
        return {"dense_objects": len(self.labels), "dense_points": self.points,
                "dense_seconds": round(self.seconds, 1), "dense_scenes": self.scenes}


def export_dense_labels(records: Iterable[SceneRecord], out_dir: Path, *, scene_ids: Sequence[int] | None = None,
                        config=None, progress: bool = True) -> dict[str, int | float]:  # noqa: ANN001
    """GraspNet-1Billion's dense label files for records (what ``export_graspnet(dense_labels=True)`` adds):

    * ``grasp_label/III_labels.npz`` per model id (the ids of :class:`AssetNames`, first appearance order, as the
      exported ``models/``): ``points`` (Np, 3) float32 m model frame, ``offsets`` (Np, 300, 12, 4, 3) float32
      [angle rad, depth m, width m], ``collision`` (Np, 300, 12, 4) bool (own object), ``scores`` (Np, 300, 12, 4)
      float32 μ level (−1 invalid) — :func:`labelers.dense.dense_object_labels` with the ``graspnet`` gripper;
    * ``collision_label/scene_XXXX/collision_labels.npz``: ``arr_k`` (Np_k, 300, 12, 4) bool per object of the
      scene in ``object_id_list`` order — :func:`labelers.dense.scene_collision_masks`.
    """
    names = AssetNames()
    w = _DenseLabelWriter(Path(out_dir), config, progress)
    for pos, r in enumerate(records):
        sid = int(scene_ids[pos]) if scene_ids is not None else r.index
        ids = np.array([names.add(a)[0] for a in r.scene.assets], np.int64)
        w.scene(sid, r.scene, ids)
    return w.counts()


# --------------------------------------------------------------------------------------------- SuctionNet labels

#: Extra per-point fields our exported ``seal_label`` files carry besides SuctionNet's (ignored by suctionnetAPI):
#: the scene id, the object index in that scene and the row of the scene's suction table each point came from.
SUCTION_SOURCE_FIELDS = ("graspfactory_scene", "graspfactory_object", "graspfactory_row")


def export_suctionnet_labels(scenes: Sequence[tuple[int, SceneState, np.ndarray, SuctionTable]], out_dir: Path,
                             num_models: int, cup=None) -> dict[str, int]:  # noqa: ANN001
    """SuctionNet-1Billion's released label files from our suction tables.

    scenes : (GraspNet scene id, scene state, model id per object (M,), suction table in the world) per scene;
    num_models : model ids 0 … num_models − 1 each get a seal file (empty when no point was sampled on it).

    Written (suctionnetAPI ``loadSealLabels`` / ``loadWrenchLabels``, the baseline's ``suction_collision_label``):

    * ``seal_label/III_seal.npz``: each model's suction points merged over every scene it appears in, in the
      model (= our object) frame: ``points`` (P, 3) float64 m, ``normals`` (P, 3) float64 outward unit,
      ``scores`` (P,) float32 seal, ``collision`` (P,) bool (the object rises > 5 mm above the tangent plane inside
      the rim: SuctionNet's seal-stage collision), ``indices`` (P,) int32 −1 (our points are not PLY vertices),
      plus :data:`SUCTION_SOURCE_FIELDS` (int32).
    * ``wrench_label/XXXX_wrench.npz``: ``arr_k`` (P_k,) float32, the wrench score of *every* seal point of the
      scene's object k (``object_id_list`` order) at its pose in that scene.
    * ``suction_collision_label/XXXX_collision.npz``: ``arr_k`` (P_k,) bool, the approach cylinder of those points
      hits the scene (objects or table).

    Rows sampled in a scene keep their stored seal / wrench / collision; a missing (NaN) seal or wrench, and every
    point sampled in another scene, is computed by :mod:`labelers.suction` on the scene (the labeler's definitions).
    Table rows (object −1) have no SuctionNet label and are counted in ``skipped``.
    """
    from graspfactory.labelers.gripper import SuctionCupSpec
    from graspfactory.labelers.scene import SceneGeometry
    from graspfactory.labelers.suction import (
        SEAL_PROTRUDE,
        approach_collision,
        object_centroids,
        seal_from_heights,
        seal_heights,
        wrench_scores,
    )

    cup = SuctionCupSpec() if cup is None else cup
    out_dir = Path(out_dir)
    per: dict[int, dict[str, list[np.ndarray]]] = {
        i: {f: [] for f in ("points", "normals", "scores", "collision", *SUCTION_SOURCE_FIELDS)} for i in range(num_models)}
    stored: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    counts = {"seal_points": 0, "skipped": 0}
    for sid, st, ids, su in scenes:  # pass 1: object-level seal labels in the model frames
        oi = np.asarray(su.object_index, np.int64)
        ok = (oi >= 0) & (oi < len(ids))
        counts["skipped"] += int(np.sum(~ok))
        if not ok.any():
            continue
        geom = SceneGeometry(st)
        p = np.asarray(su.point, float)
        n = np.asarray(su.normal, float)
        n = n / np.linalg.norm(n, axis=1, keepdims=True)
        rows = np.flatnonzero(ok)
        s, _ = seal_heights(geom, p[rows], n[rows], oi[rows], cup)
        seal = np.asarray(su.seal, float)[rows]
        seal = np.where(np.isfinite(seal), seal, seal_from_heights(s, cup))
        protrude = np.any(s > SEAL_PROTRUDE, axis=1)
        for k in np.unique(oi[rows]):
            sel = oi[rows] == k
            r = rows[sel]
            T = st.T_world_obj[k]
            d = per[int(ids[k])]
            d["points"].append((p[r] - T[:3, 3]) @ T[:3, :3])
            d["normals"].append(n[r] @ T[:3, :3])
            d["scores"].append(seal[sel].astype(np.float32))
            d["collision"].append(protrude[sel])
            d["graspfactory_scene"].append(np.full(len(r), sid, np.int32))
            d["graspfactory_object"].append(np.full(len(r), k, np.int32))
            d["graspfactory_row"].append(r.astype(np.int32))
            stored[(sid, int(k))] = (r, np.asarray(su.wrench, float)[r], np.asarray(su.collision, bool)[r])
    seal_files: dict[int, dict[str, np.ndarray]] = {}
    empty = {"points": (0, 3), "normals": (0, 3)}
    dtypes = {"points": np.float64, "normals": np.float64, "scores": np.float32, "collision": bool}
    for i, d in per.items():
        arrs = {f: (np.concatenate(v) if v else np.zeros(empty.get(f, (0,)))).astype(dtypes.get(f, np.int32))
                for f, v in d.items()}
        arrs["indices"] = np.full(len(arrs["scores"]), -1, np.int32)
        seal_files[i] = arrs
        (out_dir / "seal_label").mkdir(parents=True, exist_ok=True)
        np.savez(out_dir / "seal_label" / f"{i:03d}_seal.npz", **arrs)
        counts["seal_points"] += len(arrs["scores"])
    for sid, st, ids, _ in scenes:  # pass 2: every seal point of every object, at its pose in this scene
        geom = SceneGeometry(st) if len(ids) else None
        cen = object_centroids(geom) if geom is not None else np.zeros((0, 3))
        wr, co = [], []
        for k, oid in enumerate(ids):
            f = seal_files[int(oid)]
            T = st.T_world_obj[k]
            pw = f["points"] @ T[:3, :3].T + T[:3, 3]
            nw = f["normals"] @ T[:3, :3].T
            w = wrench_scores(pw, nw, np.broadcast_to(cen[k], pw.shape), cup.max_torque) if len(pw) else np.zeros(0)
            c = approach_collision(geom, pw, nw, cup) if len(pw) else np.zeros(0, bool)
            own = np.flatnonzero((f["graspfactory_scene"] == sid) & (f["graspfactory_object"] == k))
            if len(own):
                r, w0, c0 = stored[(sid, k)]
                pos = {int(x): j for j, x in enumerate(r)}
                j = np.array([pos[int(x)] for x in f["graspfactory_row"][own]], np.int64)
                w[own] = np.where(np.isfinite(w0[j]), w0[j], w[own])
                c[own] = c0[j]
            wr.append(w.astype(np.float32))
            co.append(c.astype(bool))
        for sub, name, arrs in (("wrench_label", "wrench", wr), ("suction_collision_label", "collision", co)):
            (out_dir / sub).mkdir(parents=True, exist_ok=True)
            np.savez(out_dir / sub / f"{sid:04d}_{name}.npz", *arrs)
    return counts
