"""VGN / GIGA raw data (``scripts/generate_data.py`` output), in and out.

Layout of a raw-data root, as ``vgn.io`` writes and reads it::

    setup.json        {"size": 0.3, "intrinsic": {"width", "height", "K": [9 floats, row-major]},
                       "max_opening_width": 0.08, "finger_depth": 0.05}
    scenes/<id>.npz   savez_compressed: depth_imgs (n, H, W) float32 m; extrinsics (n, 7) float32
                      [qx, qy, qz, qw, tx, ty, tz] of T_cam_task (task frame → camera frame)
    grasps.csv        header scene_id,qx,qy,qz,qw,x,y,z,width,label   (TCP pose in the task frame, m; label 0/1)

Frames: the task frame has its origin at the workspace corner and the table plane at z = finger_depth; our
world has the table at z = 0, so ``T_world_task = translate(0, 0, -finger_depth)``. Grasps:
``T_ours = T_vgn · Rz(90°) · Tz(d)`` (``dataset_frames.vgn_to_ours``) with ``d = dataset_frames.vgn_centre_z(gripper)`` =
``finger_length − tip_offset`` of the gripper spec (VGN's TCP is the finger root; Franka: 0.0412 m).

Export rows (``rows=``): ``"point"`` (default) writes VGN's shape — one row per sampled point, the middle of
the widest run of successful yaws (VGN's ``evaluate_grasp_point``), label 1 when any yaw of the point
succeeded, else the point's last yaw with label 0 and width 0.08 (VGN's ``max_opening_width``, which VGN
writes for every failure); ``"all"`` writes every stored row (failed rows also at width 0.08). Scene ids have
the shape of VGN's ``uuid4().hex`` (32 hex digits, version 4) and always hold a letter, so pandas keeps them
strings; they are derived from (spec hash, scene index), start with the index and sort in record order.
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from graspfactory.factory.converters import dataset_frames
from graspfactory.factory.converters.checked_io import ConversionError, check_array, npz_field, open_npz
from graspfactory.factory.converters.records import grasp_table, make_record
from graspfactory.factory.core.frames import grasp_poses, invert_transform, matrix_to_quat, pose_matrix, translate
from graspfactory.factory.core.payloads import DepthViews, GraspOutcome, GraspTable, SceneRecord, SceneState

if TYPE_CHECKING:
    from graspfactory.labelers.gripper import GripperSpec

log = logging.getLogger(__name__)

CSV_HEADER = ["scene_id", "qx", "qy", "qz", "qw", "x", "y", "z", "width", "label"]


def read_setup(root: Path) -> dict:
    p = root / "setup.json"
    if not p.is_file():
        raise ConversionError(p, "", "file not found")
    try:
        d = json.loads(p.read_text())
    except Exception as e:
        raise ConversionError(p, "", f"not valid JSON ({e})") from None
    for key in ("size", "intrinsic", "finger_depth"):
        if key not in d:
            raise ConversionError(p, key, "missing")
    intr = d["intrinsic"]
    for key in ("width", "height", "K"):
        if not isinstance(intr, dict) or key not in intr:
            raise ConversionError(p, f"intrinsic.{key}", "missing")
    check_array(p, "intrinsic.K", intr["K"], shape=(9,), kind="n")
    return d


def _extrinsics_to_T(q_t: np.ndarray) -> np.ndarray:
    """(n, 7) [qx, qy, qz, qw, tx, ty, tz] → (n, 4, 4) T_cam_task."""
    return pose_matrix(q_t[:, 4:7], q_t[:, :4])


def read_grasps_csv(path: Path) -> dict[str, np.ndarray]:
    """grasps.csv → columns (scene_id str array, q (N, 4), p (N, 3), width (N,), label (N,) int)."""
    if not path.is_file():
        raise ConversionError(path, "", "file not found")
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise ConversionError(path, "header", "file is empty") from None
        header = [h.strip() for h in header]
        missing = [c for c in CSV_HEADER if c not in header]
        if missing:
            raise ConversionError(path, missing[0], f"column missing from the header {header}")
        idx = [header.index(c) for c in CSV_HEADER]
        rows = list(reader)
    ids, num = [], np.zeros((len(rows), 9))
    for r_i, row in enumerate(rows):
        if len(row) != len(header):
            raise ConversionError(path, f"line {r_i + 2}", f"expected {len(header)} fields, got {len(row)}")
        ids.append(row[idx[0]])
        try:
            num[r_i] = [float(row[j]) for j in idx[1:]]
        except ValueError as e:
            raise ConversionError(path, f"line {r_i + 2}", f"not a number ({e})") from None
    if not np.all(np.isfinite(num)):
        bad = int(np.argwhere(~np.isfinite(num))[0, 0])
        raise ConversionError(path, f"line {bad + 2}", "NaN or inf")
    return {"scene_id": np.array(ids, dtype=str), "q": num[:, :4], "p": num[:, 4:7], "width": num[:, 7],
            "label": num[:, 8].astype(np.int64)}


def import_vgn(root: Path, *, centre_z: float | None = None, gripper: GripperSpec | None = None) -> list[SceneRecord]:
    """A VGN raw-data root → one record per ``scenes/*.npz`` (sorted by id), grasps from grasps.csv.

    centre_z : VGN TCP → our grasp centre along the approach, m; default ``dataset_frames.vgn_centre_z(gripper)``
        (``gripper``: a GripperSpec, default the Franka preset → 0.0412 m).

    Views: depth and ``T_world_cam = T_world_task · T_cam_task⁻¹``; masks are −2 (no return) / −1 (a return of
    unknown origin: the raw data has no segmentation). No objects (VGN raw data has no mesh poses).
    Grasps: label → ``success``; ``physics`` SUCCESS / FAILED; ``min_mu`` NaN (not evaluated).
    """
    root = Path(root)
    centre_z = dataset_frames.vgn_centre_z(gripper) if centre_z is None else float(centre_z)
    setup = read_setup(root)
    fd = float(setup["finger_depth"])
    size = float(setup["size"])
    intr = setup["intrinsic"]
    K = np.asarray(intr["K"], np.float64).reshape(3, 3)
    H, W = int(intr["height"]), int(intr["width"])
    T_world_task = translate([0.0, 0.0, -fd])
    g = read_grasps_csv(root / "grasps.csv")
    scene_files = sorted((root / "scenes").glob("*.npz"))
    known = {p.stem for p in scene_files}
    unknown = sorted(set(g["scene_id"].tolist()) - known)
    if unknown:
        raise ConversionError(root / "grasps.csv", "scene_id", f"{len(unknown)} ids have no scenes/<id>.npz, e.g. {unknown[0]!r}")
    order = np.argsort(g["scene_id"], kind="stable")
    sid_sorted = g["scene_id"][order]
    records = []
    for i, p in enumerate(scene_files):
        with open_npz(p) as z:
            depth = npz_field(p, z, "depth_imgs", shape=(None, None, None), kind="f")
            if len(depth) and depth.shape[1:] != (H, W):
                raise ConversionError(p, "depth_imgs", f"expected shape (n, {H}, {W}) from setup.json, got {depth.shape}")
            ext = npz_field(p, z, "extrinsics", shape=(len(depth), 7), kind="f", finite=True)
        if not len(depth):
            depth = np.zeros((0, H, W), np.float32)
        T_cam_task = _extrinsics_to_T(ext)
        T_world_cam = T_world_task[None] @ invert_transform(T_cam_task)
        depth = np.asarray(depth, np.float32)
        mask = np.where(depth > 0, -1, -2).astype(np.int16)
        views = DepthViews(K=K, T_world_cam=T_world_cam, depth=depth, mask=mask)
        a, b = np.searchsorted(sid_sorted, p.stem, "left"), np.searchsorted(sid_sorted, p.stem, "right")
        rows = np.sort(order[a:b])
        T_task_tcp = pose_matrix(g["p"][rows], g["q"][rows])
        T = dataset_frames.vgn_to_ours(T_world_task[None] @ T_task_tcp, centre_z)
        lab = g["label"][rows] != 0
        grasps = grasp_table(T, g["width"][rows], -1, success=lab,
                             physics=np.where(lab, int(GraspOutcome.SUCCESS), int(GraspOutcome.FAILED)))
        state = SceneState(assets=(), T_world_obj=np.zeros((0, 4, 4)), workspace_min=np.array([0.0, 0.0, -fd]),
                           workspace_max=np.array([size, size, size - fd]), table_size=np.array([size, size]))
        records.append(make_record(i, state, views=views, grasps=grasps))
    return records


def scene_id(index: int, spec_hash: str = "") -> str:
    """A VGN-shaped scene id (``uuid4().hex``: 32 hex digits, version nibble 4, variant a/b) that starts with
    the index (so ids sort in record order) and always holds a letter (the variant nibble), so pandas'
    ``read_csv`` keeps the column as strings. Deterministic in (spec hash, index)."""
    if not 0 <= int(index) < 16**8:
        raise ValueError(f"scene index {index} out of range for a VGN scene id (0 .. {16**8 - 1})")
    h = hashlib.sha256(f"{spec_hash}:{int(index)}".encode()).hexdigest()
    return f"{int(index):08x}{h[8:12]}4{h[13:16]}{'ab'[int(h[16], 16) & 1]}{h[17:32]}"


#: Export row modes (``export_vgn(rows=...)``, ``graspfactory export vgn --rows``).
ROW_MODES = ("point", "all")


def point_groups(position: np.ndarray, approach: np.ndarray) -> list[tuple[int, int]]:
    """Runs ``[a, b)`` of consecutive rows that share one sampled point: the same centre and approach (rows of
    the ``surface_normal`` sampler are point-major, yaw-minor). position, approach : (N, 3) world."""
    n = len(position)
    if n == 0:
        return []
    same = np.all(np.abs(np.diff(position, axis=0)) <= 1e-7, axis=1) & \
        np.all(np.abs(np.diff(approach, axis=0)) <= 1e-5, axis=1)
    starts = np.flatnonzero(np.r_[True, ~same])
    ends = np.r_[starts[1:], n]
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def vgn_rows(g: GraspTable, rows: str = "point") -> tuple[np.ndarray, np.ndarray]:
    """(row indices into the grasp table, labels 0/1) of what the VGN export writes (see the module doc)."""
    from graspfactory.labelers.samplers import widest_run_middle

    if rows not in ROW_MODES:
        raise ValueError(f"VGN export rows: got {rows!r}; allowed: {', '.join(ROW_MODES)}")
    ok = np.asarray(g.success, bool) & ~np.asarray(g.collision, bool)
    if rows == "all":
        return np.arange(len(g)), ok.astype(np.int64)
    R = grasp_poses(g)[:, :3, :3]
    idx, lab = [], []
    for a, b in point_groups(np.asarray(g.position, np.float64), R[:, :, 2]):
        j = widest_run_middle(ok[a:b])
        idx.append(a + j if j >= 0 else b - 1)  # VGN: no success → the last yaw tried
        lab.append(int(j >= 0))
    return np.asarray(idx, np.int64), np.asarray(lab, np.int64)


def export_vgn(records: Sequence[SceneRecord], out_dir: Path, *, finger_depth: float = dataset_frames.VGN_FINGER_DEPTH,
               max_opening_width: float = dataset_frames.VGN_MAX_OPENING_WIDTH, centre_z: float | None = None,
               gripper: GripperSpec | str | Mapping[str, Any] | None = None, rows: str = "point") -> dict[str, Any]:
    """Write ``setup.json``, ``scenes/<id>.npz`` and ``grasps.csv`` as VGN's ``vgn.io`` reads them.

    Task frame = world shifted so the workspace corner (x, y) is the origin and the table is at
    z = ``finger_depth``. ``size`` = the workspace's x extent. Positive = ``success and not collision``.
    TCP = our grasp centre moved back by ``centre_z`` (default ``dataset_frames.vgn_centre_z(gripper)``; ``gripper``: a
    GripperSpec, a spec's ``gripper`` value (preset name or mapping), or ``None`` for the Franka preset).
    ``rows``: ``"point"`` (VGN's one row per sampled point) or ``"all"`` (every stored row). Negatives are
    written with ``max_opening_width`` (VGN's 0.08). All records must share one intrinsic matrix and image size
    (VGN stores one in setup.json). Returns counts (``rows``, ``positives``, ``centre_z``).
    """
    if rows not in ROW_MODES:
        raise ValueError(f"VGN export rows: got {rows!r}; allowed: {', '.join(ROW_MODES)}")
    gripper = gripper_spec(gripper)
    centre_z = dataset_frames.vgn_centre_z(gripper) if centre_z is None else float(centre_z)
    out_dir = Path(out_dir)
    (out_dir / "scenes").mkdir(parents=True, exist_ok=True)
    setup = None
    out_rows = []
    for r in records:
        st = r.scene
        T_task_world = translate([-st.workspace_min[0], -st.workspace_min[1], finger_depth])
        v = r.views
        if v.num_views:
            H, W = v.depth.shape[1:]
            intr = {"width": int(W), "height": int(H), "K": [float(x) for x in np.asarray(v.K).reshape(-1)]}
            this = {"size": float(st.workspace_max[0] - st.workspace_min[0]), "intrinsic": intr,
                    "max_opening_width": float(max_opening_width), "finger_depth": float(finger_depth)}
            if setup is None:
                setup = this
            elif setup["intrinsic"] != intr:
                raise ConversionError(f"record {r.index}", "views.K", "VGN keeps one camera in setup.json; records differ")
            T_cam_task = invert_transform(T_task_world[None] @ v.T_world_cam)
            ext = np.concatenate([matrix_to_quat(T_cam_task[:, :3, :3]), T_cam_task[:, :3, 3]], axis=1)
            depth = v.depth.astype(np.float32)
        else:
            ext = np.zeros((0, 7))
            depth = np.zeros((0, 0, 0), np.float32)
        sid = scene_id(r.index, r.spec_hash)
        np.savez_compressed(out_dir / "scenes" / f"{sid}.npz", depth_imgs=depth, extrinsics=ext.astype(np.float32))
        g = r.labels.grasps
        if len(g):
            idx, lab = vgn_rows(g, rows)
            T = dataset_frames.ours_to_vgn(T_task_world[None] @ grasp_poses(g)[idx], centre_z)
            q = matrix_to_quat(T[:, :3, :3])
            width = np.where(lab == 1, np.asarray(g.width, np.float64)[idx], float(max_opening_width))
            for j in range(len(idx)):
                out_rows.append([sid, *q[j].tolist(), *T[j, :3, 3].tolist(), float(width[j]), int(lab[j])])
    if setup is None:
        setup = {"size": 0.3, "intrinsic": {"width": 640, "height": 480, "K": [540.0, 0, 320.0, 0, 540.0, 240.0, 0, 0, 1.0]},
                 "max_opening_width": float(max_opening_width), "finger_depth": float(finger_depth)}
    (out_dir / "setup.json").write_text(json.dumps(setup, indent=2))
    with open(out_dir / "grasps.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_HEADER)
        for row in out_rows:
            w.writerow([row[0], *(repr(float(x)) for x in row[1:9]), row[9]])
    return {"rows": len(out_rows), "positives": int(sum(r[9] for r in out_rows)), "row_mode": rows,
            "tcp_to_grasp_centre_m": centre_z}


def gripper_spec(g: GripperSpec | str | Mapping[str, Any] | None) -> GripperSpec | None:
    """A GripperSpec from a GripperSpec, a spec's ``gripper`` value (preset name or mapping) or ``None``."""
    if g is None or hasattr(g, "finger_length"):
        return g
    from graspfactory.factory.core.errors import Ctx
    from graspfactory.labelers.spec import parse_gripper
    return parse_gripper(g, Ctx(), Path("/"))
