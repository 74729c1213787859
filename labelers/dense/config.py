"""The dense labels' configuration and payload: :class:`DenseConfig`, :class:`DenseObjectLabels`, GraspNet's levels
and depths, and the grid's frames (cell (view v, angle a) → grasp frame; see the package docstring)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from graspfactory.labelers.samplers import fibonacci_views, graspnet_frames

#: GraspNet-1Billion's friction levels (graspnet-baseline issue #23: μ ∈ [0.1, 1.0]).
GRASPNET_MU_LEVELS = tuple(round(0.1 * i, 1) for i in range(1, 11))
#: GraspNet's label depths (fingertips past the point), m.
GRASPNET_DEPTHS = (0.01, 0.02, 0.03, 0.04)
#: Score of an invalid cell (GraspNet's −1).
INVALID = -1.0


@dataclass(frozen=True)
class DenseConfig:
    """Settings of the dense labels (SI units).

    voxel : m, grid of the label points: the true surface subdivided to edges <= voxel/2, one vertex kept per
        occupied voxel (GraspNet's points are a ~5 mm sample of the model).
    views, angles, depths : the grid (GraspNet: 300, 12, 0.01–0.04 m).
    mu_levels : ascending friction levels a score can take (GraspNet: 0.1 … 1.0).
    approach : m, each hand box swept back this far along −z for collision (0: at the pose, as GraspNet's evaluator).
    width_clearance : m, added on each side of the first-touch opening in ``width``.
    sample_spacing : m, longest edge the convex parts are subdivided to for the collision test: every point of their
        surfaces lies within 0.58 × spacing of a sample, so only shallower penetrations of a hand box can be missed.
    pad_rows, pad_levels : ray grid over each pad for the contacts (:func:`labelers.collision.pad_grid`; 1 × 1 is
        dex-net's single closing line through the grasp centre).
    score_colliding : compute μ also for cells in collision (slower; default: −1 there).
    """

    voxel: float = 0.005
    views: int = 300
    angles: int = 12
    depths: tuple[float, ...] = GRASPNET_DEPTHS
    mu_levels: tuple[float, ...] = GRASPNET_MU_LEVELS
    approach: float = 0.0
    width_clearance: float = 0.0
    sample_spacing: float = 0.004
    pad_rows: int = 3
    pad_levels: int = 5
    score_colliding: bool = False

    def __post_init__(self) -> None:
        if not (self.voxel > 0 and self.sample_spacing > 0 and self.views > 0 and self.angles > 0 and self.depths):
            raise ValueError(f"invalid dense label config {self}")
        if list(self.mu_levels) != sorted(self.mu_levels) or not self.mu_levels or min(self.mu_levels) <= 0:
            raise ValueError(f"mu_levels must be ascending and > 0, got {self.mu_levels}")

    @property
    def angle_values(self) -> np.ndarray:
        """(A,) float64 rad, k·π/A."""
        return np.arange(self.angles) * np.pi / self.angles

    def to_dict(self) -> dict:
        return {"voxel": self.voxel, "views": self.views, "angles": self.angles, "depths": list(self.depths),
                "mu_levels": list(self.mu_levels), "approach": self.approach,
                "width_clearance": self.width_clearance, "sample_spacing": self.sample_spacing,
                "pad_rows": self.pad_rows, "pad_levels": self.pad_levels, "score_colliding": self.score_colliding}


@dataclass(frozen=True, eq=False)
class DenseObjectLabels:
    """GraspNet-style dense labels of one object, in its model (= our object) frame.

    points : (Np, 3) float32 m, object frame.
    width : (Np, V, A, D) float32 m (0 where the score is −1).
    collision : (Np, V, A, D) bool, the hand collides with the object itself.
    scores : (Np, V, A, D) float32, smallest μ level at which the cell is in force closure; −1 invalid.
    angles : (A,) float32 rad.  depths : (D,) float32 m.
    tip_offset : m, the gripper's fingertips ahead of its grasp centre (cell → our pose, :meth:`poses`).
    gripper : name of the gripper spec.  config : the :class:`DenseConfig` used.
    seconds : wall time of the labelling, s.
    """

    points: np.ndarray
    width: np.ndarray
    collision: np.ndarray
    scores: np.ndarray
    angles: np.ndarray
    depths: np.ndarray
    tip_offset: float
    gripper: str
    config: DenseConfig = field(default_factory=DenseConfig)
    seconds: float = 0.0

    @property
    def shape(self) -> tuple[int, int, int, int]:
        return tuple(self.scores.shape)  # type: ignore[return-value]

    @property
    def offsets(self) -> np.ndarray:
        """(Np, V, A, D, 3) float32 [angle rad, depth m, width m] — GraspNet's ``offsets``."""
        Np, V, A, D = self.shape
        out = np.empty((Np, V, A, D, 3), np.float32)
        out[..., 0] = self.angles[None, None, :, None]
        out[..., 1] = self.depths[None, None, None, :]
        out[..., 2] = self.width
        return out

    def npz_arrays(self) -> dict[str, np.ndarray]:
        """GraspNet's ``grasp_label`` arrays: points, offsets, collision, scores."""
        return {"points": self.points.astype(np.float32), "offsets": self.offsets,
                "collision": self.collision.astype(bool), "scores": self.scores.astype(np.float32)}

    def poses(self, flat: np.ndarray) -> np.ndarray:
        """Our grasp poses (n, 4, 4) float64, object frame, of cells ``flat`` (indices into (Np, V, A, D))."""
        Np, V, A, D = self.shape
        p, v, a, d = np.unravel_index(np.asarray(flat, np.int64), (Np, V, A, D))
        R = grid_frames(V, np.asarray(self.angles, float))[v * A + a]
        T = np.tile(np.eye(4), (len(p), 1, 1))
        T[:, :3, :3] = R
        T[:, :3, 3] = self.points[p].astype(np.float64) + (self.depths[d].astype(np.float64) - self.tip_offset)[:, None] * R[:, :, 2]
        return T


#: The default settings (GraspNet-1Billion's grid), shared as the functions' default argument.
DEFAULT_CONFIG = DenseConfig()


def grid_frames(views: int, angles: np.ndarray) -> np.ndarray:
    """(V·A, 3, 3) float64 grasp frames (our axes: x closing, y, z approach = −view), view-major: row v·A + a."""
    return graspnet_frames(fibonacci_views(views), np.asarray(angles, float))


def cell_rotations(R0: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(V, A, 3, 3): frames R0 (V, 3, 3) turned by ``angles`` (A,) rad about their own z (GraspNet's in-plane turn
    in our axes, :func:`labelers.samplers.rotate_about_z`)."""
    c, s = np.cos(angles), np.sin(angles)
    Rz = np.zeros((len(angles), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    return np.einsum("vij,ajk->vaik", np.asarray(R0, float), Rz)
