"""graspfactory → GraspNet-1Billion: scene folders (camera files, depth / label / meta / annotation frames), model
PLYs, per-view graspnetAPI grasp arrays and SuctionNet suction arrays, plus the gripper model GraspNet's evaluator
judges them with. The folder layout is :mod:`.layout`'s; the dense labels and SuctionNet's label files are written by
:mod:`.dense_writer` and :mod:`.suctionnet`."""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from graspfactory.factory.converters import dataset_frames
from graspfactory.factory.converters.graspnet.dense_writer import DenseLabelWriter
from graspfactory.factory.converters.graspnet.layout import (
    CAMERAS,
    GRASP_HEIGHT,
    write_annotation_xml,
    write_meta,
    write_png,
)
from graspfactory.factory.converters.graspnet.suctionnet import export_suctionnet_labels
from graspfactory.factory.converters.meshes import AssetNames, write_ply
from graspfactory.factory.core.frames import grasp_poses, invert_transform, translate
from graspfactory.factory.core.payloads import DepthViews, GraspTable, SceneRecord, SceneState, SuctionTable

if TYPE_CHECKING:
    from graspfactory.labelers.dense import DenseConfig
    from graspfactory.labelers.gripper import GripperSpec, SuctionCupSpec

log = logging.getLogger(__name__)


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


def graspnet_depth(gripper: GripperSpec) -> float:
    """graspnetAPI ``depth`` (m) whose finger boxes span our fingers: GraspNet's fingers reach ``DEPTH_BASE`` behind
    the grasp point to ``depth`` past it, so ``depth = finger_length − DEPTH_BASE`` puts its bottom plate at our palm
    face (Franka: 0.03), clipped to GraspNet's label depths [0.01, 0.04]."""
    return float(np.clip(float(gripper.finger_length) - GN_EVAL["DEPTH_BASE"], 0.01, 0.04))


def export_grasp_frames(g: GraspTable, tip_offset: float, clearance: float = WIDTH_CLEARANCE, *,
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


def write_dense_cloud(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """SuctionNet's ``dense_point_clouds/III.npz`` of one model: ``points`` (N, 3) float32 m and ``normals`` (N, 3)
    float32, model frame, the area-uniform surface samples (:func:`labelers.suctionnet_rule.dense_cloud`) that
    suctionnetAPI scores seal and wrench on and ``suction_ap`` judges with (SuctionNet's own: 0.2 mm Poisson disk)."""
    from graspfactory.labelers.suctionnet_rule import dense_cloud

    pts, nrm = dense_cloud(vertices, faces)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, points=pts, normals=nrm)


def _graspnet_rule_rows(state: SceneState, Tg: np.ndarray, gw: np.ndarray, gk: GraspTable, depth: float
                        ) -> tuple[np.ndarray, np.ndarray, GraspTable, np.ndarray, int]:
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
                    scene_ids: Sequence[int] | None = None, gripper: GripperSpec | None = None,
                    width_clearance: float = WIDTH_CLEARANCE, cup: SuctionCupSpec | None = None,
                    fit_width: bool = True, dense_labels: bool = False, dense_config: DenseConfig | None = None,
                    progress: bool = True, graspnet_rule: bool = True) -> dict[str, int]:
    """Write a graspnetAPI-shaped root: models, scene folders per record (scene id = record index), and per view
    ``grasps/scene_XXXX/<camera>/AAAA.npy`` (N, 17) and ``suction/scene_XXXX/<camera>/suction/AAAA.npz``; per model ``models/III/nontextured.ply`` and SuctionNet's ``dense_point_clouds/III.npz``.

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
    (out_dir / "models").mkdir(parents=True, exist_ok=True)
    if gripper is None:
        from graspfactory.labelers.gripper import preset

        gripper = preset("franka")
    depth = graspnet_depth(gripper) if depth is None else float(depth)
    dense_writer = DenseLabelWriter(out_dir, dense_config, progress) if dense_labels else None
    ex = _SceneExporter(out_dir, camera, gripper, depth, fric_max, width_clearance, fit_width, graspnet_rule, dense_writer)
    ex.write_manifest()
    for pos, r in enumerate(records):
        ex.scene(int(scene_ids[pos]) if scene_ids is not None else r.index, r)
    counts = ex.counts
    if ex.suction_scenes:
        sn = export_suctionnet_labels(ex.suction_scenes, out_dir, len(ex.names.assets), cup)
        counts["seal_points"], counts["suction_skipped"] = sn["seal_points"], sn["skipped"]
    (out_dir / "models" / "graspfactory_ids.json").write_text(
        json.dumps({f"{i:03d}": {"asset_id": a.asset_id, "mesh_hash": a.mesh_hash} for i, a in enumerate(ex.names.assets)},
                   indent=1))
    if dense_writer is not None:
        counts.update(dense_writer.counts())
    return counts


class _SceneExporter:
    """Writes record after record (:func:`export_graspnet`); holds what the scenes share: the model ids
    (:class:`AssetNames`), each model's dense surface, the counts and the SuctionNet scenes written at the end."""

    def __init__(self, out_dir: Path, camera: str, gripper: GripperSpec, depth: float, fric_max: float,
                 width_clearance: float, fit_width: bool, graspnet_rule: bool, dense_writer: DenseLabelWriter | None
                 ) -> None:
        self.out_dir, self.camera, self.gripper, self.depth, self.fric_max = out_dir, camera, gripper, depth, fric_max
        self.width_clearance, self.fit_width, self.graspnet_rule = width_clearance, fit_width, graspnet_rule
        self.dense_writer = dense_writer
        self.tip_offset = float(gripper.tip_offset)
        self.names = AssetNames()
        self.dense: dict[int, np.ndarray] = {}  # model id → dense surface vertices (the exported PLY's), object frame
        self.counts: dict[str, int] = {"grasps": 0, "skipped": 0, "suction": 0}
        self.suction_scenes: list[tuple[int, SceneState, np.ndarray, SuctionTable]] = []

    def write_manifest(self) -> None:
        """``graspfactory_export.json``: what the rows, scores, poses and widths mean (the importer reads it back)."""
        rule, fric_max = self.graspnet_rule, self.fric_max
        (self.out_dir / "graspfactory_export.json").write_text(json.dumps({
            "rows": "rows with success (physics SUCCESS where a trial ran, else force closure at the simulated "
                    "friction), not in collision, min_mu <= fric_max",
            "score": ("1.1 - clip(mu, 0.1, 1.0), mu = the least mu of (0.2, ..., 1.2) closing the exported grasp by "
                      "GraspNet's rule (graspnetAPI eval_grasp: fingertip line, dex-net SDF); rows it calls wrong left out")
            if rule else "1.1 - clip(min_mu, 0.1, 1.0)", "graspnet_rule": bool(rule),
            "fric_max": fric_max if np.isfinite(fric_max) else None,
            "tip_offset": self.tip_offset, "width_clearance": float(self.width_clearance), "depth": float(self.depth),
            "gripper": self.gripper.name, "centred_on_contacts": True, "model_edge": MODEL_EDGE,
            "width": ("contact width, widened to the object's true surface across GraspNet's finger volume, "
                      "+ 2 x width_clearance") if self.fit_width else "contact width + 2 x width_clearance",
            **({"dense_labels": self.dense_writer.manifest()} if self.dense_writer is not None else {})}, indent=1))

    def scene(self, sid: int, r: SceneRecord) -> None:
        """Record ``r`` → ``scenes/scene_XXXX`` (GraspNet scene id ``sid``) and its grasp / suction arrays."""
        st, v = r.scene, r.views
        sdir = self.out_dir / "scenes" / f"scene_{sid:04d}"
        sdir.mkdir(parents=True, exist_ok=True)
        ids = self._model_ids(st)
        (sdir / "object_id_list.txt").write_text("".join(f"{i}\n" for i in ids))
        if self.dense_writer is not None:
            self.dense_writer.scene(sid, st, ids)
        np.save(sdir / "rs_wrt_kn.npy", np.eye(4))
        if len(r.labels.suction):  # SuctionNet's per-object / per-scene label files, written after the loop
            self.suction_scenes.append((sid, st, ids, r.labels.suction))
        g = r.labels.grasps
        keep = g.success & ~g.collision & np.isfinite(g.min_mu) & (g.min_mu <= self.fric_max)
        self.counts["skipped"] += int(np.sum(~keep))
        if not v.num_views:
            if len(g):
                log.warning("export graspnet: record %d has no views; its grasps need a camera frame, skipped", r.index)
            return
        cdir = sdir / self.camera
        cdir.mkdir(parents=True, exist_ok=True)
        _write_camera_files(cdir, st, v)
        Tg, gw, gk, mu_out = self._rows(st, ids, g.take(np.flatnonzero(keep)))
        oid_g, oid_s = _model_id_of(ids, gk.object_index), _model_id_of(ids, r.labels.suction.object_index)
        grasp_cols = (Tg, gw, mu_out, oid_g)
        for a in range(v.num_views):
            self._view(sid, cdir, st, v, ids, a, grasp_cols, r.labels.suction, oid_s)
        self.counts["grasps"] += len(gk)
        self.counts["suction"] += len(r.labels.suction)

    def _model_ids(self, st: SceneState) -> np.ndarray:
        """(M,) int64 model id per object of the scene; a model met for the first time gets its PLY (the dense
        surface, :func:`model_surface`) under ``models/III/``."""
        ids = []
        for a in st.assets:
            i, _, new = self.names.add(a)
            ids.append(i)
            if i not in self.dense:
                dv, df = model_surface(a.vertices, a.faces)
                self.dense[i] = dv
                if new:
                    write_ply(self.out_dir / "models" / f"{i:03d}" / "nontextured.ply", dv, df)
                    write_dense_cloud(self.out_dir / "dense_point_clouds" / f"{i:03d}.npz", a.vertices, a.faces)
        return np.array(ids, np.int64)

    def _rows(self, st: SceneState, ids: np.ndarray, gk: GraspTable
              ) -> tuple[np.ndarray, np.ndarray, GraspTable, np.ndarray]:
        """The kept grasps ``gk`` → (fingertip-centred poses (N, 4, 4) world, widths (N,) m, the grasps written,
        μ (N,) written as 1.1 − μ): :func:`export_grasp_frames`, then (``graspnet_rule``) GraspNet's own rule."""
        surf = [self.dense[int(i)] @ np.asarray(T, float)[:3, :3].T + np.asarray(T, float)[:3, 3]
                for i, T in zip(ids, st.T_world_obj, strict=True)] if self.fit_width else None
        Tg, gw = export_grasp_frames(gk, self.tip_offset, self.width_clearance, surfaces=surf, depth=self.depth,
                                     reach=0.5 * float(self.gripper.max_opening))
        mu_out = np.clip(gk.min_mu, 0.1, 1.0)
        if self.graspnet_rule and len(gk):
            Tg, gw, gk, mu_out, rejected = _graspnet_rule_rows(st, Tg, gw, gk, self.depth)
            self.counts["graspnet_rule_rejected"] = self.counts.get("graspnet_rule_rejected", 0) + rejected
        return Tg, gw, gk, mu_out

    def _view(self, sid: int, cdir: Path, st: SceneState, v: DepthViews, ids: np.ndarray, a: int,
              grasp_cols: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], su: SuctionTable, oid_s: np.ndarray
              ) -> None:
        """View ``a``: depth (uint16 mm) / label / rgb PNGs, meta and annotation, the (N, 17) grasp array
        (``grasp_cols`` = world poses, widths, μ, model ids) and the (N, 8) suction array, camera frame."""
        T_cw = invert_transform(v.T_world_cam[a])
        T_cam_model = T_cw[None] @ st.T_world_obj
        mm = np.clip(np.rint(v.depth[a].astype(np.float64) * 1000.0), 0, 65535).astype(np.uint16)
        write_png(cdir / "depth" / f"{a:04d}.png", mm)
        lut = np.zeros(len(st.assets) + 3, np.uint8)
        lut[:len(ids)] = (ids + 1).astype(np.uint8)
        mask = v.mask[a].astype(np.int64)
        write_png(cdir / "label" / f"{a:04d}.png", np.where(mask >= 0, lut[np.clip(mask, 0, None)], 0).astype(np.uint8))
        if v.rgb is not None:
            write_png(cdir / "rgb" / f"{a:04d}.png", np.asarray(v.rgb[a], np.uint8))
        write_meta(cdir / "meta" / f"{a:04d}.mat", ids, T_cam_model, v.K)
        write_annotation_xml(cdir / "annotations" / f"{a:04d}.xml", ids, T_cam_model)
        Tg, gw, mu_out, oid_g = grasp_cols
        gp = self.out_dir / "grasps" / f"scene_{sid:04d}" / self.camera / f"{a:04d}.npy"
        gp.parent.mkdir(parents=True, exist_ok=True)
        np.save(gp, grasps_to_array(T_cw[None] @ Tg, gw, mu_out, oid_g, self.depth))
        if len(su):
            sp = self.out_dir / "suction" / f"scene_{sid:04d}" / self.camera / "suction" / f"{a:04d}.npz"
            sp.parent.mkdir(parents=True, exist_ok=True)
            pt = su.point.astype(np.float64) @ T_cw[:3, :3].T + T_cw[:3, 3]
            dr = su.normal.astype(np.float64) @ T_cw[:3, :3].T
            np.savez(sp, arr_0=np.concatenate([su.score[:, None], dr, pt, oid_s[:, None]], axis=1).astype(np.float64))


def _write_camera_files(cdir: Path, st: SceneState, v: DepthViews) -> None:
    """``camK.npy``, ``camera_poses.npy`` (each camera in camera 0) and ``cam0_wrt_table.npy`` (camera 0 in
    GraspNet's table frame: the workspace centre on the table top)."""
    centre = (st.workspace_min[:2] + st.workspace_max[:2]) / 2
    T_table_world = translate([-centre[0], -centre[1], 0.0])
    np.save(cdir / "camK.npy", np.asarray(v.K, np.float64))
    np.save(cdir / "camera_poses.npy", invert_transform(v.T_world_cam[0])[None] @ v.T_world_cam)
    np.save(cdir / "cam0_wrt_table.npy", T_table_world @ v.T_world_cam[0])


def _model_id_of(ids: np.ndarray, object_index: np.ndarray) -> np.ndarray:
    """Object indices (N,) → model ids (N,), −1 for the table (and everything when the scene has no objects)."""
    return np.where(object_index >= 0, ids[np.clip(object_index, 0, max(len(ids) - 1, 0))] if len(ids) else -1, -1)
