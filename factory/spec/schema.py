"""The root scene spec: a frozen, validated tree of dataclasses parsed from YAML (see ``docs/SPECS.md``).

Each section is defined next to the code that consumes it and re-exported here:

* ``workspace``, ``layout`` (+ ``layout.settle``): :mod:`factory.scene.spec`
* ``objects`` (sources, decomposition): :mod:`factory.assets.spec`
* ``camera``: :mod:`factory.render.spec` (placements in :mod:`factory.camera`, noise in :mod:`factory.render.noise`)
* ``tsdf``, ``cloud``: :mod:`factory.fusion`
* ``gripper``, ``labels``: :mod:`labelers.spec`

Every section class has a ``to_dict()`` that gives the canonical, fully resolved mapping (all defaults filled
in, paths absolute), and ``SceneSpec.from_dict(spec.to_dict()) == spec``. Parsing goes through
:class:`~factory.core.errors.Ctx`, so every error names the file, line, key path, bad value and allowed values.

Units: metres, radians, kg/m³, seconds. World frame: +z up, table top at z = 0, the workspace box is
``[workspace_min, workspace_max]`` (see :class:`WorkspaceSpec`).
"""

from __future__ import annotations

import hashlib
import json
import pathlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from graspfactory.factory.assets.spec import (
    HOUSEHOLD_NAMES,
    PRIMITIVE_SHAPES,
    SOURCES,
    DecompositionSpec,
    MeshDirSource,
    ObjectsSpec,
    PrimitivesSource,
    PybulletSource,
    SourceSpec,
    format_ids,
)
from graspfactory.factory.camera import (
    PLACEMENTS,
    ArcPlacement,
    CapPlacement,
    LookAtPlacement,
    PlacementSpec,
    parse_placement,
)
from graspfactory.factory.core import fields as F
from graspfactory.factory.core.errors import Ctx
from graspfactory.factory.fusion import CloudSpec, TSDFSpec
from graspfactory.factory.render.noise import NOISE_MODELS, NoiseSpec
from graspfactory.factory.render.spec import CameraSpec
from graspfactory.factory.scene.spec import (
    LAYOUTS,
    LayoutSpec,
    PackedLayout,
    PileLayout,
    SettleSpec,
    SingleLayout,
    WorkspaceSpec,
    parse_layout,
)
from graspfactory.factory.spec.overrides import apply_overrides
from graspfactory.labelers.gripper import GripperSpec
from graspfactory.labelers.spec import LabelsSpec, gripper_to_dict, parse_gripper, parse_labels

SPEC_VERSION = 1

TOP_KEYS = ("version", "name", "seed", "scenes", "shard_size", "asset_root", "workspace", "objects", "layout",
            "camera", "tsdf", "cloud", "gripper", "labels")


def _canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=True)


_FILE_DIGESTS: dict[tuple[str, int, int], str] = {}


def _file_digest(f: pathlib.Path) -> str:
    st = f.stat()
    key = (str(f), st.st_mtime_ns, st.st_size)
    got = _FILE_DIGESTS.get(key)
    if got is None:
        h = hashlib.sha256()
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):  # noqa: B023 - fh is this call's file
                h.update(block)
        got = _FILE_DIGESTS[key] = h.hexdigest()
    return got


def path_digest(path: str, patterns: Sequence[str] = ("*",), recursive: bool = True) -> str:
    """``sha256:<hex>`` of what a path holds: a file's bytes, or a folder's matching files (relative POSIX names
    and the sha256 of each file's bytes, sorted by name). ``missing:<name>`` when it does not exist here.
    Each file's digest is cached per (path, mtime, size), so rehashing a large asset folder is a listing."""
    p = pathlib.Path(path)
    if not p.exists():
        return f"missing:{p.name}"
    if p.is_file():
        files = [(p.name, p)]
    else:
        found = {f for pat in patterns for f in (p.rglob(pat) if recursive else p.glob(pat)) if f.is_file()}
        files = sorted((f.relative_to(p).as_posix(), f) for f in found)
    h = hashlib.sha256()
    for name, f in files:
        h.update(f"{name}\0{_file_digest(f)}\0".encode("utf-8"))
    return f"sha256:{h.hexdigest()}"


def portable_paths(d: Any) -> Any:
    """A copy of a spec mapping with every absolute path (a ``mesh_dir`` source's ``path``, a gripper's
    ``mesh_dir``, any other absolute path string) replaced by :func:`path_digest` of its content: the hash then
    says what the data is made from, not where the files sit."""
    if isinstance(d, dict):
        if d.get("type") == "mesh_dir" and isinstance(d.get("path"), str):
            out = {k: portable_paths(v) for k, v in d.items() if k != "path"}
            out["content"] = path_digest(d["path"], tuple(d.get("pattern") or ("*",)), bool(d.get("recursive")))
            return out
        return {k: portable_paths(v) for k, v in d.items()}
    if isinstance(d, list):
        return [portable_paths(v) for v in d]
    if isinstance(d, str) and len(d) > 1 and d.startswith("/"):
        return path_digest(d)
    return d


@dataclass(frozen=True)
class SceneSpec:
    """A whole scene spec. Build with :func:`factory.spec.load_spec` or :meth:`from_dict`.

    Sections: ``workspace``/``layout`` (:mod:`factory.scene.spec`), ``objects`` (:mod:`factory.assets.spec`),
    ``camera`` (:mod:`factory.render.spec`), ``tsdf``/``cloud`` (:mod:`factory.fusion`), ``gripper``/``labels``
    (:mod:`labelers.spec`; ``None`` when the spec has none).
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
    gripper: GripperSpec | None = None
    labels: LabelsSpec | None = None
    source_file: str | None = field(default=None, compare=False)

    #: Keys left out of the content hash: where things are cached or found (``asset_root``: the sources' paths
    #: are resolved against it and hashed by content), and ``scenes``: scene i is a function of (spec, seed, i),
    #: so the count is the plan, not the content (a dataset grows by appending shards; docs/DATASET.md).
    HASH_EXCLUDE: ClassVar[tuple[tuple[str, ...], ...]] = (("objects", "cache_dir"), ("asset_root",), ("scenes",))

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
            d["gripper"] = gripper_to_dict(self.gripper)
        if self.labels is not None:
            d["labels"] = self.labels.to_dict()
        return d

    def to_json(self) -> str:
        """Canonical JSON of :meth:`to_dict` (sorted keys, no spaces)."""
        return _canonical_json(self.to_dict())

    def hash_dict(self, also_exclude: Sequence[str] = ()) -> dict[str, Any]:
        """What the content hash is computed from: ``to_dict()`` without :attr:`HASH_EXCLUDE` (and the dotted keys
        in ``also_exclude``), with every file-system path replaced by the content of what it points at
        (:func:`portable_paths`), so the same spec hashes the same on any machine or checkout."""
        d = self.to_dict()
        if self.labels is not None:  # the labels in the version-1 canonical form (keys renamed since keep their old name)
            d["labels"] = self.labels.hash_dict()
        for path in (*self.HASH_EXCLUDE, *(tuple(k.split(".")) for k in also_exclude)):
            node = d
            for k in path[:-1]:
                node = node.get(k, {})
            node.pop(path[-1], None)
        return portable_paths(d)

    def content_hash(self, also_exclude: Sequence[str] = ()) -> str:
        """sha256 hex of the canonical JSON of :meth:`hash_dict`. Portable (mesh content, not absolute paths) and
        independent of ``scenes``; stable across runs, machines and checkouts."""
        return hashlib.sha256(_canonical_json(self.hash_dict(also_exclude)).encode("ascii")).hexdigest()

    def with_overrides(self, overrides: Sequence[str]) -> SceneSpec:
        """A new spec with dotted overrides (``["scenes=5", "camera.views=2"]``) applied to ``to_dict()`` and
        validated again (paths in the resolved spec are absolute already)."""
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
        name = F.string(m, "name", ctx, None)
        asset_root = F.string(m, "asset_root", ctx, None)
        if asset_root is not None:
            asset_root = F.resolve_path(asset_root, ctx.child("asset_root"), spec_dir, must_exist=check_paths)
        ws = WorkspaceSpec.parse(m["workspace"], ctx.child("workspace")) if "workspace" in m else WorkspaceSpec()
        objects = ObjectsSpec.parse(m["objects"], ctx.child("objects"), spec_dir,
                                    pathlib.Path(asset_root) if asset_root else None, check_paths)
        layout = parse_layout(m["layout"], ctx.child("layout"), ws) if "layout" in m else parse_layout({"type": "pile"}, ctx, ws)
        center = tuple(float(x) for x in ws.center)
        camera = CameraSpec.parse(m["camera"], ctx.child("camera"), center) if "camera" in m \
            else CameraSpec.parse({}, ctx, center)
        tsdf = TSDFSpec.parse(m["tsdf"], ctx.child("tsdf")) if "tsdf" in m else TSDFSpec()
        cloud = CloudSpec.parse(m["cloud"], ctx.child("cloud")) if "cloud" in m else CloudSpec()
        scenes = F.num(m, "scenes", ctx, 10, integer=True, lo=1, hi=10**9)
        shard = F.num(m, "shard_size", ctx, 16, integer=True, lo=1, hi=10**6)
        gripper = labels = None
        if m.get("gripper") is not None:
            gripper = parse_gripper(m["gripper"], ctx.child("gripper"), spec_dir or pathlib.Path("/"))
        if m.get("labels") is not None:
            labels = parse_labels(m["labels"], ctx.child("labels"))
        return cls(name=name, objects=objects, version=version,
                   seed=F.num(m, "seed", ctx, 0, integer=True, lo=0, hi=2**63 - 1),
                   scenes=scenes, shard_size=shard, asset_root=asset_root, workspace=ws, layout=layout,
                   camera=camera, tsdf=tsdf, cloud=cloud, gripper=gripper, labels=labels,
                   source_file=ctx.file)


__all__ = [
    "SceneSpec", "WorkspaceSpec", "ObjectsSpec", "PrimitivesSource", "PybulletSource", "MeshDirSource", "SourceSpec",
    "DecompositionSpec", "SettleSpec", "PileLayout", "PackedLayout", "SingleLayout", "LayoutSpec", "CapPlacement",
    "ArcPlacement", "LookAtPlacement", "PlacementSpec", "NoiseSpec", "CameraSpec", "TSDFSpec", "CloudSpec",
    "parse_layout", "parse_placement", "format_ids", "SPEC_VERSION", "HOUSEHOLD_NAMES", "PRIMITIVE_SHAPES",
    "LAYOUTS", "PLACEMENTS", "NOISE_MODELS", "SOURCES", "GripperSpec", "LabelsSpec",
]
