"""Checks that an object can be simulated before it is dropped: its shape, its convex parts and its mass properties.

Why: MuJoCo collides an object through its convex parts (one mesh geom per part). A part with (almost) no
volume cannot be compiled at all (MuJoCo: "mesh has coplanar vertices"); an object thinner than a fraction of a
millimetre tunnels through the table and jitters for ever; an object without any part has no collision geom and
falls through the table until the settle step cap (15 s of free fall: the 147 m/s of issue 29). Each check here
is a pure function returning a reason ("" = fine); the library records the reason (``ObjectLibrary.rejected`` for a
rejected mesh, ``ObjectLibrary.repaired`` for a part that was dropped) and the scene builder refuses an object with
a problem before any simulation (``factory.scene.build_scene``).

Units: metres, kg. Vertices (V, 3) float64 in the object frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["MIN_THICKNESS_RATIO", "MIN_PART_THICKNESS_RATIO", "MIN_PART_VOLUME_RATIO", "thinnest_width",
           "sliver_reason", "part_problem", "clean_parts", "simulation_problem"]

Hull = tuple[np.ndarray, np.ndarray]

#: an object whose thinnest width is below this fraction of its largest extent is a sliver (rejected): at 9 cm,
#: 0.45 mm. Measured (MuJoCo 4.2, 5-box piles): 0.1 mm plates settle, 0.01 mm needles never settle or tunnel.
MIN_THICKNESS_RATIO = 0.005
#: a convex part thinner than this fraction of the object's largest extent carries no volume worth colliding
#: (and below ~1e-9 MuJoCo refuses to compile it): it is dropped from the object's parts.
MIN_PART_THICKNESS_RATIO = 1e-3
#: a convex part whose volume is below this fraction of the object's bounding cube is dropped (zero-volume hull).
MIN_PART_VOLUME_RATIO = 1e-9


def thinnest_width(vertices: np.ndarray) -> float:
    """Smallest width (m) of a point set over its principal axes: (max - min) of the projections on the
    eigenvectors of the point covariance. Exact for boxes and plates, an upper bound of the true minimal width."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    if len(v) < 4:
        return 0.0
    c = v - v.mean(0)
    _, V = np.linalg.eigh(c.T @ c)
    proj = c @ V
    return float(np.min(proj.max(0) - proj.min(0)))


def _extent(vertices: np.ndarray) -> float:
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    return float(np.max(np.ptp(v, axis=0))) if len(v) else 0.0


def sliver_reason(vertices: np.ndarray, ratio: float = MIN_THICKNESS_RATIO) -> str:
    """"" or why a mesh is too thin to simulate (thinnest width below ``ratio`` × its largest extent)."""
    ext = _extent(vertices)
    w = thinnest_width(vertices)
    if ext <= 0 or w < ratio * ext:
        return (f"sliver: thinnest width {w * 1000:.3g} mm is below {ratio:g} x its largest extent "
                f"({ext * 1000:.3g} mm); it would tunnel through the table or never settle")
    return ""


def _hull_volume(v: np.ndarray, f: np.ndarray) -> float:
    tri = v[np.asarray(f, dtype=np.int64)]
    if len(tri) == 0:
        return 0.0
    return float(abs(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()) / 6.0)


def part_problem(part: Hull, extent: float) -> str:
    """"" or why one convex part (vertices (V, 3), faces (F, 3)) cannot be a collision geom of an object whose
    largest extent is ``extent`` (m): too few vertices, non-finite, (almost) no volume, or a sliver."""
    v, f = np.asarray(part[0], dtype=np.float64).reshape(-1, 3), np.asarray(part[1])
    if len(v) < 4 or len(f) < 4:
        return f"degenerate part ({len(v)} vertices, {len(f)} faces)"
    if not np.all(np.isfinite(v)):
        return "part vertices contain NaN or inf"
    vol = _hull_volume(v, f)
    if not vol > MIN_PART_VOLUME_RATIO * extent ** 3:
        return f"zero-volume part ({vol:.3g} m^3)"
    w = thinnest_width(v)
    if w < MIN_PART_THICKNESS_RATIO * extent:
        return f"sliver part ({w * 1000:.3g} mm thick, {len(v)} vertices)"
    return ""


def clean_parts(parts: Sequence[Hull], extent: float) -> tuple[tuple[Hull, ...], tuple[str, ...]]:
    """The parts that can be collision geoms, and one note per part dropped (``"part j: reason"``)."""
    keep: list[Hull] = []
    notes: list[str] = []
    for j, p in enumerate(parts):
        why = part_problem(p, extent)
        if why:
            notes.append(f"part {j}: {why}")
        else:
            keep.append((np.asarray(p[0], dtype=np.float64), np.asarray(p[1], dtype=np.int32)))
    return tuple(keep), tuple(notes)


def simulation_problem(asset: object) -> str:
    """"" or why an :class:`~graspfactory.factory.core.payloads.ObjectAsset` cannot be dropped into a scene:
    no convex parts (e.g. a library whose decomposition was deferred), a degenerate part, a non-positive or
    non-finite mass, or an inertia tensor that is not a physical one (not symmetric positive definite, or
    breaking the triangle inequality of principal moments)."""
    hulls = tuple(getattr(asset, "hulls", ()) or ())
    if not hulls:
        return ("no collision parts (hulls): the object would fall through the table; decompose it first "
                "(ObjectLibrary.with_hulls, or factory.assets.complete_hulls for a stored library)")
    ext = _extent(np.concatenate([np.asarray(h[0], dtype=np.float64).reshape(-1, 3) for h in hulls]))
    for j, h in enumerate(hulls):
        why = part_problem(h, ext)
        if why:
            return f"part {j}: {why}"
    m = float(getattr(asset, "mass", 0.0))
    if not (np.isfinite(m) and m > 0):
        return f"mass {m!r} kg is not a positive number"
    inertia = np.asarray(getattr(asset, "inertia", np.zeros((3, 3))), dtype=np.float64)
    if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
        return "inertia is not a finite 3 x 3 tensor"
    w = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if not w[0] > 0:
        return f"inertia is not positive definite (principal moments {w.tolist()})"
    if w[0] + w[1] < w[2] * (1 - 1e-6):
        return f"principal moments {w.tolist()} break the triangle inequality (no rigid body has them)"
    return ""
