"""GraspNet's grasp parametrisation (graspnetAPI's frame: x approach, y closing, z height) and graspnetAPI's evaluator
constants; :func:`to_graspnet` turns our grasps into it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspfactory.labelers.gripper import GripperSpec

#: graspnetAPI's evaluator hand and sampling constants, m (``eval_utils.collision_detection``, ``eval_scene``).
GN_HAND = {"HEIGHT": 0.02, "DEPTH_BASE": 0.02, "FINGER_WIDTH": 0.01, "EMPTY_POINTS": 10, "MODEL_VOXEL": 0.008,
           "OUTLIER": 0.05, "MAX_WIDTH": 0.1, "TABLE_GRID": 0.008}
#: graspnetAPI's friction list, in the order ``get_grasp_score`` tries it (largest first).
GN_FC_LIST = (1.2, 1.0, 0.8, 0.6, 0.4, 0.2)
#: Opening added on each side of our predicted (contact) width when a grasp is handed to GraspNet's hand, m.
WIDTH_CLEARANCE = 0.005
#: M such that R_ours = R_gn @ M (GraspNet columns [approach, closing, height] = our [z, x, y]).
M_GN = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def graspnet_depth(gripper: GripperSpec) -> float:
    """graspnetAPI ``depth`` (m) whose finger boxes span our fingers: ``finger_length − DEPTH_BASE`` (the bottom
    plate at our palm face; Franka 0.03, the ``graspnet`` preset 0.04), clipped to GraspNet's depths [0.01, 0.04]."""
    return float(np.clip(float(gripper.finger_length) - GN_HAND["DEPTH_BASE"], 0.01, 0.04))


@dataclass(frozen=True)
class GNGrasps:
    """Grasps in graspnetAPI's parametrisation (same reference frame as the input): t (N, 3) grasp point m;
    R (N, 3, 3) columns [approach, closing, height]; width (N,) m; depth (N,) m."""

    t: np.ndarray
    R: np.ndarray
    width: np.ndarray
    depth: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    @property
    def tip_centre(self) -> np.ndarray:
        """(N, 3) dex-net's grasp centre ``t + depth · approach`` (the fingertips' midpoint)."""
        return self.t + self.depth[:, None] * self.R[:, :, 0]

    def take(self, idx: np.ndarray) -> GNGrasps:
        return GNGrasps(self.t[idx], self.R[idx], self.width[idx], self.depth[idx])


def to_graspnet(position: np.ndarray, R: np.ndarray, width: np.ndarray, gripper: GripperSpec, *,
                clearance: float = WIDTH_CLEARANCE, depth: float | None = None) -> GNGrasps:
    """Our grasps (centre = pads' centre, position (N, 3) m, R (N, 3, 3), width (N,) m between the pads) → graspnetAPI:
    fingertips at ours (``tip_offset`` ahead of the centre), ``depth`` (default :func:`graspnet_depth`) so the
    bottom plate sits at our palm face, width + 2·``clearance`` clipped to [0, 0.1] (graspnetAPI's ``max_width``)."""
    P = np.asarray(position, float).reshape(-1, 3)
    Rm = np.asarray(R, float).reshape(-1, 3, 3)
    d = graspnet_depth(gripper) if depth is None else float(depth)
    z = Rm[:, :, 2]
    tips = P + float(gripper.tip_offset) * z
    w = np.clip(np.asarray(width, float).reshape(-1) + 2.0 * clearance, 0.0, GN_HAND["MAX_WIDTH"])
    return GNGrasps(tips - d * z, Rm @ M_GN.T, w, np.full(len(P), d))
