"""The ``labels:`` and ``gripper:`` sections of a scene spec.

YAML form (every key optional except where noted; unknown keys are rejected)::

    gripper: franka                 # or robotiq_2f85, or a path to a gripper YAML, or an inline mapping
    labels:
      grasps:
        sampler: {type: surface_normal, points: 120, yaws: 6}   # or {type: antipodal, ...} or {type: grid, ...}
        collision: true                                        # or {approach: 0.05}
        force_closure: {mu: [0.2, 0.4, 0.6, 0.8, 1.0, 1.2], success_mu: 0.4}
        physics: {lift: 0.1, shake: true}                      # or false
      suction: {points: 1024, cup: {radius: 0.01}}
      graspness: true                                          # or {points: 256, views: 24, ...}

Sampler keys by type:

* ``surface_normal`` (VGN): ``points`` (120), ``yaws`` (6, over [0, π] inclusive as VGN), ``depth``
  ([-0.005, 0.055] m: how far the fingertips reach below the surface point, uniform), ``on``
  (``mesh`` | ``cloud``), ``keep`` (``all`` rows, or ``widest_run``: one row per point, VGN's rule).
* ``antipodal``: ``pairs`` (200), ``mu`` (0.5, friction-cone half-angle atan μ for pair acceptance),
  ``rolls`` (4 approach directions about the closing axis), ``depth`` ([0.0, 0.02] m, fingertip depth
  beyond the contact line), ``on``.
* ``grid`` (GraspNet): ``points`` (64), ``views`` (60 Fibonacci views), ``angles`` (12 in-plane angles
  over [0, π)), ``depths`` ([0.01, 0.02, 0.03, 0.04] m), ``on``.

Gripper YAML files hold the :class:`labelers.gripper.GripperSpec` fields (``preset: franka`` first
inherits a preset, the other keys override it); ``palm`` is ``{length, width, thickness}``.
"""

from __future__ import annotations

import pathlib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING, Any

import yaml

from labelers.gripper import PRESETS, GripperSpec, PalmSpec, SuctionCupSpec

SAMPLER_TYPES = ("surface_normal", "antipodal", "grid")
SOURCES = ("mesh", "cloud")
KEEP = ("all", "widest_run")

if TYPE_CHECKING:  # imported lazily: factory.spec imports this module, so a module-level import would cycle
    from factory.spec.errors import Ctx

DEFAULT_MU = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)


# ------------------------------------------------------------------------------------------ classes


@dataclass(frozen=True)
class SamplerSpec:
    """Candidate sampler. Fields not used by ``type`` keep their defaults and are left out of to_dict."""

    type: str = "surface_normal"
    on: str = "mesh"
    points: int = 120
    yaws: int = 6
    depth: tuple[float, float] = (-0.005, 0.055)
    keep: str = "all"
    pairs: int = 200
    mu: float = 0.5
    rolls: int = 4
    views: int = 60
    angles: int = 12
    depths: tuple[float, ...] = (0.01, 0.02, 0.03, 0.04)

    def to_dict(self) -> dict[str, Any]:
        d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}
        return {k: d[k] for k in ("type",) + _SAMPLER_KEYS[self.type]}


_SAMPLER_KEYS: dict[str, tuple[str, ...]] = {
    "surface_normal": ("on", "points", "yaws", "depth", "keep"),
    "antipodal": ("on", "pairs", "mu", "rolls", "depth"),
    "grid": ("on", "points", "views", "angles", "depths"),
}
_SAMPLER_DEFAULT_DEPTH = {"surface_normal": (-0.005, 0.055), "antipodal": (0.0, 0.02), "grid": (-0.005, 0.055)}


@dataclass(frozen=True)
class CollisionSpec:
    """FCL check of the open hand at the grasp pose and swept back ``approach`` m along −z."""

    approach: float = 0.05

    def to_dict(self) -> dict[str, Any]:
        return {"approach": self.approach}


@dataclass(frozen=True)
class ForceClosureSpec:
    """Force closure over a list of friction coefficients; ``success_mu`` is the μ at which a grasp counts
    as held when no physics trial decides it."""

    mu: tuple[float, ...] = DEFAULT_MU
    success_mu: float = 0.4

    def to_dict(self) -> dict[str, Any]:
        return {"mu": list(self.mu), "success_mu": self.success_mu}


@dataclass(frozen=True)
class PhysicsSpec:
    """MuJoCo trial of a floating hand (see :mod:`labelers.physics`). Lengths in m, times in s.
    ``isolate``: objects whose box lies farther than this from the hand's whole path are frozen for the trial
    (they stay as obstacles but stop simulating against the table and each other); 0 simulates all."""

    pregrasp: float = 0.05
    lift: float = 0.1
    shake: bool = False
    hold: float = 0.5
    timestep: float = 0.005
    approach_time: float = 0.1
    close_time: float = 0.12
    lift_time: float = 0.15
    shake_time: float = 0.2
    max_trials: int = 0
    isolate: float = 0.02

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class GraspLabelsSpec:
    sampler: SamplerSpec = SamplerSpec()
    collision: CollisionSpec | None = CollisionSpec()
    force_closure: ForceClosureSpec | None = ForceClosureSpec()
    physics: PhysicsSpec | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "sampler": self.sampler.to_dict(),
            "collision": self.collision.to_dict() if self.collision else False,
            "force_closure": self.force_closure.to_dict() if self.force_closure else False,
            "physics": self.physics.to_dict() if self.physics else False,
        }


@dataclass(frozen=True)
class SuctionLabelsSpec:
    points: int = 1024
    on: str = "mesh"
    cup: SuctionCupSpec = SuctionCupSpec()

    def to_dict(self) -> dict[str, Any]:
        return {"points": self.points, "on": self.on, "cup": self.cup.to_dict()}


@dataclass(frozen=True)
class GraspnessSpec:
    """Per-point labels: graspness on ``points`` anchor points of the fused cloud (views × angles × depths
    grasps each, propagated to every cloud point by nearest anchor) and Contact-GraspNet contact labels."""

    points: int = 256
    views: int = 24
    angles: int = 6
    depths: tuple[float, ...] = (0.01, 0.03)
    mu: float = 0.8
    contact_radius: float = 0.005

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["depths"] = list(self.depths)
        return d


@dataclass(frozen=True)
class LabelsSpec:
    """The ``labels:`` section. A ``None`` part is disabled (its table stays empty)."""

    grasps: GraspLabelsSpec | None = GraspLabelsSpec()
    suction: SuctionLabelsSpec | None = None
    graspness: GraspnessSpec | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "grasps": self.grasps.to_dict() if self.grasps else False,
            "suction": self.suction.to_dict() if self.suction else False,
            "graspness": self.graspness.to_dict() if self.graspness else False,
        }

    @classmethod
    def from_dict(cls, d: Any, ctx: Ctx | None = None) -> LabelsSpec:
        from factory.spec.errors import Ctx

        return parse_labels(d, ctx or Ctx())


# ------------------------------------------------------------------------------------------ parsing


def _pos_int(ctx: Ctx, node: Any, lo: int = 1) -> int:
    return ctx.number(node, lo=lo, integer=True)


def _length(ctx: Ctx, node: Any, *, lo: float = 0.0, lo_open: bool = True, hi: float = 2.0) -> float:
    return ctx.number(node, lo=lo, hi=hi, lo_open=lo_open)


def _range(ctx: Ctx, node: Any) -> tuple[float, float]:
    if not isinstance(node, (list, tuple)) or len(node) != 2:
        raise ctx.error("expected [lo, hi]", value=node, allowed="a list of two numbers in metres, lo <= hi")
    lo = ctx.child(0).number(node[0], lo=-0.5, hi=0.5)
    hi = ctx.child(1).number(node[1], lo=-0.5, hi=0.5)
    if lo > hi:
        raise ctx.error("lo > hi", value=list(node), allowed="[lo, hi] with lo <= hi")
    return (lo, hi)


def _num_list(ctx: Ctx, node: Any, *, lo: float, hi: float, lo_open: bool = True, increasing: bool = True,
              what: str = "numbers") -> tuple[float, ...]:
    if not isinstance(node, (list, tuple)) or not node:
        raise ctx.error(f"expected a non-empty list of {what}", value=node, allowed=f"a list of {what} in ({lo}, {hi}]")
    out = tuple(ctx.child(i).number(v, lo=lo, hi=hi, lo_open=lo_open) for i, v in enumerate(node))
    if increasing and any(b <= a for a, b in zip(out, out[1:], strict=False)):
        raise ctx.error("values must be strictly increasing", value=list(node), allowed=f"increasing {what}")
    return out


def _optional(ctx: Ctx, node: Any, parse: Any, default: Any) -> Any:
    """``false``/``None`` → None; ``true`` → default; mapping → parse(mapping)."""
    if node is None or node is False:
        return None
    if node is True:
        return default
    if isinstance(node, Mapping):
        return parse(node, ctx)
    raise ctx.error("expected true, false or a mapping", value=node, allowed="true, false, or a mapping of options")


def parse_sampler(node: Any, ctx: Ctx) -> SamplerSpec:
    if isinstance(node, str):
        node = {"type": node}
    m = ctx.mapping(node)
    typ = ctx.child("type").choice(m.get("type", "surface_normal"), SAMPLER_TYPES)
    allowed = {"type", *_SAMPLER_KEYS[typ]}
    ctx.mapping(m, allowed)
    kw: dict[str, Any] = {"type": typ, "depth": _SAMPLER_DEFAULT_DEPTH[typ]}
    if typ == "grid":
        kw["points"] = 64
    for k, v in m.items():
        c = ctx.child(k)
        if k == "type":
            continue
        if k == "on":
            kw[k] = c.choice(v, SOURCES)
        elif k == "keep":
            kw[k] = c.choice(v, KEEP)
        elif k in ("points", "yaws", "pairs", "rolls", "views", "angles"):
            kw[k] = _pos_int(c, v)
        elif k == "mu":
            kw[k] = c.number(v, lo=0.0, hi=10.0, lo_open=True)
        elif k == "depth":
            kw[k] = _range(c, v)
        elif k == "depths":
            kw[k] = _num_list(c, v, lo=-0.1, hi=0.2, lo_open=False, what="depths in metres")
    return SamplerSpec(**kw)


def parse_collision(node: Mapping[str, Any], ctx: Ctx) -> CollisionSpec:
    m = ctx.mapping(node, {"approach"})
    kw = {}
    if "approach" in m:
        kw["approach"] = _length(ctx.child("approach"), m["approach"], lo_open=False, hi=0.5)
    return CollisionSpec(**kw)


def parse_force_closure(node: Mapping[str, Any], ctx: Ctx) -> ForceClosureSpec:
    m = ctx.mapping(node, {"mu", "success_mu"})
    kw: dict[str, Any] = {}
    if "mu" in m:
        kw["mu"] = _num_list(ctx.child("mu"), m["mu"], lo=0.0, hi=10.0, what="friction coefficients")
    if "success_mu" in m:
        kw["success_mu"] = ctx.child("success_mu").number(m["success_mu"], lo=0.0, hi=10.0, lo_open=True)
    return ForceClosureSpec(**kw)


def parse_physics(node: Mapping[str, Any], ctx: Ctx) -> PhysicsSpec:
    names = {f.name for f in fields(PhysicsSpec)}
    m = ctx.mapping(node, names)
    kw: dict[str, Any] = {}
    for k, v in m.items():
        c = ctx.child(k)
        if k == "shake":
            kw[k] = c.boolean(v)
        elif k == "max_trials":
            kw[k] = _pos_int(c, v, lo=0)
        elif k == "isolate":
            kw[k] = _length(c, v, lo_open=False, hi=1.0)
        elif k == "hold":
            kw[k] = c.number(v, lo=0.0, hi=1.0, lo_open=True)
        elif k == "timestep":
            kw[k] = c.number(v, lo=1e-4, hi=0.02)
        else:
            kw[k] = _length(c, v, hi=2.0)
    return PhysicsSpec(**kw)


def parse_grasps(node: Mapping[str, Any], ctx: Ctx) -> GraspLabelsSpec:
    m = ctx.mapping(node, {"sampler", "collision", "force_closure", "physics"})
    kw: dict[str, Any] = {}
    if "sampler" in m:
        kw["sampler"] = parse_sampler(m["sampler"], ctx.child("sampler"))
    if "collision" in m:
        kw["collision"] = _optional(ctx.child("collision"), m["collision"], parse_collision, CollisionSpec())
    if "force_closure" in m:
        kw["force_closure"] = _optional(ctx.child("force_closure"), m["force_closure"], parse_force_closure,
                                        ForceClosureSpec())
    if "physics" in m:
        kw["physics"] = _optional(ctx.child("physics"), m["physics"], parse_physics, PhysicsSpec())
    return GraspLabelsSpec(**kw)


def parse_cup(node: Any, ctx: Ctx) -> SuctionCupSpec:
    names = {f.name for f in fields(SuctionCupSpec)}
    m = ctx.mapping(node, names)
    kw: dict[str, Any] = {}
    for k, v in m.items():
        c = ctx.child(k)
        if k == "rim_points":
            kw[k] = c.number(v, lo=8, hi=1024, integer=True)
        elif k == "max_torque":
            kw[k] = c.number(v, lo=0.0, hi=1e3, lo_open=True)
        elif k == "max_deformation":
            kw[k] = c.number(v, lo=0.0, hi=10.0, lo_open=True)
        elif k in ("flat_radius", "approach_clearance"):
            kw[k] = _length(c, v, lo_open=False, hi=0.5)
        else:
            kw[k] = _length(c, v, hi=0.5)
    return SuctionCupSpec(**kw)


def parse_suction(node: Mapping[str, Any], ctx: Ctx) -> SuctionLabelsSpec:
    m = ctx.mapping(node, {"points", "on", "cup"})
    kw: dict[str, Any] = {}
    if "points" in m:
        kw["points"] = _pos_int(ctx.child("points"), m["points"])
    if "on" in m:
        kw["on"] = ctx.child("on").choice(m["on"], SOURCES)
    if "cup" in m:
        kw["cup"] = parse_cup(m["cup"], ctx.child("cup"))
    return SuctionLabelsSpec(**kw)


def parse_graspness(node: Mapping[str, Any], ctx: Ctx) -> GraspnessSpec:
    names = {f.name for f in fields(GraspnessSpec)}
    m = ctx.mapping(node, names)
    kw: dict[str, Any] = {}
    for k, v in m.items():
        c = ctx.child(k)
        if k in ("points", "views", "angles"):
            kw[k] = _pos_int(c, v)
        elif k == "depths":
            kw[k] = _num_list(c, v, lo=-0.1, hi=0.2, lo_open=False, what="depths in metres")
        elif k == "mu":
            kw[k] = c.number(v, lo=0.0, hi=10.0, lo_open=True)
        else:
            kw[k] = _length(c, v, hi=0.1)
    return GraspnessSpec(**kw)


def parse_labels(node: Any, ctx: Ctx) -> LabelsSpec:
    """Parse the ``labels:`` mapping into a frozen :class:`LabelsSpec`. ``to_dict()`` round-trips."""
    m = ctx.mapping(node, {"grasps", "suction", "graspness"})
    kw: dict[str, Any] = {}
    if "grasps" in m:
        kw["grasps"] = _optional(ctx.child("grasps"), m["grasps"], parse_grasps, GraspLabelsSpec())
    if "suction" in m:
        kw["suction"] = _optional(ctx.child("suction"), m["suction"], parse_suction, SuctionLabelsSpec())
    if "graspness" in m:
        kw["graspness"] = _optional(ctx.child("graspness"), m["graspness"], parse_graspness, GraspnessSpec())
    return LabelsSpec(**kw)


# ------------------------------------------------------------------------------------------ gripper

_GRIPPER_NUMBERS = ("max_opening", "finger_length", "finger_width", "finger_thickness", "tip_offset",
                    "base_offset", "max_force", "mass", "friction")


def _gripper_from_mapping(m: Mapping[str, Any], ctx: Ctx, default_name: str) -> GripperSpec:
    allowed = {"preset", "name", "palm", "mesh_dir", *_GRIPPER_NUMBERS}
    ctx.mapping(m, allowed)
    if "preset" in m:
        base = PRESETS[ctx.child("preset").choice(m["preset"], sorted(PRESETS))]
        kw: dict[str, Any] = {f.name: getattr(base, f.name) for f in fields(GripperSpec)}
    else:
        required = {"max_opening", "finger_length", "finger_width", "finger_thickness", "palm"}
        ctx.mapping(m, allowed, required)
        kw = {"name": default_name, "tip_offset": 0.0, "base_offset": None, "mesh_dir": ""}
    for k, v in m.items():
        c = ctx.child(k)
        if k == "preset":
            continue
        if k in ("name", "mesh_dir"):
            if not isinstance(v, str):
                raise c.error("expected a string", value=v, allowed="a string")
            kw[k] = v
        elif k == "palm":
            pm = c.mapping(v, {"length", "width", "thickness"}, {"length", "width", "thickness"})
            kw[k] = PalmSpec(**{pk: _length(c.child(pk), pv, hi=1.0) for pk, pv in pm.items()})
        elif k == "tip_offset":
            kw[k] = _length(c, v, lo_open=False, hi=0.5)
        elif k in ("max_force", "mass"):
            kw[k] = c.number(v, lo=0.0, hi=1e4, lo_open=True)
        elif k == "friction":
            kw[k] = c.number(v, lo=0.0, hi=10.0)
        else:
            kw[k] = _length(c, v, hi=1.0)
    if kw.get("base_offset") is None:
        kw["base_offset"] = kw["finger_length"] - kw["tip_offset"] + kw["palm"].thickness
    if "preset" not in m and "name" not in m:
        kw["name"] = default_name
    try:
        return GripperSpec(**kw)
    except ValueError as e:
        raise ctx.error(str(e), allowed="finger_length > tip_offset >= 0, positive sizes") from None


def parse_gripper(node: Any, ctx: Ctx, base_dir: pathlib.Path) -> GripperSpec:
    """``franka`` | ``robotiq_2f85`` | path to a gripper YAML (relative to ``base_dir``) | inline mapping."""
    if isinstance(node, str):
        if node in PRESETS:
            return PRESETS[node]
        if not (node.endswith(".yaml") or node.endswith(".yml")):
            raise ctx.error("not a gripper preset or YAML path", value=node,
                            allowed=", ".join(sorted(PRESETS)) + ", or a path to a .yaml gripper file")
        path = pathlib.Path(node)
        path = path if path.is_absolute() else pathlib.Path(base_dir) / path
        if not path.is_file():
            raise ctx.error(f"gripper file not found: {path}", value=node, allowed="an existing gripper YAML file")
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f)
        from factory.spec.errors import Ctx

        return _gripper_from_mapping(data, Ctx(file=str(path)), path.stem)
    if isinstance(node, Mapping):
        return _gripper_from_mapping(node, ctx, "custom")
    raise ctx.error("expected a gripper name, a YAML path or a mapping", value=node,
                    allowed=", ".join(sorted(PRESETS)) + ", a path to a .yaml file, or a mapping")


def gripper_to_dict(g: GripperSpec) -> Any:
    """Canonical form: the preset name when ``g`` is an unmodified preset, else the full mapping."""
    if g.name in PRESETS and PRESETS[g.name] == g:
        return g.name
    return g.to_dict()


__all__ = [
    "LabelsSpec", "GraspLabelsSpec", "SamplerSpec", "CollisionSpec", "ForceClosureSpec", "PhysicsSpec",
    "SuctionLabelsSpec", "GraspnessSpec", "parse_labels", "parse_gripper", "gripper_to_dict",
]
