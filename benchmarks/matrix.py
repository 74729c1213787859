"""The benchmark matrix spec: datasets × models × seeds × evaluators, read from YAML.

A matrix file (``benchmarks/matrices/*.yaml``; every key in ``docs/BENCHMARKS.md``)::

    version: 1
    name: quick
    seeds: [0, 1]
    device: cpu            # auto | cpu | cuda | cuda:N   (models and training)
    precision: auto        # auto | fp32 | bf16 | fp16    (passed to predict where the model supports it)
    threads: 1             # torch threads in every task: numbers do not depend on the worker count
    datasets:
      pile:                             # a scene spec, generated on demand and cached by spec hash
        spec: ../../scene_specs/vgn-pile.yaml   # relative to this file
        scenes: 20                      # evaluation scenes
        split: test                     # object split of the evaluation scenes: train | test | all
        set: ["camera.views=1"]         # scene-spec overrides (dotted keys, as `generate --set`)
        train: {scenes: 200, split: train}   # the training data of learned models (same spec + overrides)
      imported:
        path: out/graspnet.zarr         # or an existing dataset (path or fsspec URL), e.g. from `convert`
        train_path: out/graspnet-train.zarr
    models:
      vgn: {config: lite, steps: 2000, set: {batch_size: 4}}   # key = label; model: registry name (default key)
      vgn_ckpt: {model: vgn, checkpoint: runs/vgn}            # a trained checkpoint (or run directory)
      random: {}                                              # baselines: nothing to train
    evaluators:
      latency: {repeats: 10}                                  # parameters: fields of the evaluator's Params

Parsing is ``yaml.safe_load`` semantics with line numbers (:func:`factory.spec.loader.load_yaml_with_lines`);
every error is a :class:`~graspfactory.factory.core.errors.SpecError` naming file, line, key path, the bad
value and the allowed values. Unknown keys are rejected. :meth:`Matrix.content_hash` covers the resolved
matrix, including the content hash of every dataset's resolved scene spec, so editing a scene spec makes a
new matrix (the results directory then refuses to mix the two).

Cells are the cross product minus the (model, evaluator) pairs that do not apply — the evaluator ``needs``
outputs the model does not produce (``outputs`` class attribute of each model) — and :meth:`Matrix.cells`
returns the dropped pairs with the reason. An evaluator that applies to no model is an error.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from graspfactory.benchmarks.evaluators import EVALUATORS, Output
from graspfactory.benchmarks.results import cell_id
from graspfactory.factory.core.errors import Ctx, SpecError
from graspfactory.factory.spec.loader import load_spec
from graspfactory.factory.spec.overrides import read_yaml_file

MATRIX_VERSION = 1
DEVICES = ("auto", "cpu", "cuda")
PRECISIONS = ("auto", "fp32", "bf16", "fp16")
SPLITS = ("train", "test", "all")
TOP_KEYS = {"version", "name", "seeds", "device", "precision", "threads", "datasets", "models", "evaluators"}
SPEC_DATASET_KEYS = {"spec", "scenes", "split", "set", "train"}
PATH_DATASET_KEYS = {"path", "train_path", "scene"}
TRAIN_KEYS = {"scenes", "split", "set"}
MODEL_KEYS = {"model", "config", "steps", "set", "checkpoint", "datasets"}
#: The key of an evaluator entry that is not one of its parameters: the datasets it runs on (default all).
EVALUATOR_DATASETS_KEY = "datasets"
#: Model outputs assumed when a model class declares none (``outputs`` class attribute).
DEFAULT_OUTPUTS = frozenset({Output.GRASPS.value, Output.FORWARD.value})


@dataclass(frozen=True)
class DataPart:
    """One dataset: a scene spec to generate (``spec`` + ``scenes`` + ``split`` + ``overrides``) or an existing
    dataset ``path`` (path or fsspec URL). ``spec_hash``: content hash of the resolved scene spec (generated) or
    the stored dataset's spec hash (existing)."""

    spec: str | None = None
    scenes: int = 0
    split: str = "test"
    overrides: tuple[str, ...] = ()
    path: str | None = None
    spec_hash: str = ""

    @property
    def key(self) -> str:
        """What identifies the data: the spec hash plus the scene count (the scene spec's content hash leaves the
        count out, so that a dataset can grow), or the stored dataset's spec hash for an existing one."""
        return self.spec_hash if self.path else f"{self.spec_hash[:16]}-n{self.scenes}"

    def spec_overrides(self) -> tuple[str, ...]:
        """The overrides that make this part from its spec file (scene count and object split last)."""
        return (*self.overrides, f"scenes={self.scenes}", f"objects.split={self.split}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self) | {"overrides": list(self.overrides)}


@dataclass(frozen=True)
class DatasetEntry:
    """A matrix dataset: the evaluation data (``test``), the training data of learned models (``train``, or
    None), and the scene type label (``scene``: the layout type, e.g. pile / packed, or as given)."""

    name: str
    test: DataPart
    train: DataPart | None
    scene: str

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "test": self.test.to_dict(), "train": self.train and self.train.to_dict(),
                "scene": self.scene}


@dataclass(frozen=True)
class ModelEntry:
    """A matrix model. ``label``: its key in the matrix (the ``model`` column); ``model``: registry name;
    ``config``: preset; ``steps``: training steps (learned models; None = the preset's); ``overrides``: model/train
    config keys (``--set`` of ``graspfactory train``); ``checkpoint``: a trained checkpoint instead of training;
    ``outputs``: what it produces (:class:`Output` values); ``trainable``: has learned parameters."""

    label: str
    model: str
    config: str
    steps: int | None
    overrides: tuple[tuple[str, Any], ...]
    checkpoint: str | None
    outputs: frozenset[str]
    trainable: bool
    #: the datasets it runs on (None: all of the matrix's)
    datasets: tuple[str, ...] | None = None

    @property
    def config_label(self) -> str:
        """The ``config`` column: the preset, or ``checkpoint``."""
        return "checkpoint" if self.checkpoint else self.config

    def to_dict(self) -> dict[str, Any]:
        d = {"label": self.label, "model": self.model, "config": self.config, "steps": self.steps,
             "overrides": {k: v for k, v in self.overrides}, "checkpoint": self.checkpoint,
             "outputs": sorted(self.outputs), "trainable": self.trainable}
        return d if self.datasets is None else {**d, "datasets": list(self.datasets)}  # hash unchanged without


@dataclass(frozen=True)
class EvaluatorEntry:
    """A matrix evaluator: registry ``name``, its ``params`` (a ``Params`` instance), what it ``needs``."""

    name: str
    params: Any
    needs: frozenset[str]
    #: the datasets it runs on (None: all of the matrix's)
    datasets: tuple[str, ...] | None = None

    def to_dict(self) -> dict[str, Any]:
        d = {"name": self.name, "params": _jsonable(dataclasses.asdict(self.params)), "needs": sorted(self.needs)}
        return d if self.datasets is None else {**d, "datasets": list(self.datasets)}


@dataclass(frozen=True)
class CellPlan:
    """One cell: a (dataset, model, seed, evaluator) that applies."""

    dataset: str
    model: str
    config: str
    seed: int
    evaluator: str

    @property
    def cell_id(self) -> str:
        return cell_id(self.dataset, self.model, self.config, self.seed, self.evaluator)


@dataclass(frozen=True)
class Matrix:
    """A parsed, validated matrix (see the module docstring)."""

    name: str
    seeds: tuple[int, ...]
    datasets: tuple[DatasetEntry, ...]
    models: tuple[ModelEntry, ...]
    evaluators: tuple[EvaluatorEntry, ...]
    device: str = "auto"
    precision: str = "auto"
    threads: int = 1
    file: str | None = field(default=None, compare=False)

    def dataset(self, name: str) -> DatasetEntry:
        return next(d for d in self.datasets if d.name == name)

    def model(self, label: str) -> ModelEntry:
        return next(m for m in self.models if m.label == label)

    def evaluator(self, name: str) -> EvaluatorEntry:
        return next(e for e in self.evaluators if e.name == name)

    def to_dict(self) -> dict[str, Any]:
        return {"version": MATRIX_VERSION, "name": self.name, "seeds": list(self.seeds), "device": self.device,
                "precision": self.precision, "threads": self.threads,
                "datasets": [d.to_dict() for d in self.datasets], "models": [m.to_dict() for m in self.models],
                "evaluators": [e.to_dict() for e in self.evaluators]}

    def content_hash(self) -> str:
        """sha256 hex of the canonical JSON of :meth:`to_dict` (dataset paths and spec hashes included)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True, default=str).encode()).hexdigest()

    def cells(self) -> tuple[list[CellPlan], list[dict[str, Any]]]:
        """(planned cells, dropped pairs). Each dropped entry: ``cell`` id, ``dataset``, ``model``, ``seed``,
        ``evaluator`` and ``reason`` (what the evaluator needs that the model does not produce)."""
        planned, dropped = [], []
        for d in self.datasets:
            for m in self.models:
                for s in self.seeds:
                    for e in self.evaluators:
                        c = CellPlan(d.name, m.label, m.config_label, s, e.name)
                        why = _not_planned(d.name, m, e)
                        if why:
                            dropped.append({"cell": c.cell_id, "dataset": d.name, "model": m.label, "seed": s,
                                            "evaluator": e.name, "reason": why})
                        else:
                            planned.append(c)
        return planned, dropped


def _not_planned(dataset: str, m: ModelEntry, e: EvaluatorEntry) -> str:
    """Why (dataset, model, evaluator) is not a cell ("" when it is): a ``datasets`` restriction of the model or
    the evaluator, or an output the evaluator needs that the model does not produce."""
    if m.datasets is not None and dataset not in m.datasets:
        return f"{m.label} runs on {', '.join(m.datasets)} only (models.{m.label}.datasets)"
    if e.datasets is not None and dataset not in e.datasets:
        return f"{e.name} runs on {', '.join(e.datasets)} only (evaluators.{e.name}.datasets)"
    missing = e.needs - m.outputs
    if missing:
        return f"{e.name} needs {', '.join(sorted(missing))}; {m.label} produces {', '.join(sorted(m.outputs))}"
    return ""


def _dataset_list(node: Any, ctx: Ctx, known: tuple[str, ...]) -> tuple[str, ...]:
    """A ``datasets:`` restriction: a non-empty list of the matrix's dataset names."""
    if not isinstance(node, list) or not node:
        raise ctx.error("expected a non-empty list of dataset names", value=node, allowed=", ".join(known))
    for i, n in enumerate(node):
        if n not in known:
            raise ctx.child(i).error("unknown dataset", value=n, allowed=", ".join(known))
    return tuple(str(n) for n in node)


def _jsonable(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


# ---------------------------------------------------------------------------------------------- parsing


def load_matrix(path: str | pathlib.Path, *, resolve: bool = True) -> Matrix:
    """Read and validate a matrix file. ``resolve`` loads each dataset's scene spec (for its content hash) and
    checks that existing dataset paths exist. Raises :class:`SpecError` (file:line, key path, allowed)."""
    data, lines, file = read_yaml_file(path, "matrix")
    return parse_matrix(data, Ctx(file=file, lines=lines), base_dir=pathlib.Path(path).expanduser().resolve().parent,
                        resolve=resolve)


def parse_matrix(data: Any, ctx: Ctx | None = None, *, base_dir: str | pathlib.Path | None = None,
                 resolve: bool = True) -> Matrix:
    """A matrix from a loaded mapping (see :func:`load_matrix`)."""
    ctx = ctx or Ctx()
    base = pathlib.Path(base_dir) if base_dir is not None else pathlib.Path.cwd()
    if data is None:
        raise ctx.error("the matrix file is empty", allowed="a mapping with version, name, datasets, models, "
                                                          "evaluators, seeds")
    m = ctx.mapping(data, TOP_KEYS, required={"name", "datasets", "models", "evaluators"})
    version = ctx.child("version").number(m.get("version", MATRIX_VERSION), integer=True)
    if version != MATRIX_VERSION:
        raise ctx.child("version").error("unsupported matrix version", value=version, allowed=str(MATRIX_VERSION))
    name = m["name"]
    if not isinstance(name, str) or not name.strip():
        raise ctx.child("name").error("expected a non-empty string", value=name, allowed="a name, e.g. quick")
    seeds = _seeds(m.get("seeds", [0]), ctx.child("seeds"))
    device = m.get("device", "auto")
    if not isinstance(device, str) or not (device in DEVICES or device.startswith("cuda:")):
        raise ctx.child("device").error("not a known device", value=device, allowed="auto, cpu, cuda, cuda:N")
    precision = ctx.child("precision").choice(m.get("precision", "auto"), PRECISIONS)
    threads = ctx.child("threads").number(m.get("threads", 1), lo=1, integer=True)
    datasets = _datasets(m["datasets"], ctx.child("datasets"), base, resolve)
    names = tuple(d.name for d in datasets)
    models = _models(m["models"], ctx.child("models"), base, names)
    evaluators = _evaluators(m["evaluators"], ctx.child("evaluators"), names)
    mx = Matrix(name=name, seeds=seeds, datasets=datasets, models=models, evaluators=evaluators, device=device,
                precision=precision, threads=threads, file=ctx.file)
    # an evaluator that applies to no model is a mistake in the matrix, not a silent empty column
    for e in evaluators:
        if not any(e.needs <= mo.outputs for mo in models):
            raise ctx.child("evaluators").child(e.name).error(
                f"applies to no model of the matrix (needs {', '.join(sorted(e.needs))})",
                allowed="models that produce it: " + ", ".join(f"{mo.label} ({', '.join(sorted(mo.outputs))})"
                                                               for mo in models))
    # learned models that must be trained need training data on every dataset
    for mo in models:
        if mo.trainable and not mo.checkpoint:
            for d in datasets:
                if d.train is None and (mo.datasets is None or d.name in mo.datasets):
                    raise ctx.child("datasets").child(d.name).error(
                        f"has no training data, but model {mo.label!r} is trained in this matrix",
                        allowed="a train: {scenes, split} mapping (spec datasets) or train_path (existing ones), "
                                f"or a checkpoint for {mo.label!r}")
    return mx


def _seeds(node: Any, ctx: Ctx) -> tuple[int, ...]:
    if isinstance(node, int) and not isinstance(node, bool):
        node = [node]
    if not isinstance(node, list) or not node:
        raise ctx.error("expected a non-empty list of integers", value=node, allowed="e.g. [0, 1, 2]")
    seeds = tuple(ctx.child(i).number(s, lo=0, integer=True) for i, s in enumerate(node))
    if len(set(seeds)) != len(seeds):
        raise ctx.error("seeds repeat", value=list(seeds), allowed="distinct integers >= 0")
    return seeds


def _overrides(node: Any, ctx: Ctx) -> tuple[str, ...]:
    if node is None:
        return ()
    if not isinstance(node, list) or not all(isinstance(s, str) and "=" in s for s in node):
        raise ctx.error("expected a list of KEY=VALUE strings", value=node, allowed='e.g. ["camera.views=1"]')
    return tuple(node)


def _label(node: Any, ctx: Ctx) -> None:
    if not isinstance(node, str) or not node or not all(ch.isalnum() or ch in "_-." for ch in node):
        raise ctx.error("bad name", value=node, allowed="letters, digits, '_', '-', '.'")


def _spec_part(spec_file: pathlib.Path, scenes: int, split: str, overrides: tuple[str, ...], ctx: Ctx,
               resolve: bool) -> tuple[DataPart, str]:
    part = DataPart(spec=str(spec_file), scenes=scenes, split=split, overrides=overrides)
    if not resolve:
        return part, ""
    try:
        spec = load_spec(spec_file, part.spec_overrides())
    except SpecError as e:
        raise ctx.error(f"the scene spec does not load: {e}", allowed="a valid scene spec and overrides") from None
    return dataclasses.replace(part, spec_hash=spec.content_hash()), str(spec.layout.type)


def _datasets(node: Any, ctx: Ctx, base: pathlib.Path, resolve: bool) -> tuple[DatasetEntry, ...]:
    if not isinstance(node, Mapping) or not node:
        raise ctx.error("expected a non-empty mapping of dataset names", value=node,
                        allowed="name: {spec, scenes, split} or name: {path}")
    out = []
    for name, d in node.items():
        c = ctx.child(name)
        _label(name, c)
        if isinstance(d, Mapping) and "path" in d:
            c.mapping(d, PATH_DATASET_KEYS, required={"path"})
            parts = []
            for key in ("path", "train_path"):
                if key not in d:
                    parts.append(None)
                    continue
                url = d[key]
                if not isinstance(url, str) or not url:
                    raise c.child(key).error("expected a dataset path or URL", value=url, allowed="a path or URL")
                url = url if "://" in url else str((base / url).resolve())
                h = ""
                if resolve:
                    try:
                        from graspfactory.factory.store import open_dataset
                        h = open_dataset(url).spec_hash
                    except Exception as e:  # noqa: BLE001 - any failure to open is "missing"
                        raise c.child(key).error(f"missing dataset ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})",
                                                 value=d[key], allowed="an existing graspfactory dataset "
                                                 "(made by `graspfactory generate` or `convert`)") from None
                parts.append(DataPart(path=url, spec_hash=h, split="test" if key == "path" else "train"))
            scene = d.get("scene", "")
            if not isinstance(scene, str):
                raise c.child("scene").error("expected a string", value=scene, allowed="a scene label, e.g. pile")
            out.append(DatasetEntry(str(name), parts[0], parts[1], scene or str(name)))
            continue
        m = c.mapping(d, SPEC_DATASET_KEYS | PATH_DATASET_KEYS, required={"spec"})
        c.mapping(d, SPEC_DATASET_KEYS)
        spec = m["spec"]
        if not isinstance(spec, str) or not spec:
            raise c.child("spec").error("expected a scene spec path", value=spec, allowed="a YAML scene spec path")
        spec_file = (base / spec).resolve()
        if not spec_file.is_file():
            raise c.child("spec").error("missing dataset: scene spec file not found", value=spec,
                                        allowed="an existing scene spec (relative to the matrix file)")
        scenes = c.child("scenes").number(m.get("scenes", 10), lo=1, integer=True)
        split = c.child("split").choice(m.get("split", "test"), SPLITS)
        over = _overrides(m.get("set"), c.child("set"))
        test, scene = _spec_part(spec_file, scenes, split, over, c, resolve)
        train = None
        if "train" in m:
            tc = c.child("train")
            t = tc.mapping(m["train"], TRAIN_KEYS, required={"scenes"})
            train, _ = _spec_part(spec_file, tc.child("scenes").number(t["scenes"], lo=1, integer=True),
                                  tc.child("split").choice(t.get("split", "train"), SPLITS),
                                  over + _overrides(t.get("set"), tc.child("set")), tc, resolve)
        out.append(DatasetEntry(str(name), test, train, scene or str(name)))
    return tuple(out)


def model_outputs(model: Any) -> frozenset[str]:
    """What ``model`` produces: its ``outputs`` class attribute (values of :class:`Output`), plus ``forward``."""
    outs = getattr(model, "outputs", None)
    vals = frozenset(str(getattr(o, "value", o)) for o in outs) if outs is not None else DEFAULT_OUTPUTS
    return vals | {Output.FORWARD.value}


def _models(node: Any, ctx: Ctx, base: pathlib.Path, dataset_names: tuple[str, ...]) -> tuple[ModelEntry, ...]:
    from graspfactory.models.base import MODELS
    from graspfactory.models.registry import build_model

    if not isinstance(node, Mapping) or not node:
        raise ctx.error("expected a non-empty mapping of model labels", value=node,
                        allowed="label: {model, config, steps, set} or label: {model, checkpoint}")
    out = []
    for label, d in node.items():
        c = ctx.child(label)
        _label(label, c)
        m = c.mapping({} if d is None else d, MODEL_KEYS)
        name = m.get("model", label)
        if name not in MODELS:
            cc = c.child("model") if "model" in m else c
            raise cc.error("unknown model", value=name, allowed=", ".join(MODELS.names()))
        preset = c.child("config").choice(m.get("config", "lite"), ("lite", "full"))
        steps = None if m.get("steps") is None else c.child("steps").number(m["steps"], lo=1, integer=True)
        over = m.get("set") or {}
        if not isinstance(over, Mapping):
            raise c.child("set").error("expected a mapping of config keys", value=over,
                                       allowed="e.g. {batch_size: 2, lr: 0.001}")
        ckpt = m.get("checkpoint")
        if ckpt is not None:
            if not isinstance(ckpt, str) or not ckpt:
                raise c.child("checkpoint").error("expected a path", value=ckpt, allowed="a checkpoint or run dir")
            ckpt = str((base / ckpt).resolve())
            if not pathlib.Path(ckpt).exists():
                raise c.child("checkpoint").error("checkpoint not found", value=m["checkpoint"],
                                                  allowed="an existing checkpoint file or run directory")
        model_over = {k: v for k, v in over.items() if not str(k).startswith("train.")}
        try:
            from graspfactory.models.trainer import split_overrides
            mo, _ = split_overrides(name, preset, dict(over))
            probe = build_model(name, {"preset": preset, **mo} if mo else preset)
        except (ValueError, TypeError, KeyError) as e:
            raise c.child("set").error(f"{e}", value=dict(model_over), allowed="keys of the model or train config") \
                from None
        trainable = bool(getattr(probe, "trainable", True)) and any(True for _ in probe.parameters())
        if ckpt is None and not trainable and steps is not None:
            raise c.child("steps").error(f"{name} has nothing to train (an analytic baseline)", value=steps,
                                         allowed="no steps for a baseline")
        only = None if m.get("datasets") is None else _dataset_list(m["datasets"], c.child("datasets"), dataset_names)
        out.append(ModelEntry(label=str(label), model=name, config=preset, steps=steps,
                              overrides=tuple(sorted((str(k), v) for k, v in over.items())), checkpoint=ckpt,
                              outputs=model_outputs(probe), trainable=trainable, datasets=only))
    return tuple(out)


def _params(cls: type, node: Any, ctx: Ctx) -> Any:
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r}: an evaluator's Params must be a dataclass")
    fields_ = {f.name: f for f in dataclasses.fields(cls)}
    m = ctx.mapping({} if node is None else node, set(fields_))
    defaults = cls()
    kw = {}
    for k, v in m.items():
        d = getattr(defaults, k)
        c = ctx.child(k)
        if isinstance(d, bool):
            v = c.boolean(v)
        elif isinstance(d, int):
            v = c.number(v, integer=True)
        elif isinstance(d, float):
            v = c.number(v)
        elif isinstance(d, str):
            if not isinstance(v, str):
                raise c.error("expected a string", value=v, allowed=f"a string, e.g. {d!r}")
        elif isinstance(d, tuple):
            if not isinstance(v, list):
                raise c.error("expected a list", value=v, allowed=f"a list like {list(d)}")
            v = tuple(v)
        kw[k] = v
    try:
        return cls(**kw)
    except (ValueError, TypeError) as e:
        raise ctx.error(str(e), allowed=", ".join(f"{k}={getattr(defaults, k)!r}" for k in fields_)) from None


def _evaluators(node: Any, ctx: Ctx, dataset_names: tuple[str, ...]) -> tuple[EvaluatorEntry, ...]:
    if not isinstance(node, Mapping) or not node:
        raise ctx.error("expected a non-empty mapping of evaluator names", value=node,
                        allowed=", ".join(EVALUATORS.names()))
    out = []
    for name, params in node.items():
        c = ctx.child(name)
        if name not in EVALUATORS:
            raise c.error("unknown evaluator", value=name, allowed=", ".join(EVALUATORS.names()))
        cls = EVALUATORS.get(name)
        params = dict(params) if isinstance(params, Mapping) else params
        only = None
        if isinstance(params, dict) and EVALUATOR_DATASETS_KEY in params:
            only = _dataset_list(params.pop(EVALUATOR_DATASETS_KEY), c.child(EVALUATOR_DATASETS_KEY), dataset_names)
        out.append(EvaluatorEntry(str(name), _params(cls.Params, params, c),
                                  frozenset(str(getattr(o, "value", o)) for o in cls.needs), datasets=only))
    return tuple(out)
