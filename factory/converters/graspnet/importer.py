"""GraspNet-1Billion → graspfactory: one :class:`SceneRecord` per (scene, camera), with the selected views, the
model meshes as assets, grasps from the dense labels (or the 17-float arrays) and SuctionNet's suction labels.

The folder layout, the frames and the score conventions are in :mod:`.layout` (and ``docs/CONVERTERS.md``)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from graspfactory.factory.converters import dataset_frames
from graspfactory.factory.converters.checked_io import ConversionError, npz_field, open_npz
from graspfactory.factory.converters.graspnet.layout import (
    CAMERAS,
    SUCTION_SOURCE_FIELDS,
    LabelCache,
    available_scenes,
    depth_frames,
    export_info,
    grasp_label_path,
    model_path,
    read_annotation_xml,
    read_camera_files,
    read_grasp_array,
    read_meta,
    read_png,
    read_suction_array,
    scene_collision,
    scene_object_ids,
)
from graspfactory.factory.converters.meshes import load_mesh, make_asset
from graspfactory.factory.converters.records import grasp_table, make_record
from graspfactory.factory.core.frames import translate
from graspfactory.factory.core.payloads import (
    DepthViews,
    GraspTable,
    ObjectAsset,
    SceneRecord,
    SceneState,
    SuctionTable,
)
from graspfactory.factory.core.rng import scene_rng

log = logging.getLogger(__name__)

#: model id → (the model as an asset, its centre of mass (3,) m in the model frame)
Models = dict[int, tuple[ObjectAsset, np.ndarray]]


def load_models(root: Path, ids: Iterable[int], *, bad_mesh: str = "error", cache: Models | None = None) -> Models:
    """Model meshes ``models/III/nontextured.ply`` → {id: (ObjectAsset, com in the model frame)}."""
    cache = {} if cache is None else cache
    for oid in ids:
        oid = int(oid)
        if oid in cache:
            continue
        mp = model_path(Path(root), oid)
        if mp is None:
            raise ConversionError(Path(root) / "models" / f"{oid:03d}" / "nontextured.ply", "", "model mesh not found")
        v, f = load_mesh(mp, field="vertices")
        cache[oid] = make_asset(f"graspnet/{oid:03d}", "graspnet", v, f, file=mp, field="vertices", bad_mesh=bad_mesh)
    return cache


def import_graspnet(root: Path, *, scenes: Sequence[int] | None = None, camera: str = "realsense",
                    views: Sequence[int] | None = None, fric_max: float = 0.4, keep: str = "positive",
                    grasp_source: str = "auto", max_grasps_per_object: int | None = None,
                    suction: bool = True, table_size: float = 1.0, seed: int = 0,
                    stats: dict | None = None, models: Models | None = None,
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
    root = Path(root)
    _check_options(camera, keep, grasp_source)
    have = available_scenes(root)
    scenes = list(have if scenes is None else scenes)
    missing = sorted(set(scenes) - set(have))
    if missing:
        raise ConversionError(root / "scenes", f"scene_{missing[0]:04d}", "scene folder not found")
    stats = stats if stats is not None else {}
    stats.setdefault("bytes_read", 0)
    opts = _Options(root, camera, views, fric_max, keep, grasp_source, max_grasps_per_object, suction, table_size,
                    seed, bad_mesh, workers)
    importer = _SceneImporter(opts, stats, {} if models is None else models)
    for s in scenes:
        yield importer.scene(s)


def _check_options(camera: str, keep: str, grasp_source: str) -> None:
    if camera not in CAMERAS:
        raise ValueError(f"camera: got {camera!r}; allowed: {', '.join(CAMERAS)}")
    if keep not in ("positive", "valid"):
        raise ValueError(f"keep: got {keep!r}; allowed: positive, valid")
    if grasp_source not in ("auto", "labels", "arrays", "none"):
        raise ValueError(f"grasp_source: got {grasp_source!r}; allowed: auto, labels, arrays, none")


@dataclass(frozen=True)
class _Options:
    """The options of :func:`import_graspnet` (see there)."""

    root: Path
    camera: str
    views: Sequence[int] | None
    fric_max: float
    keep: str
    grasp_source: str
    max_grasps_per_object: int | None
    suction: bool
    table_size: float
    seed: int
    bad_mesh: str
    workers: int


@dataclass(frozen=True)
class _Poses:
    """Where a scene's cameras and objects are, world frame (m): ``T_world_cam`` (A, 4, 4) of the selected
    views, ``T_world_model`` (M, 4, 4) of each object's model frame (``object_id_list`` order)."""

    T_world_cam: np.ndarray
    T_world_model: np.ndarray


class _SceneImporter:
    """Imports scene after scene; holds what the scenes share (the label cache, the loaded models, ``stats``)."""

    def __init__(self, opts: _Options, stats: dict, models: Models) -> None:
        self.o, self.stats, self.assets = opts, stats, models
        self.labels = LabelCache(opts.root, opts.fric_max, opts.keep if opts.grasp_source != "none" else "positive")
        self.T_world_table = translate([opts.table_size / 2, opts.table_size / 2, 0.0])

    def scene(self, s: int) -> SceneRecord:
        """One scene (its folder of the selected camera) → SceneRecord."""
        o = self.o
        cdir = o.root / "scenes" / f"scene_{s:04d}" / o.camera
        ids = scene_object_ids(o.root, s)
        K, cam_poses, cam0 = read_camera_files(cdir)
        sel = _selected_views(cdir, o.views, cam_poses)
        lut = _label_lut(ids)
        T_world_cam = np.array([self.T_world_table @ cam0 @ cam_poses[a] for a in sel])
        T_world_model, factor = self._object_poses(cdir, sel[0], ids, K, T_world_cam[0])
        poses = _Poses(T_world_cam, T_world_model)
        label_bytes_before = self.labels.bytes_read
        prefetch = self._start_prefetch(ids)
        depth, mask = self._load_frames(cdir, sel, factor, lut)
        objs, T_world_obj = self._objects(ids, T_world_model)
        views_p = DepthViews(K=K, T_world_cam=T_world_cam, depth=depth, mask=mask)
        grasps = self._grasps(s, ids, poses, sel[0], prefetch, label_bytes_before)
        suc = self._suction(s, ids, poses, sel[0]) if o.suction else None
        ts = o.table_size
        state = SceneState(assets=tuple(objs), T_world_obj=np.array(T_world_obj).reshape(-1, 4, 4),
                           workspace_min=np.array([0.0, 0.0, -0.05]), workspace_max=np.array([ts, ts, 0.5]),
                           table_size=np.array([ts, ts]))
        return make_record(s, state, views=views_p, grasps=grasps, suction=suc, seed=o.seed)

    def _object_poses(self, cdir: Path, a0: int, ids: np.ndarray, K: np.ndarray, T_world_cam0: np.ndarray
                      ) -> tuple[np.ndarray, float]:
        """Object poses (M, 4, 4) world and the depth factor, from the first selected view ``a0`` (the scenes are
        static): its ``meta/AAAA.mat``, else its ``annotations/AAAA.xml`` (factor 1000)."""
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
        self.stats["bytes_read"] += src_p.stat().st_size
        pos = {int(i): j for j, i in enumerate(meta["ids"])}
        miss = [int(o) for o in ids if int(o) not in pos]
        if miss:
            raise ConversionError(src_p, src_field, f"object {miss[0]} of object_id_list.txt has no pose")
        T = np.array([T_world_cam0 @ meta["T_cam_model"][pos[int(o)]] for o in ids]).reshape(-1, 4, 4)
        return T, factor

    def _start_prefetch(self, ids: np.ndarray) -> threading.Thread | None:
        """The per-object label files (zlib inflate, which releases the GIL) load on one thread of their own while
        the frames decode: the scene's later ``labels.get()`` calls then hit the cache. Errors are not lost: a
        failed get caches nothing, so the main thread's own get raises it again."""
        if not (self.o.workers > 1 and self.o.grasp_source in ("auto", "labels")):
            return None
        todo = [int(o) for o in ids][: self.labels.size]
        thread = threading.Thread(target=_prefetch_labels, args=(self.labels, todo), daemon=True)
        thread.start()
        return thread

    def _load_frames(self, cdir: Path, sel: list[int], factor: float, lut: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The selected views → (depth (A, H, W) float32 m, mask (A, H, W) int16 object index, −1 background,
        −2 no depth). PNG decoding releases the GIL: with ``workers`` > 1 the frames decode on a few threads, in
        order."""
        load = partial(_load_frame, cdir, factor, lut)
        if self.o.workers > 1 and len(sel) > 1:
            with ThreadPoolExecutor(max_workers=self.o.workers) as ex:
                loaded = list(ex.map(load, sel))
        else:
            loaded = [load(a) for a in sel]
        self.stats["bytes_read"] += sum(x[2] for x in loaded)
        return np.stack([x[0] for x in loaded]), np.stack([x[1] for x in loaded])

    def _objects(self, ids: np.ndarray, T_world_model: np.ndarray) -> tuple[list[ObjectAsset], list[np.ndarray]]:
        """The scene's assets (models loaded on first use) and their poses (4, 4) world: the model pose shifted to
        the asset's centre of mass."""
        objs, T_world_obj = [], []
        for k, oid in enumerate(ids):
            oid = int(oid)
            if oid not in self.assets:
                load_models(self.o.root, [oid], bad_mesh=self.o.bad_mesh, cache=self.assets)
                self.stats["bytes_read"] += model_path(self.o.root, oid).stat().st_size
            a, com = self.assets[oid]
            objs.append(a)
            T_world_obj.append(T_world_model[k] @ translate(com))
        return objs, T_world_obj

    def _grasps(self, s: int, ids: np.ndarray, poses: _Poses, a0: int, prefetch: threading.Thread | None,
                label_bytes_before: int) -> GraspTable:
        """The scene's grasps from the source ``grasp_source`` picks (``auto``: dense labels when any object has
        them, else the arrays of view ``a0``)."""
        o = self.o
        src = o.grasp_source
        if src == "auto":
            src = "labels" if any(grasp_label_path(o.root, int(i)).is_file() for i in ids) else "arrays"
        rng = scene_rng(o.seed, s, "label")
        parts: list[GraspTable] = []
        if prefetch is not None:
            prefetch.join()
        if src == "labels":
            parts = self._label_grasps(s, ids, poses.T_world_model, rng)
            self.stats["bytes_read"] += self.labels.bytes_read - label_bytes_before
        elif src == "arrays":
            p = o.root / "grasps" / f"scene_{s:04d}" / o.camera / f"{a0:04d}.npy"
            if p.is_file():
                arr = read_grasp_array(p)
                self.stats["bytes_read"] += p.stat().st_size
                parts.append(grasps_from_array(arr, poses.T_world_cam[0], ids, o.fric_max, export_info(o.root)))
        return GraspTable.concat(parts) if parts else GraspTable.empty()

    def _label_grasps(self, s: int, ids: np.ndarray, T_world_model: np.ndarray, rng: np.random.Generator
                      ) -> list[GraspTable]:
        """One GraspTable per object with a dense label file: the kept cells, minus the scene collisions."""
        root = self.o.root
        dense_tip = float((export_info(root).get("dense_labels") or {}).get("tip_offset", 0.0))
        scoll = scene_collision(root, s)
        parts = []
        for k, oid in enumerate(ids):
            lab = self.labels.get(int(oid))
            if lab is None:
                continue
            sc = np.zeros(len(lab["flat"]), bool)
            if scoll is not None:
                if k >= len(scoll):
                    raise ConversionError(root / "collision_label" / f"scene_{s:04d}" / "collision_labels.npz",
                                          f"arr_{k}", "missing")
                sc = scoll[k].reshape(-1)[lab["flat"]].astype(bool)
            parts.append(self._object_label_grasps(lab, k, sc, T_world_model[k], dense_tip, rng))
        return parts

    def _object_label_grasps(self, lab: dict[str, np.ndarray], k: int, sc: np.ndarray, T_world_model: np.ndarray,
                             dense_tip: float, rng: np.random.Generator) -> GraspTable:
        """Object ``k``'s decoded label cells (:func:`.layout.decode_grasp_grid`, plus ``mu``) with their scene
        collision ``sc`` (n,) bool → GraspTable in the world (``T_world_model`` (4, 4))."""
        o = self.o
        collision = sc.copy()
        keep_rows = ~sc if o.keep == "positive" else np.ones(len(sc), bool)
        rows = np.flatnonzero(keep_rows)
        if o.max_grasps_per_object is not None and len(rows) > o.max_grasps_per_object:
            rows = np.sort(rng.choice(rows, size=o.max_grasps_per_object, replace=False))
        Tm = dataset_frames.graspnet_to_ours(lab["R"][rows], lab["t"][rows], lab["depth"][rows])
        Tm[:, :3, 3] -= dense_tip * Tm[:, :3, 2]  # our export: centre = point + (depth − tip_offset)·approach
        mu = lab["mu"][rows]
        return grasp_table(T_world_model[None] @ Tm, lab["width"][rows], k,
                           success=(mu <= o.fric_max) & ~collision[rows], collision=collision[rows], min_mu=mu)

    def _suction(self, s: int, ids: np.ndarray, poses: _Poses, a0: int) -> SuctionTable | None:
        """SuctionNet's dense labels of the scene when present, else the suction array of view ``a0``, else None."""
        suc = suction_from_labels(self.o.root, s, ids, poses.T_world_model)
        p = self.o.root / "suction" / f"scene_{s:04d}" / self.o.camera / "suction" / f"{a0:04d}.npz"
        if suc is None and p.is_file():
            suc = suction_from_array(read_suction_array(p), poses.T_world_cam[0], ids)
        return suc


def _selected_views(cdir: Path, views: Sequence[int] | None, cam_poses: np.ndarray) -> list[int]:
    """The annotation ids to import (default every depth frame), checked against the frames and camera poses."""
    frames_here = depth_frames(cdir)
    sel = list(frames_here if views is None else views)
    absent = sorted(set(sel) - set(frames_here))
    if absent:
        raise ConversionError(cdir / "depth" / f"{absent[0]:04d}.png", "", "file not found (view not in this scene)")
    if any(a >= len(cam_poses) for a in sel):
        raise ConversionError(cdir / "camera_poses.npy", "<array>", f"has {len(cam_poses)} poses; view {max(sel)} requested")
    if not sel:
        raise ConversionError(cdir / "depth", "", "no views selected")
    return sel


def _label_lut(ids: np.ndarray) -> np.ndarray:
    """(256,) int16: label image value (model id + 1) → object index k, −1 for anything else."""
    lut = np.full(256, -1, np.int16)
    for k, oid in enumerate(ids):
        if 0 <= oid + 1 < 256:
            lut[oid + 1] = k
    return lut


def _load_frame(cdir: Path, factor: float, lut: np.ndarray, a: int) -> tuple[np.ndarray, np.ndarray, int]:
    """View ``a`` → (depth (H, W) float32 m, mask (H, W) int16 object index, bytes read)."""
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


def _prefetch_labels(labels: LabelCache, todo: list[int]) -> None:
    for o in todo:
        try:
            labels.get(o)
        except Exception:  # noqa: BLE001 - re-raised by the main thread's get
            return


def suction_from_labels(root: Path, scene: int, ids: np.ndarray, T_world_model: np.ndarray) -> SuctionTable | None:
    """SuctionNet's label files of a scene (``seal_label`` per model, ``wrench_label`` and
    ``suction_collision_label`` per scene) → its suction table in the world (``T_world_model`` (M, 4, 4)); None
    when no object of the scene has a seal file. A root of our own export gives back each scene's own rows, in
    their order (:data:`.layout.SUCTION_SOURCE_FIELDS`)."""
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


def grasps_from_array(arr: np.ndarray, T_world_cam: np.ndarray, ids: np.ndarray, fric_max: float,
                      info: dict | None = None) -> GraspTable:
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


def suction_from_array(arr: np.ndarray, T_world_cam: np.ndarray, ids: np.ndarray) -> SuctionTable:
    """(N, 8) or (N, 7) SuctionNet array of a view (camera ``T_world_cam`` (4, 4)) → SuctionTable in the world: the
    array's score, no seal / wrench / flatness (NaN), object index from the 8th column (−1 without it)."""
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    p, n = dataset_frames.suctionnet_to_ours(arr[:, 4:7] @ R.T + t, arr[:, 1:4] @ R.T)
    pos = {int(o): k for k, o in enumerate(ids)}
    oi = np.array([pos.get(int(o), -1) for o in arr[:, 7]], np.int16) if arr.shape[1] == 8 else np.full(len(arr), -1)
    nan = np.full(len(arr), np.nan)
    return SuctionTable(point=p, normal=n, object_index=oi, seal=nan, wrench=nan, flatness=nan,
                        collision=np.zeros(len(arr), bool), score=arr[:, 0])
