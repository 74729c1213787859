"""GraspNet-1Billion's dense label files from our scenes: ``grasp_label/III_labels.npz`` per model and
``collision_label/scene_XXXX/collision_labels.npz`` per scene, by :mod:`labelers.dense` with GraspNet's gripper."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from graspfactory.factory.converters.meshes import AssetNames
from graspfactory.factory.core.payloads import ObjectAsset, SceneRecord, SceneState

if TYPE_CHECKING:  # the labeler and the progress bar load only when dense labels are written
    from graspfactory.labelers.dense import DenseConfig, DenseObjectLabels


class DenseLabelWriter:
    """Writes GraspNet's dense label files while :func:`export_graspnet` walks the records (see
    :func:`export_dense_labels`): each model's ``grasp_label`` on its first appearance, each scene's
    ``collision_label`` right away. Keeps per model only the points and the self-collision mask."""

    def __init__(self, out_dir: Path, config: DenseConfig | None = None, progress: bool = True) -> None:
        from graspfactory.labelers.dense import DenseConfig
        from graspfactory.labelers.gripper import preset

        self.out_dir = Path(out_dir)
        self.config = DenseConfig() if config is None else config
        self.gripper = preset("graspnet")
        self.progress = progress
        self.labels: dict[int, DenseObjectLabels] = {}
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

    def _model(self, i: int, asset: ObjectAsset) -> DenseObjectLabels:
        """Model ``i``'s labels, written to ``grasp_label/III_labels.npz`` on its first appearance; kept are only
        its points and self-collision mask (width and scores zeroed), what the scene masks need."""
        if i in self.labels:
            return self.labels[i]
        from tqdm.auto import tqdm

        from graspfactory.labelers.dense import dense_object_labels, object_points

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
        """Scene ``sid`` (model ids ``ids`` (M,)) → ``collision_label/scene_XXXX/collision_labels.npz``."""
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
                        config: DenseConfig | None = None, progress: bool = True) -> dict[str, int | float]:
    """GraspNet-1Billion's dense label files for records (what ``export_graspnet(dense_labels=True)`` adds):

    * ``grasp_label/III_labels.npz`` per model id (the ids of :class:`AssetNames`, first appearance order, as the
      exported ``models/``): ``points`` (Np, 3) float32 m model frame, ``offsets`` (Np, 300, 12, 4, 3) float32
      [angle rad, depth m, width m], ``collision`` (Np, 300, 12, 4) bool (own object), ``scores`` (Np, 300, 12, 4)
      float32 μ level (−1 invalid) — :func:`labelers.dense.dense_object_labels` with the ``graspnet`` gripper;
    * ``collision_label/scene_XXXX/collision_labels.npz``: ``arr_k`` (Np_k, 300, 12, 4) bool per object of the
      scene in ``object_id_list`` order — :func:`labelers.dense.scene_collision_masks`.
    """
    names = AssetNames()
    w = DenseLabelWriter(Path(out_dir), config, progress)
    for pos, r in enumerate(records):
        sid = int(scene_ids[pos]) if scene_ids is not None else r.index
        ids = np.array([names.add(a)[0] for a in r.scene.assets], np.int64)
        w.scene(sid, r.scene, ids)
    return w.counts()
