"""The one grasp frame of graspfactory, and pure numpy helpers around it.

::

                 approach (+z)
                     |
              hand base (origin - d_base * z, per gripper spec)
             ________|________
            |        |        |         palm
            |  |     |     |  |
            |  |     o-----|--|--> closing (+x)     o = grasp centre, midway between the pads
            |  |           |  |
               finger      finger        width = opening between the two pads (m)
                     v
                  object

* origin: the grasp centre, midway between the two finger pads;
* +z: approach direction, from the hand into the object;
* +x: closing direction (the line between the two fingers);
* +y = z × x (right-handed).

A parallel-jaw grasp is symmetric under a 180° turn about +z: (x, y, z) → (−x, −y, z).
Each gripper spec gives the offset from the grasp centre back to its hand base along −z
(see ``labelers/gripper.py``). Quaternions are scalar-last ``(x, y, z, w)`` with ``w >= 0``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from factory.typing import F64

#: 180° about +z: maps a grasp frame to its symmetric twin (R @ FLIP_Z).
FLIP_Z = np.diag([-1.0, -1.0, 1.0])


def frame_from_axes(approach: np.ndarray, closing: np.ndarray) -> F64:
    """Rotation matrices whose columns are (x = closing, y = z × x, z = approach).

    approach : (..., 3) float, need not be unit.  closing : (..., 3) float; its component along
    ``approach`` is removed (Gram–Schmidt), so only its direction across the approach matters.
    Returns (..., 3, 3) float64. Raises ``ValueError`` where closing is parallel to approach.
    """
    z = np.asarray(approach, dtype=np.float64)
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.asarray(closing, dtype=np.float64)
    x = x - np.sum(x * z, axis=-1, keepdims=True) * z
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    if np.any(n < 1e-9):
        raise ValueError("closing direction is parallel to the approach direction")
    x = x / n
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def canonical_quat(q_xyzw: np.ndarray) -> np.ndarray:
    """Unit quaternions with w >= 0 (q and -q are the same rotation). (..., 4) → (..., 4)."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices → (..., 4) float64 quaternions (x, y, z, w), w >= 0."""
    R = np.asarray(R, dtype=np.float64)
    shape = R.shape[:-2]
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    return canonical_quat(q).reshape(*shape, 4)


def quat_to_matrix(q_xyzw: np.ndarray) -> F64:
    """(..., 4) quaternions (x, y, z, w) → (..., 3, 3) float64 rotation matrices."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    shape = q.shape[:-1]
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(*shape, 3, 3)


def pose_matrix(position: np.ndarray, quat_xyzw: np.ndarray) -> F64:
    """(..., 3) positions and (..., 4) quaternions → (..., 4, 4) float64 transforms T_world_grasp."""
    p = np.asarray(position, dtype=np.float64)
    T = np.zeros(p.shape[:-1] + (4, 4))
    T[..., :3, :3] = quat_to_matrix(quat_xyzw)
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def pose_from_matrix(T: np.ndarray) -> tuple[F64, F64]:
    """(..., 4, 4) transforms → ((..., 3) positions, (..., 4) quaternions x, y, z, w)."""
    T = np.asarray(T, dtype=np.float64)
    return T[..., :3, 3].copy(), matrix_to_quat(T[..., :3, :3])


def symmetric_twin(R: np.ndarray) -> F64:
    """The same parallel-jaw grasp turned 180° about its approach axis. (..., 3, 3) → (..., 3, 3)."""
    return np.asarray(R, dtype=np.float64) @ FLIP_Z


def rotation_distance(R1: np.ndarray, R2: np.ndarray, symmetric: bool = True) -> F64:
    """Geodesic angle (rad) between rotations; with ``symmetric`` the smaller of R2 and its twin."""
    def ang(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        tr = np.einsum("...ij,...ij->...", a, b)
        return np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))

    d = ang(R1, R2)
    return np.minimum(d, ang(R1, symmetric_twin(R2))) if symmetric else d
