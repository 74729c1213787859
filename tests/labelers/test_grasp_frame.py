"""The grasp frame helpers: right-handed frames, quaternion round trips, the 180° symmetry."""

import numpy as np
import pytest

from labelers.grasp import (frame_from_axes, matrix_to_quat, pose_from_matrix, pose_matrix, quat_to_matrix,
                            rotation_distance, symmetric_twin)


def test_frame_columns_are_closing_y_approach_and_right_handed():
    R = frame_from_axes(np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.3]))
    assert np.allclose(R[:, 2], [0, 0, -1]) and np.allclose(R[:, 0], [1, 0, 0])
    assert np.allclose(R[:, 1], np.cross(R[:, 2], R[:, 0]))
    assert np.isclose(np.linalg.det(R), 1.0)
    with pytest.raises(ValueError, match="parallel"):
        frame_from_axes(np.array([0, 0, 1.0]), np.array([0, 0, 2.0]))


def test_quaternion_round_trip_and_canonical_sign():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4))
    R = quat_to_matrix(q)
    q2 = matrix_to_quat(R)
    assert np.all(q2[:, 3] >= 0)
    assert np.allclose(quat_to_matrix(q2), R, atol=1e-12)
    T = pose_matrix(rng.normal(size=(50, 3)), q2)
    p, qq = pose_from_matrix(T)
    assert np.allclose(pose_matrix(p, qq), T)


def test_symmetric_twin_is_zero_distance_under_symmetry():
    R = frame_from_axes(np.array([0.2, 0.1, -1.0]), np.array([1.0, 0.5, 0.0]))
    twin = symmetric_twin(R)
    assert np.allclose(twin[:, 2], R[:, 2]) and np.allclose(twin[:, 0], -R[:, 0])
    assert np.isclose(rotation_distance(R, twin, symmetric=False), np.pi)
    assert np.isclose(rotation_distance(R, twin, symmetric=True), 0.0, atol=1e-6)
