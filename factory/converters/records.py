"""Building the records and grasp tables the importers yield: empty views / TSDF, a converter's
:class:`SceneRecord`, and a :class:`GraspTable` of imported grasps."""

from __future__ import annotations

import numpy as np

from graspfactory.factory.core.frames import matrix_to_quat
from graspfactory.factory.core.payloads import (
    DepthViews,
    GraspTable,
    LabelSet,
    PointCloud,
    Sampler,
    SceneRecord,
    SceneState,
    SuctionTable,
    TSDFGrid,
)


def no_views() -> DepthViews:
    return DepthViews(K=np.zeros((3, 3)), T_world_cam=np.zeros((0, 4, 4)), depth=np.zeros((0, 0, 0), np.float32),
                      mask=np.zeros((0, 0, 0), np.int16))


def no_tsdf() -> TSDFGrid:
    z = np.zeros((0, 0, 0), np.float32)
    return TSDFGrid(tsdf=z, weight=z.copy(), origin=np.zeros(3), voxel_size=0.0, truncation=0.0)


def make_record(index: int, state: SceneState, *, views: DepthViews | None = None, grasps: GraspTable | None = None,
                suction: SuctionTable | None = None, spec_hash: str = "", seed: int = 0) -> SceneRecord:
    """A SceneRecord as the converters produce it: no TSDF, no clouds (empty tables), labels as given."""
    return SceneRecord(
        index=index, seed=seed, spec_hash=spec_hash, scene=state, views=views if views is not None else no_views(),
        tsdf=no_tsdf(), cloud=PointCloud.empty(), view_clouds=PointCloud.empty(),
        labels=LabelSet(grasps=grasps if grasps is not None else GraspTable.empty(),
                        suction=suction if suction is not None else SuctionTable.empty()),
    )


def grasp_table(T_world_grasp: np.ndarray, width: np.ndarray, object_index: np.ndarray, *, success: np.ndarray,
                collision: np.ndarray | None = None, min_mu: np.ndarray | None = None,
                physics: np.ndarray | None = None, contacts: np.ndarray | None = None) -> GraspTable:
    """A GraspTable of imported grasps. T_world_grasp : (N, 4, 4) our grasp frame; min_mu NaN = not evaluated."""
    T = np.asarray(T_world_grasp, dtype=np.float64).reshape(-1, 4, 4)
    n = len(T)
    return GraspTable(
        position=T[:, :3, 3], quat_xyzw=matrix_to_quat(T[:, :3, :3], orthonormal=True),
        width=np.broadcast_to(np.asarray(width, np.float32), (n,)),
        object_index=np.broadcast_to(np.asarray(object_index, np.int16), (n,)),
        collision=np.zeros(n, bool) if collision is None else collision,
        min_mu=np.full(n, np.nan, np.float32) if min_mu is None else min_mu,
        physics=np.zeros(n, np.uint8) if physics is None else np.broadcast_to(np.asarray(physics, np.uint8), (n,)),
        sampler=np.full(n, int(Sampler.IMPORTED), np.uint8),
        contacts=np.full((n, 2, 3), np.nan, np.float32) if contacts is None else contacts,
        success=np.broadcast_to(np.asarray(success, bool), (n,)),
    )
