"""SuctionNet-1Billion's label files from our suction tables: ``seal_label`` per model (object level, model frame),
``wrench_label`` and ``suction_collision_label`` per scene. Values missing from the tables are computed by
:mod:`labelers.suction`'s public scoring (:func:`~graspfactory.labelers.suction.seal_labels`,
:func:`~graspfactory.labelers.suction.object_scene_labels`), the labeler's own definitions."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from graspfactory.factory.converters.graspnet.layout import SUCTION_SOURCE_FIELDS
from graspfactory.factory.core.payloads import SceneState, SuctionTable

if TYPE_CHECKING:
    from graspfactory.labelers.gripper import SuctionCupSpec

#: (scene id, object index k) → (the suction table rows sampled on it (n,), their stored wrench (n,), collision (n,))
_Stored = dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]]
#: model id → field → the per-scene parts of its seal file
_PerModel = dict[int, dict[str, list[np.ndarray]]]


def export_suctionnet_labels(scenes: Sequence[tuple[int, SceneState, np.ndarray, SuctionTable]], out_dir: Path,
                             num_models: int, cup: SuctionCupSpec | None = None) -> dict[str, int]:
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

    cup = SuctionCupSpec() if cup is None else cup
    out_dir = Path(out_dir)
    per: _PerModel = {
        i: {f: [] for f in ("points", "normals", "scores", "collision", *SUCTION_SOURCE_FIELDS)} for i in range(num_models)}
    stored: _Stored = {}
    counts = {"seal_points": 0, "skipped": 0}
    for sid, st, ids, su in scenes:  # pass 1: object-level seal labels in the model frames
        counts["skipped"] += _scene_seal_rows(sid, st, ids, su, cup, per, stored)
    seal_files = _write_seal_files(per, out_dir)
    counts["seal_points"] += sum(len(arrs["scores"]) for arrs in seal_files.values())
    for sid, st, ids, _ in scenes:  # pass 2: every seal point of every object, at its pose in this scene
        _write_scene_labels(sid, st, ids, seal_files, stored, cup, out_dir)
    return counts


def _scene_seal_rows(sid: int, st: SceneState, ids: np.ndarray, su: SuctionTable, cup: SuctionCupSpec,
                     per: _PerModel, stored: _Stored) -> int:
    """A scene's suction rows on objects → their seal labels in the model frames, appended to ``per`` (the stored
    seal where finite, else :func:`labelers.suction.seal_labels`); their stored wrench / collision go to
    ``stored``. Returns the number of rows skipped (table rows, object −1)."""
    from graspfactory.labelers.scene import SceneGeometry
    from graspfactory.labelers.suction import seal_labels

    oi = np.asarray(su.object_index, np.int64)
    ok = (oi >= 0) & (oi < len(ids))
    skipped = int(np.sum(~ok))
    if not ok.any():
        return skipped
    geom = SceneGeometry(st)
    p = np.asarray(su.point, float)
    n = np.asarray(su.normal, float)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    rows = np.flatnonzero(ok)
    computed, protrude = seal_labels(geom, p[rows], n[rows], oi[rows], cup)
    seal = np.asarray(su.seal, float)[rows]
    seal = np.where(np.isfinite(seal), seal, computed)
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
    return skipped


def _write_seal_files(per: _PerModel, out_dir: Path) -> dict[int, dict[str, np.ndarray]]:
    """``seal_label/III_seal.npz`` of every model (empty arrays for a model no point was sampled on); returns the
    arrays written, by model id."""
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
    return seal_files


def _write_scene_labels(sid: int, st: SceneState, ids: np.ndarray, seal_files: dict[int, dict[str, np.ndarray]],
                        stored: _Stored, cup: SuctionCupSpec, out_dir: Path) -> None:
    """``wrench_label/XXXX_wrench.npz`` and ``suction_collision_label/XXXX_collision.npz`` of scene ``sid``: every
    seal point of each object at its pose here (:func:`labelers.suction.object_scene_labels`), the rows sampled in
    this scene keeping their stored (finite) wrench and their collision."""
    from graspfactory.labelers.scene import SceneGeometry
    from graspfactory.labelers.suction import object_scene_labels

    geom = SceneGeometry(st) if len(ids) else None
    wr, co = [], []
    for k, oid in enumerate(ids):
        f = seal_files[int(oid)]
        T = st.T_world_obj[k]
        pw = f["points"] @ T[:3, :3].T + T[:3, 3]
        nw = f["normals"] @ T[:3, :3].T
        w, c = object_scene_labels(geom, pw, nw, k, cup)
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
