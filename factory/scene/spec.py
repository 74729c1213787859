"""Spec sections of scene building: ``workspace``, ``layout`` (pile / packed / single) and ``layout.settle``.

Units: metres, radians, seconds. World frame: +z up, table top at z = 0, the workspace box is
``[workspace_min, workspace_max]`` (see :class:`WorkspaceSpec`).

Layouts are dispatched by the registry :data:`LAYOUTS` (name → :class:`Layout`: spec class + builder). The
builders register themselves in ``factory/scene/{pile,packed,single}.py``; the package ``factory.scene``
imports them, so the registry is complete whenever this module is importable. A new layout is one
``LAYOUTS.add(MyLayout.type, Layout(MyLayout, build))``: ``layout.type`` is validated against the registry.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from graspfactory.factory.core import fields as F
from graspfactory.factory.core.errors import Ctx
from graspfactory.factory.core.registry import Registry

if TYPE_CHECKING:
    from graspfactory.factory.core.payloads import ObjectAsset, SceneState

__all__ = ["WorkspaceSpec", "SettleSpec", "DEFAULT_SETTLE", "PileLayout", "PackedLayout", "SingleLayout",
           "LayoutSpec", "Layout", "LAYOUTS", "parse_layout"]


# ============================================================================== workspace


@dataclass(frozen=True)
class WorkspaceSpec:
    """The world box. x, y in [0, size_x] × [0, size_y]; the table top is the plane z = 0 and the box reaches
    ``below_table`` under it (VGN's TSDF cube includes a slice below the table).

    size : (sx, sy, sz) m.  table_size : (tx, ty) m, centred on the workspace centre.  below_table : m.
    """

    size: tuple[float, float, float] = (0.3, 0.3, 0.3)
    table_size: tuple[float, float] = (0.6, 0.6)
    below_table: float = 0.05

    @property
    def workspace_min(self) -> np.ndarray:
        """(3,) float64, m, world: ``(0, 0, -below_table)``."""
        return np.array([0.0, 0.0, -self.below_table])

    @property
    def workspace_max(self) -> np.ndarray:
        """(3,) float64, m, world: ``(sx, sy, sz - below_table)``."""
        return np.array([self.size[0], self.size[1], self.size[2] - self.below_table])

    @property
    def center(self) -> np.ndarray:
        """(3,) float64, m, world: the centre of the table area, on the table: ``(sx/2, sy/2, 0)``."""
        return np.array([self.size[0] / 2, self.size[1] / 2, 0.0])

    @property
    def table_center(self) -> np.ndarray:
        """(3,) float64: the table is centred on the workspace centre, its top at z = 0."""
        return self.center

    def to_dict(self) -> dict[str, Any]:
        return {"size": F.float_list(self.size), "table_size": F.float_list(self.table_size),
                "below_table": float(self.below_table)}

    @classmethod
    def parse(cls, node: Any, ctx: Ctx) -> WorkspaceSpec:
        m = ctx.mapping(node, {"size", "table_size", "below_table"})
        size = F.vec(m, "size", ctx, cls.size, 3, lo=0.01, hi=10.0)
        table = F.vec(m, "table_size", ctx, cls.table_size, 2, lo=0.01, hi=20.0)
        below = F.num(m, "below_table", ctx, cls.below_table, lo=0.0, hi=1.0)
        if below >= size[2]:
            raise ctx.child("below_table").error("must be smaller than size[2]", value=below,
                                                 allowed=f"a number in [0, {size[2]})")
        return cls(size, table, float(below))


# ============================================================================== settle


@dataclass(frozen=True)
class SettleSpec:
    """When a scene counts as settled (``layout.settle``): every object's mean linear speed < ``lin_tol`` (m/s)
    and mean angular speed < ``ang_tol`` (rad/s) over a window (see :func:`factory.scene.settle.settle`) after
    at least ``min_steps``; at most ``max_steps`` physics steps of ``timestep`` s per settle phase.
    Objects interpenetrating deeper than ``penetration_tol`` (m) or leaving the workspace are removed.

    Speed guard: a body faster than ``max_speed`` (m/s; ``None`` = automatic, twice the free-fall speed from the
    top of the scene to the workspace floor, at least 2 m/s: :func:`factory.scene.settle.speed_bound`) is a
    simulation blow-up; the scene is re-drawn from a deterministic sub-stream at most ``redraws`` times (an
    object that blows up in two draws is removed from the scene), each re-draw noted in ``SceneState.removed``."""

    lin_tol: float = 5e-3
    ang_tol: float = 0.05
    min_steps: int = 100
    max_steps: int = 5000
    timestep: float = 0.002
    penetration_tol: float = 0.005
    max_speed: float | None = None
    redraws: int = 2

    #: the spec key prefix named in errors
    key: ClassVar[str] = "layout.settle"

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"lin_tol": self.lin_tol, "ang_tol": self.ang_tol, "min_steps": self.min_steps,
                             "max_steps": self.max_steps, "timestep": self.timestep,
                             "penetration_tol": self.penetration_tol}
        # the guard's keys appear only when set, so the content hash of every spec written before them is unchanged
        if self.max_speed is not None:
            d["max_speed"] = self.max_speed
        if self.redraws != SettleSpec.redraws:
            d["redraws"] = self.redraws
        return d

    @classmethod
    def parse(cls, node: Any, ctx: Ctx) -> SettleSpec:
        m = ctx.mapping(node, {"lin_tol", "ang_tol", "min_steps", "max_steps", "timestep", "penetration_tol",
                               "max_speed", "redraws"})
        d = cls()
        s = cls(
            lin_tol=F.num(m, "lin_tol", ctx, d.lin_tol, lo=0.0, lo_open=True, hi=1.0),
            ang_tol=F.num(m, "ang_tol", ctx, d.ang_tol, lo=0.0, lo_open=True, hi=10.0),
            min_steps=F.num(m, "min_steps", ctx, d.min_steps, integer=True, lo=0, hi=10_000_000),
            max_steps=F.num(m, "max_steps", ctx, d.max_steps, integer=True, lo=1, hi=10_000_000),
            timestep=F.num(m, "timestep", ctx, d.timestep, lo=1e-5, hi=0.05),
            penetration_tol=F.num(m, "penetration_tol", ctx, d.penetration_tol, lo=0.0, hi=0.1),
            max_speed=F.num(m, "max_speed", ctx, None, lo=0.0, lo_open=True, hi=1000.0),
            redraws=F.num(m, "redraws", ctx, d.redraws, integer=True, lo=0, hi=100),
        )
        if s.min_steps > s.max_steps:
            raise ctx.child("min_steps").error("must not exceed max_steps", value=s.min_steps,
                                               allowed=f"an integer in [0, {s.max_steps}]")
        return s


#: the defaults of :class:`SettleSpec` (module-level, so it can be a default argument)
DEFAULT_SETTLE = SettleSpec()


def _settle(m: Mapping[str, Any], ctx: Ctx, default: SettleSpec) -> SettleSpec:
    return SettleSpec.parse(m["settle"], ctx.child("settle")) if "settle" in m else default


# ============================================================================== layouts


@dataclass(frozen=True)
class PileLayout:
    """VGN "pile": objects are dropped at random orientations from ``drop_height`` (m above the table) over a
    ``drop_area`` (x, y extent, m) centred on the workspace centre, inside a box of inner size ``box_size``
    (x, y, m; ``None`` = no box) that is removed before the final settle. ``max_attempts`` bounds re-drops."""

    drop_area: tuple[float, float] = (0.1, 0.1)
    drop_height: float = 0.2
    box_size: tuple[float, float] | None = (0.13, 0.13)
    max_attempts: int = 3
    settle: SettleSpec = SettleSpec()
    type: str = field(default="pile", init=False)

    #: objects per scene at most (``None``: as many as ``objects.count`` draws)
    max_objects: ClassVar[int | None] = None

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "drop_area": F.float_list(self.drop_area), "drop_height": self.drop_height,
                "box_size": F.float_list(self.box_size), "max_attempts": self.max_attempts,
                "settle": self.settle.to_dict()}

    @classmethod
    def parse(cls, m: Mapping[str, Any], ctx: Ctx, ws: WorkspaceSpec) -> PileLayout:
        ctx.mapping(m, {"type", "drop_area", "drop_height", "box_size", "max_attempts", "settle"})
        d = cls()
        return cls(
            drop_area=F.vec(m, "drop_area", ctx, d.drop_area, 2, lo=0.0, hi=max(ws.size[:2])),
            drop_height=F.num(m, "drop_height", ctx, d.drop_height, lo=0.0, lo_open=True, hi=ws.size[2] * 10),
            box_size=None if ("box_size" in m and m["box_size"] is None)
            else F.vec(m, "box_size", ctx, d.box_size, 2, lo=0.01, hi=max(ws.table_size)),
            max_attempts=F.num(m, "max_attempts", ctx, d.max_attempts, integer=True, lo=1, hi=1000),
            settle=_settle(m, ctx, d.settle),
        )


@dataclass(frozen=True)
class PackedLayout:
    """VGN "packed": upright objects placed one at a time at random x, y at least ``margin`` (m) inside the
    workspace edge, random yaw, lowered to ``drop_gap`` (m) above rest; overlapping placements are rejected,
    at most ``max_attempts`` tries per scene (VGN: 12)."""

    margin: float = 0.08
    drop_gap: float = 0.002
    max_attempts: int = 12
    settle: SettleSpec = SettleSpec()
    type: str = field(default="packed", init=False)

    max_objects: ClassVar[int | None] = None

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "margin": self.margin, "drop_gap": self.drop_gap,
                "max_attempts": self.max_attempts, "settle": self.settle.to_dict()}

    @classmethod
    def parse(cls, m: Mapping[str, Any], ctx: Ctx, ws: WorkspaceSpec) -> PackedLayout:
        ctx.mapping(m, {"type", "margin", "drop_gap", "max_attempts", "settle"})
        d = cls()
        half = min(ws.size[:2]) / 2
        return cls(
            margin=F.num(m, "margin", ctx, d.margin, lo=0.0, hi=half) if "margin" in m else min(d.margin, half * 0.9),
            drop_gap=F.num(m, "drop_gap", ctx, d.drop_gap, lo=0.0, hi=0.1),
            max_attempts=F.num(m, "max_attempts", ctx, d.max_attempts, integer=True, lo=1, hi=10000),
            settle=_settle(m, ctx, d.settle),
        )


@dataclass(frozen=True)
class SingleLayout:
    """One object (ACRONYM-like) resting at ``position`` (x, y, m; default the workspace centre) on a stable
    pose (``stable_pose: true``: one of the mesh's stable resting poses, drawn by probability; false: a random
    orientation dropped and settled), random yaw when ``random_yaw``."""

    position: tuple[float, float] = (0.15, 0.15)
    stable_pose: bool = True
    random_yaw: bool = True
    settle: SettleSpec = SettleSpec()
    type: str = field(default="single", init=False)

    max_objects: ClassVar[int | None] = 1

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "position": F.float_list(self.position), "stable_pose": self.stable_pose,
                "random_yaw": self.random_yaw, "settle": self.settle.to_dict()}

    @classmethod
    def parse(cls, m: Mapping[str, Any], ctx: Ctx, ws: WorkspaceSpec) -> SingleLayout:
        ctx.mapping(m, {"type", "position", "stable_pose", "random_yaw", "settle"})
        d = cls()
        pos = F.vec(m, "position", ctx, (ws.size[0] / 2, ws.size[1] / 2), 2, lo=0.0, hi=max(ws.size[:2]))
        return cls(
            position=pos,
            stable_pose=F.boolean(m, "stable_pose", ctx, d.stable_pose),
            random_yaw=F.boolean(m, "random_yaw", ctx, d.random_yaw),
            settle=_settle(m, ctx, d.settle),
        )


LayoutSpec = PileLayout | PackedLayout | SingleLayout


@dataclass(frozen=True)
class Layout:
    """A registered layout: its spec class (``parse(m, ctx, ws)``, ``to_dict()``, ``settle``, ``max_objects``)
    and ``build(layout_spec, assets, rng, ws) -> SceneState`` (``ws``: a :class:`factory.scene.workspace.Workspace`)."""

    spec: type
    build: Callable[[Any, Sequence[ObjectAsset], np.random.Generator, Any], SceneState]


#: name (``layout.type``) → :class:`Layout`
LAYOUTS: Registry[Layout] = Registry("layout")


def parse_layout(node: Any, ctx: Ctx, ws: WorkspaceSpec) -> LayoutSpec:
    """``layout`` (a mapping with ``type`` among the registered layouts, or a bare type name) → its spec."""
    m, _, entry = F.variant(node, ctx, LAYOUTS)
    return entry.spec.parse(m, ctx, ws)
