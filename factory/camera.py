"""Pinhole cameras: intrinsics, projection, look-at poses and view samplers. Pure numpy.

Conventions
-----------
* Camera frame: OpenCV — +z forward (viewing direction), +x right, +y down.
* ``T_world_cam`` (4, 4) float64 maps camera coordinates to world coordinates.
* Pixel coordinates: ``u`` is the column, ``v`` the row; the *centre* of pixel (row v, column u)
  is at (u, v) (OpenCV / Open3D convention), so a symmetric 640x480 camera has cx = 319.5.
  The VGN recipe (and the spec default) uses cx = 320, cy = 240, which is half a pixel off centre;
  it is honoured exactly by every back end.
* Depth is z-depth in metres (the camera-frame z coordinate), 0 = no return.

View samplers all take ``rng: numpy.random.Generator`` (deterministic ones ignore it but keep the
signature so the spec adapters can call any of them the same way) and return
``(V, 4, 4) float64`` ``T_world_cam`` stacks.

The spec section ``camera.placement`` lives here too: :class:`CapPlacement`, :class:`ArcPlacement` and
:class:`LookAtPlacement`, dispatched by the registry :data:`PLACEMENTS` (name → :class:`Placement`: spec
class + view function). A new placement is one ``PLACEMENTS.add(...)``; ``camera.placement.type`` is
validated against the registry.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from graspfactory.factory.core import fields as F
from graspfactory.factory.core.arrays import F64
from graspfactory.factory.core.distributions import Distribution, Uniform
from graspfactory.factory.core.errors import Ctx
from graspfactory.factory.core.frames import invert_transform
from graspfactory.factory.core.registry import Registry

__all__ = [
    "intrinsics_matrix",
    "project",
    "back_project",
    "pixel_rays",
    "look_at",
    "invert_transform",
    "transform_points",
    "spherical_to_cartesian",
    "sample_cap_views",
    "arc_views",
    "look_at_views",
    "views_from_spec",
    "CapPlacement",
    "ArcPlacement",
    "LookAtPlacement",
    "PlacementSpec",
    "Placement",
    "PLACEMENTS",
    "parse_placement",
]


def intrinsics_matrix(fx: float, fy: float, cx: float, cy: float) -> F64:
    """(3, 3) float64 pixel intrinsics ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
    if fx <= 0 or fy <= 0:
        raise ValueError(f"focal lengths must be > 0, got fx={fx}, fy={fy}")
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=np.float64)


def project(points_cam: np.ndarray, K: np.ndarray) -> tuple[F64, F64]:
    """Project camera-frame points to pixels.

    points_cam : (N, 3) float, m, camera frame (OpenCV). K : (3, 3).
    Returns ``uv`` (N, 2) float64 pixel coordinates (column, row) and ``z`` (N,) float64 z-depth, m.
    Points with z <= 0 get NaN pixel coordinates.
    """
    p = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * p[:, 0] / z + K[0, 2]
        v = K[1, 1] * p[:, 1] / z + K[1, 2]
    uv = np.stack([u, v], axis=1)
    uv[z <= 0] = np.nan
    return uv, z


def back_project(uv: np.ndarray, z: np.ndarray, K: np.ndarray) -> F64:
    """Inverse of :func:`project`: pixels (N, 2) (column, row) and z-depth (N,) m → (N, 3) camera-frame points."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    z = np.asarray(z, dtype=np.float64).reshape(-1)
    x = (uv[:, 0] - K[0, 2]) / K[0, 0] * z
    y = (uv[:, 1] - K[1, 2]) / K[1, 1] * z
    return np.stack([x, y, z], axis=1)


def pixel_rays(K: np.ndarray, width: int, height: int) -> F64:
    """(H, W, 3) float64 camera-frame ray directions with unit z (so ``z_depth * ray`` is the point).

    Divide by the norm to get unit rays; ``range = z_depth * norm`` and ``z_depth = range / norm``.
    """
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    return np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)


def transform_points(T: np.ndarray, points: np.ndarray) -> F64:
    """Apply a (4, 4) transform to (N, 3) points → (N, 3) float64."""
    p = np.asarray(points, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> F64:
    """``T_world_cam`` (OpenCV frame) of a camera at ``eye`` looking at ``target``.

    The camera +z points from eye to target; camera -y (image up) is as close to ``up`` as possible.
    When the viewing direction is (anti)parallel to ``up`` (a camera looking straight down), the
    image up falls back to world +y, then +x, so the result is always a valid rotation.
    eye, target, up : (3,) float, world, m.
    """
    eye = np.asarray(eye, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    z = target - eye
    n = np.linalg.norm(z)
    if n < 1e-12:
        raise ValueError("look_at: eye and target coincide")
    z = z / n
    for cand in (np.asarray(up, dtype=np.float64), np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])):
        # image "down" (+y) is -up projected onto the image plane
        y = -cand + np.dot(cand, z) * z
        ny = np.linalg.norm(y)
        if ny > 1e-6:
            break
    y = y / ny
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def spherical_to_cartesian(r: np.ndarray, theta: np.ndarray, phi: np.ndarray) -> F64:
    """Offsets (N, 3) from a centre: polar angle ``theta`` from world +z, azimuth ``phi`` from +x, radius ``r``."""
    r, theta, phi = (np.asarray(a, dtype=np.float64) for a in (r, theta, phi))
    return np.stack([r * np.sin(theta) * np.cos(phi), r * np.sin(theta) * np.sin(phi), r * np.cos(theta)], axis=-1)


def sample_cap_views(
    rng: np.random.Generator,
    n: int,
    center: Sequence[float],
    radius: tuple[float, float],
    theta: tuple[float, float],
    phi: tuple[float, float] = (0.0, 2.0 * np.pi),
    uniform_area: bool = False,
) -> F64:
    """Cameras on a spherical cap around ``center``, all looking at it (VGN data generation).

    VGN: r ~ U(1.6, 2.4)·size, θ ~ U(0, π/4), φ ~ U(0, 2π). With ``uniform_area`` θ is drawn so
    that the points are uniform on the cap's surface (cos θ uniform) instead of uniform in θ.
    Returns (n, 4, 4) float64 ``T_world_cam``.
    """
    if n < 0:
        raise ValueError(f"view count must be >= 0, got {n}")
    r = rng.uniform(radius[0], radius[1], n)
    if uniform_area:
        c = rng.uniform(np.cos(theta[1]), np.cos(theta[0]), n)
        th = np.arccos(np.clip(c, -1.0, 1.0))
    else:
        th = rng.uniform(theta[0], theta[1], n)
    ph = rng.uniform(phi[0], phi[1], n)
    return look_at_views(np.asarray(center, dtype=np.float64) + spherical_to_cartesian(r, th, ph), [center] * n)


def arc_views(
    rng: np.random.Generator,
    n: int,
    center: Sequence[float],
    radius: float,
    theta: float,
    phi: tuple[float, float] = (0.0, 2.0 * np.pi),
    jitter: float = 0.0,
) -> F64:
    """``n`` cameras evenly spaced in azimuth on a circle of polar angle ``theta`` and ``radius``.

    The azimuths cover ``phi`` (the end is excluded when the arc is a full circle, so no two views
    coincide). ``jitter`` (rad) adds U(-jitter, jitter) to each azimuth (drawn from ``rng``).
    VGN's ``acquire_tsdf`` uses r = 2·size, θ = π/6. Returns (n, 4, 4) float64.
    """
    full = np.isclose((phi[1] - phi[0]) % (2 * np.pi), 0.0) and not np.isclose(phi[1], phi[0])
    ph = np.linspace(phi[0], phi[1], n, endpoint=not full or n == 1) if n > 1 else np.array([phi[0]] * n)
    if jitter > 0:
        ph = ph + rng.uniform(-jitter, jitter, n)
    eyes = np.asarray(center, dtype=np.float64) + spherical_to_cartesian(np.full(n, radius), np.full(n, theta), ph)
    return look_at_views(eyes, [center] * n)


def look_at_views(eyes: np.ndarray, targets: np.ndarray, rng: np.random.Generator | None = None) -> F64:
    """Explicit list of cameras: eyes (V, 3) looking at targets (V, 3) → (V, 4, 4) float64."""
    eyes = np.asarray(eyes, dtype=np.float64).reshape(-1, 3)
    targets = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
    if len(eyes) != len(targets):
        raise ValueError(f"{len(eyes)} eyes but {len(targets)} targets")
    if len(eyes) == 0:
        return np.zeros((0, 4, 4))
    return np.stack([look_at(e, t) for e, t in zip(eyes, targets, strict=True)])


# ============================================================================== spec: camera.placement


@dataclass(frozen=True)
class CapPlacement:
    """VGN: cameras on a spherical cap around ``center`` (3,) m, world, looking at it: distance ``radius`` (m),
    polar angle ``theta`` from +z (rad), azimuth ``phi`` (rad), each a distribution drawn per view."""

    center: tuple[float, float, float]
    radius: Distribution = Uniform(0.48, 0.72)
    theta: Distribution = Uniform(0.0, math.pi / 4)
    phi: Distribution = Uniform(0.0, 2 * math.pi)
    type: str = field(default="cap", init=False)

    #: the most views this placement can give (``None``: any number)
    max_views: ClassVar[int | None] = None

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "center": F.float_list(self.center), "radius": self.radius.to_dict(),
                "theta": self.theta.to_dict(), "phi": self.phi.to_dict()}

    @classmethod
    def parse(cls, m: Mapping[str, Any], ctx: Ctx, center: tuple[float, float, float]) -> CapPlacement:
        ctx.mapping(m, {"type", "center", "radius", "theta", "phi"})
        d = cls(center)
        return cls(center,
                   radius=F.dist(m, "radius", ctx, d.radius, lo=0.0, lo_open=True, hi=100.0),
                   theta=F.dist(m, "theta", ctx, d.theta, lo=0.0, hi=math.pi),
                   phi=F.dist(m, "phi", ctx, d.phi, lo=-4 * math.pi, hi=4 * math.pi))

    def views(self, rng: np.random.Generator, n: int) -> F64:
        """(n, 4, 4) float64 ``T_world_cam``; draws radius, theta, phi (n each, in that order)."""
        center = np.asarray(self.center, dtype=np.float64)
        r = np.asarray(self.radius.sample(rng, size=n), dtype=np.float64)
        th = np.asarray(self.theta.sample(rng, size=n), dtype=np.float64)
        ph = np.asarray(self.phi.sample(rng, size=n), dtype=np.float64)
        return look_at_views(center + spherical_to_cartesian(r, th, ph), np.tile(center, (n, 1)))


@dataclass(frozen=True)
class ArcPlacement:
    """A fixed arc: views evenly spaced in azimuth from ``phi_start`` to ``phi_end`` (rad, inclusive when more
    than one view, except that a full circle does not repeat its first view) at polar angle ``theta`` (rad) and
    distance ``radius`` (m) from ``center`` ((3,) m, world), looking at it. Draws nothing."""

    center: tuple[float, float, float]
    radius: float = 0.6
    theta: float = math.pi / 4
    phi_start: float = 0.0
    phi_end: float = math.pi
    type: str = field(default="arc", init=False)

    max_views: ClassVar[int | None] = None

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "center": F.float_list(self.center), "radius": self.radius, "theta": self.theta,
                "phi_start": self.phi_start, "phi_end": self.phi_end}

    @classmethod
    def parse(cls, m: Mapping[str, Any], ctx: Ctx, center: tuple[float, float, float]) -> ArcPlacement:
        ctx.mapping(m, {"type", "center", "radius", "theta", "phi_start", "phi_end"})
        d = cls(center)
        return cls(center,
                   radius=float(F.num(m, "radius", ctx, d.radius, lo=0.0, lo_open=True, hi=100.0)),
                   theta=float(F.num(m, "theta", ctx, d.theta, lo=0.0, hi=math.pi)),
                   phi_start=float(F.num(m, "phi_start", ctx, d.phi_start, lo=-4 * math.pi, hi=4 * math.pi)),
                   phi_end=float(F.num(m, "phi_end", ctx, d.phi_end, lo=-4 * math.pi, hi=4 * math.pi)))

    def views(self, rng: np.random.Generator, n: int) -> F64:
        """(n, 4, 4) float64 ``T_world_cam``."""
        return arc_views(rng, n, np.asarray(self.center, dtype=np.float64), float(self.radius), float(self.theta),
                         (float(self.phi_start), float(self.phi_end)))


@dataclass(frozen=True)
class LookAtPlacement:
    """Fixed cameras at ``eyes`` (list of (x, y, z), m, world) looking at ``center``; a scene with n views uses
    the first n eyes. Draws nothing."""

    center: tuple[float, float, float]
    eyes: tuple[tuple[float, float, float], ...] = ()
    type: str = field(default="look_at", init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "center": F.float_list(self.center), "eyes": [F.float_list(e) for e in self.eyes]}

    @property
    def max_views(self) -> int:
        """The most views this placement can give (``camera.views`` is checked against it)."""
        return len(self.eyes)

    @classmethod
    def parse(cls, m: Mapping[str, Any], ctx: Ctx, center: tuple[float, float, float]) -> LookAtPlacement:
        ctx.mapping(m, {"type", "center", "eyes"}, required={"eyes"})
        ce = ctx.child("eyes")
        eyes = m["eyes"]
        if not isinstance(eyes, Sequence) or isinstance(eyes, str) or len(eyes) == 0:
            raise ce.error("expected a non-empty list of [x, y, z] camera positions", value=eyes,
                           allowed="[[x, y, z], ...]")
        out = []
        for i, e in enumerate(eyes):
            v = F.vec_node(e, ce.child(i), 3, lo=-100.0, hi=100.0)
            if np.linalg.norm(np.subtract(v, center)) < 1e-6:
                raise ce.child(i).error("camera position coincides with the centre", value=e,
                                        allowed="a point away from center")
            out.append(v)
        return cls(center, tuple(out))

    def views(self, rng: np.random.Generator, n: int) -> F64:
        """(n, 4, 4) float64 ``T_world_cam`` of the first n eyes."""
        eyes = np.asarray(self.eyes, dtype=np.float64).reshape(-1, 3)
        if n > len(eyes):
            raise ValueError(f"camera.views drew {n} views but camera.placement.eyes has only {len(eyes)}")
        return look_at_views(eyes[:n], np.tile(np.asarray(self.center, dtype=np.float64), (n, 1)))


PlacementSpec = CapPlacement | ArcPlacement | LookAtPlacement


@dataclass(frozen=True)
class Placement:
    """A registered camera placement: its spec class (``parse(m, ctx, center)``, ``to_dict()``) and
    ``views(placement_spec, rng, n) -> (n, 4, 4) float64 T_world_cam``."""

    spec: type
    views: Callable[[Any, np.random.Generator, int], F64]


#: name (``camera.placement.type``) → :class:`Placement`
PLACEMENTS: Registry[Placement] = Registry("camera placement")
for _cls in (CapPlacement, ArcPlacement, LookAtPlacement):
    PLACEMENTS.add(_cls.type, Placement(_cls, _cls.views))
del _cls


def parse_placement(node: Any, ctx: Ctx, center: Sequence[float]) -> PlacementSpec:
    """``camera.placement`` (``type`` among :data:`PLACEMENTS`); ``center`` (3,) m, world, is the default
    ``center`` (the workspace centre on the table)."""
    m, _, entry = F.variant(node, ctx, PLACEMENTS)
    c = F.vec(m, "center", ctx, tuple(float(x) for x in center), 3, lo=-100.0, hi=100.0)
    return entry.spec.parse(m, ctx, c)


def views_from_spec(camera_spec: Any, rng: np.random.Generator, n: int | None = None) -> F64:
    """Camera poses (n, 4, 4) float64 ``T_world_cam`` for one scene from a ``CameraSpec``.

    ``n`` views (default: drawn from ``camera_spec.views``), placed by ``camera_spec.placement`` through
    :data:`PLACEMENTS`: ``cap`` draws radius, theta and phi per view from their distributions; ``arc`` spaces
    the views evenly from ``phi_start`` to ``phi_end``; ``look_at`` uses the first n eyes.
    Draw order: n, then the placement's draws.
    """
    if n is None:
        n = int(camera_spec.views.sample(rng))
    pl = camera_spec.placement
    return PLACEMENTS.get(pl.type).views(pl, rng, n)
