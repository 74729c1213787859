"""Pure-PyTorch PointNet++ building blocks (FPS, ball query, grouping, MSG set abstraction, feature
propagation), used by the Contact-GraspNet backbone."""

from .modules import FeaturePropagation, SetAbstractionMSG, SharedMLP
from .ops import (
    ball_query,
    farthest_point_sample,
    index_points,
    knn,
    three_interpolate,
    three_nn,
)

__all__ = ["FeaturePropagation", "SetAbstractionMSG", "SharedMLP", "ball_query", "farthest_point_sample",
           "index_points", "knn", "three_interpolate", "three_nn"]
