"""The scene spec: a frozen, validated tree of dataclasses parsed from YAML (see ``docs/SPECS.md``).

Every section class has a ``to_dict()`` that gives the canonical, fully resolved mapping (all
defaults filled in, paths absolute), and ``SceneSpec.from_dict(spec.to_dict()) == spec``.
Parsing goes through :class:`~factory.spec.errors.Ctx`, so every error names the file, line, key
path, bad value and allowed values.

Units: metres, radians, kg/m³, seconds. World frame: +z up, table top at z = 0, the workspace box
is ``[workspace_min, workspace_max]`` (see :class:`WorkspaceSpec`).
"""

from __future__ import annotations

import hashlib
import json
import math
import pathlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from factory.spec.distributions import Constant, Distribution, Poisson, Uniform, parse_dist
from factory.spec.errors import Ctx

SPEC_VERSION = 1

PRIMITIVE_SHAPES = ("box", "cylinder", "sphere", "capsule", "superellipsoid", "convex")
PRIMITIVE_SETS = ("random", "blocks")
PYBULLET_SETS = ("random_urdfs", "household")
#: Household meshes shipped in pybullet_data (see factory/assets/pybullet.py for the files).
HOUSEHOLD_NAMES = ("bunny", "duck", "jenga", "toy_cube", "toy_cylinder", "toy_prism", "concave_box",
                   "shape_sorter", "teddy")
RANDOM_URDF_IDS = 1000
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
SPLITS = ("train", "test", "all")
DECOMPOSITION_METHODS = ("coacd", "convex_hull")
LAYOUT_TYPES = ("pile", "packed", "single")
PLACEMENT_TYPES = ("cap", "arc", "look_at")
NOISE_TYPES = ("none", "structured_light")
RENDERERS = ("mujoco", "open3d")

TOP_KEYS = ("version", "name", "seed", "scenes", "shard_size", "asset_root", "workspace", "objects", "layout",
            "camera", "tsdf", "cloud", "gripper", "labels")


# ============================================================================== small parse helpers


def _num(m: Mapping[str, Any], key: str, ctx: Ctx, default: Any, **kw: Any) -> Any:
    if key not in m:
        return default
    if m[key] is None and default is None:
        return None
    return ctx.child(key).number(m[key], **kw)


def _bool(m: Mapping[str, Any], key: str, ctx: Ctx, default: bool) -> bool:
    return default if key not in m else ctx.child(key).boolean(m[key])


def _choice(m: Mapping[str, Any], key: str, ctx: Ctx, default: str, options: Sequence[str]) -> str:
    return default if key not in m else ctx.child(key).choice(m[key], tuple(options))


def _vec(m: Mapping[str, Any], key: str, ctx: Ctx, default: Any, n: int, **kw: Any) -> Any:
    """A list of ``n`` numbers (each checked with ``kw``) → tuple of floats."""
    if key not in m:
        return default
    if m[key] is None and default is None:
        return None
    return _vec_node(m[key], ctx.child(key), n, **kw)


def _vec_node(v: Any, c: Ctx, n: int, **kw: Any) -> tuple[float, ...]:
    if not isinstance(v, Sequence) or isinstance(v, str) or len(v) != n:
        lo, hi = kw.get("lo"), kw.get("hi")
        rng = f" in [{lo}, {hi}]" if lo is not None and hi is not None else (f" >= {lo}" if lo is not None else "")
        raise c.error(f"expected a list of {n} numbers", value=v, allowed=f"[{', '.join(['x'] * n)}] with each{rng}")
    return tuple(float(c.child(i).number(x, **kw)) for i, x in enumerate(v))


def _str(m: Mapping[str, Any], key: str, ctx: Ctx, default: Any, *, nonempty: bool = True) -> Any:
    if key not in m:
        return default
    v = m[key]
    if v is None and default is None:
        return None
    if not isinstance(v, str) or (nonempty and not v.strip()):
        raise ctx.child(key).error("expected a non-empty string", value=v, allowed="a non-empty string")
    return v


def _dist(m: Mapping[str, Any], key: str, ctx: Ctx, default: Any, **kw: Any) -> Any:
    if key not in m:
        return default
    if m[key] is None and default is None:
        return None
    return parse_dist(m[key], ctx.child(key), **kw)


def _type_of(node: Any, ctx: Ctx, options: Sequence[str]) -> tuple[Mapping[str, Any], str]:
    """A mapping with a ``type`` key among ``options`` (a bare string is short for ``{type: ...}``)."""
    if isinstance(node, str):
        node = {"type": node}
    m = ctx.mapping(node)
    if "type" not in m:
        raise ctx.child("type").error("required key is missing", allowed=", ".join(options))
    return m, ctx.child("type").choice(m["type"], tuple(options))


def _dd(d: Distribution | None) -> Any:
    return None if d is None else d.to_dict()


def _lst(t: tuple[float, ...] | None) -> Any:
    return None if t is None else [float(x) for x in t]


def _resolve_path(value: str, ctx: Ctx, base: pathlib.Path | None, *, must_exist: bool, kind: str = "dir") -> str:
    """Resolve ``value`` against ``base`` (absolute paths stay); check it exists when asked."""
    p = pathlib.Path(value).expanduser()
    if not p.is_absolute():
        if base is None:
            raise ctx.error("a relative path needs a spec file to be relative to", value=value,
                            allowed="an absolute path, or load the spec with load_spec(file)")
        p = base / p
    p = pathlib.Path(str(p.resolve()))
    if must_exist:
        ok = p.is_dir() if kind == "dir" else p.exists()
        if not ok:
            raise ctx.error(f"{'directory' if kind == 'dir' else 'path'} not found: {p}", value=value,
                            allowed=f"an existing {'directory' if kind == 'dir' else 'file'}")
    return str(p)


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
        return {"size": _lst(self.size), "table_size": _lst(self.table_size), "below_table": float(self.below_table)}

    @classmethod
    def parse(cls, node: Any, ctx: Ctx) -> WorkspaceSpec:
        m = ctx.mapping(node, {"size", "table_size", "below_table"})
        size = _vec(m, "size", ctx, cls.size, 3, lo=0.01, hi=10.0)
        table = _vec(m, "table_size", ctx, cls.table_size, 2, lo=0.01, hi=20.0)
        below = _num(m, "below_table", ctx, cls.below_table, lo=0.0, hi=1.0)
        if below >= size[2]:
            raise ctx.child("below_table").error("must be smaller than size[2]", value=below,
                                                 allowed=f"a number in [0, {size[2]})")
        return cls(size, table, float(below))


# ============================================================================== objects


@dataclass(frozen=True)
class PrimitivesSource:
    """Seeded procedural shapes. ``set: random`` draws ``count`` shapes of the listed kinds with random
    proportions (seeded by ``seed``); ``set: blocks`` is a fixed VGN-like set of boxes and cylinders."""

    shapes: tuple[str, ...] = PRIMITIVE_SHAPES
    set: str = "random"
    count: int = 50
    seed: int = 0
    type: str = field(default="primitives", init=False)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"type": self.type, "set": self.set, "count": self.count, "seed": self.seed}
        if self.set == "random":
            d["shapes"] = list(self.shapes)
        return d

    @classmethod
    def parse(cls, m: Mapping[str, Any], ctx: Ctx) -> PrimitivesSource:
        ctx.mapping(m, {"type", "shapes", "set", "count", "seed"})
        set_ = _choice(m, "set", ctx, "random", PRIMITIVE_SETS)
        shapes = cls.shapes
        if "shapes" in m and set_ == "blocks":
            raise ctx.child("shapes").error("the blocks set has fixed shapes", value=m["shapes"],
                                            allowed="no shapes key with set: blocks (or set: random)")
        if "shapes" in m:
            c = ctx.child("shapes")
            v = m["shapes"]
            if isinstance(v, str):
                v = [v]
            if not isinstance(v, Sequence) or len(v) == 0:
                raise c.error("expected a non-empty list of shapes", value=v, allowed=", ".join(PRIMITIVE_SHAPES))
            shapes = tuple(c.child(i).choice(s, PRIMITIVE_SHAPES) for i, s in enumerate(v))
            if len(set(shapes)) != len(shapes):
                raise c.error("shapes are repeated", value=list(v), allowed="each of " + ", ".join(PRIMITIVE_SHAPES) + " at most once")
        count = _num(m, "count", ctx, 50, integer=True, lo=1, hi=100000)
        seed = _num(m, "seed", ctx, 0, integer=True, lo=0)
        return cls(shapes, set_, count, seed)


def _parse_ids(node: Any, ctx: Ctx, n: int) -> tuple[int, ...]:
    """``"0-49"``, ``"0-4,7,10-12"``, ``"all"``, an int or a list of ints → sorted unique ids in [0, n)."""
    allowed = f'"all", an id, a list of ids, or ranges like "0-49,60" with ids in [0, {n - 1}]'
    if isinstance(node, bool):
        raise ctx.error("expected ids", value=node, allowed=allowed)
    if isinstance(node, int):
        items: list[Any] = [node]
    elif isinstance(node, str):
        if node.strip() == "all":
            return tuple(range(n))
        items = []
        for part in node.split(","):
            part = part.strip()
            try:
                if "-" in part:
                    a, b = part.split("-", 1)
                    a_i, b_i = int(a), int(b)
                    if a_i > b_i:
                        raise ValueError
                    items.extend(range(a_i, b_i + 1))
                else:
                    items.append(int(part))
            except ValueError:
                raise ctx.error(f"bad id range {part!r}", value=node, allowed=allowed) from None
    elif isinstance(node, Sequence) and len(node) > 0:
        items = list(node)
    else:
        raise ctx.error("expected ids", value=node, allowed=allowed)
    out = set()
    for i, x in enumerate(items):
        if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x < n:
            raise (ctx.child(i) if isinstance(node, list) else ctx).error("id out of range", value=x, allowed=allowed)
        out.add(int(x))
    return tuple(sorted(out))


def format_ids(ids: Sequence[int]) -> str:
    """Sorted ids → compact ranges ``"0-4,7,10-12"``."""
    parts: list[str] = []
    ids = sorted(ids)
    i = 0
    while i < len(ids):
        j = i
        while j + 1 < len(ids) and ids[j + 1] == ids[j] + 1:
            j += 1
        parts.append(str(ids[i]) if i == j else f"{ids[i]}-{ids[j]}")
        i = j + 1
    return ",".join(parts)


@dataclass(frozen=True)
class PybulletSource:
    """Meshes from the installed ``pybullet_data`` package (never downloaded).

    ``set: random_urdfs``: ``ids`` are ints in [0, 999] (random_urdfs/NNN, URDF scale 0.015 → about 12 cm).
    ``set: household``: ``names`` from :data:`HOUSEHOLD_NAMES`.
    """

    set: str = "random_urdfs"
    ids: tuple[int, ...] = tuple(range(50))
    names: tuple[str, ...] = ()
    type: str = field(default="pybullet", init=False)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"type": self.type, "set": self.set}
        if self.set == "random_urdfs":
            d["ids"] = format_ids(self.ids)
        else:
            d["names"] = list(self.names)
        return d

    @classmethod
    def parse(cls, m: Mapping[str, Any], ctx: Ctx) -> PybulletSource:
        set_ = _choice(m, "set", ctx, "random_urdfs", PYBULLET_SETS)
        if set_ == "random_urdfs":
            ctx.mapping(m, {"type", "set", "ids"})
            ids = _parse_ids(m["ids"], ctx.child("ids"), RANDOM_URDF_IDS) if "ids" in m else cls.ids
            return cls(set_, ids, ())
        ctx.mapping(m, {"type", "set", "names"})
        names = HOUSEHOLD_NAMES
        if "names" in m:
            c = ctx.child("names")
            v = m["names"]
            if v == "all":
                v = list(HOUSEHOLD_NAMES)
            if isinstance(v, str):
                v = [v]
            if not isinstance(v, Sequence) or len(v) == 0:
                raise c.error("expected a list of names", value=v, allowed='"all" or a list of ' + ", ".join(HOUSEHOLD_NAMES))
            names = tuple(dict.fromkeys(c.child(i).choice(s, HOUSEHOLD_NAMES) for i, s in enumerate(v)))
        return cls(set_, (), names)


@dataclass(frozen=True)
class MeshDirSource:
    """A user's meshes: files in ``path`` (absolute after parsing; relative paths resolve against
    ``asset_root``, else the spec file's folder) matching ``pattern`` (globs), times ``scale`` (mesh units → m)."""

    path: str
    pattern: tuple[str, ...] = ("*.obj", "*.stl", "*.ply", "*.glb")
    scale: float = 1.0
    recursive: bool = False
    type: str = field(default="mesh_dir", init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "path": self.path, "pattern": list(self.pattern), "scale": self.scale,
                "recursive": self.recursive}

    @classmethod
    def parse(cls, m: Mapping[str, Any], ctx: Ctx, base: pathlib.Path | None, check_paths: bool) -> MeshDirSource:
        ctx.mapping(m, {"type", "path", "pattern", "scale", "recursive"}, required={"path"})
        path = _resolve_path(_str(m, "path", ctx, None), ctx.child("path"), base, must_exist=check_paths)
        pattern = cls.pattern
        if "pattern" in m:
            c = ctx.child("pattern")
            v = m["pattern"]
            if isinstance(v, str):
                v = [v]
            if not isinstance(v, Sequence) or not v or not all(isinstance(x, str) and x for x in v):
                raise c.error("expected a glob or a list of globs", value=m["pattern"], allowed='e.g. "*.obj" or ["*.obj", "*.stl"]')
            pattern = tuple(v)
        scale = _num(m, "scale", ctx, 1.0, lo=0.0, lo_open=True, hi=1000.0)
        recursive = _bool(m, "recursive", ctx, False)
        return cls(path, pattern, float(scale), recursive)


SourceSpec = PrimitivesSource | PybulletSource | MeshDirSource
SOURCE_TYPES = ("primitives", "pybullet", "mesh_dir")


@dataclass(frozen=True)
class DecompositionSpec:
    """Convex decomposition for physics. ``coacd`` (cached on disk) or ``convex_hull`` (one hull per object).
    Meshes that are already convex skip CoACD. The defaults are CoACD's fast settings."""

    method: str = "coacd"
    threshold: float = 0.1
    max_convex_hull: int = 8
    preprocess_resolution: int = 30
    resolution: int = 1000
    mcts_iterations: int = 60
    mcts_nodes: int = 10
    mcts_max_depth: int = 2
    seed: int = 0

    def coacd_params(self) -> dict[str, Any]:
        """Keyword arguments for ``coacd.run_coacd`` (and the CoACD cache key)."""
        return {"threshold": self.threshold, "max_convex_hull": self.max_convex_hull,
                "preprocess_resolution": self.preprocess_resolution, "resolution": self.resolution,
                "mcts_iterations": self.mcts_iterations, "mcts_nodes": self.mcts_nodes,
                "mcts_max_depth": self.mcts_max_depth, "seed": self.seed}

    def to_dict(self) -> dict[str, Any]:
        return {"method": self.method, **self.coacd_params()}

    @classmethod
    def parse(cls, node: Any, ctx: Ctx) -> DecompositionSpec:
        keys = {"method", "threshold", "max_convex_hull", "preprocess_resolution", "resolution", "mcts_iterations",
                "mcts_nodes", "mcts_max_depth", "seed"}
        if isinstance(node, str):
            node = {"method": node}
        m = ctx.mapping(node, keys)
        d = cls()
        return cls(
            method=_choice(m, "method", ctx, d.method, DECOMPOSITION_METHODS),
            threshold=_num(m, "threshold", ctx, d.threshold, lo=0.01, hi=1.0),
            max_convex_hull=_num(m, "max_convex_hull", ctx, d.max_convex_hull, integer=True, lo=1, hi=256),
            preprocess_resolution=_num(m, "preprocess_resolution", ctx, d.preprocess_resolution, integer=True, lo=10, hi=200),
            resolution=_num(m, "resolution", ctx, d.resolution, integer=True, lo=100, hi=100000),
            mcts_iterations=_num(m, "mcts_iterations", ctx, d.mcts_iterations, integer=True, lo=1, hi=10000),
            mcts_nodes=_num(m, "mcts_nodes", ctx, d.mcts_nodes, integer=True, lo=1, hi=1000),
            mcts_max_depth=_num(m, "mcts_max_depth", ctx, d.mcts_max_depth, integer=True, lo=1, hi=100),
            seed=_num(m, "seed", ctx, d.seed, integer=True, lo=0),
        )


@dataclass(frozen=True)
class ObjectsSpec:
    """Which objects go into a scene and how they are scaled and weighted.

    count : integer distribution, objects per scene (>= 1).
    size : distribution of the largest bounding-box extent of an instance, m; ``None`` keeps the source's
        own size (mesh units × source scale).
    scale : distribution of a multiplier applied after ``size`` (1.0 = none).
    density : kg/m³.   friction : sliding friction coefficient.
    split : which part of the deterministic train/test split of assets (by asset id) is used.
    cache_dir : absolute path of the CoACD hull cache, or ``None`` (the pipeline picks its default).
    """

    sources: tuple[SourceSpec, ...]
    count: Distribution = Poisson(4.0, 1)
    size: Distribution | None = None
    scale: Distribution = Constant(1.0)
    density: Distribution = Constant(500.0)
    friction: Distribution = Constant(1.0)
    split: str = "train"
    test_fraction: float = 0.2
    decomposition: DecompositionSpec = DecompositionSpec()
    cache_dir: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"sources": [s.to_dict() for s in self.sources], "count": self.count.to_dict(), "size": _dd(self.size),
                "scale": self.scale.to_dict(), "density": self.density.to_dict(), "friction": self.friction.to_dict(),
                "split": self.split, "test_fraction": float(self.test_fraction),
                "decomposition": self.decomposition.to_dict(), "cache_dir": self.cache_dir}

    @classmethod
    def parse(cls, node: Any, ctx: Ctx, spec_dir: pathlib.Path | None, asset_root: pathlib.Path | None,
              check_paths: bool) -> ObjectsSpec:
        keys = {"sources", "count", "size", "scale", "density", "friction", "split", "test_fraction",
                "decomposition", "cache_dir"}
        m = ctx.mapping(node, keys, required={"sources"})
        cs = ctx.child("sources")
        srcs = m["sources"]
        if isinstance(srcs, Mapping):
            srcs = [srcs]
        if not isinstance(srcs, Sequence) or isinstance(srcs, str) or len(srcs) == 0:
            raise cs.error("expected a non-empty list of sources", value=srcs,
                           allowed="a list of {type: " + " | ".join(SOURCE_TYPES) + ", ...}")
        sources: list[SourceSpec] = []
        for i, s in enumerate(srcs):
            c = cs.child(i)
            if isinstance(s, str):
                raise c.error("expected a source mapping", value=s, allowed="{type: " + " | ".join(SOURCE_TYPES) + ", ...}")
            sm, t = _type_of(s, c, SOURCE_TYPES)
            if t == "primitives":
                sources.append(PrimitivesSource.parse(sm, c))
            elif t == "pybullet":
                sources.append(PybulletSource.parse(sm, c))
            else:
                sources.append(MeshDirSource.parse(sm, c, asset_root or spec_dir, check_paths))
        d = cls(())
        cache_dir = _str(m, "cache_dir", ctx, None)
        if cache_dir is not None:
            cache_dir = _resolve_path(cache_dir, ctx.child("cache_dir"), spec_dir, must_exist=False)
        return cls(
            sources=tuple(sources),
            count=_dist(m, "count", ctx, d.count, integer=True, lo=1, hi=None),
            size=_dist(m, "size", ctx, None, lo=0.001, hi=2.0),
            scale=_dist(m, "scale", ctx, d.scale, lo=0.0, lo_open=True, hi=100.0),
            density=_dist(m, "density", ctx, d.density, lo=1.0, hi=100000.0),
            friction=_dist(m, "friction", ctx, d.friction, lo=0.0, hi=10.0),
            split=_choice(m, "split", ctx, d.split, SPLITS),
            test_fraction=float(_num(m, "test_fraction", ctx, d.test_fraction, lo=0.0, hi=1.0)),
            decomposition=DecompositionSpec.parse(m["decomposition"], ctx.child("decomposition"))
            if "decomposition" in m else d.decomposition,
            cache_dir=cache_dir,
        )


# ============================================================================== layout


@dataclass(frozen=True)
class SettleSpec:
    """When a scene counts as settled: every object's linear speed < ``lin_tol`` (m/s) and angular speed
    < ``ang_tol`` (rad/s) after at least ``min_steps``; at most ``max_steps`` steps of ``timestep`` s.
    Objects interpenetrating deeper than ``penetration_tol`` (m) or leaving the workspace are removed."""

    lin_tol: float = 5e-3
    ang_tol: float = 0.05
    min_steps: int = 100
    max_steps: int = 5000
    timestep: float = 0.002
    penetration_tol: float = 0.005

    def to_dict(self) -> dict[str, Any]:
        return {"lin_tol": self.lin_tol, "ang_tol": self.ang_tol, "min_steps": self.min_steps,
                "max_steps": self.max_steps, "timestep": self.timestep, "penetration_tol": self.penetration_tol}

    @classmethod
    def parse(cls, node: Any, ctx: Ctx) -> SettleSpec:
        m = ctx.mapping(node, {"lin_tol", "ang_tol", "min_steps", "max_steps", "timestep", "penetration_tol"})
        d = cls()
        s = cls(
            lin_tol=_num(m, "lin_tol", ctx, d.lin_tol, lo=0.0, lo_open=True, hi=1.0),
            ang_tol=_num(m, "ang_tol", ctx, d.ang_tol, lo=0.0, lo_open=True, hi=10.0),
            min_steps=_num(m, "min_steps", ctx, d.min_steps, integer=True, lo=0, hi=10_000_000),
            max_steps=_num(m, "max_steps", ctx, d.max_steps, integer=True, lo=1, hi=10_000_000),
            timestep=_num(m, "timestep", ctx, d.timestep, lo=1e-5, hi=0.05),
            penetration_tol=_num(m, "penetration_tol", ctx, d.penetration_tol, lo=0.0, hi=0.1),
        )
        if s.min_steps > s.max_steps:
            raise ctx.child("min_steps").error("must not exceed max_steps", value=s.min_steps,
                                               allowed=f"an integer in [0, {s.max_steps}]")
        return s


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

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "drop_area": _lst(self.drop_area), "drop_height": self.drop_height,
                "box_size": _lst(self.box_size), "max_attempts": self.max_attempts, "settle": self.settle.to_dict()}

    @classmethod
    def parse(cls, m: Mapping[str, Any], ctx: Ctx, ws: WorkspaceSpec) -> PileLayout:
        ctx.mapping(m, {"type", "drop_area", "drop_height", "box_size", "max_attempts", "settle"})
        d = cls()
        return cls(
            drop_area=_vec(m, "drop_area", ctx, d.drop_area, 2, lo=0.0, hi=max(ws.size[:2])),
            drop_height=_num(m, "drop_height", ctx, d.drop_height, lo=0.0, lo_open=True, hi=ws.size[2] * 10),
            box_size=None if ("box_size" in m and m["box_size"] is None)
            else _vec(m, "box_size", ctx, d.box_size, 2, lo=0.01, hi=max(ws.table_size)),
            max_attempts=_num(m, "max_attempts", ctx, d.max_attempts, integer=True, lo=1, hi=1000),
            settle=SettleSpec.parse(m["settle"], ctx.child("settle")) if "settle" in m else d.settle,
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

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "margin": self.margin, "drop_gap": self.drop_gap,
                "max_attempts": self.max_attempts, "settle": self.settle.to_dict()}

    @classmethod
    def parse(cls, m: Mapping[str, Any], ctx: Ctx, ws: WorkspaceSpec) -> PackedLayout:
        ctx.mapping(m, {"type", "margin", "drop_gap", "max_attempts", "settle"})
        d = cls()
        half = min(ws.size[:2]) / 2
        return cls(
            margin=_num(m, "margin", ctx, d.margin, lo=0.0, hi=half) if "margin" in m else min(d.margin, half * 0.9),
            drop_gap=_num(m, "drop_gap", ctx, d.drop_gap, lo=0.0, hi=0.1),
            max_attempts=_num(m, "max_attempts", ctx, d.max_attempts, integer=True, lo=1, hi=10000),
            settle=SettleSpec.parse(m["settle"], ctx.child("settle")) if "settle" in m else d.settle,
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

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "position": _lst(self.position), "stable_pose": self.stable_pose,
                "random_yaw": self.random_yaw, "settle": self.settle.to_dict()}

    @classmethod
    def parse(cls, m: Mapping[str, Any], ctx: Ctx, ws: WorkspaceSpec) -> SingleLayout:
        ctx.mapping(m, {"type", "position", "stable_pose", "random_yaw", "settle"})
        d = cls()
        pos = _vec(m, "position", ctx, (ws.size[0] / 2, ws.size[1] / 2), 2, lo=0.0, hi=max(ws.size[:2]))
        return cls(
            position=pos,
            stable_pose=_bool(m, "stable_pose", ctx, d.stable_pose),
            random_yaw=_bool(m, "random_yaw", ctx, d.random_yaw),
            settle=SettleSpec.parse(m["settle"], ctx.child("settle")) if "settle" in m else d.settle,
        )


LayoutSpec = PileLayout | PackedLayout | SingleLayout


def parse_layout(node: Any, ctx: Ctx, ws: WorkspaceSpec) -> LayoutSpec:
    m, t = _type_of(node, ctx, LAYOUT_TYPES)
    return {"pile": PileLayout, "packed": PackedLayout, "single": SingleLayout}[t].parse(m, ctx, ws)


# ============================================================================== camera


@dataclass(frozen=True)
class CapPlacement:
    """VGN: cameras on a spherical cap around ``center`` (m, world), looking at it: distance ``radius`` (m),
    polar angle ``theta`` from +z (rad), azimuth ``phi`` (rad), each a distribution drawn per view."""

    center: tuple[float, float, float]
    radius: Distribution = Uniform(0.48, 0.72)
    theta: Distribution = Uniform(0.0, math.pi / 4)
    phi: Distribution = Uniform(0.0, 2 * math.pi)
    type: str = field(default="cap", init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "center": _lst(self.center), "radius": self.radius.to_dict(),
                "theta": self.theta.to_dict(), "phi": self.phi.to_dict()}


@dataclass(frozen=True)
class ArcPlacement:
    """A fixed arc: views evenly spaced in azimuth from ``phi_start`` to ``phi_end`` (rad, inclusive when more
    than one view) at polar angle ``theta`` (rad) and distance ``radius`` (m) from ``center``, looking at it."""

    center: tuple[float, float, float]
    radius: float = 0.6
    theta: float = math.pi / 4
    phi_start: float = 0.0
    phi_end: float = math.pi
    type: str = field(default="arc", init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "center": _lst(self.center), "radius": self.radius, "theta": self.theta,
                "phi_start": self.phi_start, "phi_end": self.phi_end}


@dataclass(frozen=True)
class LookAtPlacement:
    """Fixed cameras at ``eyes`` (list of (x, y, z), m, world) looking at ``center``; a scene with n views uses
    the first n eyes."""

    center: tuple[float, float, float]
    eyes: tuple[tuple[float, float, float], ...] = ()
    type: str = field(default="look_at", init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "center": _lst(self.center), "eyes": [_lst(e) for e in self.eyes]}


PlacementSpec = CapPlacement | ArcPlacement | LookAtPlacement


def parse_placement(node: Any, ctx: Ctx, ws: WorkspaceSpec) -> PlacementSpec:
    m, t = _type_of(node, ctx, PLACEMENT_TYPES)
    center = _vec(m, "center", ctx, tuple(float(x) for x in ws.center), 3, lo=-100.0, hi=100.0)
    if t == "cap":
        ctx.mapping(m, {"type", "center", "radius", "theta", "phi"})
        d = CapPlacement(center)
        return CapPlacement(center,
                            radius=_dist(m, "radius", ctx, d.radius, lo=0.0, lo_open=True, hi=100.0),
                            theta=_dist(m, "theta", ctx, d.theta, lo=0.0, hi=math.pi),
                            phi=_dist(m, "phi", ctx, d.phi, lo=-4 * math.pi, hi=4 * math.pi))
    if t == "arc":
        ctx.mapping(m, {"type", "center", "radius", "theta", "phi_start", "phi_end"})
        d2 = ArcPlacement(center)
        return ArcPlacement(center,
                            radius=float(_num(m, "radius", ctx, d2.radius, lo=0.0, lo_open=True, hi=100.0)),
                            theta=float(_num(m, "theta", ctx, d2.theta, lo=0.0, hi=math.pi)),
                            phi_start=float(_num(m, "phi_start", ctx, d2.phi_start, lo=-4 * math.pi, hi=4 * math.pi)),
                            phi_end=float(_num(m, "phi_end", ctx, d2.phi_end, lo=-4 * math.pi, hi=4 * math.pi)))
    ctx.mapping(m, {"type", "center", "eyes"}, required={"eyes"})
    ce = ctx.child("eyes")
    eyes = m["eyes"]
    if not isinstance(eyes, Sequence) or isinstance(eyes, str) or len(eyes) == 0:
        raise ce.error("expected a non-empty list of [x, y, z] camera positions", value=eyes, allowed="[[x, y, z], ...]")
    out = []
    for i, e in enumerate(eyes):
        v = _vec_node(e, ce.child(i), 3, lo=-100.0, hi=100.0)
        if np.linalg.norm(np.subtract(v, center)) < 1e-6:
            raise ce.child(i).error("camera position coincides with the centre", value=e, allowed="a point away from center")
        out.append(v)
    return LookAtPlacement(center, tuple(out))


@dataclass(frozen=True)
class NoiseSpec:
    """Depth noise. ``none``, or ``structured_light``: Gaussian noise with std ``depth_std`` (m) at 1 m, growing
    with z²; a random ``dropout`` fraction of pixels set to 0; at depth edges (jumps > ``edge_threshold`` m)
    pixels drop with probability ``edge_dropout`` and shift by ``edge_jitter_px`` (pixel std)."""

    type: str = "none"
    depth_std: float = 0.001
    dropout: float = 0.005
    edge_threshold: float = 0.01
    edge_dropout: float = 0.3
    edge_jitter_px: float = 0.5

    def to_dict(self) -> dict[str, Any]:
        if self.type == "none":
            return {"type": "none"}
        return {"type": self.type, "depth_std": self.depth_std, "dropout": self.dropout,
                "edge_threshold": self.edge_threshold, "edge_dropout": self.edge_dropout,
                "edge_jitter_px": self.edge_jitter_px}

    @classmethod
    def parse(cls, node: Any, ctx: Ctx) -> NoiseSpec:
        m, t = _type_of(node, ctx, NOISE_TYPES)
        if t == "none":
            ctx.mapping(m, {"type"})
            return cls()
        ctx.mapping(m, {"type", "depth_std", "dropout", "edge_threshold", "edge_dropout", "edge_jitter_px"})
        d = cls()
        return cls(t,
                   depth_std=_num(m, "depth_std", ctx, d.depth_std, lo=0.0, hi=0.1),
                   dropout=_num(m, "dropout", ctx, d.dropout, lo=0.0, hi=1.0),
                   edge_threshold=_num(m, "edge_threshold", ctx, d.edge_threshold, lo=0.0, lo_open=True, hi=1.0),
                   edge_dropout=_num(m, "edge_dropout", ctx, d.edge_dropout, lo=0.0, hi=1.0),
                   edge_jitter_px=_num(m, "edge_jitter_px", ctx, d.edge_jitter_px, lo=0.0, hi=10.0))


@dataclass(frozen=True)
class CameraSpec:
    """Pinhole depth camera (OpenCV frame: +z forward, +y down). Pixels; ``znear``/``zfar`` m.
    ``views``: integer distribution of views per scene. ``cx``/``cy`` default to width/2, height/2."""

    width: int = 640
    height: int = 480
    fx: float = 540.0
    fy: float = 540.0
    cx: float = 320.0
    cy: float = 240.0
    znear: float = 0.1
    zfar: float = 2.0
    views: Distribution = Uniform(1, 6, integer=True)
    placement: PlacementSpec = CapPlacement((0.15, 0.15, 0.0))
    noise: NoiseSpec = NoiseSpec()
    renderer: str = "mujoco"
    rgb: bool = False
    masks: bool = True

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 pixel intrinsics."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def max_views(self) -> int:
        return int(self.views.high)

    def to_dict(self) -> dict[str, Any]:
        return {"width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy, "cx": self.cx,
                "cy": self.cy, "znear": self.znear, "zfar": self.zfar, "views": self.views.to_dict(),
                "placement": self.placement.to_dict(), "noise": self.noise.to_dict(), "renderer": self.renderer,
                "rgb": self.rgb, "masks": self.masks}

    @classmethod
    def parse(cls, node: Any, ctx: Ctx, ws: WorkspaceSpec) -> CameraSpec:
        keys = {"width", "height", "fx", "fy", "cx", "cy", "znear", "zfar", "views", "placement", "noise",
                "renderer", "rgb", "masks"}
        m = ctx.mapping(node, keys)
        d = cls()
        w = _num(m, "width", ctx, d.width, integer=True, lo=8, hi=8192)
        h = _num(m, "height", ctx, d.height, integer=True, lo=8, hi=8192)
        znear = _num(m, "znear", ctx, d.znear, lo=0.0, lo_open=True, hi=100.0)
        zfar = _num(m, "zfar", ctx, d.zfar, lo=0.0, lo_open=True, hi=1000.0)
        if zfar <= znear:
            raise ctx.child("zfar").error("must be greater than znear", value=zfar, allowed=f"a number > {znear}")
        views = _dist(m, "views", ctx, d.views, integer=True, lo=1, hi=1024)
        placement = parse_placement(m["placement"], ctx.child("placement"), ws) if "placement" in m \
            else CapPlacement(tuple(float(x) for x in ws.center))
        if isinstance(placement, LookAtPlacement) and views.high > len(placement.eyes):
            raise ctx.child("views").error(f"look_at placement has only {len(placement.eyes)} eyes", value=views.to_dict(),
                                           allowed=f"at most {len(placement.eyes)} views")
        return cls(
            width=w, height=h,
            fx=_num(m, "fx", ctx, d.fx, lo=1.0, hi=100000.0),
            fy=_num(m, "fy", ctx, d.fy, lo=1.0, hi=100000.0),
            cx=_num(m, "cx", ctx, w / 2, lo=0.0, hi=float(w)),
            cy=_num(m, "cy", ctx, h / 2, lo=0.0, hi=float(h)),
            znear=znear, zfar=zfar, views=views, placement=placement,
            noise=NoiseSpec.parse(m["noise"], ctx.child("noise")) if "noise" in m else d.noise,
            renderer=_choice(m, "renderer", ctx, d.renderer, RENDERERS),
            rgb=_bool(m, "rgb", ctx, d.rgb),
            masks=_bool(m, "masks", ctx, d.masks),
        )


# ============================================================================== tsdf, cloud


@dataclass(frozen=True)
class TSDFSpec:
    """TSDF grid: ``resolution``³ voxels over a cube whose side is the largest workspace extent, corner at
    ``workspace_min``; truncation = ``truncation_voxels`` voxels (VGN: 40³ over 0.3 m, 4 voxels)."""

    resolution: int = 40
    truncation_voxels: float = 4.0

    def to_dict(self) -> dict[str, Any]:
        return {"resolution": self.resolution, "truncation_voxels": self.truncation_voxels}

    @classmethod
    def parse(cls, node: Any, ctx: Ctx) -> TSDFSpec:
        m = ctx.mapping(node, {"resolution", "truncation_voxels"})
        d = cls()
        return cls(_num(m, "resolution", ctx, d.resolution, integer=True, lo=4, hi=512),
                   float(_num(m, "truncation_voxels", ctx, d.truncation_voxels, lo=0.5, hi=64.0)))


@dataclass(frozen=True)
class CloudSpec:
    """Point clouds: voxel-downsampling sizes (m) per view and for the fused cloud, normal-estimation radius (m),
    and a cap on the fused cloud's points (``None`` = no cap; a seeded random subset otherwise)."""

    view_voxel: float = 0.005
    fused_voxel: float = 0.003
    normal_radius: float = 0.01
    max_points: int | None = 20000

    def to_dict(self) -> dict[str, Any]:
        return {"view_voxel": self.view_voxel, "fused_voxel": self.fused_voxel, "normal_radius": self.normal_radius,
                "max_points": self.max_points}

    @classmethod
    def parse(cls, node: Any, ctx: Ctx) -> CloudSpec:
        m = ctx.mapping(node, {"view_voxel", "fused_voxel", "normal_radius", "max_points"})
        d = cls()
        mp = d.max_points
        if "max_points" in m:
            mp = None if m["max_points"] is None else ctx.child("max_points").number(m["max_points"], integer=True, lo=1, hi=10**8)
        return cls(_num(m, "view_voxel", ctx, d.view_voxel, lo=0.0, hi=0.1),
                   _num(m, "fused_voxel", ctx, d.fused_voxel, lo=0.0, hi=0.1),
                   _num(m, "normal_radius", ctx, d.normal_radius, lo=0.0, lo_open=True, hi=0.5),
                   mp)


# ============================================================================== the spec


def _canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=True)


@dataclass(frozen=True)
class SceneSpec:
    """A whole scene spec. Build with :func:`factory.spec.load_spec` or :meth:`from_dict`.

    ``gripper`` is a ``labelers.gripper.GripperSpec`` and ``labels`` a ``labelers.spec.LabelsSpec`` (or ``None``).
    ``source_file`` (the YAML it came from) is informational: not part of ``to_dict`` or equality.
    """

    name: str
    objects: ObjectsSpec
    version: int = SPEC_VERSION
    seed: int = 0
    scenes: int = 10
    shard_size: int = 16
    asset_root: str | None = None
    workspace: WorkspaceSpec = WorkspaceSpec()
    layout: LayoutSpec = PileLayout()
    camera: CameraSpec = CameraSpec()
    tsdf: TSDFSpec = TSDFSpec()
    cloud: CloudSpec = CloudSpec()
    gripper: Any = None
    labels: Any = None
    source_file: str | None = field(default=None, compare=False)

    #: Keys left out of the content hash: they change where things are cached, not what is made.
    HASH_EXCLUDE: ClassVar[tuple[tuple[str, ...], ...]] = (("objects", "cache_dir"),)

    # ------------------------------------------------------------------ derived
    @property
    def workspace_min(self) -> np.ndarray:
        return self.workspace.workspace_min

    @property
    def workspace_max(self) -> np.ndarray:
        return self.workspace.workspace_max

    @property
    def tsdf_length(self) -> float:
        """Side of the TSDF cube, m (the largest workspace extent)."""
        return float(max(self.workspace.size))

    @property
    def voxel_size(self) -> float:
        """TSDF voxel size, m (VGN: 0.3 / 40 = 7.5 mm)."""
        return self.tsdf_length / self.tsdf.resolution

    @property
    def truncation(self) -> float:
        """TSDF truncation distance, m."""
        return self.voxel_size * self.tsdf.truncation_voxels

    @property
    def tsdf_origin(self) -> np.ndarray:
        """(3,) float64, m, world: corner of the TSDF grid (= workspace_min)."""
        return self.workspace.workspace_min

    @property
    def num_shards(self) -> int:
        return -(-self.scenes // self.shard_size)

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        """Canonical, fully resolved mapping; ``from_dict`` of it gives an equal spec."""
        d: dict[str, Any] = {
            "version": self.version, "name": self.name, "seed": self.seed, "scenes": self.scenes,
            "shard_size": self.shard_size, "asset_root": self.asset_root, "workspace": self.workspace.to_dict(),
            "objects": self.objects.to_dict(), "layout": self.layout.to_dict(), "camera": self.camera.to_dict(),
            "tsdf": self.tsdf.to_dict(), "cloud": self.cloud.to_dict(),
        }
        if self.gripper is not None:
            try:
                from labelers.spec import gripper_to_dict
            except ImportError:  # pragma: no cover - older labelers
                d["gripper"] = self.gripper.to_dict()
            else:
                d["gripper"] = gripper_to_dict(self.gripper)
        if self.labels is not None:
            d["labels"] = self.labels.to_dict()
        return d

    def to_json(self) -> str:
        """Canonical JSON of :meth:`to_dict` (sorted keys, no spaces)."""
        return _canonical_json(self.to_dict())

    def content_hash(self, also_exclude: Sequence[str] = ()) -> str:
        """sha256 hex of the canonical JSON of ``to_dict()`` without :attr:`HASH_EXCLUDE` (and the dotted keys in
        ``also_exclude``, e.g. ``["scenes"]`` to let a dataset grow); stable across runs."""
        d = self.to_dict()
        for path in (*self.HASH_EXCLUDE, *(tuple(k.split(".")) for k in also_exclude)):
            node = d
            for k in path[:-1]:
                node = node.get(k, {})
            node.pop(path[-1], None)
        return hashlib.sha256(_canonical_json(d).encode("ascii")).hexdigest()

    def with_overrides(self, overrides: Sequence[str]) -> SceneSpec:
        """A new spec with dotted overrides (``["scenes=5", "camera.views=2"]``) applied to ``to_dict()`` and
        validated again (paths in the resolved spec are absolute already)."""
        from factory.spec.loader import apply_overrides

        d = apply_overrides(self.to_dict(), list(overrides), file=self.source_file)
        return SceneSpec.from_dict(d, Ctx(file=self.source_file), check_paths=False)

    @classmethod
    def from_dict(cls, d: Any, ctx: Ctx | None = None, *, base_dir: str | pathlib.Path | None = None,
                  check_paths: bool = True) -> SceneSpec:
        """Validate a mapping (as from YAML) into a spec.

        Relative paths resolve against ``base_dir`` (default: the folder of ``ctx.file``). With
        ``check_paths=False`` missing directories are accepted (e.g. re-reading the spec stored in a dataset
        on another machine).
        """
        ctx = ctx or Ctx()
        if base_dir is None and ctx.file:
            base_dir = pathlib.Path(ctx.file).resolve().parent
        spec_dir = pathlib.Path(base_dir).resolve() if base_dir is not None else None
        m = ctx.mapping(d, set(TOP_KEYS), required={"version", "name", "objects"})
        version = ctx.child("version").number(m["version"], integer=True, lo=1)
        if version != SPEC_VERSION:
            raise ctx.child("version").error("unsupported spec version", value=version, allowed=str(SPEC_VERSION))
        name = _str(m, "name", ctx, None)
        asset_root = _str(m, "asset_root", ctx, None)
        if asset_root is not None:
            asset_root = _resolve_path(asset_root, ctx.child("asset_root"), spec_dir, must_exist=check_paths)
        ws = WorkspaceSpec.parse(m["workspace"], ctx.child("workspace")) if "workspace" in m else WorkspaceSpec()
        objects = ObjectsSpec.parse(m["objects"], ctx.child("objects"), spec_dir,
                                    pathlib.Path(asset_root) if asset_root else None, check_paths)
        layout = parse_layout(m["layout"], ctx.child("layout"), ws) if "layout" in m else parse_layout({"type": "pile"}, ctx, ws)
        camera = CameraSpec.parse(m["camera"], ctx.child("camera"), ws) if "camera" in m else CameraSpec.parse({}, ctx, ws)
        tsdf = TSDFSpec.parse(m["tsdf"], ctx.child("tsdf")) if "tsdf" in m else TSDFSpec()
        cloud = CloudSpec.parse(m["cloud"], ctx.child("cloud")) if "cloud" in m else CloudSpec()
        scenes = _num(m, "scenes", ctx, 10, integer=True, lo=1, hi=10**9)
        shard = _num(m, "shard_size", ctx, 16, integer=True, lo=1, hi=10**6)
        gripper = labels = None
        if m.get("gripper") is not None:
            from labelers.spec import parse_gripper  # lazy: labelers imports factory.spec

            gripper = parse_gripper(m["gripper"], ctx.child("gripper"), spec_dir or pathlib.Path("/"))
        if m.get("labels") is not None:
            from labelers.spec import parse_labels

            labels = parse_labels(m["labels"], ctx.child("labels"))
        return cls(name=name, objects=objects, version=version,
                   seed=_num(m, "seed", ctx, 0, integer=True, lo=0, hi=2**63 - 1),
                   scenes=scenes, shard_size=shard, asset_root=asset_root, workspace=ws, layout=layout,
                   camera=camera, tsdf=tsdf, cloud=cloud, gripper=gripper, labels=labels,
                   source_file=ctx.file)


__all__ = [
    "SceneSpec", "WorkspaceSpec", "ObjectsSpec", "PrimitivesSource", "PybulletSource", "MeshDirSource", "SourceSpec",
    "DecompositionSpec", "SettleSpec", "PileLayout", "PackedLayout", "SingleLayout", "LayoutSpec", "CapPlacement",
    "ArcPlacement", "LookAtPlacement", "PlacementSpec", "NoiseSpec", "CameraSpec", "TSDFSpec", "CloudSpec",
    "parse_layout", "parse_placement", "format_ids", "SPEC_VERSION", "HOUSEHOLD_NAMES", "PRIMITIVE_SHAPES",
]
