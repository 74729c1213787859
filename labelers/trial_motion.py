"""The hand's motions after closing in a physics trial (:mod:`labelers.physics` drives the mocap target along them).

* :func:`retreat_direction` — where the hand moves after closing (``PhysicsSpec.retreat``);
* :func:`shake_path` — the shake as a sequence of target poses, one per physics step (``PhysicsSpec.shake_motion``):
  ``sideways`` ±2 cm in world x and y at :data:`SHAKE_HZ`; ``acronym`` (ACRONYM's protocol) ±``shake_distance``
  along the approach, then ±``shake_angle`` about the closing axis through the grasp centre, each for ``shake_time``.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from graspfactory.factory.core.frames import matrix_to_quat_wxyz
from graspfactory.labelers.spec import PhysicsSpec

#: Frequency of every shake, Hz.
SHAKE_HZ = 5.0
#: Amplitude of the ``sideways`` shake, m (world x and y together).
SIDEWAYS_AMPLITUDE = 0.02


def retreat_direction(retreat: str, R: np.ndarray) -> np.ndarray:
    """(3,) world vector of the hand's motion after closing: ``up`` world +z; ``vgn`` back along −approach when the
    approach is within 60° of straight down, else world +z; ``none`` zero (no lift: the free-floating protocol)."""
    up = np.array([0.0, 0.0, 1.0])
    if retreat == "none":
        return np.zeros(3)
    if retreat == "up":
        return up
    z = np.asarray(R, float)[:, 2]
    return up if float(np.dot(z, -up)) < np.cos(np.pi / 3) else -z


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def shake_path(spec: PhysicsSpec, start: np.ndarray, R: np.ndarray, dt: float) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(position (3,), quat wxyz (4,)) of the hand target at each step of the shake about ``start`` (the pose after
    the retreat; grasp frame ``R``, columns x closing, z approach)."""
    R = np.asarray(R, float)
    n = max(1, int(round(spec.shake_time / dt)))
    w = 2.0 * np.pi * SHAKE_HZ * dt
    q0 = matrix_to_quat_wxyz(R)
    if spec.shake_motion == "sideways":
        for i in range(1, n + 1):
            s = SIDEWAYS_AMPLITUDE * np.sin(w * i)
            yield start + np.array([s, s, 0.0]), q0
        return
    for i in range(1, n + 1):  # acronym: along the approach first ...
        yield start + spec.shake_distance * np.sin(w * i) * R[:, 2], q0
    for i in range(1, n + 1):  # ... then about the finger axis (the frame's x) through the grasp centre
        yield start, matrix_to_quat_wxyz(R @ _rot_x(spec.shake_angle * np.sin(w * i)))
