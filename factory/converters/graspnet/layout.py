"""The GraspNet-1Billion folder layout (graspnetAPI, SuctionNet-1Billion labels), its file names and checked
readers / writers of its files. Every reader raises ``ConversionError`` naming the file and the field.

Files (``docs/CONVERTERS.md`` has the full table)::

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
import xml.etree.ElementTree as ET
from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from graspfactory.factory.converters import dataset_frames
from graspfactory.factory.converters.checked_io import ConversionError, check_array, load_npy, npz_field, open_npz
from graspfactory.factory.core.frames import matrix_to_quat, quat_to_matrix

CAMERAS = ("realsense", "kinect")
NUM_VIEWS, NUM_ANGLES, NUM_DEPTHS = 300, 12, 4
GRASP_HEIGHT = 0.02
#: Extra per-point fields our exported ``seal_label`` files carry besides SuctionNet's (ignored by suctionnetAPI):
#: the scene id, the object index in that scene and the row of the scene's suction table each point came from.
SUCTION_SOURCE_FIELDS = ("graspfactory_scene", "graspfactory_object", "graspfactory_row")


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


class LabelCache:
    """Per-object label files, filtered to the cells that can be kept, shared between scenes (LRU)."""

    def __init__(self, root: Path, fric_max: float, keep: str, size: int = 8) -> None:
        self.root, self.fric_max, self.keep, self.size = root, fric_max, keep, size
        self.items: OrderedDict[int, dict[str, np.ndarray] | None] = OrderedDict()
        self.bytes_read = 0

    def get(self, oid: int) -> dict[str, np.ndarray] | None:
        if oid in self.items:
            self.items.move_to_end(oid)
            return self.items[oid]
        p = grasp_label_path(self.root, oid)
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


def scene_collision(root: Path, scene: int) -> list[np.ndarray] | None:
    p = root / "collision_label" / f"scene_{scene:04d}" / "collision_labels.npz"
    if not p.is_file():
        return None
    with open_npz(p) as z:
        return [npz_field(p, z, f"arr_{k}") for k in range(len(z.files))]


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


def model_path(root: Path, oid: int) -> Path | None:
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


def export_info(root: Path) -> dict:
    """``graspfactory_export.json`` of a root written by :func:`export_graspnet` ({} for GraspNet's own data)."""
    p = Path(root) / "graspfactory_export.json"
    return json.loads(p.read_text()) if p.is_file() else {}


def read_camera_files(cdir: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A scene's camera folder → (K (3, 3) float64 intrinsics, camera_poses (A, 4, 4) camera a in camera 0,
    cam0_wrt_table (4, 4) camera 0 in GraspNet's table frame), m."""
    K = load_npy(cdir / "camK.npy", shape=(3, 3), kind="n").astype(np.float64)
    cam_poses = load_npy(cdir / "camera_poses.npy", shape=(None, 4, 4), kind="n", finite=True)
    cam0 = load_npy(cdir / "cam0_wrt_table.npy", shape=(4, 4), kind="n", finite=True)
    return K, cam_poses, cam0


def depth_frames(cdir: Path) -> list[int]:
    """Annotation ids of the depth frames a camera folder holds (``depth/AAAA.png``), sorted."""
    return sorted(int(p.stem) for p in (cdir / "depth").glob("*.png"))


def grasp_label_path(root: Path, oid: int) -> Path:
    """``grasp_label/III_labels.npz`` of model ``oid``."""
    return root / "grasp_label" / f"{oid:03d}_labels.npz"
