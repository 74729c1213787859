"""The ``labels:`` and ``gripper:`` sections of a scene spec.

YAML form (every key optional except where noted; unknown keys are rejected)::

    gripper: franka                 # or robotiq_2f85, graspnet, or a path to a gripper YAML, or an inline mapping
    labels:
      grasps:
        sampler: {type: surface_normal, points: 120, yaws: 6}   # or {type: antipodal, ...} or {type: grid, ...}
        collision: true                                        # or {approach: 0.05}
        force_closure: {mu: [0.2, 0.4, 0.6, 0.8, 1.0, 1.2], success_mu: pair}   # pair = the simulated pair μ
        physics: {lift: 0.1, shake: true}                      # or false
      suction: {points: 1024, cup: {radius: 0.01}}
      graspness: true                                          # or {points: 256, views: 24, ...}

Sampler keys by type (each type is a registration in ``labelers.samplers.SAMPLERS``, which also holds its keys):

* ``surface_normal`` (VGN): ``points`` (120), ``yaws`` (6, over [0, π] inclusive as VGN), ``depth``
  ([-0.005, 0.055] m: how far the fingertips reach below the surface point, uniform), ``surface``
  (``mesh`` | ``cloud``: where the reference points are drawn), ``keep`` (``all`` rows, or ``widest_run``: one row per point, VGN's rule).
* ``antipodal``: ``pairs`` (200), ``mu`` (0.5, friction-cone half-angle atan μ for pair acceptance),
  ``rolls`` (4 approach directions about the closing axis), ``depth`` ([0.0, 0.02] m, fingertip depth
  beyond the contact line), ``surface``.
* ``grid`` (GraspNet): ``points`` (64), ``views`` (60 Fibonacci views), ``angles`` (12 in-plane angles
  over [0, π)), ``depths`` ([0.01, 0.02, 0.03, 0.04] m), ``surface``.

``surface`` was called ``on`` in spec version 1 (until graspfactory 0.x, issue 22): YAML 1.1 (PyYAML) reads the key
``on`` as the boolean ``True``, so a spec scripted through ``yaml.safe_load``/``safe_dump`` came back refused. The old
key (and PyYAML's ``True``) is still read, with a :class:`DeprecationWarning`; the content hash is of the version-1
canonical form (:meth:`LabelsSpec.hash_dict`), so a spec hashes the same under either name.

Gripper YAML files hold the :class:`labelers.gripper.GripperSpec` fields (``preset: franka`` first
inherits a preset, the other keys override it); ``palm`` is ``{length, width, thickness}``.
"""

from __future__ import annotations

import pathlib
import warnings
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING, Any

import yaml

from graspfactory.labelers.gripper import PRESETS, SHAPES, GripperSpec, PalmSpec, SuctionCupSpec
from graspfactory.labelers.samplers import SAMPLERS

SOURCES = ("mesh", "cloud")
#: Where the hand moves after closing in a physics trial (``PhysicsSpec.retreat``).
RETREATS = ("up", "vgn", "none")
#: What counts as a held grasp in a physics trial (``PhysicsSpec.success_rule``).
SUCCESS_RULES = ("held", "contact", "both_fingers")
#: How the hand shakes a held object (``PhysicsSpec.shake_motion``; :mod:`labelers.trial_motion`).
SHAKE_MOTIONS = ("sideways", "acronym")
KEEP = ("all", "widest_run")

if TYPE_CHECKING:  # imported lazily: factory.spec imports this module, so a module-level import would cycle
    from graspfactory.factory.core.errors import Ctx

DEFAULT_MU = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)
#: Force-closure rules of ``labels.grasps.force_closure.rule``.
FC_RULES = ("pad_lines", "graspnet")


# ------------------------------------------------------------------------------------------ classes


@dataclass(frozen=True)
class SamplerSpec:
    """Candidate sampler. Fields not used by ``type`` keep their defaults and are left out of to_dict."""

    type: str = "surface_normal"
    surface: str = "mesh"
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
        return {k: d[k] for k in ("type",) + SAMPLERS.get(self.type).keys}


@dataclass(frozen=True)
class CollisionSpec:
    """FCL check of the open hand at the grasp pose and swept back ``approach`` m along −z, against the objects and
    (``table``, the default) the table; ``table: false`` is ACRONYM's object-only check. ``geometry``: ``hulls`` (the
    objects' convex parts, the shapes MuJoCo collides) or ``mesh`` (their true meshes as FCL BVHs, which do not
    overfill thin walls; :class:`labelers.collision.SceneCollider`)."""

    approach: float = 0.05
    table: bool = True
    geometry: str = "hulls"

    def to_dict(self) -> dict[str, Any]:
        return {"approach": self.approach, **({} if self.table else {"table": False}),
                **({} if self.geometry == "hulls" else {"geometry": self.geometry})}


@dataclass(frozen=True)
class ForceClosureSpec:
    """Force closure over a list of friction coefficients (extended past its end by μ* itself, see
    :func:`labelers.quality.min_mu_over_list`). ``success_mu`` is the μ at which a grasp counts as held when no
    physics trial decides it: ``None`` (YAML ``pair``, the default) = the friction the physics trial simulates for
    that grasp, ``max(gripper.friction, object friction)`` (MuJoCo's pair rule), so analytic and physical labels
    describe one gripper; a number fixes it for every object."""

    mu: tuple[float, ...] = DEFAULT_MU
    success_mu: float | None = None
    #: how μ* is found: ``pad_lines`` (our 3 × 5 pad lines on the convex parts, least-μ line) or ``graspnet``
    #: (GraspNet-1Billion's rule, :mod:`labelers.graspnet_rule`: one line at the fingertips, dex-net's SDF search)
    rule: str = "pad_lines"

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"mu": list(self.mu), "success_mu": "pair" if self.success_mu is None else self.success_mu}
        if self.rule != "pad_lines":  # the default stays out, so specs written before the field keep their hash
            d["rule"] = self.rule
        return d


@dataclass(frozen=True)
class PhysicsSpec:
    """MuJoCo trial of a floating hand that tests a hold (see :mod:`labelers.physics`). Lengths in m, times in s.

    pregrasp : approach length, swept kinematically in ``approach_step`` increments (contact-checked).
    settle_time : simulated with the hand held at the pose before closing.
    close_time : time the finger targets take for the full stroke (0.3 s: 0.33 mm per 2.5 ms step per finger, no
        tunnelling through a 1 cm plate); ``squeeze_time`` at most after that, until the fingers stop.
    lift : rise, in ``lift_time`` (>= 0.5 s), then ``hold_time`` (>= 0.25 s) held still; ``hold`` is the fraction
        of ``lift`` the object must rise. ``noslip`` : MuJoCo noslip iterations (creep-free friction);
        ``impratio`` : friction-to-normal impedance ratio. ``table_condim`` : the table's contact dimension in trials
        (3: sliding, as the objects' own condim 3 in trials; 6: also the rolling friction used to settle piles).
    timestep : s per physics step. 2.5 ms resolves the lift: on 10 vgn-pile scenes (308 trials) 2.5, 2 and 1 ms
        hold 181–184 grasps, 5 ms only 153 (a held grasp squirted out at the start of the lift).
    isolate : objects whose box lies farther than this from the hand's whole path are frozen for the trial
        (they stay as obstacles but stop simulating against the table and each other); 0 simulates all.

    The trial's rules (``docs/LABELERS.md`` says which recipe uses which, and why):

    approach_clearance : m, the approach fails where the hand comes closer than this to anything (0, the default:
        only a touch — MuJoCo's penetration — counts; VGN's pybullet reports contacts up to about 1 mm apart, so the
        ``vgn-*`` recipes set 0.001).
    retreat : where the hand moves after closing (:data:`RETREATS`): ``up`` (default) ``lift`` m world-up;
        ``vgn`` VGN's rule, ``lift`` m back along the approach for approaches within 60° of straight down, else up.
    success_rule : (:data:`SUCCESS_RULES`) ``held`` (default): both pads closed on one object that rose at least
        ``hold`` of the retreat's rise with them (one object, fingers wider than ``min_width``); ``contact``: VGN's
        ``check_success``, the hand still touches an object after the retreat and the fingers are open wider than
        ``min_width`` · max opening (no rise test, one pad suffices).
    min_width : fraction of the max opening below which closed fingers hold nothing (VGN: 0.1; 0 turns the rule off).
    gravity : False = ACRONYM's free-floating object: no gravity and no table in the trial (the object floats where
        it rests; FCL's table check is ``collision.table``). Use it with ``retreat: none``.
    shake_motion : (:data:`SHAKE_MOTIONS`) ``sideways`` (default): ±2 cm in world x and y at 5 Hz for ``shake_time``;
        ``acronym``: ±``shake_distance`` along the approach for ``shake_time``, then ±``shake_angle`` rad about the
        closing (finger) axis through the grasp centre for ``shake_time``, 5 Hz each (:mod:`labelers.trial_motion`).
    grip_force : N, the closing force limit of both fingers together (0: the gripper's ``max_force``).
    approach_check : False = ACRONYM's placement: the open hand is put at the grasp, no approach sweep and no contact
        test before closing (the FCL check, e.g. on the true mesh, decides collision; convex parts that overfill a
        thin wall then only push the object a little instead of failing the grasp).
    contact_margin : m, the pads meet an object this far before its surface (the pad contact pairs' MuJoCo
        ``margin``: an object that much fatter to the fingers). 0 by default; pybullet pads every convex part with
        its collision margin, so a VGN-compatible trial may set about 0.0015 (docs/LABELERS.md).

    ``retreat: none`` skips the lift (the hand holds still ``hold_time``); ``success_rule: both_fingers`` is
    ACRONYM's: both pads still touch the object at the end (no rise test; ``min_width`` where > 0)."""

    pregrasp: float = 0.05
    lift: float = 0.1
    shake: bool = False
    hold: float = 0.5
    timestep: float = 0.0025
    approach_step: float = 0.002
    settle_time: float = 0.02
    close_time: float = 0.3
    squeeze_time: float = 0.1
    lift_time: float = 0.5
    hold_time: float = 0.25
    shake_time: float = 0.2
    noslip: int = 10
    impratio: float = 1.0
    table_condim: int = 3
    max_trials: int = 0
    isolate: float = 0.02
    approach_clearance: float = 0.0
    retreat: str = "up"
    success_rule: str = "held"
    min_width: float = 0.1
    gravity: bool = True
    shake_motion: str = "sideways"
    shake_distance: float = 0.02
    shake_angle: float = 0.35
    grip_force: float = 0.0
    approach_check: bool = True
    contact_margin: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """All fields, except the trial rules added later (:data:`RULE_DEFAULTS`) where they keep their defaults, so
        the specs (and content hashes) written before those fields existed still read the same."""
        d = asdict(self)
        return {k: v for k, v in d.items() if k not in RULE_DEFAULTS or v != RULE_DEFAULTS[k]}


#: Trial-rule fields of :class:`PhysicsSpec` and their defaults (left out of ``to_dict`` at these values).
RULE_DEFAULTS: dict[str, Any] = {"approach_clearance": 0.0, "retreat": "up", "success_rule": "held", "min_width": 0.1,
                                 "gravity": True, "shake_motion": "sideways", "shake_distance": 0.02,
                                 "shake_angle": 0.35, "grip_force": 0.0, "approach_check": True,
                                 "contact_margin": 0.0}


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


#: Where suction points are drawn: ``visible`` (mesh points a scene camera sees, true normals), ``cloud`` (fused
#: cloud points, estimated normals) or ``mesh`` (the whole object surface, for object-level labels).
SUCTION_SOURCES = ("visible", "cloud", "mesh")


@dataclass(frozen=True)
class SuctionLabelsSpec:
    """SuctionNet-1Billion suction labels (see :mod:`labelers.suction`) on ``points`` points drawn on the
    ``surface`` :data:`SUCTION_SOURCES` names (the observed surface by default; spec version 1 called it ``on``)."""

    points: int = 1024
    surface: str = "visible"
    cup: SuctionCupSpec = SuctionCupSpec()

    def to_dict(self) -> dict[str, Any]:
        return {"points": self.points, "surface": self.surface, "cup": self.cup.to_dict()}


#: Graspness normalisation: min-max per ``object`` (default), over the ``scene``'s object points (GSNet's
#: generation script), or ``none`` (the raw fraction of feasible grid grasps).
GRASPNESS_NORMALISE = ("object", "scene", "none")


@dataclass(frozen=True)
class GraspnessSpec:
    """Per-point labels (see :mod:`labelers.graspness`): GSNet graspness on ``points`` anchor points of the
    fused cloud's object points (views × angles × depths grid grasps each; every object point when ``points`` is at
    least their number), spread to the other object points by inverse-distance weighting over 3 anchors,
    min-max normalised per ``normalise`` (:data:`GRASPNESS_NORMALISE`); Contact-GraspNet contact labels within
    ``contact_radius`` m."""

    points: int = 256
    views: int = 24
    angles: int = 6
    depths: tuple[float, ...] = (0.01, 0.03)
    mu: float = 0.8
    contact_radius: float = 0.005
    normalise: str = "object"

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

    def hash_dict(self) -> dict[str, Any]:
        """What a spec's content hash is computed from (``factory.spec.SceneSpec.hash_dict``): :meth:`to_dict` in the
        version-1 canonical form, which names ``surface`` ``on`` (:data:`V1_NAMES`) — so the hashes, and the datasets
        they name, stay those of the specs written before the rename."""
        d = self.to_dict()
        for section in (d.get("grasps") or {}).get("sampler"), d.get("suction"):
            if isinstance(section, dict):
                for new, old in V1_NAMES.items():
                    if new in section:
                        section[old] = section.pop(new)
        return d

    @classmethod
    def from_dict(cls, d: Any, ctx: Ctx | None = None) -> LabelsSpec:
        from graspfactory.factory.core.errors import Ctx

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


#: A value check of one key: ``check(ctx_of_the_key, value) -> parsed value`` (raises ``ctx.error``).
Check = Callable[["Ctx", Any], Any]


def _number(**bounds: Any) -> Check:
    return lambda c, v: c.number(v, **bounds)


def _metres(**bounds: Any) -> Check:
    return lambda c, v: _length(c, v, **bounds)


def _one_of(options: tuple[str, ...]) -> Check:
    return lambda c, v: c.choice(v, options)


def _section(parse: Callable[[Any, Ctx], Any], default: Any) -> Check:
    """A sub-section that may be ``true`` (its defaults), ``false`` (disabled) or a mapping."""
    return lambda c, v: _optional(c, v, parse, default)


#: Keys renamed since spec version 1: new name -> version-1 name (the name the content hash keeps).
V1_NAMES: dict[str, str] = {"surface": "on"}
#: Version-1 keys still read, with a deprecation warning: old key -> new name. ``True`` is ``on`` as YAML 1.1
#: (PyYAML's ``safe_load``) reads it.
_DEPRECATED_KEYS: dict[Any, str] = {"on": "surface", True: "surface"}


def _renamed_keys(node: Any, ctx: Ctx) -> Any:
    """``node`` with the version-1 keys (:data:`_DEPRECATED_KEYS`) under their new names, each renamed key warned
    about (a :class:`DeprecationWarning` naming the file and the field); both names at once is an error."""
    if not isinstance(node, Mapping) or not any(k in _DEPRECATED_KEYS for k in node):
        return node
    out: dict[Any, Any] = {}
    for k, v in node.items():
        new = _DEPRECATED_KEYS.get(k) if isinstance(k, (str, bool)) else None
        if new is None:
            out[k] = v
            continue
        c = ctx.child(new)
        if new in node or new in out:
            raise c.error(f"both '{new}' and its old name '{'on' if k is True else k}' given", value=v,
                          allowed=f"'{new}' only")
        where = f"{ctx.file or '<spec>'}: {'.'.join(str(x) for x in (*ctx.path, 'on'))}"
        warnings.warn(f"{where}: the key 'on'{' (read by YAML 1.1 as true)' if k is True else ''} is deprecated, "
                      f"write '{new}' (it means the same)", DeprecationWarning, stacklevel=2)
        out[new] = v
    return out


def _parse_keys(m: Mapping[str, Any], ctx: Ctx, checks: Mapping[str, Check], default: Check | None = None,
                skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """``{key: check(ctx.child(key), value)}`` for the keys of ``m`` (``checks[key]``, else ``default``), in
    the mapping's order; keys in ``skip`` are left out (the caller parsed them)."""
    return {k: (checks.get(k) or default)(ctx.child(k), v) for k, v in m.items() if k not in skip}


def _parse_fields(cls: type, node: Any, ctx: Ctx, checks: Mapping[str, Check], default: Check | None = None) -> Any:
    """A frozen spec dataclass from a mapping: every key checked by ``checks`` (or ``default``, which then
    stands for every other field of ``cls``); unknown keys are rejected with the allowed ones listed."""
    allowed = set(checks) if default is None else {f.name for f in fields(cls)}
    return cls(**_parse_keys(ctx.mapping(node, allowed), ctx, checks, default))


_POS_INT: Check = _pos_int
_MU: Check = _number(lo=0.0, hi=10.0, lo_open=True)
_DEPTHS: Check = lambda c, v: _num_list(c, v, lo=-0.1, hi=0.2, lo_open=False, what="depths in metres")  # noqa: E731

_SAMPLER_CHECKS: dict[str, Check] = {
    "surface": _one_of(SOURCES), "keep": _one_of(KEEP), "mu": _MU, "depth": _range, "depths": _DEPTHS,
    **dict.fromkeys(("points", "yaws", "pairs", "rolls", "views", "angles"), _POS_INT),
}


def parse_sampler(node: Any, ctx: Ctx) -> SamplerSpec:
    """``type`` is a name of :data:`labelers.samplers.SAMPLERS`; the other keys are the ones that type registers."""
    if isinstance(node, str):
        node = {"type": node}
    m = _renamed_keys(ctx.mapping(node), ctx)
    typ = ctx.child("type").choice(m.get("type", "surface_normal"), SAMPLERS.names())
    kind = SAMPLERS.get(typ)
    ctx.mapping(m, {"type", *kind.keys})
    return SamplerSpec(type=typ, **{**kind.defaults, **_parse_keys(m, ctx, _SAMPLER_CHECKS, skip=("type",))})


def parse_collision(node: Mapping[str, Any], ctx: Ctx) -> CollisionSpec:
    return _parse_fields(CollisionSpec, node, ctx, {"approach": _metres(lo_open=False, hi=0.5),
                                                    "table": lambda c, v: c.boolean(v),
                                                    "geometry": _one_of(("hulls", "mesh"))})


def parse_force_closure(node: Mapping[str, Any], ctx: Ctx) -> ForceClosureSpec:
    mu_list: Check = lambda c, v: _num_list(c, v, lo=0.0, hi=10.0, what="friction coefficients")  # noqa: E731
    def success(c: Ctx, v: Any) -> float | None:
        if isinstance(v, str):
            if v != "pair":
                raise c.error("expected 'pair' or a number", value=v, allowed="pair (the simulated pair friction) or a number in (0, 10]")
            return None
        return _MU(c, v)

    return _parse_fields(ForceClosureSpec, node, ctx, {"mu": mu_list, "success_mu": success,
                                                       "rule": _one_of(FC_RULES)})


def _table_condim(c: Ctx, v: Any) -> int:
    if isinstance(v, bool) or v not in (1, 3, 4, 6):
        raise c.error("not a MuJoCo contact dimension", value=v, allowed="1, 3, 4 or 6")
    return int(v)


def parse_physics(node: Mapping[str, Any], ctx: Ctx) -> PhysicsSpec:
    checks: dict[str, Check] = {
        "shake": lambda c, v: c.boolean(v), "max_trials": lambda c, v: _pos_int(c, v, lo=0),
        "isolate": _metres(lo_open=False, hi=1.0), "hold": _number(lo=0.0, hi=1.0, lo_open=True),
        "timestep": _number(lo=1e-4, hi=0.02), "noslip": lambda c, v: _pos_int(c, v, lo=0),
        "table_condim": _table_condim,
        "impratio": _number(lo=0.0, hi=100.0, lo_open=True), "lift_time": _number(lo=0.5, hi=10.0),
        "hold_time": _number(lo=0.25, hi=20.0), "close_time": _number(lo=0.05, hi=5.0),
        "approach_clearance": _metres(lo_open=False, hi=0.01), "retreat": _one_of(RETREATS),
        "success_rule": _one_of(SUCCESS_RULES), "min_width": _number(lo=0.0, hi=0.9),
        "gravity": lambda c, v: c.boolean(v), "shake_motion": _one_of(SHAKE_MOTIONS),
        "shake_distance": _metres(lo_open=False, hi=0.2), "shake_angle": _number(lo=0.0, hi=3.2),
        "grip_force": _number(lo=0.0, hi=1e4), "approach_check": lambda c, v: c.boolean(v),
        "contact_margin": _metres(lo_open=False, hi=0.005),
    }
    return _parse_fields(PhysicsSpec, node, ctx, checks, default=_metres(hi=2.0))


def parse_grasps(node: Mapping[str, Any], ctx: Ctx) -> GraspLabelsSpec:
    return _parse_fields(GraspLabelsSpec, node, ctx, {
        "sampler": lambda c, v: parse_sampler(v, c),
        "collision": _section(parse_collision, CollisionSpec()),
        "force_closure": _section(parse_force_closure, ForceClosureSpec()),
        "physics": _section(parse_physics, PhysicsSpec()),
    })


def parse_cup(node: Any, ctx: Ctx) -> SuctionCupSpec:
    checks: dict[str, Check] = {
        "rim_points": _number(lo=8, hi=1024, integer=True), "max_torque": _number(lo=0.0, hi=1e3, lo_open=True),
        "max_deformation": _number(lo=0.0, hi=10.0, lo_open=True),
        **dict.fromkeys(("flat_radius", "approach_clearance"), _metres(lo_open=False, hi=0.5)),
    }
    return _parse_fields(SuctionCupSpec, node, ctx, checks, default=_metres(hi=0.5))


def parse_suction(node: Mapping[str, Any], ctx: Ctx) -> SuctionLabelsSpec:
    return _parse_fields(SuctionLabelsSpec, _renamed_keys(node, ctx), ctx,
                         {"points": _POS_INT, "surface": _one_of(SUCTION_SOURCES), "cup": lambda c, v: parse_cup(v, c)})


def parse_graspness(node: Mapping[str, Any], ctx: Ctx) -> GraspnessSpec:
    checks: dict[str, Check] = {"depths": _DEPTHS, "mu": _MU, "normalise": _one_of(GRASPNESS_NORMALISE),
                                **dict.fromkeys(("points", "views", "angles"), _POS_INT)}
    return _parse_fields(GraspnessSpec, node, ctx, checks, default=_metres(hi=0.1))


def parse_labels(node: Any, ctx: Ctx) -> LabelsSpec:
    """Parse the ``labels:`` mapping into a frozen :class:`LabelsSpec`. ``to_dict()`` round-trips."""
    return _parse_fields(LabelsSpec, node, ctx, {
        "grasps": _section(parse_grasps, GraspLabelsSpec()),
        "suction": _section(parse_suction, SuctionLabelsSpec()),
        "graspness": _section(parse_graspness, GraspnessSpec()),
    })


# ------------------------------------------------------------------------------------------ gripper

_GRIPPER_NUMBERS = ("max_opening", "finger_length", "finger_width", "finger_thickness", "tip_offset",
                    "base_offset", "max_force", "mass", "friction", "torsional_friction")


def _gripper_from_mapping(m: Mapping[str, Any], ctx: Ctx, default_name: str) -> GripperSpec:
    allowed = {"preset", "name", "palm", "mesh_dir", "shape", *_GRIPPER_NUMBERS}
    ctx.mapping(m, allowed)
    if "preset" in m:
        base = PRESETS[ctx.child("preset").choice(m["preset"], sorted(PRESETS))]
        kw: dict[str, Any] = {f.name: getattr(base, f.name) for f in fields(GripperSpec)}
    else:
        required = {"max_opening", "finger_length", "finger_width", "finger_thickness", "palm"}
        ctx.mapping(m, allowed, required)
        kw = {"name": default_name, "tip_offset": 0.0, "base_offset": None, "mesh_dir": "", "shape": "boxes"}
    for k, v in m.items():
        c = ctx.child(k)
        if k == "preset":
            continue
        if k in ("name", "mesh_dir"):
            if not isinstance(v, str):
                raise c.error("expected a string", value=v, allowed="a string")
            kw[k] = v
        elif k == "shape":
            kw[k] = c.choice(v, SHAPES)
        elif k == "palm":
            pm = c.mapping(v, {"length", "width", "thickness"}, {"length", "width", "thickness"})
            kw[k] = PalmSpec(**{pk: _length(c.child(pk), pv, hi=1.0) for pk, pv in pm.items()})
        elif k == "tip_offset":
            kw[k] = _length(c, v, lo_open=False, hi=0.5)
        elif k in ("max_force", "mass"):
            kw[k] = c.number(v, lo=0.0, hi=1e4, lo_open=True)
        elif k == "friction":
            kw[k] = c.number(v, lo=0.0, hi=10.0)
        elif k == "torsional_friction":
            kw[k] = c.number(v, lo=0.0, hi=1.0)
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
        from graspfactory.factory.core.errors import Ctx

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
