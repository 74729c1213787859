"""SuctionNet-1Billion's judge of suction points, on our geometry: what suctionnetAPI 1.0 (``SuctionNetEval.eval_scene``
→ ``eval_suction``) computes for one view of an exported scene. Pure numpy (Open3D only for the voxel sampling
graspnetAPI and suctionnetAPI share).

Everything is in the **camera frame of the view**, as suctionnetAPI computes it: three of its steps depend on the frame.
A suction is a point ``p`` (m) and a unit ``direction`` d, SuctionNet's outward surface normal (the cup comes in along
−d). Per object, suctionnetAPI reads two point sets:

* **model points**: the model PLY's points (for our export: :func:`labelers.graspnet_rule.model_surface`'s vertices)
  voxel-sampled at 5 mm in the model frame (:data:`SN["MODEL_VOXEL"]`), for assigning suctions to objects and for the
  approach collision;
* **the dense cloud** (``dense_point_clouds/III.npz``, SuctionNet's 0.2 mm Poisson-disk samples of the textured mesh;
  ours: :func:`dense_cloud`, area-uniform samples of the true surface at :data:`DENSE_DENSITY`), for seal and wrench.

The judge of one suction of object i:

* **collision** (``collision_detection``): the scene is every object's model points plus a 1 m × 1 m × 5 cm lattice
  of table points (1 cm grid, below the table frame's z = 0), cropped to object i's model-point box ± 5 cm (the box
  is axis-aligned in the camera frame); the suction collides when any such point lies within 1 cm of the axis, between
  1 cm and 10 cm out along d;
* **seal** ("smoothness", ``get_smoothness_score``) on object i's dense cloud in the frame z = d,
  y = (d_y, −d_x, 0)/‖·‖, x = y × z (a direction along the camera's optical axis has no such y: 0): 0 when any dense
  point within the 1 cm rim radius lies more than 5 mm out along d, or when any of the 72 angular bins of the
  ±1 mm band around the rim is empty; else the rim polygon's vertices (bin centre on the ideal circle, height = the
  bin's highest point) give ``deform = min(ideal edge / real edge)`` and ``fit = exp(−1e5 · variance of the
  heights)``, seal = fit · deform;
* **wrench** (``get_wrench_score``): gravity 9.8 on a unit mass at the mean of the dense cloud, in the frame x = d,
  y = (−d_y, d_x, 0)/‖·‖, z = x × y; ``1 − min(max(|τ_y|, |τ_z|) / (15.6 · 0.01 · π), 1)``. suctionnetAPI's gravity
  direction is the table-frame *point* (0, 0, −1) moved into the camera frame and normalised, translation included
  (:func:`gravity_direction`); we keep that, so our numbers are its numbers;
* the suction's quality at threshold t is right when ``seal · wrench >= t``, and both are 0 in collision.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from graspfactory.factory.core.payloads import SceneState
from graspfactory.labelers.graspnet_rule import model_surface, table_points, voxel_down_sample

#: suctionnetAPI 1.0's constants (``utils/eval_utils.py``, ``suctionnet_eval.py``).
SN = {"RADIUS": 0.01, "BINS": 72, "BAND": 0.001, "PROTRUDE": 0.005, "FIT_GAIN": 1e5, "K": 15.6, "G": 9.8,
      "CYL_START": 0.01, "CYL_END": 0.1, "OUTLIER": 0.05, "MODEL_VOXEL": 0.005, "TABLE_GRID": 0.01, "PER_OBJECT": 10,
      "TOP_K": 50, "NMS_DIST": 0.02, "THRESHOLDS": (0.2, 0.4, 0.6, 0.8)}
#: samples per m² of :func:`dense_cloud` (10 per mm², mean spacing ≈ 0.3 mm): each 5°, 2 mm-wide rim bin of a 1 cm
#: cup then holds ≈ 17 points, so an empty bin by chance has probability ≈ e⁻¹⁷ (SuctionNet's 0.2 mm disk: never)
DENSE_DENSITY = 1.0e7
_DENSE_CACHE: dict[str, tuple[np.ndarray, np.ndarray]] = {}
_MODEL_CACHE: dict[str, np.ndarray] = {}


def _mesh_key(vertices: np.ndarray, faces: np.ndarray, extra: str = "") -> str:
    h = hashlib.sha256(np.ascontiguousarray(vertices, np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, np.int64).tobytes())
    h.update(extra.encode())
    return h.hexdigest()


def dense_cloud(vertices: np.ndarray, faces: np.ndarray, density: float = DENSE_DENSITY
                ) -> tuple[np.ndarray, np.ndarray]:
    """(points (N, 3) float32 m, normals (N, 3) float32 unit outward), object frame: area-uniform samples of the mesh
    surface, ``density`` per m², the same for the same mesh (the generator is seeded by the mesh's bytes). What the
    SuctionNet export writes as ``dense_point_clouds/III.npz`` and :class:`SuctionNetScene` judges seal and wrench on.
    vertices (V, 3) m, faces (F, 3) int."""
    key = _mesh_key(vertices, faces, f"dense:{density:.6g}")
    if key not in _DENSE_CACHE:
        v = np.asarray(vertices, np.float64)
        f = np.asarray(faces, np.int64)
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        cross = np.cross(b - a, c - a)
        area = 0.5 * np.linalg.norm(cross, axis=1)
        n = max(1, int(round(float(area.sum()) * density)))
        rng = np.random.default_rng(int(key[:16], 16))
        tri = rng.choice(len(f), size=n, p=area / area.sum())
        u, w = rng.random(n), rng.random(n)
        flip = u + w > 1.0
        u[flip], w[flip] = 1.0 - u[flip], 1.0 - w[flip]
        pts = a[tri] + u[:, None] * (b - a)[tri] + w[:, None] * (c - a)[tri]
        nrm = cross[tri] / np.maximum(np.linalg.norm(cross[tri], axis=1, keepdims=True), 1e-300)
        _DENSE_CACHE[key] = (pts.astype(np.float32), nrm.astype(np.float32))
    return _DENSE_CACHE[key]


def model_points(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P, 3) float64 m, object frame: the model PLY's points (:func:`model_surface`'s vertices) voxel-sampled at
    5 mm, suctionnetAPI's ``voxel_sample_points(model, 0.005)``."""
    key = _mesh_key(vertices, faces, "model5mm")
    if key not in _MODEL_CACHE:
        _MODEL_CACHE[key] = voxel_down_sample(model_surface(vertices, faces)[0], SN["MODEL_VOXEL"])
    return _MODEL_CACHE[key]


def _apply(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    T = np.asarray(T, np.float64)
    return np.asarray(P, np.float64) @ T[:3, :3].T + T[:3, 3]


def gravity_direction(T_cam_table: np.ndarray) -> np.ndarray:
    """(3,) float64 unit, camera frame: suctionnetAPI's gravity direction, the table-frame *point* (0, 0, −1) moved
    into the camera frame (rotation and translation) and normalised. Not the true down unless the table origin lies
    on the camera's axis; kept because it is what SuctionNet's published numbers use."""
    g = _apply(T_cam_table, np.array([[0.0, 0.0, -1.0]]))[0]
    return g / np.linalg.norm(g)


def _unit(d: np.ndarray) -> np.ndarray:
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def seal_frame(direction: np.ndarray) -> np.ndarray | None:
    """(3, 3) float64 with columns x, y, z: the frame of ``get_smoothness_score`` (z = d, y = (d_y, −d_x, 0)/‖·‖,
    x = y × z), or None when d is parallel to the optical axis (suctionnetAPI divides by zero and scores 0)."""
    z = _unit(np.asarray(direction, np.float64))
    y = np.array([z[1], -z[0], 0.0])
    if not np.linalg.norm(y) > 0:
        return None
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    return np.stack([x / np.linalg.norm(x), y, z], axis=1)


def _rim_geometry() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bin edges (BINS+1,), ideal vertices (BINS, 3), ideal edge lengths (BINS,)) of the 1 cm rim polygon."""
    n, r = SN["BINS"], SN["RADIUS"]
    edges = np.append(2 * np.pi * np.arange(n) / n - np.pi, np.pi)
    ang = edges[:-1] + np.pi / n
    ideal = np.stack([r * np.cos(ang), r * np.sin(ang), np.zeros(n)], axis=1)
    return edges, ideal, np.linalg.norm(np.roll(ideal, -1, axis=0) - ideal, axis=1)


_EDGES, _IDEAL, _IDEAL_LEN = _rim_geometry()


def seal_score(point: np.ndarray, direction: np.ndarray, dense: np.ndarray) -> float:
    """suctionnetAPI's smoothness of one suction: point (3,) m and direction (3,) unit in the camera frame, dense
    (N, 3) the object's dense cloud in the camera frame. In [0, 1]."""
    R = seal_frame(direction)
    if R is None:
        return 0.0
    local = (np.asarray(dense, np.float64) - np.asarray(point, np.float64)) @ R
    dist = np.linalg.norm(local[:, :2], axis=1)
    r, band = SN["RADIUS"], SN["BAND"]
    if np.any((local[:, 2] > SN["PROTRUDE"]) & (dist < r)):
        return 0.0
    ring = local[(dist > r - band) & (dist < r + band)]
    if len(ring) == 0:
        return 0.0
    theta = np.arctan2(ring[:, 1], ring[:, 0])
    b = np.searchsorted(_EDGES, theta, side="right") - 1  # edges[b] <= theta < edges[b + 1]
    inside = (b >= 0) & (b < SN["BINS"]) & (theta > _EDGES[np.clip(b, 0, SN["BINS"])])  # bins are open intervals
    height = np.full(SN["BINS"], -np.inf)
    np.maximum.at(height, b[inside], ring[inside, 2])
    if not np.all(np.isfinite(height)):
        return 0.0
    real = np.column_stack([_IDEAL[:, :2], height])
    deform = float(np.min(_IDEAL_LEN / np.linalg.norm(np.roll(real, -1, axis=0) - real, axis=1)))
    fit = float(np.exp(-SN["FIT_GAIN"] * np.mean((height - height.mean()) ** 2)))
    return fit * deform


def wrench_scores(points: np.ndarray, directions: np.ndarray, centre: np.ndarray, gravity_dir: np.ndarray
                  ) -> np.ndarray:
    """(K,) float64: suctionnetAPI's wrench score of K suctions (points, directions (K, 3), camera frame) of an object
    whose dense-cloud mean is ``centre`` (3,), under gravity 9.8 · ``gravity_dir`` (:func:`gravity_direction`) on a
    unit mass. A direction along the optical axis has no frame: NaN, which no threshold accepts (as in suctionnetAPI)."""
    x = np.asarray(directions, np.float64)
    y = np.stack([-x[:, 1], x[:, 0], np.zeros(len(x))], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        xn, yn = _unit(x), _unit(y)
        zn = np.cross(xn, yn)
        R = np.stack([xn, yn, zn], axis=2)  # (K, 3, 3), columns x y z
        c = np.einsum("ki,kij->kj", np.asarray(centre, np.float64)[None] - np.asarray(points, np.float64), R)
        g = np.einsum("i,kij->kj", SN["G"] * np.asarray(gravity_dir, np.float64), R)
        ty = g[:, 0] * c[:, 2] - g[:, 2] * c[:, 0]
        tz = -g[:, 0] * c[:, 1] + g[:, 1] * c[:, 0]
        tmax = np.maximum(np.abs(tz), np.abs(ty))
        tmax = np.where(np.isnan(tz) | np.isnan(ty), np.nan, tmax)
        return 1.0 - np.minimum(tmax / (SN["K"] * SN["RADIUS"] * np.pi), 1.0)


def approach_collisions(points: np.ndarray, directions: np.ndarray, object_points: np.ndarray, scene: np.ndarray
                        ) -> np.ndarray:
    """(K,) bool: suctionnetAPI's ``collision_detection`` for K suctions of one object (camera frame): any point of
    ``scene`` (S, 3) inside the object's model-point box ± 5 cm lies within 1 cm of the suction axis, 1–10 cm out
    along the direction."""
    lo, hi = object_points.min(axis=0) - SN["OUTLIER"], object_points.max(axis=0) + SN["OUTLIER"]
    ws = scene[np.all((scene > lo) & (scene < hi), axis=1)]
    d = np.asarray(directions, np.float64)
    along = (ws[None, :, :] - np.asarray(points, np.float64)[:, None, :]) @ _unit(d)[:, :, None]  # (K, S, 1)
    rel = ws[None, :, :] - np.asarray(points, np.float64)[:, None, :]
    radial = np.linalg.norm(rel - along * _unit(d)[:, None, :], axis=2)
    a = along[..., 0]
    return np.any((radial < SN["RADIUS"]) & (a > SN["CYL_START"]) & (a < SN["CYL_END"]), axis=1)


@dataclass(frozen=True)
class SuctionVerdict:
    """Per judged suction (K,): ``seal``, ``wrench`` float64 (0 in collision), ``collision`` bool."""

    seal: np.ndarray
    wrench: np.ndarray
    collision: np.ndarray

    @property
    def quality(self) -> np.ndarray:
        """(K,) float64 seal · wrench (NaN where the wrench frame is undefined: wrong at every threshold)."""
        return self.seal * self.wrench


class SuctionNetScene:
    """One view of a scene as suctionnetAPI sees it, in that view's camera frame.

    state : the scene (objects, poses in the world); T_world_cam : (4, 4) the view's camera pose; T_world_table :
    (4, 4) the table frame the export writes (``cam0_wrt_table``: origin at the workspace centre on the table top)."""

    def __init__(self, state: SceneState, T_world_cam: np.ndarray, T_world_table: np.ndarray) -> None:
        T_cam_world = np.linalg.inv(np.asarray(T_world_cam, np.float64))
        self.T_cam_world = T_cam_world
        T_cam_table = T_cam_world @ np.asarray(T_world_table, np.float64)
        self.gravity = gravity_direction(T_cam_table)
        self.models, self.dense, self.centres = [], [], []
        for a, T in zip(state.assets, state.T_world_obj, strict=True):
            T_cam_obj = T_cam_world @ np.asarray(T, np.float64)
            self.models.append(_apply(T_cam_obj, model_points(a.vertices, a.faces)))
            d = _apply(T_cam_obj, dense_cloud(a.vertices, a.faces)[0].astype(np.float64))
            self.dense.append(d)
            self.centres.append(d.mean(axis=0))
        self.seg = np.concatenate([np.full(len(m), i, np.int64) for i, m in enumerate(self.models)]) \
            if self.models else np.zeros(0, np.int64)
        scene = np.concatenate(self.models) if self.models else np.zeros((0, 3))
        self.model_cloud = scene
        self.scene_points = np.concatenate([scene, table_points(T_cam_table, SN["TABLE_GRID"])])

    def to_camera(self, points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points and normals (K, 3) → the camera frame."""
        R, t = self.T_cam_world[:3, :3], self.T_cam_world[:3, 3]
        return np.asarray(points, np.float64) @ R.T + t, np.asarray(normals, np.float64) @ R.T

    def assign(self, points: np.ndarray) -> np.ndarray:
        """(K,) int64 object of the nearest model point (suctionnetAPI: every suction belongs to some object; −1 only
        when the scene has none). points (K, 3) camera frame."""
        P = np.asarray(points, np.float64)
        if len(self.model_cloud) == 0 or len(P) == 0:
            return np.full(len(P), -1, np.int64)
        from scipy.spatial import cKDTree

        _, idx = cKDTree(self.model_cloud).query(P)
        return self.seg[idx]

    def judge(self, obj: int, points: np.ndarray, directions: np.ndarray) -> SuctionVerdict:
        """Seal, wrench and collision of suctions (K, 3) camera frame, all assigned to object ``obj``."""
        P, D = np.asarray(points, np.float64), np.asarray(directions, np.float64)
        col = approach_collisions(P, D, self.models[obj], self.scene_points)
        seal = np.array([0.0 if c else seal_score(p, d, self.dense[obj]) for p, d, c in zip(P, D, col, strict=True)])
        wrench = np.where(col, 0.0, wrench_scores(P, D, self.centres[obj], self.gravity))
        return SuctionVerdict(seal, wrench, col)


@dataclass(frozen=True)
class RankedView:
    """One view's judged list, best predicted score first (M ≤ objects × 10): ``index`` (M,) int64 rows of the
    input suctions, ``object`` (M,) int64, ``verdict`` the judge's values, ``accuracy`` (top_k, thresholds) float64
    precision@k (k = 1..top_k; missing predictions count as wrong)."""

    index: np.ndarray
    object: np.ndarray
    verdict: SuctionVerdict
    accuracy: np.ndarray


def rank_view(scene: SuctionNetScene, points: np.ndarray, directions: np.ndarray, scores: np.ndarray,
              per_object: int = SN["PER_OBJECT"], top_k: int = SN["TOP_K"],
              thresholds: tuple[float, ...] = SN["THRESHOLDS"]) -> RankedView:
    """suctionnetAPI's ``eval_suction`` + the precision loop of ``eval_scene`` for suctions that already passed its
    NMS: each assigned to the object of its nearest model point, the best ``per_object`` per object kept, judged,
    then ranked by score over the view. points, directions (K, 3) camera frame; scores (K,)."""
    P, D, S = np.asarray(points, np.float64), np.asarray(directions, np.float64), np.asarray(scores, np.float64)
    obj = scene.assign(P)
    idx, objs, seal, wrench, col = [], [], [], [], []
    for i in range(len(scene.models)):
        rows = np.flatnonzero(obj == i)
        if len(rows) == 0:
            continue
        rows = rows[np.argsort(-S[rows], kind="stable")[:per_object]]
        v = scene.judge(i, P[rows], D[rows])
        idx.append(rows)
        objs.append(np.full(len(rows), i, np.int64))
        seal.append(v.seal)
        wrench.append(v.wrench)
        col.append(v.collision)
    if not idx:
        z = np.zeros(0)
        return RankedView(np.zeros(0, np.int64), np.zeros(0, np.int64), SuctionVerdict(z, z, z.astype(bool)),
                          np.zeros((top_k, len(thresholds))))
    cat = [np.concatenate(x) for x in (idx, objs, seal, wrench, col)]
    order = np.argsort(-S[cat[0]], kind="stable")
    index, object_, seal_, wrench_, col_ = (x[order] for x in cat)
    verdict = SuctionVerdict(seal_, wrench_, col_)
    q = verdict.quality
    k = np.arange(1, top_k + 1)
    acc = np.stack([np.cumsum(np.pad(q >= t, (0, max(0, top_k - len(q))))[:top_k]) / k for t in thresholds], axis=1)
    return RankedView(index, object_, verdict, acc)
