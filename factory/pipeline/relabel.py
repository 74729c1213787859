"""``relabel``: a dataset's scenes and grasp poses, judged again by another spec's ``gripper`` and ``labels.grasps``.

The new dataset holds every scene of the source as stored (views, TSDF, clouds, objects, suction and point labels),
shard for shard and scene for scene (same indices); only the grasp table's outcome columns are new (width,
collision, min_mu, physics, contacts, success; the poses, object and sampler columns are the source's, row for row).

Provenance, beside the new outcomes:

* the stored spec is the source's with the new ``gripper`` and ``labels.grasps`` (``collision``, ``force_closure``,
  ``physics``; the source's ``sampler``, which drew the poses, is kept) and the name ``<source>-relabel[-<spec>]``;
  its hash is the new dataset's identity (a rerun of the same command resumes, committed shards are skipped);
* the root provenance's ``relabel`` names the source (URL, spec hash, name) and the spec file (path, sha256);
* each shard's manifest entry carries ``relabel.source_shard`` and the source's own outcome columns of that shard
  (``relabel.original``: success, collision, physics, min_mu, width, base64 of their little-endian bytes), read back
  by :func:`original_outcomes` row for row with the new table.
"""

from __future__ import annotations

import base64
import copy
import hashlib
import logging
import pathlib
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from graspfactory.factory.core.errors import Ctx
from graspfactory.factory.core.payloads import FailureRecord, GraspTable, SceneRecord
from graspfactory.factory.spec.overrides import read_yaml_file
from graspfactory.factory.store import create_dataset, open_dataset
from graspfactory.factory.store.writer import StoreError
from graspfactory.labelers.spec import gripper_to_dict, parse_gripper, parse_labels

if TYPE_CHECKING:
    from graspfactory.factory.assets.spec import DecompositionSpec
    from graspfactory.factory.store.library import StoredLibrary
    from graspfactory.factory.store.reader import Dataset
    from graspfactory.labelers.gripper import GripperSpec
    from graspfactory.labelers.spec import LabelsSpec

log = logging.getLogger(__name__)

#: The source's grasp columns kept in each shard's manifest entry (``relabel.original``), beside the new outcomes.
ORIGINAL_COLUMNS = ("success", "collision", "physics", "min_mu", "width")


@dataclass(frozen=True)
class RelabelSpec:
    """What ``relabel`` applies: the gripper and the grasp labels of a spec file (its other sections are unused)."""

    labels: LabelsSpec
    gripper: GripperSpec
    name: str
    file: str
    sha256: str
    #: the spec's ``objects.decomposition``: where given, every library object's convex parts (what the trial collides)
    #: are made again by it (cached by mesh hash) — an imported object's single hull fills a mug
    decomposition: DecompositionSpec | None = None


@dataclass(frozen=True)
class RelabelResult:
    url: str
    source: str
    scenes: int
    grasps: int
    shards_written: int
    shards_skipped: int
    failures: int
    success_before: float
    success_after: float
    wall_s: float


def load_relabel_spec(path: str | pathlib.Path) -> RelabelSpec:
    """The ``gripper`` and ``labels`` of a YAML spec (a full scene spec, or one with only those keys). Errors are
    :class:`SpecError` naming the file, line and key; a spec without ``labels.grasps`` is refused."""
    data, lines, file = read_yaml_file(path, "spec")
    ctx = Ctx(file=file, lines=lines)
    m = ctx.mapping(data)
    if not m.get("labels"):
        raise ctx.child("labels").error("relabel needs a labels section", allowed="labels: {grasps: {...}}")
    labels = parse_labels(m["labels"], ctx.child("labels"))
    if labels.grasps is None:
        raise ctx.child("labels").child("grasps").error("relabel judges grasps: labels.grasps is off",
                                                        allowed="a grasps section (collision, force_closure, physics)")
    base = pathlib.Path(file).resolve().parent
    g = parse_gripper(m.get("gripper", "franka"), ctx.child("gripper"), base)
    sha = hashlib.sha256(pathlib.Path(file).read_bytes()).hexdigest()
    dec = None
    objs = m.get("objects")
    if isinstance(objs, Mapping) and "decomposition" in objs:
        from graspfactory.factory.assets.spec import DecompositionSpec

        dec = DecompositionSpec.parse(objs["decomposition"], ctx.child("objects").child("decomposition"))
    return RelabelSpec(labels=labels, gripper=g, name=str(m.get("name", "")), file=str(file), sha256=sha,
                       decomposition=dec)


def decomposed_library(lib: StoredLibrary, dec: DecompositionSpec) -> StoredLibrary:
    """The library with every base asset's convex parts made by ``dec`` (CoACD cached by mesh hash in the factory's
    hull cache, ``factory.assets.decompose``)."""
    from graspfactory.factory.assets.decompose import HullCache, decompose, default_cache_dir

    cache = HullCache(default_cache_dir())
    params = dec.coacd_params() if dec.method == "coacd" else {}
    assets = tuple(replace(a, hulls=tuple(decompose(a.vertices, a.faces, convex=False, method=dec.method,
                                                    params=params, cache=cache))) for a in lib.assets)
    return replace(lib, assets=assets)


def with_library_hulls(record: SceneRecord, lib: StoredLibrary) -> SceneRecord:
    """The record with each object's convex parts those of its base asset in ``lib``, scaled to the instance."""
    objs = tuple(replace(a, hulls=lib.instance(lib.index_of(a.asset_id), a.scale, a.density, a.friction, mass=a.mass,
                                               inertia=a.inertia, mesh_hash=a.mesh_hash).hulls)
                 for a in record.scene.assets)
    return replace(record, scene=replace(record.scene, assets=objs))


def relabelled_spec_dict(source: Mapping[str, Any], spec: RelabelSpec) -> dict[str, Any]:
    """The spec stored with the new dataset: the source's, with the new gripper and grasp judging (the sampler that
    drew the poses stays the source's) under the name ``<source>-relabel[-<spec name>]``."""
    d = copy.deepcopy(dict(source))
    new = spec.labels.hash_dict()["grasps"]
    labels = d.get("labels") if isinstance(d.get("labels"), dict) else {"grasps": False, "suction": False,
                                                                          "graspness": False}
    grasps = labels.get("grasps") if isinstance(labels.get("grasps"), dict) else {}
    labels["grasps"] = {**new, **({"sampler": grasps["sampler"]} if "sampler" in grasps else {})}
    d["labels"] = labels
    d["gripper"] = gripper_to_dict(spec.gripper)
    d["name"] = f"{d.get('name', 'dataset')}-relabel" + (f"-{spec.name}" if spec.name else "")
    if spec.decomposition is not None:  # part of the identity: the trial collides these parts
        section = d["objects"] if isinstance(d.get("objects"), dict) else d.setdefault("converter", {})
        section["decomposition"] = spec.decomposition.to_dict()
    return d


def _pack(a: np.ndarray) -> dict[str, Any]:
    a = np.ascontiguousarray(a)
    return {"dtype": a.dtype.newbyteorder("<").str, "shape": list(a.shape),
            "b64": base64.b64encode(a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes()).decode("ascii")}


def _unpack(d: Mapping[str, Any]) -> np.ndarray:
    return np.frombuffer(base64.b64decode(d["b64"]), dtype=np.dtype(d["dtype"])).reshape(d["shape"])


def original_outcomes(ds: Dataset, scene_index: int) -> dict[str, np.ndarray]:
    """The source dataset's outcome columns (:data:`ORIGINAL_COLUMNS`) of scene ``scene_index`` of a relabelled
    dataset ``ds``, row for row with ``ds``'s grasp table of that scene. KeyError where ``ds`` is no relabel output
    or lacks the scene."""
    for e in ds.entries:
        if scene_index in e["scenes"]:
            orig = e["relabel"]["original"]
            s = e["scenes"].index(scene_index)
            off = _unpack(orig["offsets"])
            return {c: _unpack(orig[c])[off[s]:off[s + 1]] for c in ORIGINAL_COLUMNS}
    raise KeyError(f"scene {scene_index} is not in {ds.url}")


def _original_entry(records: list[SceneRecord], source_shard: str) -> dict[str, Any]:
    tabs = [r.labels.grasps for r in records]
    off = np.cumsum([0] + [len(t) for t in tabs]).astype(np.int64)
    cols = {c: _pack(np.concatenate([np.asarray(getattr(t, c)) for t in tabs]) if tabs else np.zeros(0))
            for c in ORIGINAL_COLUMNS}
    return {"source_shard": source_shard, "original": {"offsets": _pack(off), **cols}}


def relabel_record(record: SceneRecord, spec: RelabelSpec, spec_hash: str) -> SceneRecord:
    """One scene of the source with its grasps judged again (:func:`labelers.run.relabel_grasps`)."""
    from graspfactory.labelers.run import relabel_grasps

    grasps: GraspTable = relabel_grasps(spec.labels, spec.gripper, record)
    return replace(record, spec_hash=spec_hash, labels=replace(record.labels, grasps=grasps))


def relabel(source: str, spec: RelabelSpec, out: str, *, overwrite: bool = False, progress: bool = True,
            command: list[str] | None = None) -> RelabelResult:
    """Write at ``out`` the dataset ``source`` relabelled by ``spec`` (see the module docstring). Serial; resumes:
    rerunning into the same ``out`` skips the shards already committed. A scene whose relabelling raises becomes a
    failure record (stage ``relabel``); the source's own failure records are carried over."""
    from tqdm.auto import tqdm

    from graspfactory.factory.core.provenance import git_revision

    t0 = time.perf_counter()
    src = open_dataset(source)
    if pathlib.Path(out).resolve() == pathlib.Path(source).resolve():
        raise StoreError(f"{out}: relabel writes a new dataset; --out must differ from the source")
    d = relabelled_spec_dict(src.spec_dict, spec)
    prov = {"command": list(command or []), "git_revision": git_revision(),
            "relabel": {"source": str(source), "source_spec_hash": src.spec_hash,
                        "source_name": str(src.spec_dict.get("name", "")), "spec_file": spec.file,
                        "spec_sha256": spec.sha256}}
    lib = src.library if spec.decomposition is None else decomposed_library(src.library, spec.decomposition)
    w = create_dataset(out, spec=d, provenance=prov, overwrite=overwrite, library=lib.assets,
                       num_scenes=int(src.attrs["num_scenes"]), shard_size=int(src.attrs["shard_size"]))
    by_shard = {int(e["shard"]): k for k, e in enumerate(src.entries)}
    todo = w.pending()
    total = sum(len(src.entries[by_shard[s]]["scenes"]) for s in todo if s in by_shard)
    bar = tqdm(total=total, unit="scene", desc="relabel", disable=not progress, dynamic_ncols=True)
    n_scenes = n_grasps = n_fail = 0
    before = after = 0
    try:
        for s in todo:
            if s not in by_shard:  # the source never committed this shard: carry its failure records over
                fails = [FailureRecord(scene_index=i, stage="source", reason="not in the source dataset",
                                       seed=int(d.get("seed", 0))) for i in w.shard_scenes(s)]
                w.write_shard(s, [], fails, {}, extra={"relabel": _original_entry([], "")})
                n_fail += len(fails)
                continue
            entry = src.entries[by_shard[s]]
            reader = src.shard(by_shard[s])
            fails = [FailureRecord(**f) for f in entry.get("failures", [])]
            old, new = [], []
            tim = {"relabel": 0.0}
            for j in range(len(reader)):
                rec = reader.record(j)
                t = time.perf_counter()
                try:
                    r2 = relabel_record(rec if spec.decomposition is None else with_library_hulls(rec, lib), spec,
                                        w.spec_hash)
                except Exception as e:  # noqa: BLE001 - every failure is recorded with its scene
                    fails.append(FailureRecord(scene_index=rec.index, stage="relabel",
                                               reason=f"{type(e).__name__}: {e}"[:500], seed=rec.seed))
                    bar.update(1)
                    continue
                tim["relabel"] += time.perf_counter() - t
                old.append(rec)
                new.append(r2)
                bar.update(1)
            w.write_shard(s, new, fails, tim, scene_indices=entry.get("planned"),
                          extra={"relabel": _original_entry(old, str(entry.get("name", "")))})
            n_scenes += len(new)
            n_fail += len(fails)
            n_grasps += sum(len(r.labels.grasps) for r in new)
            before += sum(int(np.sum(r.labels.grasps.success)) for r in old)
            after += sum(int(np.sum(r.labels.grasps.success)) for r in new)
    finally:
        bar.close()
    w.finalize()
    return RelabelResult(url=str(out), source=str(source), scenes=n_scenes, grasps=n_grasps, shards_written=len(todo),
                         shards_skipped=w.num_shards - len(todo), failures=n_fail,
                         success_before=before / max(n_grasps, 1), success_after=after / max(n_grasps, 1),
                         wall_s=time.perf_counter() - t0)
