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
(see ``labelers/gripper.py``). Quaternions are scalar-last ``(x, y, z, w)`` with ``w >= 0``, on disk and
in every table; :func:`quat_xyzw_to_wxyz` / :func:`quat_wxyz_to_xyzw` reorder them for MuJoCo (scalar-first).

This module is the one set of matrix / quaternion / rigid-transform conversions of the project: the store,
the scene builder, the labelers, the models and the converters all use it.
"""

from __future__ import annotations

import numpy as np

from graspfactory.factory.core.arrays import F64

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


def matrix_to_quat(R: np.ndarray, *, orthonormal: bool = False) -> np.ndarray:
    """(..., 3, 3) rotation matrices → (..., 4) float64 quaternions (x, y, z, w), w >= 0.

    By default through SciPy, which first projects ``R`` onto the nearest rotation (safe for matrices that
    drifted). ``orthonormal=True`` promises orthonormal input and uses Shepperd's method, vectorised: the same
    quaternions to rounding, about 10× faster (the converters' import hot paths use it).
    """
    R = np.asarray(R, dtype=np.float64)
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    if orthonormal:
        q = _shepperd(R)
    else:
        from scipy.spatial.transform import Rotation  # lazy: SciPy costs ~0.2 s to import, the contracts stay light

        q = Rotation.from_matrix(R).as_quat()
    return canonical_quat(q).reshape(*shape, 4)


def _shepperd(R: np.ndarray) -> np.ndarray:
    """(N, 3, 3) orthonormal rotations → (N, 4) quaternions (x, y, z, w), by the largest of w, x, y, z."""
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    tr = m00 + m11 + m22
    k = np.argmax(np.stack([tr, m00, m11, m22], axis=1), axis=1)
    q = np.empty((len(R), 4))
    i = k == 0  # w largest
    t = np.sqrt(np.maximum(1.0 + tr[i], 1e-300)) * 2
    q[i] = np.stack([(R[i, 2, 1] - R[i, 1, 2]) / t, (R[i, 0, 2] - R[i, 2, 0]) / t, (R[i, 1, 0] - R[i, 0, 1]) / t, t / 4], 1)
    i = k == 1
    t = np.sqrt(np.maximum(1.0 + m00[i] - m11[i] - m22[i], 1e-300)) * 2
    q[i] = np.stack([t / 4, (R[i, 0, 1] + R[i, 1, 0]) / t, (R[i, 0, 2] + R[i, 2, 0]) / t, (R[i, 2, 1] - R[i, 1, 2]) / t], 1)
    i = k == 2
    t = np.sqrt(np.maximum(1.0 - m00[i] + m11[i] - m22[i], 1e-300)) * 2
    q[i] = np.stack([(R[i, 0, 1] + R[i, 1, 0]) / t, t / 4, (R[i, 1, 2] + R[i, 2, 1]) / t, (R[i, 0, 2] - R[i, 2, 0]) / t], 1)
    i = k == 3
    t = np.sqrt(np.maximum(1.0 - m00[i] - m11[i] + m22[i], 1e-300)) * 2
    q[i] = np.stack([(R[i, 0, 2] + R[i, 2, 0]) / t, (R[i, 1, 2] + R[i, 2, 1]) / t, t / 4, (R[i, 1, 0] - R[i, 0, 1]) / t], 1)
    return q


def quat_to_matrix(q_xyzw: np.ndarray) -> F64:
    """(..., 4) quaternions (x, y, z, w) → (..., 3, 3) float64 rotation matrices."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(q_xyzw, dtype=np.float64)
    shape = q.shape[:-1]
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(*shape, 3, 3)


def quat_xyzw_to_wxyz(q_xyzw: np.ndarray) -> F64:
    """(..., 4) scalar-last (x, y, z, w) → (..., 4) float64 scalar-first (w, x, y, z), MuJoCo's order."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    return np.concatenate([q[..., 3:4], q[..., :3]], axis=-1)


def quat_wxyz_to_xyzw(q_wxyz: np.ndarray) -> F64:
    """(..., 4) scalar-first (w, x, y, z), MuJoCo's order → (..., 4) float64 scalar-last (x, y, z, w)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def matrix_to_quat_wxyz(R: np.ndarray) -> F64:
    """(..., 3, 3) rotations → (..., 4) float64 MuJoCo quaternions (w, x, y, z), w >= 0."""
    return quat_xyzw_to_wxyz(matrix_to_quat(R))


def quat_wxyz_to_matrix(q_wxyz: np.ndarray) -> F64:
    """(..., 4) MuJoCo quaternions (w, x, y, z) → (..., 3, 3) float64 rotation matrices."""
    return quat_to_matrix(quat_wxyz_to_xyzw(q_wxyz))


def transform(R: np.ndarray, t: np.ndarray) -> F64:
    """(..., 3, 3) rotations and (..., 3) translations → (..., 4, 4) float64 rigid transforms."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    T = np.zeros(np.broadcast_shapes(R.shape[:-2], t.shape[:-1]) + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def translate(t: np.ndarray) -> F64:
    """(3,) translation, m → (4, 4) float64 transform with identity rotation."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(t, dtype=np.float64)
    return T


def invert_transform(T: np.ndarray) -> F64:
    """Inverse of rigid transform(s) (..., 4, 4): ``[Rᵀ | −Rᵀ t]``."""
    T = np.asarray(T, dtype=np.float64)
    out = np.zeros_like(T)
    R = T[..., :3, :3]
    out[..., :3, :3] = np.swapaxes(R, -1, -2)
    out[..., :3, 3] = -np.einsum("...ji,...j->...i", R, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def pose_matrix(position: np.ndarray, quat_xyzw: np.ndarray) -> F64:
    """(..., 3) positions and (..., 4) quaternions → (..., 4, 4) float64 transforms T_world_grasp (N may be 0)."""
    return transform(quat_to_matrix(quat_xyzw), position)


def grasp_poses(table: object) -> F64:
    """(N, 4, 4) float64 poses of a table with ``position`` (N, 3) and ``quat_xyzw`` (N, 4) columns
    (``GraspTable``: T_world_grasp); N may be 0."""
    return pose_matrix(table.position, table.quat_xyzw)  # type: ignore[attr-defined]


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
