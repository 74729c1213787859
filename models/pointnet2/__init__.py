"""PointNet++ building blocks (FPS, ball query, grouping, MSG set abstraction, feature propagation), used by
the Contact-GraspNet backbone. Sampling and neighbour search run on ``fpsample`` / ``scipy.spatial.cKDTree``
for CPU tensors and on batched torch ops elsewhere (see :mod:`.ops`)."""

from .modules import BatchNormLast, FeaturePropagation, SetAbstractionMSG, SharedMLP
from .ops import (
    ball_query,
    ball_query_multi,
    farthest_point_sample,
    index_points,
    knn,
    three_interpolate,
    three_nn,
)

__all__ = ["BatchNormLast", "FeaturePropagation", "SetAbstractionMSG", "SharedMLP", "ball_query", "ball_query_multi",
           "farthest_point_sample", "index_points", "knn", "three_interpolate", "three_nn"]
