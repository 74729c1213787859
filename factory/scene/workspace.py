"""The workspace box and table of a scene, and the draws the layouts place objects with: random rotations
(uniform on SO(3), yaw about z) and an object's bounding radius."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspfactory.factory.core.payloads import ObjectAsset

__all__ = ["Workspace", "random_rotation", "yaw_rotation", "bounding_radius"]


@dataclass(frozen=True)
class Workspace:
    """World box and table: ``lo``, ``hi`` (3,) float64, m, world corners of the workspace box; ``table_size``
    (2,) float64, m, the table's x, y extent, centred on the workspace centre (its top is z = 0)."""

    lo: np.ndarray
    hi: np.ndarray
    table_size: np.ndarray

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (np.asarray(self.lo) + np.asarray(self.hi))

    @property
    def table_center(self) -> tuple[float, float]:
        c = self.center
        return float(c[0]), float(c[1])


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """(3, 3) rotation uniform on SO(3) (normalised Gaussian quaternion)."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def yaw_rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def bounding_radius(asset: ObjectAsset) -> float:
    """Largest distance (m) of a vertex from the object origin (the centre of mass)."""
    v = np.asarray(asset.vertices)
    if len(v) == 0:
        v = np.concatenate([np.asarray(h[0]) for h in asset.hulls]) if asset.hulls else np.zeros((1, 3))
    return float(np.linalg.norm(v, axis=1).max())
